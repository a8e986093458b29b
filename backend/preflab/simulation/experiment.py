"""The parameter-estimation experiment (RQ1), one simulated user at a time.

Protocol of the paper: omega* uniform in the unit ball; queries in [-1, 1]^d;
a 5,000-particle belief with rationality 10; per user a regret dataset of
5,000 N(0, I_d) points; 30 queries of k = 4 items; initial step size 0.5.
With a ``domain`` (RQ2) the queries are projected onto the domain's items
before they are shown and regret is measured over those items.

Each user's random stream (omega*, regret dataset, ranking noise) is
independent of the streams handed to the belief and the generator: seeding
both from one integer can give the belief a particle that points exactly at
omega* and inflate every result. The same user (same omega*, dataset and
prior particles) is given to every algorithm, so comparisons are paired.

Where the paper's text and its reference code differ, the configuration says
which one a run follows (:data:`PAPER` selects the reference code's choices,
the defaults are PrefLab's; docs/simulation.md explains each):

- ``belief_update``: the full Plackett-Luce ranking (eq. 3) or its top choice;
- ``alignment``: E_omega[cos(omega, omega*)] (eq. 6) or cos(E[omega], omega*);
- ``quality``: mean true reward of the shown items (eq. 8) or mean cosine;
- ``regret_from_prior``: whether the regret curve starts at t = 0, under the prior.

Every run records all definitions' curves; the switches choose which ones
the tables summarise.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field, fields
from typing import Any, Literal

import numpy as np

from preflab.algorithms import ParticleBelief, make_generator
from preflab.algorithms._validation import FloatArray, IntArray
from preflab.algorithms.belief import TopChoiceBelief, sample_unit_ball

from .metrics import QualityKind, alignment, expected_alignment, quality, regret
from .users import SimulatedUser, UserNoise

# Roles in the seed tree: one stream per purpose, per (dim, user).
_USER, _BELIEF, _GENERATOR = 0, 1, 2

BeliefUpdate = Literal["full", "top-choice"]
AlignmentKind = Literal["expected-cosine", "mean-cosine"]
METRICS = ("alignment", "regret", "quality")


@dataclass(frozen=True)
class ItemSet:
    """A domain's items: queries are projected onto them and regret is measured over them."""

    name: str
    features: FloatArray = field(repr=False, compare=False)
    fingerprint: str = ""

    def __post_init__(self) -> None:
        f = np.ascontiguousarray(self.features, dtype=np.float64)
        if f.ndim != 2 or f.shape[0] < 2 or not np.all(np.isfinite(f)):
            raise ValueError(f"domain {self.name!r}: features must be a finite (n >= 2, d) array")
        object.__setattr__(self, "features", f)

    @property
    def dim(self) -> int:
        return int(self.features.shape[1])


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
    mh_steps: int = 5
    regret_points: int = 5000
    user_noise: UserNoise = "deterministic"
    user_rationality: float = 10.0
    belief_update: BeliefUpdate = "full"
    alignment: AlignmentKind = "expected-cosine"
    quality: QualityKind = "reward"
    regret_from_prior: bool = True
    preset: str = "preflab"
    domain: ItemSet | None = None
    generator_options: dict[str, dict[str, Any]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        choices: dict[str, tuple[str, ...]] = {
            "belief_update": ("full", "top-choice"),
            "alignment": ("expected-cosine", "mean-cosine"),
            "quality": ("reward", "cosine"),
            "user_noise": ("deterministic", "plackett-luce"),
        }
        for name, allowed in choices.items():
            if getattr(self, name) not in allowed:
                raise ValueError(
                    f"{name} must be one of {', '.join(allowed)}, got {getattr(self, name)!r}"
                )
        for name in ("users", "iterations", "particles", "regret_points"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be at least 1, got {getattr(self, name)}")
        if self.domain is not None and set(self.dims) != {self.domain.dim}:
            raise ValueError(
                f"domain {self.domain.name!r} is {self.domain.dim}-dimensional; "
                f"dims must be ({self.domain.dim},), got {self.dims}"
            )

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name == "domain":
                value = (
                    None
                    if value is None
                    else {
                        "name": value.name,
                        "n_items": int(value.features.shape[0]),
                        "dim": value.dim,
                        "fingerprint": value.fingerprint,
                    }
                )
            elif isinstance(value, tuple):
                value = list(value)
            out[f.name] = value
        return out

    def curve(self, run: UserRun, metric: str) -> FloatArray:
        """The curve of ``metric`` this configuration summarises, from a run's recorded curves."""
        if metric == "alignment":
            return run.curves[f"alignment_{self.alignment.replace('-', '_')}"]
        if metric == "regret":
            full = run.curves["regret"]
            return full if self.regret_from_prior else full[1:]
        if metric == "quality":
            return run.curves[f"quality_{self.quality}"]
        raise ValueError(f"unknown metric {metric!r}; choose one of {', '.join(METRICS)}")


# The reference code's choices, where they differ from PrefLab's defaults:
# the belief learns from each ranking's top choice by plain importance sampling;
# alignment is the cosine of the posterior mean; quality is the mean cosine;
# the regret curve has no point for the prior; Infogain searches from one
# random start (its L-BFGS-B run to convergence) with omega-hat the posterior
# mean; every generator projects onto the plain nearest items (a set may be
# shown again) and CMA-ES keeps its own step size. Users are noise-free, as
# behind the paper's Table 1.
PAPER: dict[str, Any] = {
    "preset": "paper",
    "belief_update": "top-choice",
    "ess_threshold": 0.0,
    "alignment": "mean-cosine",
    "quality": "cosine",
    "regret_from_prior": False,
    "user_noise": "deterministic",
}
PAPER_GENERATOR_OPTIONS: dict[str, dict[str, Any]] = {
    "cmaes-ig": {"projection": "nearest", "sigma_floor": "none"},
    "cmaes": {"projection": "nearest", "sigma_floor": "none"},
    "infogain": {"search": "reference", "omega_hat": "mean", "projection": "nearest"},
    "random": {"projection": "nearest"},
}


def paper_config(**overrides: Any) -> ExperimentConfig:
    """The reference code's protocol, with ``overrides`` on top."""
    options = {a: dict(o) for a, o in PAPER_GENERATOR_OPTIONS.items()}
    for algorithm, extra in overrides.pop("generator_options", {}).items():
        options.setdefault(algorithm, {}).update(extra)
    return ExperimentConfig(**{**PAPER, **overrides, "generator_options": options})


@dataclass(frozen=True)
class UserRun:
    """Curves of one simulated user under one algorithm.

    ``curves`` holds every definition's curve: ``alignment_mean_cosine`` and
    ``alignment_expected_cosine`` (iterations + 1 entries; index 0 is before
    any query, where the mean cosine is 0 by convention because the prior mean
    has no direction), ``regret`` (iterations + 1, index 0 under the prior),
    ``quality_cosine`` and ``quality_reward`` (one per query) and ``step_size``
    (CMA-ES's sigma before each query and after the last; NaN for other
    generators). ``shown`` holds the dataset rows of each query when the run
    had a domain. ``ask_seconds`` times proposing each query (with its
    projection), ``tell_seconds`` learning from its ranking (generator and
    belief).
    """

    algorithm: str
    dim: int
    user: int
    curves: dict[str, FloatArray]
    ask_seconds: FloatArray
    tell_seconds: FloatArray
    shown: IntArray | None = None


def _stream(config: ExperimentConfig, dim: int, user: int, role: int) -> np.random.SeedSequence:
    return np.random.SeedSequence([config.seed, dim, user, role])


def _int_seed(seq: np.random.SeedSequence) -> int:
    return int(seq.generate_state(1, dtype=np.uint32)[0])


def generator_options(config: ExperimentConfig, algorithm: str) -> dict[str, Any]:
    """The keyword arguments ``algorithm``'s generator gets in this experiment."""
    options: dict[str, Any] = {}
    if algorithm in ("cmaes", "cmaes-ig"):
        options["sigma"] = config.sigma
    if algorithm == "cmaes-ig":
        options["n_samples"] = config.n_samples
    options.update(config.generator_options.get(algorithm, {}))
    return options


def _step_size(generator: Any) -> float:
    es = getattr(generator, "es", None)
    return float(es.sigma) if es is not None else float("nan")


@dataclass(frozen=True)
class Participant:
    """One simulated user of an experiment: the same for every algorithm (paired design)."""

    omega_star: FloatArray
    dataset: FloatArray  # regret is measured over these items
    user: SimulatedUser


def participant(config: ExperimentConfig, dim: int, user: int) -> Participant:
    """User ``user`` of dimension ``dim``: omega*, the regret dataset and the ranking noise."""
    user_rng = np.random.default_rng(_stream(config, dim, user, _USER))
    omega_star = sample_unit_ball(user_rng, 1, dim)[0]
    if config.domain is None:
        dataset = user_rng.standard_normal((config.regret_points, dim))
    else:
        dataset = config.domain.features
    simulated = SimulatedUser(
        omega_star, rng=user_rng, noise=config.user_noise, rationality=config.user_rationality
    )
    return Participant(omega_star, dataset, simulated)


def generator_seed(config: ExperimentConfig, dim: int, user: int) -> int:
    """The seed of the query generator that meets user ``user`` of dimension ``dim``."""
    return _int_seed(_stream(config, dim, user, _GENERATOR))


def run_user(config: ExperimentConfig, algorithm: str, dim: int, user: int) -> UserRun:
    who = participant(config, dim, user)
    omega_star, dataset, simulated = who.omega_star, who.dataset, who.user
    items = None if config.domain is None else config.domain.features
    belief_cls = TopChoiceBelief if config.belief_update == "top-choice" else ParticleBelief
    belief = belief_cls(
        dim=dim,
        n_particles=config.particles,
        rationality=config.rationality,
        seed=_int_seed(_stream(config, dim, user, _BELIEF)),
        ess_threshold=config.ess_threshold,
        mh_steps=config.mh_steps,
    )
    generator = make_generator(
        algorithm,
        dim=dim,
        k=config.k,
        seed=generator_seed(config, dim, user),
        **generator_options(config, algorithm),
    )

    n = config.iterations
    align_mean = np.zeros(n + 1)
    align_expected = np.zeros(n + 1)
    reg = np.zeros(n + 1)
    qual_cos = np.zeros(n)
    qual_reward = np.zeros(n)
    sigma = np.zeros(n + 1)
    ask_s = np.zeros(n)
    tell_s = np.zeros(n)
    shown: list[IntArray] = []
    align_expected[0] = expected_alignment(belief.particles, belief.weights(), omega_star)
    reg[0] = regret(belief.mean(), omega_star, dataset)
    for t in range(n):
        sigma[t] = _step_size(generator)
        start = time.perf_counter()
        query = generator.ask(belief)
        if items is not None:
            rows = generator.project(query, items, shown=shown)
            shown.append(rows)
            query = items[rows]
        ask_s[t] = time.perf_counter() - start
        ranking = simulated.rank(query)
        start = time.perf_counter()
        generator.tell(query, ranking)
        belief.update(query, ranking)
        tell_s[t] = time.perf_counter() - start
        estimate = belief.mean()
        align_mean[t + 1] = alignment(estimate, omega_star)
        align_expected[t + 1] = expected_alignment(belief.particles, belief.weights(), omega_star)
        reg[t + 1] = regret(estimate, omega_star, dataset)
        qual_cos[t] = quality(query, omega_star, "cosine")
        qual_reward[t] = quality(query, omega_star, "reward")
    sigma[n] = _step_size(generator)
    curves = {
        "alignment_mean_cosine": align_mean,
        "alignment_expected_cosine": align_expected,
        "regret": reg,
        "quality_cosine": qual_cos,
        "quality_reward": qual_reward,
        "step_size": sigma,
    }
    return UserRun(
        algorithm,
        dim,
        user,
        curves,
        ask_s,
        tell_s,
        shown=np.stack(shown) if shown else None,
    )


Task = tuple[str, int, int]


def tasks(config: ExperimentConfig) -> list[Task]:
    """(algorithm, dim, user) triples; costly ones first so parallel workers finish together."""
    cost = {"infogain": 2, "cmaes-ig": 1}
    triples = [
        (a, d, u) for d in config.dims for a in config.algorithms for u in range(config.users)
    ]
    return sorted(triples, key=lambda t: (-cost.get(t[0], 0), -t[1]))


def run_experiment(
    config: ExperimentConfig,
    *,
    jobs: int = 1,
    cluster: str | None = None,
    progress: Callable[[Iterator[UserRun], int], Iterator[UserRun]] | None = None,
) -> list[UserRun]:
    """Run every (algorithm, dim, user); the results are the same however they are run.

    ``jobs`` worker processes on this machine (1: in this process), or the
    workers of the distributed cluster at ``cluster`` (see executors.py).
    """
    from .executors import map_runs

    runs = map_runs(config, tasks(config), jobs=jobs, cluster=cluster, progress=progress)
    return sorted(runs, key=lambda r: (config.algorithms.index(r.algorithm), r.dim, r.user))


def select(runs: Sequence[UserRun], algorithm: str, dim: int) -> list[UserRun]:
    return [r for r in runs if r.algorithm == algorithm and r.dim == dim]
