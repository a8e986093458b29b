"""A particle belief over the user's reward weights omega (the paper's eq. 4).

The prior is uniform in the d-dimensional unit ball. Each ranking multiplies
every particle's weight by its Plackett-Luce likelihood (in log space, so
that long sessions never underflow). When the effective sample size falls
below a threshold the particles are resampled and moved by a few
Metropolis-Hastings steps under the full posterior ("resample-move"), which
keeps a d = 32 belief from collapsing onto a handful of particles.
``ess_threshold=0`` turns that off and gives plain sequential importance
sampling, as in the paper's reference code.

The state dict stores the particle arrays as of a *checkpoint* (the last
move, or every ``CHECKPOINT_EVERY`` updates) plus the rankings since; loading
repeats those updates with the same code, so the belief continues
bit-identically while a stored state changes little from one ranking to the
next (the big arrays only at a checkpoint).

:class:`TopChoiceBelief` learns from each ranking's first pick only, the
update of the paper's reference code (kept to reproduce its numbers; it
discards most of what a ranking says).
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike

from ._serial import pack_array, pack_rng, unpack_array, unpack_rng
from ._validation import (
    FloatArray,
    IntArray,
    check_dim,
    check_features,
    check_positive,
    check_query,
    check_ranking,
)
from .likelihood import ranked_log_likelihood, top_choice_log_likelihood


def sample_unit_ball(rng: np.random.Generator, n: int, dim: int) -> FloatArray:
    """n points uniform in the d-dimensional unit ball (direction x radius^(1/d))."""
    directions = rng.standard_normal((n, dim))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    radii = rng.random(n) ** (1.0 / dim)
    return directions * radii[:, None]


def systematic_resample(weights: FloatArray, m: int, rng: np.random.Generator) -> IntArray:
    """m indices drawn in proportion to ``weights``: one uniform draw, m evenly spaced pointers."""
    positions = (rng.random() + np.arange(m)) / m
    cumulative = np.cumsum(weights)
    cumulative[-1] = 1.0
    return np.asarray(np.searchsorted(cumulative, positions), dtype=np.intp)


def _log_normalise(log_w: FloatArray) -> FloatArray:
    top = np.max(log_w)
    return np.asarray(log_w - (top + np.log(np.sum(np.exp(log_w - top)))), dtype=np.float64)


class ParticleBelief:
    """Weighted particles approximating b_t(omega).

    >>> import numpy as np
    >>> belief = ParticleBelief(dim=3, n_particles=2000, rationality=10.0, seed=0)
    >>> Q = np.array([[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]])
    >>> belief.update(Q, [0, 2, 1])  # item 0 preferred, then item 2, then item 1
    >>> bool(belief.mean()[0] > belief.mean()[2] > belief.mean()[1])
    True
    """

    # The state dict's "kind"; a subclass with another likelihood has its own.
    kind: ClassVar[str] = "particle-belief"
    # Updates between two checkpoints of the particle arrays when nothing moves them:
    # loading a state repeats at most this many - 1 updates (well under a millisecond
    # each), and a stored state rewrites its big arrays once per this many rankings.
    CHECKPOINT_EVERY: ClassVar[int] = 8

    def __init__(
        self,
        dim: int,
        n_particles: int = 5000,
        rationality: float = 10.0,
        seed: int | None = None,
        *,
        ess_threshold: float = 0.5,
        mh_steps: int = 5,
    ) -> None:
        self.dim = check_dim(dim)
        if not isinstance(n_particles, int | np.integer) or n_particles < 2:
            raise ValueError(f"n_particles must be an integer >= 2, got {n_particles!r}")
        self.n_particles = int(n_particles)
        self.rationality = check_positive("rationality", rationality)
        if not 0.0 <= float(ess_threshold) <= 1.0:
            raise ValueError(f"ess_threshold must lie in [0, 1], got {ess_threshold!r}")
        self.ess_threshold = float(ess_threshold)
        if not isinstance(mh_steps, int | np.integer) or mh_steps < 0:
            raise ValueError(f"mh_steps must be a non-negative integer, got {mh_steps!r}")
        self.mh_steps = int(mh_steps)
        self.seed = seed
        self.rng = np.random.default_rng(seed)
        self.particles: FloatArray = sample_unit_ball(self.rng, self.n_particles, self.dim)
        self.log_weights: FloatArray = np.full(self.n_particles, -np.log(self.n_particles))
        # Sum over all past rankings of log P(ranking | Q, particle): the unnormalised
        # log posterior (the prior is flat inside the ball), needed by the MAP estimate
        # and by the Metropolis-Hastings moves.
        self.log_likelihood: FloatArray = np.zeros(self.n_particles)
        self.queries: list[FloatArray] = []
        self.rankings: list[IntArray] = []
        self.n_resamples = 0
        self._ranked_cache: tuple[tuple[int, float], list[list[FloatArray]]] | None = None
        self._checkpoint = _Checkpoint(0, self.particles, self.log_weights, self.log_likelihood)

    # ----------------------------------------------------------------- update
    def update(self, query: ArrayLike, ranking: ArrayLike) -> None:
        """Bayes update (eq. 4) with the Plackett-Luce likelihood of the full ranking (eq. 3)."""
        q = check_query(query, self.dim)
        r = check_ranking(ranking, q.shape[0])
        self._weigh(q, r)
        self.queries.append(q)
        self.rankings.append(r)
        if self.ess() < self.ess_threshold * self.n_particles:
            self._resample_move()
        if len(self.queries) - self._checkpoint.step >= self.CHECKPOINT_EVERY or (
            self.particles is not self._checkpoint.particles
        ):
            self._checkpoint = _Checkpoint(
                len(self.queries), self.particles, self.log_weights, self.log_likelihood
            )

    def _weigh(self, q: FloatArray, r: IntArray) -> None:
        """Multiply the weights by the ranking's likelihood (the whole update between moves)."""
        rewards = self.rationality * (self.particles @ q.T)
        ll = self._log_likelihood([rewards[:, int(j)] for j in r])
        self.log_likelihood = self.log_likelihood + ll
        self.log_weights = _log_normalise(self.log_weights + ll)

    @staticmethod
    def _log_likelihood(ranked: list[FloatArray]) -> FloatArray:
        """log P(ranking | Q, omega) from the items' rewards in rank order (eq. 3)."""
        return ranked_log_likelihood(ranked)

    def _history_log_likelihood(self, omegas: FloatArray) -> FloatArray:
        """Total log-likelihood of all past rankings for each row of ``omegas``."""
        total = np.zeros(omegas.shape[0])
        for ranked in self._ranked_history():
            # (n, T) rewards of the i-th ranked item of each of T queries, per rank i.
            total += self._log_likelihood([omegas @ items for items in ranked]).sum(axis=1)
        return total

    def _ranked_history(self) -> list[list[FloatArray]]:
        """Past queries' items in rank order, stacked per query size K, times the rationality.

        One group per K holds K matrices of shape (d, T_K): column t of matrix i
        is the item ranked i-th in the group's query t. A Metropolis-Hastings
        move then scores all past rankings with K matrix products instead of a
        loop over queries. Rebuilt only when the history grows.
        """
        key = (len(self.queries), self.rationality)
        if self._ranked_cache is None or self._ranked_cache[0] != key:
            by_size: dict[int, list[FloatArray]] = {}
            for q, r in zip(self.queries, self.rankings, strict=True):
                by_size.setdefault(q.shape[0], []).append(q[r])
            groups = []
            for size, ordered in sorted(by_size.items()):
                stacked = self.rationality * np.stack(ordered)  # (T, K, d)
                groups.append([np.ascontiguousarray(stacked[:, i, :].T) for i in range(size)])
            self._ranked_cache = (key, groups)
        return self._ranked_cache[1]

    def _resample_move(self) -> None:
        weights = self.weights()
        mean = weights @ self.particles
        centred = self.particles - mean
        cov = (centred * weights[:, None]).T @ centred
        idx = systematic_resample(weights, self.n_particles, self.rng)
        particles = self.particles[idx]
        log_lik = self.log_likelihood[idx]
        # Random-walk proposals shaped like the posterior, at the classic 2.38/sqrt(d)
        # scale; the jitter keeps the proposal proper when the cloud is degenerate.
        scale = 2.38 / np.sqrt(self.dim)
        chol = np.linalg.cholesky(scale**2 * cov + 1e-10 * np.eye(self.dim))
        for _ in range(self.mh_steps):
            proposal = particles + self.rng.standard_normal(particles.shape) @ chol.T
            inside = np.einsum("ij,ij->i", proposal, proposal) <= 1.0
            prop_ll = np.full(self.n_particles, -np.inf)
            prop_ll[inside] = self._history_log_likelihood(proposal[inside])
            accept = np.log(self.rng.random(self.n_particles)) < prop_ll - log_lik
            particles = np.where(accept[:, None], proposal, particles)
            log_lik = np.where(accept, prop_ll, log_lik)
        self.particles = particles
        self.log_likelihood = log_lik
        self.log_weights = np.full(self.n_particles, -np.log(self.n_particles))
        self.n_resamples += 1

    # -------------------------------------------------------------- estimates
    def weights(self) -> FloatArray:
        """Normalised particle weights (sum to 1)."""
        w = np.exp(self.log_weights - np.max(self.log_weights))
        return np.asarray(w / np.sum(w), dtype=np.float64)

    def ess(self) -> float:
        """Effective sample size 1 / sum(w^2), between 1 and n_particles."""
        w = self.weights()
        return float(1.0 / np.sum(w * w))

    def mean(self) -> FloatArray:
        """Posterior mean of omega, shape (d,)."""
        return np.asarray(self.weights() @ self.particles, dtype=np.float64)

    def map(self) -> FloatArray:
        """The particle with the highest posterior density (flat prior in the ball)."""
        return np.array(self.particles[int(np.argmax(self.log_likelihood))], dtype=np.float64)

    def predicted_best(self, features: ArrayLike) -> int:
        """Row index of the dataset item with the highest reward under mean()."""
        f = check_features(features, self.dim)
        return int(np.argmax(f @ self.mean()))

    # ------------------------------------------------------------------ state
    def state_dict(self) -> dict[str, Any]:
        """Everything needed to continue bit-identically, as JSON-safe values.

        The arrays are the checkpoint's (see the module doc): ``checkpoint``
        updates in, before the rankings after it. They are packed once per
        checkpoint, so a state dict taken after every ranking costs little.
        """
        cp = self._checkpoint
        return {
            "kind": self.kind,
            "dim": self.dim,
            "n_particles": self.n_particles,
            "rationality": self.rationality,
            "seed": self.seed,
            "ess_threshold": self.ess_threshold,
            "mh_steps": self.mh_steps,
            "n_resamples": self.n_resamples,
            "rng": pack_rng(self.rng),
            "checkpoint": cp.step,
            "particles": cp.packed("particles"),
            "log_weights": cp.packed("log_weights"),
            "log_likelihood": cp.packed("log_likelihood"),
            "queries": [q.tolist() for q in self.queries],
            "rankings": [r.tolist() for r in self.rankings],
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if state.get("kind") != self.kind:
            raise ValueError(f"not a {type(self).__name__} state dict")
        if int(state["dim"]) != self.dim or int(state["n_particles"]) != self.n_particles:
            raise ValueError(
                f"state is for dim={state['dim']}, n_particles={state['n_particles']}; "
                f"this belief has dim={self.dim}, n_particles={self.n_particles}"
            )
        particles = unpack_array(state["particles"]).astype(np.float64)
        if particles.shape != (self.n_particles, self.dim):
            raise ValueError(f"state particles have shape {particles.shape}")
        self.rationality = check_positive("rationality", state["rationality"])
        self.seed = state["seed"]
        self.ess_threshold = float(state["ess_threshold"])
        self.mh_steps = int(state["mh_steps"])
        self.n_resamples = int(state["n_resamples"])
        self.rng = unpack_rng(state["rng"])
        self.particles = particles
        self.log_weights = unpack_array(state["log_weights"]).astype(np.float64)
        self.log_likelihood = unpack_array(state["log_likelihood"]).astype(np.float64)
        for name in ("log_weights", "log_likelihood"):
            if getattr(self, name).shape != (self.n_particles,):
                raise ValueError(f"state {name} has shape {getattr(self, name).shape}")
        self.queries = [np.asarray(q, dtype=np.float64) for q in state["queries"]]
        self.rankings = [np.asarray(r, dtype=np.intp) for r in state["rankings"]]
        if len(self.queries) != len(self.rankings):
            raise ValueError("state has a different number of queries and rankings")
        self._ranked_cache = None
        # A state without "checkpoint" holds the arrays after its last ranking.
        step = int(state.get("checkpoint", len(self.queries)))
        if not 0 <= step <= len(self.queries):
            raise ValueError(f"state checkpoint {step} is not between 0 and its rankings")
        self._checkpoint = _Checkpoint(step, self.particles, self.log_weights, self.log_likelihood)
        for q, r in zip(self.queries[step:], self.rankings[step:], strict=True):
            self._weigh(q, r)

    @classmethod
    def from_state_dict(cls, state: dict[str, Any]) -> ParticleBelief:
        belief = cls.__new__(cls)
        belief.dim = check_dim(int(state["dim"]))
        belief.n_particles = int(state["n_particles"])
        belief.load_state_dict(state)
        return belief


class _Checkpoint:
    """The particle arrays as they were ``step`` updates in, packed on first request.

    The arrays are never written to in place (every update makes new ones),
    so holding them costs no copy.
    """

    def __init__(
        self, step: int, particles: FloatArray, log_weights: FloatArray, log_likelihood: FloatArray
    ) -> None:
        self.step = step
        self.particles = particles
        self.arrays = {
            "particles": particles,
            "log_weights": log_weights,
            "log_likelihood": log_likelihood,
        }
        self._packed: dict[str, dict[str, Any]] = {}

    def packed(self, name: str) -> dict[str, Any]:
        if name not in self._packed:
            self._packed[name] = pack_array(self.arrays[name])
        return dict(self._packed[name])


class TopChoiceBelief(ParticleBelief):
    """The reference code's belief update: only each ranking's top choice counts.

    The likelihood of a ranking is the Luce-Shepard probability of its first
    pick from all k items (eq. 2); the order of the other k - 1 is ignored.
    PrefLab keeps it to reproduce the paper's numbers (``preflab simulate
    --belief-update top-choice``, part of ``--paper``); studies use the full
    ranking.
    """

    kind: ClassVar[str] = "particle-belief-top-choice"

    @staticmethod
    def _log_likelihood(ranked: list[FloatArray]) -> FloatArray:
        return top_choice_log_likelihood(ranked)
