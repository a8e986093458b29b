"""The parameter-estimation experiment (RQ1), one simulated user at a time.

Protocol, as the paper's reference code ran it: omega* uniform in the unit
ball; queries in [-1, 1]^d; a 5,000-particle belief with rationality 10; per
user a regret dataset of 5,000 N(0, I_d) points; 30 queries of k = 4 items;
initial step size 0.5.

Each user's random stream (omega*, regret dataset, ranking noise) is
independent of the streams handed to the belief and the generator: seeding
both from one integer can give the belief a particle that points exactly at
omega* and inflate every result. The same user (same omega*, dataset and
prior particles) is given to every algorithm, so comparisons are paired.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from preflab.algorithms import ParticleBelief, make_generator
from preflab.algorithms._validation import FloatArray
from preflab.algorithms.belief import sample_unit_ball

from .metrics import alignment, quality, regret
from .users import SimulatedUser, UserNoise

# Roles in the seed tree: one stream per purpose, per (dim, user).
_USER, _BELIEF, _GENERATOR = 0, 1, 2


@dataclass(frozen=True)
class ExperimentConfig:
    dims: tuple[int, ...] = (4, 8, 16, 32)
    algorithms: tuple[str, ...] = ("cmaes-ig", "cmaes", "infogain")
    users: int = 100
    iterations: int = 30
    k: int = 4
    seed: int = 0
    sigma: float = 0.5
    n_samples: int = 200
    particles: int = 5000
    rationality: float = 10.0
    ess_threshold: float = 0.5
    regret_points: int = 5000
    user_noise: UserNoise = "deterministic"
    user_rationality: float = 10.0
    generator_options: dict[str, dict[str, Any]] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {
            "dims": list(self.dims),
            "algorithms": list(self.algorithms),
            "users": self.users,
            "iterations": self.iterations,
            "k": self.k,
            "seed": self.seed,
            "sigma": self.sigma,
            "n_samples": self.n_samples,
            "particles": self.particles,
            "rationality": self.rationality,
            "ess_threshold": self.ess_threshold,
            "regret_points": self.regret_points,
            "user_noise": self.user_noise,
            "user_rationality": self.user_rationality,
            "generator_options": self.generator_options,
        }


@dataclass(frozen=True)
class UserRun:
    """Curves of one simulated user under one algorithm.

    ``alignment`` and ``regret`` have iterations + 1 entries (index 0 is before any
    query: alignment 0 by convention, regret under the prior mean); ``quality``
    has one entry per query; ``ask_seconds`` times each query generation.
    """

    algorithm: str
    dim: int
    user: int
    alignment: FloatArray
    regret: FloatArray
    quality: FloatArray
    ask_seconds: FloatArray


def _stream(config: ExperimentConfig, dim: int, user: int, role: int) -> np.random.SeedSequence:
    return np.random.SeedSequence([config.seed, dim, user, role])


def _int_seed(seq: np.random.SeedSequence) -> int:
    return int(seq.generate_state(1, dtype=np.uint32)[0])


def run_user(config: ExperimentConfig, algorithm: str, dim: int, user: int) -> UserRun:
    user_rng = np.random.default_rng(_stream(config, dim, user, _USER))
    omega_star = sample_unit_ball(user_rng, 1, dim)[0]
    dataset = user_rng.standard_normal((config.regret_points, dim))
    simulated = SimulatedUser(
        omega_star, rng=user_rng, noise=config.user_noise, rationality=config.user_rationality
    )
    belief = ParticleBelief(
        dim=dim,
        n_particles=config.particles,
        rationality=config.rationality,
        seed=_int_seed(_stream(config, dim, user, _BELIEF)),
        ess_threshold=config.ess_threshold,
    )
    options: dict[str, Any] = {}
    if algorithm in ("cmaes", "cmaes-ig"):
        options["sigma"] = config.sigma
    if algorithm == "cmaes-ig":
        options["n_samples"] = config.n_samples
    options.update(config.generator_options.get(algorithm, {}))
    generator = make_generator(
        algorithm,
        dim=dim,
        k=config.k,
        seed=_int_seed(_stream(config, dim, user, _GENERATOR)),
        **options,
    )

    n = config.iterations
    align = np.zeros(n + 1)
    reg = np.zeros(n + 1)
    qual = np.zeros(n)
    ask_s = np.zeros(n)
    reg[0] = regret(belief.mean(), omega_star, dataset)
    for t in range(n):
        start = time.perf_counter()
        query = generator.ask(belief)
        ask_s[t] = time.perf_counter() - start
        ranking = simulated.rank(query)
        generator.tell(query, ranking)
        belief.update(query, ranking)
        estimate = belief.mean()
        align[t + 1] = alignment(estimate, omega_star)
        reg[t + 1] = regret(estimate, omega_star, dataset)
        qual[t] = quality(query, omega_star)
    return UserRun(algorithm, dim, user, align, reg, qual, ask_s)


def tasks(config: ExperimentConfig) -> list[tuple[str, int, int]]:
    """(algorithm, dim, user) triples; costly ones first so parallel workers finish together."""
    cost = {"infogain": 2, "cmaes-ig": 1}
    triples = [
        (a, d, u) for d in config.dims for a in config.algorithms for u in range(config.users)
    ]
    return sorted(triples, key=lambda t: (-cost.get(t[0], 0), -t[1]))


def _worker(args: tuple[ExperimentConfig, str, int, int]) -> UserRun:
    return run_user(*args)


def _init_worker() -> None:
    from preflab._runtime import tune_process

    tune_process()


def run_experiment(
    config: ExperimentConfig,
    *,
    jobs: int = 1,
    progress: Callable[[Iterator[UserRun], int], Iterator[UserRun]] | None = None,
) -> list[UserRun]:
    """Run every (algorithm, dim, user); results are the same for any ``jobs``."""
    work = [(config, *t) for t in tasks(config)]
    if jobs <= 1:
        results: Iterator[UserRun] = (run_user(*w) for w in work)
        runs = list(progress(results, len(work)) if progress else results)
    else:
        import multiprocessing

        ctx = multiprocessing.get_context("spawn")
        with ctx.Pool(jobs, initializer=_init_worker) as pool:
            results = pool.imap_unordered(_worker, work, chunksize=1)
            runs = list(progress(results, len(work)) if progress else results)
    return sorted(runs, key=lambda r: (config.algorithms.index(r.algorithm), r.dim, r.user))


def select(runs: Sequence[UserRun], algorithm: str, dim: int) -> list[UserRun]:
    return [r for r in runs if r.algorithm == algorithm and r.dim == dim]
