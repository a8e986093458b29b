"""Information-gain queries (the paper's eq. 5), the active-learning baseline.

    Q* = argmax_Q  H(ranking | Q, omega_hat) - E_omega[ H(ranking | Q, omega) ]

The first term wants the current estimate omega_hat (the posterior mean, as in
the reference code) to be unsure how the user will rank Q; the second wants
every plausible omega to be sure, i.e. items far apart. The expectation is
taken under the *weighted* posterior particles (the reference code averaged
unweighted prior samples, which ignores everything learned). With
``objective="mutual-information"`` the first term is the entropy of the
posterior-predictive ranking distribution instead, which makes the objective
the exact mutual information I(omega; ranking | Q).

Rankings are full Plackett-Luce orderings (all k! of them) for k <= 4 and the
top choice beyond. The objective and its analytic gradient are vectorised over
particles and over a batch of queries.

The objective has many local optima, so the search is global by many starts
and local by L-BFGS-B run to convergence (``search="lbfgs"``, the default):
``n_candidates`` random queries are scored, the ``n_starts`` best are refined
by L-BFGS-B with the analytic gradient until SciPy's convergence test holds
(largest projected-gradient component below ``gtol`` or a relative objective
change below ``ftol``), and the best result wins. The calibration behind the
default counts is ``benchmarks/infogain_convergence.py`` (results in
``benchmarks/results/infogain_convergence.md``). ``search="reference"`` is the
paper's code's search: one random start, L-BFGS-B to convergence.
``search="adam"`` is the search of PrefLab before the calibration (4 random
starts, 60 projected Adam steps, not converged), kept so that studies created
with it replay exactly.
"""

from __future__ import annotations

from typing import Any, ClassVar, Literal

import numpy as np

from ._validation import FloatArray
from .base import Projection, QueryGenerator
from .belief import ParticleBelief, systematic_resample
from .likelihood import OutcomeSet, grad_rewards, outcome_log_probs, outcome_set
from .options import BOUNDS, OMEGA_HAT, PROJECTION, SEARCH, Option

Objective = Literal["paper", "mutual-information"]
Search = Literal["lbfgs", "reference", "adam"]
Estimate = Literal["mean", "map"]

# Defaults of each search, measured by benchmarks/infogain_convergence.py.
_SEARCH_DEFAULTS: dict[str, dict[str, int]] = {
    "lbfgs": {"n_starts": 8, "n_candidates": 256},
    "reference": {"n_starts": 1, "n_candidates": 0},
    "adam": {"n_starts": 4, "n_candidates": 0},
}
# Chunk of candidate queries scored at once: (chunk, particles, k!) arrays stay ~10 MB.
_SCORE_CHUNK = 32


def _entropy_and_coef(log_p: FloatArray) -> tuple[FloatArray, FloatArray]:
    """H = -sum_m P_m L_m and dH/dL-weighted coefficients -P_m L_m.

    dH/dR = sum_m (-P_m L_m) dL_m/dR, because sum_m P_m dL_m/dR = 0.
    """
    p = np.exp(log_p)
    coef = -p * log_p
    return coef.sum(axis=-1), coef


