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
particles and over a batch of random starts; projected Adam ascends them in
the box, and the best start wins.
"""

from __future__ import annotations

from typing import Any, ClassVar, Literal

import numpy as np

from ._validation import FloatArray
from .base import QueryGenerator
from .belief import ParticleBelief, systematic_resample
from .likelihood import OutcomeSet, grad_rewards, outcome_log_probs, outcome_set

Objective = Literal["paper", "mutual-information"]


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


class InfogainGenerator(QueryGenerator):
    """Maximise eq. 5 over Q in the box by batched projected Adam.

    >>> from preflab.algorithms.belief import ParticleBelief
    >>> belief = ParticleBelief(dim=4, n_particles=1000, seed=1)
    >>> gen = InfogainGenerator(dim=4, k=4, seed=0)
    >>> gen.ask(belief).shape
    (4, 4)
    """

    name: ClassVar[str] = "infogain"

    def __init__(
        self,
        dim: int,
        k: int,
        seed: int | None = None,
        *,
        objective: Objective = "paper",
        n_starts: int = 4,
        n_steps: int = 60,
        learning_rate: float = 0.08,
        max_particles: int | None = 2000,
        bounds: tuple[float, float] = (-1.0, 1.0),
    ) -> None:
        super().__init__(dim, k, seed, bounds)
        if objective not in ("paper", "mutual-information"):
            raise ValueError(
                f"objective must be 'paper' or 'mutual-information', got {objective!r}"
            )
        for label, value in (("n_starts", n_starts), ("n_steps", n_steps)):
            if not isinstance(value, int | np.integer) or value < 1:
                raise ValueError(f"{label} must be a positive integer, got {value!r}")
        if max_particles is not None and max_particles < 2:
            raise ValueError(f"max_particles must be >= 2 or None, got {max_particles!r}")
        self.objective: Objective = objective
        self.n_starts = int(n_starts)
        self.n_steps = int(n_steps)
        self.learning_rate = float(learning_rate)
        self.max_particles = max_particles
        self.outcomes = outcome_set(self.k)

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
        omega_hat = belief.mean()
        low, high = self.bounds
        q = self.rng.uniform(low, high, size=(self.n_starts, self.k, self.dim))
        m1 = np.zeros_like(q)
        m2 = np.zeros_like(q)
        b1, b2, eps = 0.9, 0.999, 1e-8
        lr = self.learning_rate * (high - low) / 2
        for t in range(1, self.n_steps + 1):
            _, grad = infogain_objective(
                q, particles, weights, belief.rationality, self.outcomes, self.objective, omega_hat
            )
            m1 = b1 * m1 + (1 - b1) * grad
            m2 = b2 * m2 + (1 - b2) * grad * grad
            step = lr * (m1 / (1 - b1**t)) / (np.sqrt(m2 / (1 - b2**t)) + eps)
            q = np.clip(q + step, low, high)  # ascent, projected back into the box
        values, _ = infogain_objective(
            q, particles, weights, belief.rationality, self.outcomes, self.objective, omega_hat
        )
        return np.asarray(q[int(np.argmax(values))], dtype=np.float64)

    def _extra_state(self) -> dict[str, Any]:
        return {
            "objective": self.objective,
            "n_starts": self.n_starts,
            "n_steps": self.n_steps,
            "learning_rate": self.learning_rate,
            "max_particles": self.max_particles,
        }

    def _load_extra_state(self, state: dict[str, Any]) -> None:
        self.objective = state["objective"]
        self.n_starts = int(state["n_starts"])
        self.n_steps = int(state["n_steps"])
        self.learning_rate = float(state["learning_rate"])
        self.max_particles = state["max_particles"]
