"""The settings a generator takes from a study protocol, declared beside the generator.

Each generator class lists its protocol-settable options in ``options``; the
protocol schema builds its ``optimizer`` fields from these declarations and the
study server passes exactly these names to the generator, so an option is
declared once, where the algorithm that uses it lives.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

OptionKind = Literal["float", "int", "interval"]
OptionValue = float | int | tuple[float, float]


@dataclass(frozen=True)
class Option:
    """One protocol setting of a generator: its type, default, documented range and meaning.

    ``interval`` options are (low, high) pairs with low < high, e.g. the search box.
    """

    name: str
    kind: OptionKind
    default: OptionValue
    description: str
    gt: float | None = None  # exclusive lower bound
    ge: float | None = None  # inclusive lower bound
    le: float | None = None  # inclusive upper bound


SIGMA = Option(
    "sigma",
    "float",
    0.5,
    "initial CMA-ES step size (the paper's simulation used 0.5, its study code 1.0-1.3)",
    gt=0.0,
)
N_SAMPLES = Option("n_samples", "int", 200, "CMA-ES-IG draws per query, clustered into k", ge=2)
BOUNDS = Option(
    "bounds", "interval", (-1.0, 1.0), "the box of the representation space searched (low, high)"
)
