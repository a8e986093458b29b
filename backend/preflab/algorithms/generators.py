"""CMA-ES, CMA-ES-IG (the paper's Algorithm 1) and a random baseline."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike

from ._validation import FloatArray, check_positive
from .base import QueryGenerator
from .belief import ParticleBelief
from .cma import CMAES
from .kmeans import kmeans
from .options import BOUNDS, N_SAMPLES, SIGMA, Option


class CMAESGenerator(QueryGenerator):
    """Plain CMA-ES: the query is k draws from N(m, sigma^2 C), clipped to the box.

    The population is k, the items of one query, as in the paper.

    >>> gen = CMAESGenerator(dim=4, k=3, seed=0)
    >>> Q = gen.ask()
    >>> Q.shape
    (3, 4)
    >>> gen.tell(Q, [1, 0, 2])
    """

    name: ClassVar[str] = "cmaes"
    options: ClassVar[tuple[Option, ...]] = (SIGMA, BOUNDS)

    def __init__(
        self,
        dim: int,
        k: int,
        seed: int | None = None,
        *,
        sigma: float = 0.5,
        mean: ArrayLike | None = None,
        bounds: tuple[float, float] = (-1.0, 1.0),
    ) -> None:
        super().__init__(dim, k, seed, bounds)
        m = np.zeros(self.dim) if mean is None else np.asarray(mean, dtype=np.float64)
        if m.shape != (self.dim,):
            raise ValueError(f"mean must have shape ({self.dim},), got {m.shape}")
        self.es = CMAES(mean=m, sigma=check_positive("sigma", sigma), population_size=self.k)

    def ask(self, belief: ParticleBelief | None = None) -> FloatArray:
        return self.clip(self.es.sample(self.rng, self.k))

    def tell(self, query: ArrayLike, ranking: ArrayLike) -> None:
        q, r = self.check_told(query, ranking)
        self.es.tell(q, r)

    def _extra_state(self) -> dict[str, Any]:
        return {"cma": self.es.state_dict()}

    def _load_extra_state(self, state: dict[str, Any]) -> None:
        self.es.load_state_dict(state["cma"])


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
    options: ClassVar[tuple[Option, ...]] = (SIGMA, N_SAMPLES, BOUNDS)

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
    ) -> None:
        super().__init__(dim, k, seed, sigma=sigma, mean=mean, bounds=bounds)
        if not isinstance(n_samples, int | np.integer) or n_samples < self.k:
            raise ValueError(f"n_samples must be an integer >= k={self.k}, got {n_samples!r}")
        self.n_samples = int(n_samples)

    def ask(self, belief: ParticleBelief | None = None) -> FloatArray:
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
