"""The settings a generator takes from a study protocol, declared beside the generator.

Each generator class lists its protocol-settable options in ``options``; the
protocol schema builds its ``optimizer`` fields from these declarations and the
study server passes exactly these names to the generator, so an option is
declared once, where the algorithm that uses it lives.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

OptionKind = Literal["float", "int", "interval", "choice"]
OptionValue = float | int | str | tuple[float, float]


@dataclass(frozen=True)
class Option:
    """One protocol setting of a generator: its type, default, documented range and meaning.

    ``interval`` options are (low, high) pairs with low < high, e.g. the search box;
    ``choice`` options are one of the strings in ``choices``.

    ``legacy`` is the value that reproduces what the generator did before the
    option existed, when that differs from ``default``: a study stored before
    then must replay with it (its stored protocol lacks the option), while new
    studies get ``default``. None: the default is the old behaviour.
    """

    name: str
    kind: OptionKind
    default: OptionValue
    description: str
    gt: float | None = None  # exclusive lower bound
    ge: float | None = None  # inclusive lower bound
    le: float | None = None  # inclusive upper bound
    choices: tuple[str, ...] = ()
    legacy: OptionValue | None = None

    def __post_init__(self) -> None:
        if self.kind == "choice" and self.default not in self.choices:
            raise ValueError(
                f"option {self.name!r}: default {self.default!r} not in {self.choices}"
            )
        if self.kind == "choice" and self.legacy is not None and self.legacy not in self.choices:
            raise ValueError(f"option {self.name!r}: legacy {self.legacy!r} not in {self.choices}")

    @property
    def replay_value(self) -> OptionValue:
        """The value for a stored protocol that does not name this option."""
        return self.default if self.legacy is None else self.legacy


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
SIGMA_FLOOR = Option(
    "sigma_floor",
    "choice",
    "shown-items",
    "CMA-ES step-size floor: 'shown-items' (before each update sigma is raised so that the "
    "search distribution is no narrower than the dataset items actually shown) or 'none' "
    "(CMA-ES's own step size, as in the paper and in PrefLab before)",
    choices=("shown-items", "none"),
    legacy="none",
)
PROJECTION = Option(
    "projection",
    "choice",
    "novel",
    "how query points become dataset items: 'novel' (the nearest items, but never a set "
    "already shown in the trial) or 'nearest' (the nearest items, as PrefLab did before)",
    choices=("novel", "nearest"),
    legacy="nearest",
)
BOUNDS = Option(
    "bounds",
    "interval",
    (-1.0, 1.0),
    "the box of the representation space searched (low, high), each end within -1000..1000",
    ge=-1000.0,
    le=1000.0,
)
SEARCH = Option(
    "search",
    "choice",
    "lbfgs",
    "Infogain's search for the query: 'lbfgs' (256 random queries scored, the 8 best refined "
    "by L-BFGS-B to convergence), 'reference' (the paper's code: one random start, L-BFGS-B) "
    "or 'adam' (4 starts x 60 Adam steps, PrefLab's search before it was calibrated)",
    choices=("lbfgs", "reference", "adam"),
    legacy="adam",
)
OMEGA_HAT = Option(
    "omega_hat",
    "choice",
    "mean",
    "Infogain's estimate in the first entropy term of eq. 5: the posterior 'mean' "
    "(the reference code's) or the 'map' particle (the paper's text)",
    choices=("mean", "map"),
)
# CMA-ES-IG's top-two Thompson slots (see generators.CMAESIGGenerator and slots.py).
# Off is spelt 'none' (as sigma_floor's), not 'off': YAML reads a bare `off` as false.
# The defaults of start and threshold are placeholders until simulations choose them.
BELIEF_SLOTS = Option(
    "belief_slots",
    "choice",
    "none",
    "CMA-ES-IG's belief slots (top-two Thompson sampling): 'none' (every item of a query is "
    "CMA-ES-IG's, as in the paper), 'fixed' (from ranking belief_slots_start on, two of the k "
    "items are the belief's recommendation and a challenger drawn from the belief) or "
    "'adaptive' (the same, from the first query at which the belief's probability that its "
    "recommendation is the best item reaches belief_slots_threshold; then for the rest of the "
    "trial); needs k >= 3",
    choices=("none", "fixed", "adaptive"),
)
BELIEF_SLOTS_START = Option(
    "belief_slots_start",
    "int",
    6,
    "with belief_slots 'fixed': the first ranking (counted from 1) whose query has the belief "
    "slots, 1 to 200",
    ge=1,
    le=200,
)
BELIEF_SLOTS_THRESHOLD = Option(
    "belief_slots_threshold",
    "float",
    0.5,
    "with belief_slots 'adaptive': the probability (above 0, at most 1) that the belief's "
    "recommendation is the best item, estimated from its particles, at which the belief "
    "slots start",
    gt=0.0,
    le=1.0,
)
