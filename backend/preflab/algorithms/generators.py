"""CMA-ES, CMA-ES-IG (the paper's Algorithm 1) and a random baseline."""

from __future__ import annotations

from typing import Any, ClassVar, Literal

import numpy as np
from numpy.typing import ArrayLike

from ._validation import FloatArray, check_positive
from .base import Projection, QueryGenerator
from .belief import ParticleBelief
from .cma import CMAES
from .kmeans import kmeans
from .options import BOUNDS, N_SAMPLES, PROJECTION, SIGMA, SIGMA_FLOOR, Option

SigmaFloor = Literal["shown-items", "none"]


def _spread(points: FloatArray, mean: FloatArray) -> float:
    """Mean Euclidean distance of the points from the search mean."""
    return float(np.mean(np.linalg.norm(points - mean, axis=1)))


class CMAESGenerator(QueryGenerator):
    """Plain CMA-ES: the query is k draws from N(m, sigma^2 C), clipped to the box.

    The population is k, the items of one query, as in the paper.

    ``sigma_floor="shown-items"`` keeps the search distribution from becoming
    narrower than what a dataset can show: when the items shown (after
    projection) lie farther from the mean than the points proposed, sigma is
    scaled by that ratio before the update. Without it, sigma keeps shrinking
    once the distribution is narrower than the gaps between items, every
    query lands on the same few items, and the ranking teaches nothing new
    (measured in ``benchmarks/late_rounds.py``). Shown points equal to the
    proposed ones (no dataset) leave sigma as it is. ``"none"`` is CMA-ES's
    own step size, as in the paper.

    >>> gen = CMAESGenerator(dim=4, k=3, seed=0)
    >>> Q = gen.ask()
    >>> Q.shape
    (3, 4)
    >>> gen.tell(Q, [1, 0, 2])
    """

    name: ClassVar[str] = "cmaes"
    options: ClassVar[tuple[Option, ...]] = (SIGMA, SIGMA_FLOOR, PROJECTION, BOUNDS)

    def __init__(
        self,
        dim: int,
        k: int,
        seed: int | None = None,
        *,
        sigma: float = 0.5,
        mean: ArrayLike | None = None,
        bounds: tuple[float, float] = (-1.0, 1.0),
        projection: Projection = "novel",
        sigma_floor: SigmaFloor = "shown-items",
    ) -> None:
        super().__init__(dim, k, seed, bounds, projection=projection)
        m = np.zeros(self.dim) if mean is None else np.asarray(mean, dtype=np.float64)
        if m.shape != (self.dim,):
            raise ValueError(f"mean must have shape ({self.dim},), got {m.shape}")
        if sigma_floor not in SIGMA_FLOOR.choices:
            raise ValueError(
                f"sigma_floor must be one of {', '.join(SIGMA_FLOOR.choices)}, got {sigma_floor!r}"
            )
        self.sigma_floor: SigmaFloor = sigma_floor
        self.es = CMAES(mean=m, sigma=check_positive("sigma", sigma), population_size=self.k)
        # Spread of the last proposed query around the mean (for sigma_floor).
        self.proposed_spread: float | None = None

    def _propose(self) -> FloatArray:
        return self.clip(self.es.sample(self.rng, self.k))

    def ask(self, belief: ParticleBelief | None = None) -> FloatArray:
        query = self._propose()
        if self.sigma_floor != "none":
            self.proposed_spread = _spread(query, self.es.mean)
        return query

    def tell(self, query: ArrayLike, ranking: ArrayLike) -> None:
        q, r = self.check_told(query, ranking)
        if self.sigma_floor == "shown-items" and self.proposed_spread:
            shown = _spread(q, self.es.mean)
            if shown > self.proposed_spread:
                self.es.sigma *= shown / self.proposed_spread
        self.proposed_spread = None
        self.es.tell(q, r)

    def _extra_state(self) -> dict[str, Any]:
        state: dict[str, Any] = {"cma": self.es.state_dict()}
        # Stored only when on, so states stored before the setting existed replay equal.
        if self.sigma_floor != "none":
            state["sigma_floor"] = self.sigma_floor
            state["proposed_spread"] = self.proposed_spread
        return state

    def _load_extra_state(self, state: dict[str, Any]) -> None:
        self.es.load_state_dict(state["cma"])
        self.sigma_floor = state.get("sigma_floor", "none")
        self.proposed_spread = state.get("proposed_spread")


class CMAESIGGenerator(CMAESGenerator):
    """CMA-ES-IG (Algorithm 1): cluster many CMA-ES samples, show the k centroids.

    D = ``n_samples`` draws from N(m, sigma^2 C) are clipped to the box and
    quantised by k-means into k clusters; the centroids are the query, so the
    items are spread over the search distribution (easy to tell apart) while
    the distribution itself still moves towards what the user ranks highly.
    The user's ranking of the centroids is told to CMA-ES as its population.

    >>> gen = CMAESIGGenerator(dim=4, k=4, seed=0, n_samples=200)
    >>> Q = gen.ask()
    >>> Q.shape
    (4, 4)
    """

    name: ClassVar[str] = "cmaes-ig"
    options: ClassVar[tuple[Option, ...]] = (SIGMA, N_SAMPLES, SIGMA_FLOOR, PROJECTION, BOUNDS)

    def __init__(
        self,
        dim: int,
        k: int,
        seed: int | None = None,
        *,
        sigma: float = 0.5,
        n_samples: int = 200,
        mean: ArrayLike | None = None,
        bounds: tuple[float, float] = (-1.0, 1.0),
        projection: Projection = "novel",
        sigma_floor: SigmaFloor = "shown-items",
    ) -> None:
        super().__init__(
            dim,
            k,
            seed,
            sigma=sigma,
            mean=mean,
            bounds=bounds,
            projection=projection,
            sigma_floor=sigma_floor,
        )
        if not isinstance(n_samples, int | np.integer) or n_samples < self.k:
            raise ValueError(f"n_samples must be an integer >= k={self.k}, got {n_samples!r}")
        self.n_samples = int(n_samples)

    def _propose(self) -> FloatArray:
        samples = self.clip(self.es.sample(self.rng, self.n_samples))  # S ~ N(mu, C)
        return kmeans(samples, self.k, self.rng).centroids  # Q <- KMeans(S, K)

    def _extra_state(self) -> dict[str, Any]:
        return {**super()._extra_state(), "n_samples": self.n_samples}

    def _load_extra_state(self, state: dict[str, Any]) -> None:
        super()._load_extra_state(state)
        self.n_samples = int(state["n_samples"])


class RandomGenerator(QueryGenerator):
    """k points uniform in the box: a sanity baseline that learns nothing."""

    name: ClassVar[str] = "random"

    def ask(self, belief: ParticleBelief | None = None) -> FloatArray:
        low, high = self.bounds
        return self.rng.uniform(low, high, size=(self.k, self.dim))