def infogain_objective(
    queries: FloatArray,
    particles: FloatArray,
    weights: FloatArray,
    rationality: float,
    outcomes: OutcomeSet,
    objective: Objective = "paper",
    omega_hat: FloatArray | None = None,
) -> tuple[FloatArray, FloatArray]:
    """Value (B,) and gradient (B, k, d) of eq. 5 for a batch of queries (B, k, d)."""
    beta = rationality
    rewards = beta * np.swapaxes(queries @ particles.T, 1, 2)  # (B, n, k)
    log_p, terms = outcome_log_probs(rewards, outcomes)  # (B, n, M)
    h_user, coef_user = _entropy_and_coef(log_p)
    expected_h = h_user @ weights  # E_omega[H(ranking | Q, omega)], (B,)
    d_expected = grad_rewards(coef_user, terms, outcomes) * weights[None, :, None]  # (B, n, k)

    if objective == "paper":
        if omega_hat is None:
            omega_hat = weights @ particles
        r_hat = beta * (queries @ omega_hat)  # (B, k)
        log_p_hat, terms_hat = outcome_log_probs(r_hat, outcomes)
        h_robot, coef_hat = _entropy_and_coef(log_p_hat)
        d_hat = grad_rewards(coef_hat, terms_hat, outcomes)  # (B, k)
        grad_q = beta * d_hat[:, :, None] * omega_hat[None, None, :]
        d_rewards = -d_expected
    elif objective == "mutual-information":
        p_bar = np.einsum("bnm,n->bm", np.exp(log_p), weights)  # predictive, (B, M)
        log_p_bar = np.log(np.maximum(p_bar, 1e-300))
        h_robot = -np.sum(p_bar * log_p_bar, axis=-1)
        # dH(P_bar)/dR_n = w_n sum_m (-P_nm log P_bar_m) dL_nm/dR_n
        coef_pred = -np.exp(log_p) * log_p_bar[:, None, :]
        d_pred = grad_rewards(coef_pred, terms, outcomes) * weights[None, :, None]
        grad_q = np.zeros_like(queries)
        d_rewards = d_pred - d_expected
    else:
        raise ValueError(f"objective must be 'paper' or 'mutual-information', got {objective!r}")

    grad_q = grad_q + beta * (np.swapaxes(d_rewards, 1, 2) @ particles)
    return h_robot - expected_h, grad_q


def infogain_values(
    queries: FloatArray,
    particles: FloatArray,
    weights: FloatArray,
    rationality: float,
    outcomes: OutcomeSet,
    objective: Objective = "paper",
    omega_hat: FloatArray | None = None,
) -> FloatArray:
    """The value (B,) of eq. 5 alone, as :func:`infogain_objective` computes it (for screening).

    The same operations in the same order as there, so the values are equal to
    the last bit; the gradient's terms are not computed.
    """
    beta = rationality
    rewards = beta * np.swapaxes(queries @ particles.T, 1, 2)
    log_p, _ = outcome_log_probs(rewards, outcomes)
    p = np.exp(log_p)
    expected_h = (-p * log_p).sum(axis=-1) @ weights
    if objective == "paper":
        if omega_hat is None:
            omega_hat = weights @ particles
        log_p_hat, _ = outcome_log_probs(beta * (queries @ omega_hat), outcomes)
        h_robot = (-np.exp(log_p_hat) * log_p_hat).sum(axis=-1)
    elif objective == "mutual-information":
        p_bar = np.einsum("bnm,n->bm", p, weights)
        log_p_bar = np.log(np.maximum(p_bar, 1e-300))
        h_robot = -np.sum(p_bar * log_p_bar, axis=-1)
    else:
        raise ValueError(f"objective must be 'paper' or 'mutual-information', got {objective!r}")
    return np.asarray(h_robot - expected_h, dtype=np.float64)


