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
    "initial CMA-ES step size, above 0 and at most 100 (the paper's simulation used 0.5, "
    "its study code 1.0-1.3)",
    gt=0.0,
    le=100.0,
)
N_SAMPLES = Option(
    "n_samples",
    "int",
    200,
    "CMA-ES-IG draws per query, clustered into k (2 to 10,000)",
    ge=2,
    le=10_000,
)
BOUNDS = Option(
    "bounds",
    "interval",
    (-1.0, 1.0),
    "the box of the representation space searched (low, high), each end within -1000..1000",
    ge=-1000.0,
    le=1000.0,
)
