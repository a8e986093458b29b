"""What every query generator shares: ask/tell, its own random stream, JSON state."""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Iterable, Sequence
from typing import Any, ClassVar, Literal

import numpy as np
from numpy.typing import ArrayLike

from ._serial import pack_rng, unpack_rng
from ._validation import FloatArray, IntArray, check_bounds, check_dim, check_k, check_query
from ._validation import check_ranking as _check_ranking
from .belief import ParticleBelief
from .dataset import project_to_dataset
from .options import BOUNDS, PROJECTION, Option

Projection = Literal["novel", "nearest"]


class QueryGenerator(ABC):
    """Proposes k items (feature vectors) to rank and learns from their ranking.

    ``ask(belief)`` returns the query, shape (k, dim). ``tell(Q, ranking)`` reports
    what was shown (after projection to a dataset this may differ from what
    ``ask`` proposed) and its ranking, most preferred first. The belief is
    updated by the caller, so every generator is compared on the same belief.
    """

    name: ClassVar[str]
    # The settings a study protocol may give this generator (see options.py).
    options: ClassVar[tuple[Option, ...]] = (PROJECTION, BOUNDS)

    def __init__(
        self,
        dim: int,
        k: int,
        seed: int | None = None,
        bounds: tuple[float, float] = (-1.0, 1.0),
        *,
        projection: Projection = "novel",
    ) -> None:
        self.dim = check_dim(dim)
        self.k = check_k(k)
        self.bounds = check_bounds(bounds)
        if projection not in PROJECTION.choices:
            raise ValueError(
                f"projection must be one of {', '.join(PROJECTION.choices)}, got {projection!r}"
            )
        self.projection: Projection = projection
        self.seed = seed
        self.rng = np.random.default_rng(seed)

    @abstractmethod
    def ask(self, belief: ParticleBelief | None = None) -> FloatArray: ...

    def project(
        self, points: ArrayLike, features: ArrayLike, *, shown: Sequence[Iterable[int]] = ()
    ) -> IntArray:
        """The k distinct dataset rows to show for the query ``points``.

        ``shown`` lists the rows of the queries already shown in this trial;
        with ``projection="novel"`` the result is never one of those sets.
        """
        avoid = shown if self.projection == "novel" else ()
        return project_to_dataset(points, features, avoid=avoid)

    def tell(self, query: ArrayLike, ranking: ArrayLike) -> None:
        """Record the ranking of a shown query; generators without a model ignore it."""
        self.check_told(query, ranking)

    def check_told(self, query: ArrayLike, ranking: ArrayLike) -> tuple[FloatArray, IntArray]:
        q = check_query(query, self.dim, self.k)
        return q, _check_ranking(ranking, self.k)

    def clip(self, x: FloatArray) -> FloatArray:
        return np.clip(x, self.bounds[0], self.bounds[1])

    # ---------------------------------------------------------------- state
    def state_dict(self) -> dict[str, Any]:
        return {
            "algorithm": self.name,
            "dim": self.dim,
            "k": self.k,
            "bounds": list(self.bounds),
            "seed": self.seed,
            "rng": pack_rng(self.rng),
            # Stored only when it is not the behaviour before the setting existed, so a
            # state stored then equals the state a replay of its trial produces now.
            **({"projection": self.projection} if self.projection != "nearest" else {}),
            **self._extra_state(),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if state.get("algorithm") != self.name:
            raise ValueError(
                f"state dict is for algorithm {state.get('algorithm')!r}, not {self.name!r}"
            )
        if int(state["dim"]) != self.dim or int(state["k"]) != self.k:
            raise ValueError(
                f"state dict is for dim={state['dim']}, k={state['k']}; "
                f"this generator has dim={self.dim}, k={self.k}"
            )
        self.bounds = check_bounds(tuple(state["bounds"]))
        self.seed = state["seed"]
        self.projection = state.get("projection", "nearest")
        self.rng = unpack_rng(state["rng"])
        self._load_extra_state(state)

    def _extra_state(self) -> dict[str, Any]:
        return {}

    def _load_extra_state(self, state: dict[str, Any]) -> None:
        return None

    def __repr__(self) -> str:
        return f"{type(self).__name__}(dim={self.dim}, k={self.k}, seed={self.seed})"
