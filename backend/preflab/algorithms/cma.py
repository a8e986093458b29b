"""CMA-ES with rank-only feedback (Hansen 2016, "The CMA Evolution Strategy: A Tutorial").

Human rankings carry no function values, so ``tell`` takes the population and
its order (best first). The update is the tutorial's active CMA-ES with the
default weights; equation numbers below refer to that tutorial. With
population k = 3 there is a single positive weight (mu = 1), so the mean moves
straight onto the best-ranked item, as in the paper's study.

Solutions CMA-ES did not sample itself can be *injected* (``tell(...,
injected=rows)``): their steps are first clipped in Mahalanobis norm, as
Hansen (2011, "Injecting external solutions into CMA-ES", arXiv:1110.4181)
prescribes, so that one far-away solution cannot drag the mean, the paths and
the covariance further than a sample of the distribution could.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ._serial import pack_array, unpack_array
from ._validation import FloatArray, check_dim, check_positive, check_ranking

_EPS = 1e-8  # floor for eigenvalues of C that rounding pushed below zero
_SIGMA_MAX = 1e32


class CMAES:
    """The search distribution N(m, sigma^2 C) and its update from ranked samples.

    >>> import numpy as np
    >>> es = CMAES(mean=np.zeros(2), sigma=0.5, population_size=3)
    >>> x = es.sample(np.random.default_rng(0), 3)
    >>> es.tell(x, ranking=[2, 0, 1])  # x[2] best, x[1] worst
    >>> bool(np.allclose(es.mean, x[2]))
    True
    """

    def __init__(self, mean: ArrayLike, sigma: float, population_size: int) -> None:
        m = np.array(mean, dtype=np.float64)
        self.dim = n = check_dim(m.shape[0] if m.ndim == 1 else 0)
        if not np.all(np.isfinite(m)):
            raise ValueError("CMA-ES mean must be finite")
        self.sigma = check_positive("sigma", sigma)
        if not isinstance(population_size, int | np.integer) or population_size < 2:
            raise ValueError(f"population_size must be an integer >= 2, got {population_size!r}")
        lam = self.population_size = int(population_size)
        mu = self.mu = lam // 2

        # Default weights (eq. 49) and the variance-effective selection masses.
        w_prime = np.array([math.log((lam + 1) / 2) - math.log(i + 1) for i in range(lam)])
        self.mu_eff = float(np.sum(w_prime[:mu]) ** 2 / np.sum(w_prime[:mu] ** 2))
        mu_eff_minus = float(np.sum(w_prime[mu:]) ** 2 / np.sum(w_prime[mu:] ** 2))

        # Learning rates for the covariance (eqs. 55-57).
        alpha_cov = 2.0
        self.c1 = alpha_cov / ((n + 1.3) ** 2 + self.mu_eff)
        self.cmu = min(
            1 - self.c1 - 1e-8,
            alpha_cov
            * (self.mu_eff - 2 + 1 / self.mu_eff)
            / ((n + 2) ** 2 + alpha_cov * self.mu_eff / 2),
        )
        # Negative weights scaled so the active update stays positive definite (eqs. 50-53).
        # With mu = 1 (population 2 or 3, the paper's study) mu_eff = 1 and cmu = 0: the
        # rank-mu update is off and the bounds that divide by cmu do not constrain.
        min_alpha = min(
            1 + self.c1 / self.cmu if self.cmu > 0 else math.inf,
            1 + (2 * mu_eff_minus) / (self.mu_eff + 2),
            (1 - self.c1 - self.cmu) / (n * self.cmu) if self.cmu > 0 else math.inf,
        )
        positive_sum = np.sum(w_prime[w_prime > 0])
        negative_sum = np.sum(np.abs(w_prime[w_prime < 0]))
        self.weights: FloatArray = np.where(
            w_prime >= 0, w_prime / positive_sum, min_alpha / negative_sum * w_prime
        )
        self.cm = 1.0  # learning rate of the mean (eq. 54)

        # Step-size control (eq. 55) and cumulation for the rank-one update (eq. 56).
        self.c_sigma = (self.mu_eff + 2) / (n + self.mu_eff + 5)
        self.d_sigma = 1 + 2 * max(0.0, math.sqrt((self.mu_eff - 1) / (n + 1)) - 1) + self.c_sigma
        self.cc = (4 + self.mu_eff / n) / (n + 4 + 2 * self.mu_eff / n)
        # E||N(0, I)||, the yardstick for the step-size path.
        self.chi_n = math.sqrt(n) * (1.0 - 1.0 / (4.0 * n) + 1.0 / (21.0 * n**2))
        # Longest Mahalanobis step ||C^(-1/2) y|| an injected solution may make: Hansen's
        # (2011, arXiv:1110.4181) c_y = sqrt(n) + 2n / (n + 2), a little above E||N(0, I)||
        # (about sqrt(n)), so that only steps longer than almost any sample's are shortened
        # (the same bound as pycma's repair_genotype).
        self.injection_bound = math.sqrt(n) + 2.0 * n / (n + 2.0)

        self.mean: FloatArray = m
        self.C: FloatArray = np.eye(n)
        self.p_sigma: FloatArray = np.zeros(n)
        self.p_c: FloatArray = np.zeros(n)
        self.generation = 0
        # Eigen-decomposition C = B diag(D^2) B^T, cached until the next update.
        self._B: FloatArray | None = None
        self._D: FloatArray | None = None

    # ----------------------------------------------------------- sampling
    def eigen(self) -> tuple[FloatArray, FloatArray]:
        if self._B is None or self._D is None:
            self.C = (self.C + self.C.T) / 2
            d2, b = np.linalg.eigh(self.C)
            d = np.sqrt(np.where(d2 < 0, _EPS, d2))
            self.C = (b * d**2) @ b.T
            self._B, self._D = b, d
        return self._B, self._D

    def sample(self, rng: np.random.Generator, n: int) -> FloatArray:
        """n draws x = m + sigma * B D z with z ~ N(0, I) (eqs. 38-40), shape (n, d)."""
        b, d = self.eigen()
        z = rng.standard_normal((n, self.dim))
        return self.mean + self.sigma * (z @ (b * d).T)

    def clip_injected(self, x: ArrayLike) -> FloatArray:
        """``x`` as CMA-ES learns from it when it was not sampled from N(m, sigma^2 C).

        Hansen (2011, "Injecting external solutions into CMA-ES", arXiv:1110.4181):
        the step y = (x - m) / sigma is scaled by min(1, c_y / ||C^(-1/2) y||), so
        that its Mahalanobis norm is at most c_y = ``injection_bound``. Without it,
        one injected solution far from the mean (in units of the distribution)
        moves the mean onto itself, lengthens the step-size path by its full
        Mahalanobis length (sigma grows by exp of it) and stretches C along it.

        >>> import numpy as np
        >>> es = CMAES(mean=np.zeros(2), sigma=0.1, population_size=4)
        >>> es.clip_injected([3.0, 4.0]).round(4).tolist()  # 50 sigmas away -> c_y = 2.4142
        [0.1449, 0.1931]
        """
        b, d = self.eigen()
        x = np.asarray(x, dtype=np.float64)
        y = (x - self.mean) / self.sigma
        length = float(np.linalg.norm(((b / d) @ b.T) @ y))  # ||C^(-1/2) y||, C^(-1/2) = B D^-1 B^T
        if length <= self.injection_bound:
            return x
        return np.asarray(self.mean + self.sigma * (self.injection_bound / length) * y)

    # ------------------------------------------------------------- update
    def tell(
        self, solutions: ArrayLike, ranking: ArrayLike, *, injected: Sequence[int] = ()
    ) -> None:
        """Update from a ranked population; ``ranking`` lists rows of ``solutions``, best first.

        ``injected``: rows of ``solutions`` that were not sampled by ``sample``
        (e.g. chosen by someone else); they are clipped by ``clip_injected``
        first. Without it the update is the tutorial's, unchanged.
        """
        x = np.asarray(solutions, dtype=np.float64)
        if x.shape != (self.population_size, self.dim):
            raise ValueError(
                f"CMA-ES needs all {self.population_size} solutions of dimension {self.dim}, "
                f"got shape {x.shape}"
            )
        if not np.all(np.isfinite(x)):
            raise ValueError("solutions contain NaN or infinite values")
        order = check_ranking(ranking, self.population_size)
        rows = [int(i) for i in injected]
        if rows:
            if len(set(rows)) != len(rows) or not all(0 <= i < len(x) for i in rows):
                raise ValueError(
                    f"injected must list distinct rows of the {len(x)} solutions, got {rows}"
                )
            x = x.copy()
            for i in rows:
                x[i] = self.clip_injected(x[i])

        self.generation += 1
        b, d = self.eigen()
        self._B, self._D = None, None

        y = (x[order] - self.mean) / self.sigma  # ranked steps, ~ N(0, C)
        y_w = self.weights[: self.mu] @ y[: self.mu]  # eq. 41
        self.mean = self.mean + self.cm * self.sigma * y_w  # eq. 42

        c_inv_sqrt = (b / d) @ b.T  # C^(-1/2) = B D^-1 B^T
        self.p_sigma = (1 - self.c_sigma) * self.p_sigma + math.sqrt(
            self.c_sigma * (2 - self.c_sigma) * self.mu_eff
        ) * (c_inv_sqrt @ y_w)  # eq. 43
        norm_p_sigma = float(np.linalg.norm(self.p_sigma))
        self.sigma *= math.exp((self.c_sigma / self.d_sigma) * (norm_p_sigma / self.chi_n - 1))
        self.sigma = min(self.sigma, _SIGMA_MAX)  # eq. 44

        # Stall the rank-one path while the step-size path is long (p. 28).
        h_left = norm_p_sigma / math.sqrt(1 - (1 - self.c_sigma) ** (2 * (self.generation + 1)))
        h_sigma = 1.0 if h_left < (1.4 + 2 / (self.dim + 1)) * self.chi_n else 0.0
        self.p_c = (1 - self.cc) * self.p_c + h_sigma * math.sqrt(
            self.cc * (2 - self.cc) * self.mu_eff
        ) * y_w  # eq. 45

        # Negative weights act on Mahalanobis-normalised steps (eq. 46).
        w_io = self.weights * np.where(
            self.weights >= 0,
            1.0,
            self.dim / (np.linalg.norm(c_inv_sqrt @ y.T, axis=0) ** 2 + _EPS),
        )
        delta_h_sigma = (1 - h_sigma) * self.cc * (2 - self.cc)
        rank_one = np.outer(self.p_c, self.p_c)
        rank_mu = (y.T * w_io) @ y
        self.C = (
            (1 + self.c1 * delta_h_sigma - self.c1 - self.cmu * float(np.sum(self.weights)))
            * self.C
            + self.c1 * rank_one
            + self.cmu * rank_mu
        )  # eq. 47

    # -------------------------------------------------------------- state
    def state_dict(self) -> dict[str, Any]:
        return {
            "dim": self.dim,
            "population_size": self.population_size,
            "generation": self.generation,
            "mean": self.mean.tolist(),
            "sigma": self.sigma,
            "C": pack_array(self.C),
            "p_sigma": self.p_sigma.tolist(),
            "p_c": self.p_c.tolist(),
            "B": None if self._B is None else pack_array(self._B),
            "D": None if self._D is None else pack_array(self._D),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if int(state["dim"]) != self.dim or int(state["population_size"]) != self.population_size:
            raise ValueError(
                f"CMA-ES state is for dim={state['dim']}, population {state['population_size']}; "
                f"this one has dim={self.dim}, population {self.population_size}"
            )
        self.generation = int(state["generation"])
        self.mean = np.asarray(state["mean"], dtype=np.float64)
        self.sigma = float(state["sigma"])
        self.C = unpack_array(state["C"]).astype(np.float64)
        self.p_sigma = np.asarray(state["p_sigma"], dtype=np.float64)
        self.p_c = np.asarray(state["p_c"], dtype=np.float64)
        self._B = None if state["B"] is None else unpack_array(state["B"]).astype(np.float64)
        self._D = None if state["D"] is None else unpack_array(state["D"]).astype(np.float64)
