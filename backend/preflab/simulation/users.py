"""Simulated users with a hidden linear reward R(x) = omega* . x."""

from __future__ import annotations

from typing import Literal

import numpy as np

from preflab.algorithms._validation import FloatArray, IntArray, check_positive, check_query

UserNoise = Literal["deterministic", "plackett-luce"]


class SimulatedUser:
    """Ranks queries by a hidden reward vector.

    ``noise="deterministic"`` ranks by true reward (what produced the paper's
    Table 1); ``noise="plackett-luce"`` samples the ranking from the
    Plackett-Luce model with the given rationality (the paper's text), so
    robustness to inconsistent users can be measured.

    >>> import numpy as np
    >>> user = SimulatedUser(np.array([1.0, 0.0]), rng=np.random.default_rng(0))
    >>> user.rank(np.array([[0.0, 1.0], [1.0, 0.0], [-1.0, 0.0]])).tolist()
    [1, 0, 2]
    """

    def __init__(
        self,
        omega: FloatArray,
        *,
        rng: np.random.Generator,
        noise: UserNoise = "deterministic",
        rationality: float = 10.0,
    ) -> None:
        if noise not in ("deterministic", "plackett-luce"):
            raise ValueError(f"noise must be 'deterministic' or 'plackett-luce', got {noise!r}")
        self.omega = np.asarray(omega, dtype=np.float64)
        self.noise: UserNoise = noise
        self.rationality = check_positive("rationality", rationality)
        self.rng = rng

    def rank(self, query: FloatArray) -> IntArray:
        """Row indices of ``query``, most preferred first."""
        q = check_query(query, self.omega.shape[0])
        rewards = q @ self.omega
        if self.noise == "deterministic":
            return np.argsort(-rewards, kind="stable").astype(np.intp)
        # Sequential choice without replacement (Gumbel-max gives the same law in one sort).
        gumbel = self.rng.gumbel(size=rewards.shape[0])
        return np.argsort(-(self.rationality * rewards + gumbel), kind="stable").astype(np.intp)