class InfogainGenerator(QueryGenerator):
    """Maximise eq. 5 over Q in the box (see the module docstring for the search).

    ``omega_hat`` is the estimate in the first term: the posterior ``"mean"``
    (the reference code's, and PrefLab's estimate everywhere else) or the
    ``"map"`` particle (the paper's text).

    >>> from preflab.algorithms.belief import ParticleBelief
    >>> belief = ParticleBelief(dim=4, n_particles=1000, seed=1)
    >>> gen = InfogainGenerator(dim=4, k=4, seed=0)
    >>> gen.ask(belief).shape
    (4, 4)
    """

    name: ClassVar[str] = "infogain"
    options: ClassVar[tuple[Option, ...]] = (SEARCH, OMEGA_HAT, PROJECTION, BOUNDS)

    def __init__(
        self,
        dim: int,
        k: int,
        seed: int | None = None,
        *,
        objective: Objective = "paper",
        search: Search = "lbfgs",
        omega_hat: Estimate = "mean",
        n_starts: int | None = None,
        n_candidates: int | None = None,
        n_steps: int = 60,
        learning_rate: float = 0.08,
        gtol: float = 1e-5,
        ftol: float = 1e-9,
        max_iter: int = 500,
        max_particles: int | None = 2000,
        bounds: tuple[float, float] = (-1.0, 1.0),
        projection: Projection = "novel",
    ) -> None:
        super().__init__(dim, k, seed, bounds, projection=projection)
        if objective not in ("paper", "mutual-information"):
            raise ValueError(
                f"objective must be 'paper' or 'mutual-information', got {objective!r}"
            )
        if search not in _SEARCH_DEFAULTS:
            raise ValueError(f"search must be one of {', '.join(_SEARCH_DEFAULTS)}, got {search!r}")
        if omega_hat not in ("mean", "map"):
            raise ValueError(f"omega_hat must be 'mean' or 'map', got {omega_hat!r}")
        defaults = _SEARCH_DEFAULTS[search]
        n_starts = defaults["n_starts"] if n_starts is None else n_starts
        n_candidates = defaults["n_candidates"] if n_candidates is None else n_candidates
        for label, value in (("n_starts", n_starts), ("n_steps", n_steps), ("max_iter", max_iter)):
            if not isinstance(value, int | np.integer) or value < 1:
                raise ValueError(f"{label} must be a positive integer, got {value!r}")
        if not isinstance(n_candidates, int | np.integer) or n_candidates < 0:
            raise ValueError(f"n_candidates must be a non-negative integer, got {n_candidates!r}")
        if max_particles is not None and max_particles < 2:
            raise ValueError(f"max_particles must be >= 2 or None, got {max_particles!r}")
        self.objective: Objective = objective
        self.search: Search = search
        self.omega_hat: Estimate = omega_hat
        self.n_starts = int(n_starts)
        self.n_candidates = int(n_candidates)
        self.n_steps = int(n_steps)
        self.learning_rate = float(learning_rate)
        self.gtol = float(gtol)
        self.ftol = float(ftol)
        self.max_iter = int(max_iter)
        self.max_particles = max_particles
        self.outcomes = outcome_set(self.k)
        # What the last ask() did: objective value, L-BFGS-B iterations and
        # objective evaluations summed over starts (for benchmarks).
        self.last_search: dict[str, float] = {}

    def _posterior_sample(self, belief: ParticleBelief) -> tuple[FloatArray, FloatArray]:
        """The particles and weights the expectation runs over.

        Above ``max_particles`` the weighted cloud is thinned by systematic
        resampling, which keeps the expectation under the posterior (not the
        prior) while bounding the cost of each gradient step.
        """
        weights = belief.weights()
        if self.max_particles is None or belief.n_particles <= self.max_particles:
            return belief.particles, weights
        m = self.max_particles
        idx = systematic_resample(weights, m, self.rng)
        return belief.particles[idx], np.full(m, 1.0 / m)

    def ask(self, belief: ParticleBelief | None = None) -> FloatArray:
        if belief is None:
            raise ValueError("infogain needs the current belief: call ask(belief)")
        if belief.dim != self.dim:
            raise ValueError(f"belief has dim={belief.dim}, generator has dim={self.dim}")
        particles, weights = self._posterior_sample(belief)
        omega_hat = belief.mean() if self.omega_hat == "mean" else belief.map()

        def objective(q: FloatArray) -> tuple[FloatArray, FloatArray]:
            return infogain_objective(
                q, particles, weights, belief.rationality, self.outcomes, self.objective, omega_hat
            )

        def values(q: FloatArray) -> FloatArray:
            return infogain_values(
                q, particles, weights, belief.rationality, self.outcomes, self.objective, omega_hat
            )

        if self.search == "adam":
            return self._adam(objective)
        return self._lbfgs(objective, values)

    def _lbfgs(self, objective: Any, values: Any) -> FloatArray:
        from scipy.optimize import minimize  # imported here: the core itself needs only numpy

        low, high = self.bounds
        n_draw = max(self.n_candidates, self.n_starts)
        candidates = self.rng.uniform(low, high, size=(n_draw, self.k, self.dim))
        if n_draw > self.n_starts:
            scores = np.concatenate(
                [values(c) for c in np.array_split(candidates, -(-n_draw // _SCORE_CHUNK))]
            )
            # The n_starts best; a stable sort keeps ties in draw order (deterministic).
            starts = candidates[np.argsort(-scores, kind="stable")[: self.n_starts]]
        else:
            starts = candidates
        shape = (1, self.k, self.dim)

        def negative(x: FloatArray) -> tuple[float, FloatArray]:
            value, grad = objective(x.reshape(shape))
            return -float(value[0]), -grad.ravel()

        best_q, best_value, n_iter, n_eval = starts[0], -np.inf, 0, 0
        for start in starts:
            result = minimize(
                negative,
                start.ravel(),
                jac=True,
                method="L-BFGS-B",
                bounds=[(low, high)] * start.size,
                options={"gtol": self.gtol, "ftol": self.ftol, "maxiter": self.max_iter},
            )
            n_iter += int(result.nit)
            n_eval += int(result.nfev)
            if -result.fun > best_value:
                best_value, best_q = -float(result.fun), result.x.reshape(self.k, self.dim)
        self.last_search = {"value": best_value, "iterations": n_iter, "evaluations": n_eval}
        return np.asarray(np.clip(best_q, low, high), dtype=np.float64)

    def _adam(self, objective: Any) -> FloatArray:
        low, high = self.bounds
        q = self.rng.uniform(low, high, size=(self.n_starts, self.k, self.dim))
        m1 = np.zeros_like(q)
        m2 = np.zeros_like(q)
        b1, b2, eps = 0.9, 0.999, 1e-8
        lr = self.learning_rate * (high - low) / 2
        for t in range(1, self.n_steps + 1):
            _, grad = objective(q)
            m1 = b1 * m1 + (1 - b1) * grad
            m2 = b2 * m2 + (1 - b2) * grad * grad
            step = lr * (m1 / (1 - b1**t)) / (np.sqrt(m2 / (1 - b2**t)) + eps)
            q = np.clip(q + step, low, high)  # ascent, projected back into the box
        values, _ = objective(q)
        best = int(np.argmax(values))
        self.last_search = {
            "value": float(values[best]),
            "iterations": self.n_steps * self.n_starts,
            "evaluations": self.n_steps + 1,
        }
        return np.asarray(q[best], dtype=np.float64)

    # Settings added after studies were first run are stored only when they differ
    # from what the generator did before they existed, so a state stored then
    # equals, key for key, the state a replay of that trial produces now.
    _LATER: ClassVar[dict[str, Any]] = {
        "search": "adam",
        "omega_hat": "mean",
        "n_candidates": 0,
        "gtol": 1e-5,
        "ftol": 1e-9,
        "max_iter": 500,
    }

    def _extra_state(self) -> dict[str, Any]:
        state: dict[str, Any] = {
            "objective": self.objective,
            "n_starts": self.n_starts,
            "n_steps": self.n_steps,
            "learning_rate": self.learning_rate,
            "max_particles": self.max_particles,
        }
        for name, before in self._LATER.items():
            if getattr(self, name) != before:
                state[name] = getattr(self, name)
        return state

    def _load_extra_state(self, state: dict[str, Any]) -> None:
        self.objective = state["objective"]
        self.n_starts = int(state["n_starts"])
        self.n_steps = int(state["n_steps"])
        self.learning_rate = float(state["learning_rate"])
        self.max_particles = state["max_particles"]
        later = {**self._LATER, **{k: state[k] for k in self._LATER if k in state}}
        self.search = later["search"]
        self.omega_hat = later["omega_hat"]
        self.n_candidates = int(later["n_candidates"])
        self.gtol = float(later["gtol"])
        self.ftol = float(later["ftol"])
        self.max_iter = int(later["max_iter"])
