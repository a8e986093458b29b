"""Lunar Lander: a quality-diversity collection of landings in a random network's 4-D space.

The paper's domain: gymnasium's ``LunarLander`` (box2d), trajectories of up
to 600 steps at 50 Hz, a collection "procedurally generated using
quality-diversity optimization" whose objective is the environment's reward
and whose behaviour space is "a randomly initialized neural network that
converts a trajectory to a vector in R^4"; that behaviour space is the
representation the algorithms search.

What the paper leaves open, and what PrefLab does:

* **What the search optimises.** A deterministic controller per item: a
  linear policy ``a = argmax(W^T s + b)`` over the 8-D observation and the 4
  discrete actions (W 8 x 4, b 4: 36 parameters), the kind of policy linear
  random search is known to land with. Every rollout starts from the same
  environment seed (one terrain, one initial push, derived from the build
  seed), so a policy's return and trajectory are exact functions of its
  parameters and the collection differs only by how the lander is flown.
* **QD algorithm.** CMA-ME (pyribs: a 4-D ``GridArchive`` with
  ``EvolutionStrategyEmitter``s ranking by improvement, ``"2imp"``).
* **The random network.** The trajectory's states, padded to 600 with the
  final state after landing or crashing, every 12th state kept (50 x 8 = 400
  inputs) -> 32 tanh units -> 4 linear outputs; weights and biases uniform in
  +-1/sqrt(fan_in), drawn from the build seed and stored in the file.
* **Archive bounds.** The network's outputs for random policies (1st-99th
  percentile per axis, widened by half the span on each side); measures
  outside fall in the edge cells, as pyribs does.
* **The collection.** The archive's elites (one per cell, so spread over the
  behaviour space); if there are more than asked for, the highest-return
  ones. The search runs a budget of iterations that grows with the
  collection, and past it (up to three times the budget) until the archive
  holds enough elites.
"""

from __future__ import annotations

import hashlib
import math
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np

from preflab_robots.rq2.base import DIM, Generated, Progress, require_modules

ENV_ID = "LunarLander-v3"
MAX_STEPS = 600
STATE_RATE_HZ = 50
STATE_NAMES = (
    "x", "y", "vx", "vy", "angle", "angular_velocity", "left_leg_contact", "right_leg_contact",
)  # fmt: skip
ACTION_NAMES = ("noop", "fire_left", "fire_main", "fire_right")  # gymnasium's order
N_OBS, N_ACTIONS = 8, 4
POLICY_DIM = N_OBS * N_ACTIONS + N_ACTIONS
BEHAVIOUR_STRIDE = 12  # 600 / 12 = 50 states enter the network
BEHAVIOUR_HIDDEN = 32
N_EMITTERS = 5
BATCH_SIZE = 20  # solutions per emitter per iteration
SIGMA0 = 0.5
N_CALIBRATION = 200
NO_ACTION = -1  # action padding after the episode ended
MAX_BUDGET_FACTOR = 3


@dataclass(frozen=True)
class BehaviourNetwork:
    """The random network Φ: trajectory (600, 8) -> R^4."""

    w1: np.ndarray  # (400, 32)
    b1: np.ndarray  # (32,)
    w2: np.ndarray  # (32, 4)
    b2: np.ndarray  # (4,)

    @classmethod
    def from_seed(cls, seed: int) -> BehaviourNetwork:
        rng = np.random.default_rng([seed, 0x1A4D])
        n_in = (MAX_STEPS // BEHAVIOUR_STRIDE) * N_OBS

        def uniform(fan_in: int, shape: tuple[int, ...]) -> np.ndarray:
            bound = 1.0 / math.sqrt(fan_in)
            return rng.uniform(-bound, bound, size=shape)

        return cls(
            w1=uniform(n_in, (n_in, BEHAVIOUR_HIDDEN)),
            b1=uniform(n_in, (BEHAVIOUR_HIDDEN,)),
            w2=uniform(BEHAVIOUR_HIDDEN, (BEHAVIOUR_HIDDEN, DIM)),
            b2=uniform(BEHAVIOUR_HIDDEN, (DIM,)),
        )

    def digest(self) -> str:
        """sha256 of the weights, so a rebuilt network can be checked against the file's."""
        h = hashlib.sha256()
        for array in (self.w1, self.b1, self.w2, self.b2):
            h.update(np.ascontiguousarray(array, dtype=np.float64).tobytes())
        return h.hexdigest()

    def __call__(self, states: np.ndarray) -> np.ndarray:
        """Φ of one (600, 8) trajectory or a batch (m, 600, 8)."""
        batch = states[None] if states.ndim == 2 else states
        x = batch[:, ::BEHAVIOUR_STRIDE, :].reshape(len(batch), -1)
        out: np.ndarray = np.tanh(x @ self.w1 + self.b1) @ self.w2 + self.b2
        return out[0] if states.ndim == 2 else out


@dataclass
class Rollout:
    states: np.ndarray  # (600, 8), padded with the final state
    actions: np.ndarray  # (600,) int8, NO_ACTION after the end
    length: int  # actions taken
    total_reward: float
    landed: bool  # ended at rest (not crashed, not out of the 600 steps)


def act(theta: np.ndarray, observation: np.ndarray) -> int:
    """The linear policy: argmax over the 4 actions of W^T s + b."""
    w = theta[: N_OBS * N_ACTIONS].reshape(N_OBS, N_ACTIONS)
    b = theta[N_OBS * N_ACTIONS :]
    return int(np.argmax(observation @ w + b))


def rollout(env: Any, theta: np.ndarray, env_seed: int) -> Rollout:
    states = np.empty((MAX_STEPS, N_OBS))
    actions = np.full(MAX_STEPS, NO_ACTION, dtype=np.int8)
    observation, _ = env.reset(seed=env_seed)
    total = 0.0
    landed = False
    length = MAX_STEPS
    for t in range(MAX_STEPS):
        states[t] = observation
        action = act(theta, observation)
        actions[t] = action
        observation, reward, terminated, truncated, _ = env.step(action)
        total += float(reward)
        if terminated or truncated:
            length = t + 1
            landed = bool(terminated and not env.unwrapped.game_over and reward > 0)
            break
    if length < MAX_STEPS:
        states[length:] = observation
    return Rollout(states, actions, length, total, landed)


def make_env() -> Any:
    import gymnasium as gym

    # The 600-step cap is ours (the paper's); gymnasium's own limit is 1,000.
    return gym.make(ENV_ID, max_episode_steps=MAX_STEPS)


# --- evaluation, in this process or a pool's workers --------------------------

_WORKER: dict[str, Any] = {}


def _init_worker(env_seed: int, network: BehaviourNetwork) -> None:
    _WORKER.update(env=make_env(), env_seed=env_seed, network=network)


def _evaluate(thetas: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    env, env_seed, network = _WORKER["env"], _WORKER["env_seed"], _WORKER["network"]
    objective = np.empty(len(thetas))
    measures = np.empty((len(thetas), DIM))
    for i, theta in enumerate(thetas):
        run = rollout(env, theta, env_seed)
        objective[i] = run.total_reward
        measures[i] = network(run.states)
    return objective, measures


class Evaluator:
    """Objective (episode return) and measures (Φ) of policies; ordered, so seed-deterministic."""

    def __init__(self, *, env_seed: int, network: BehaviourNetwork, jobs: int) -> None:
        self.jobs = jobs
        self._pool: ProcessPoolExecutor | None = None
        if jobs > 1:
            import multiprocessing

            self._pool = ProcessPoolExecutor(
                jobs,
                mp_context=multiprocessing.get_context("spawn"),
                initializer=_init_worker,
                initargs=(env_seed, network),
            )
        else:
            _init_worker(env_seed, network)

    def __call__(self, thetas: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self._pool is None:
            return _evaluate(thetas)
        chunks = np.array_split(thetas, self.jobs * 2)
        parts = list(self._pool.map(_evaluate, [c for c in chunks if len(c)]))
        return np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts])

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown()


def cells_per_axis(n_items: int) -> int:
    """Grid resolution: about four cells per wanted item, since a 4-D archive fills sparsely."""
    return max(3, math.ceil(math.pow(4 * n_items, 1 / DIM)))


def iterations_for(n_items: int) -> int:
    """CMA-ME iterations (each N_EMITTERS x BATCH_SIZE rollouts) for a collection of n_items."""
    return max(4, n_items // 5)


def calibration_size(n_items: int) -> int:
    """Random policies that set the archive's bounds (fewer for the small test builds)."""
    return min(N_CALIBRATION, max(40, 4 * n_items))


def generate(
    n_items: int,
    *,
    seed: int,
    jobs: int = 1,
    progress: Progress,
    iterations: int | None = None,
) -> Generated:
    require_modules("lunar-lander", "gymnasium", "Box2D", "ribs")
    from ribs.archives import GridArchive
    from ribs.emitters import EvolutionStrategyEmitter
    from ribs.schedulers import Scheduler
    from threadpoolctl import threadpool_limits

    iterations = iterations_for(n_items) if iterations is None else iterations
    rng = np.random.default_rng([seed, 0x1A4])
    env_seed = int(rng.integers(2**31 - 1))
    network = BehaviourNetwork.from_seed(seed)
    seconds: dict[str, float] = {}
    started = time.perf_counter()
    evaluate = Evaluator(env_seed=env_seed, network=network, jobs=jobs)
    try:
        with threadpool_limits(limits=1):
            n_calibration = calibration_size(n_items)
            progress.stage("lunar-lander: calibrating the behaviour space", n_calibration)
            calibration = rng.normal(0.0, 1.0, size=(n_calibration, POLICY_DIM))
            _, calibration_measures = evaluate(calibration)
            progress.advance(n_calibration)
            lo, hi = np.percentile(calibration_measures, [1, 99], axis=0)
            span = np.maximum(hi - lo, 1e-6)
            ranges = [
                (float(a - s / 2), float(b + s / 2)) for a, b, s in zip(lo, hi, span, strict=True)
            ]
            cells = cells_per_axis(n_items)
            archive = GridArchive(
                solution_dim=POLICY_DIM, dims=[cells] * DIM, ranges=ranges, seed=seed
            )
            emitters = [
                EvolutionStrategyEmitter(
                    archive,
                    x0=np.zeros(POLICY_DIM),
                    sigma0=SIGMA0,
                    ranker="2imp",
                    batch_size=BATCH_SIZE,
                    seed=seed * 1000 + i,
                )
                for i in range(N_EMITTERS)
            ]
            scheduler = Scheduler(archive, emitters)
            progress.stage("lunar-lander: CMA-ME iterations", iterations)
            done = 0
            # Past the budget, go on (up to three times it) until the archive can fill the
            # collection; the stopping point depends only on the seed.
            while done < iterations or (
                len(archive) < n_items and done < MAX_BUDGET_FACTOR * iterations
            ):
                if done == iterations:
                    progress.stage(
                        f"lunar-lander: more iterations until {n_items} elites",
                        (MAX_BUDGET_FACTOR - 1) * iterations,
                    )
                solutions = scheduler.ask()
                objective, measures = evaluate(solutions)
                scheduler.tell(objective, measures)
                done += 1
                progress.advance(1)
        seconds["search_s"] = time.perf_counter() - started
    finally:
        evaluate.close()

    elites = archive.data()
    order = np.argsort(elites["index"])  # cell order: independent of insertion history
    solutions, objectives = elites["solution"][order], elites["objective"][order]
    if len(solutions) < DIM + 2:
        raise RuntimeError(f"the QD archive holds only {len(solutions)} elites; run longer")
    if len(solutions) > n_items:
        # The best elites, still one per cell; ties (none in practice) keep cell order.
        keep = np.sort(np.argsort(-objectives, kind="stable")[:n_items])
        solutions = solutions[keep]

    started = time.perf_counter()
    env = make_env()
    runs = []
    progress.stage("lunar-lander: replaying the collection", len(solutions))
    for theta in solutions:
        runs.append(rollout(env, theta, env_seed))
        progress.advance(1)
    env.close()
    states = np.stack([r.states for r in runs])
    codes = network(states)
    seconds["replay_s"] = time.perf_counter() - started

    returns = np.array([r.total_reward for r in runs])
    lengths = np.array([r.length for r in runs], dtype=np.int16)
    stats = archive.stats
    import Box2D
    import gymnasium
    import ribs

    metadata: dict[str, Any] = {
        "robot": "Lunar Lander (gymnasium LunarLander-v3, Box2D)",
        "description": (
            "A lander flown by a linear controller lands between two flags; items differ in the "
            "path taken. Each trajectory: up to 600 states (8-D) at 50 Hz."
        ),
        "duration_s": MAX_STEPS / STATE_RATE_HZ,
        "frame_rate": STATE_RATE_HZ,
        "state_rate_hz": STATE_RATE_HZ,
        "n_states": MAX_STEPS,
        "joint_names": list(STATE_NAMES),
        "joint_units": "gymnasium's normalised observation",
        "representation": {
            "kind": "random-network-behaviour-space",
            "input": f"every {BEHAVIOUR_STRIDE}th state of the padded 600-step trajectory",
            "layers": [(MAX_STEPS // BEHAVIOUR_STRIDE) * N_OBS, BEHAVIOUR_HIDDEN, DIM],
            "activation": "tanh, then linear",
            "weights": (
                "preflab_robots.rq2.lander.BehaviourNetwork.from_seed(seed): uniform "
                "+-1/sqrt(fan_in)"
            ),
            "weights_sha256": network.digest(),
            "reconstruction_error": None,
        },
        "generation": {
            "algorithm": "CMA-ME (pyribs GridArchive + EvolutionStrategyEmitter, ranker 2imp)",
            "objective": "episode return (sum of LunarLander rewards over <= 600 steps)",
            "solution": "linear policy argmax(W^T s + b), W 8x4, b 4 (parameters, 36 columns)",
            "env_id": ENV_ID,
            "env_seed": env_seed,
            "max_steps": MAX_STEPS,
            "emitters": N_EMITTERS,
            "batch_size": BATCH_SIZE,
            "sigma0": SIGMA0,
            "iterations_budget": iterations,
            "iterations": done,
            "evaluations": n_calibration + done * N_EMITTERS * BATCH_SIZE,
            "calibration_policies": n_calibration,
            "archive_cells_per_axis": cells,
            "archive_ranges": [list(r) for r in ranges],
            "archive_elites": len(elites["solution"]),
            "archive_coverage": float(stats.coverage),
            "archive_best_return": float(objectives.max()),
            "collection_size": len(solutions),
            "return_median": float(np.median(returns)),
            "return_min": float(returns.min()),
            "return_max": float(returns.max()),
            "landed_share": float(np.mean([r.landed for r in runs])),
            "episode_length_median": float(np.median(lengths)),
            "versions": {
                "gymnasium": gymnasium.__version__,
                "box2d": getattr(Box2D, "__version__", "unknown"),
                "ribs": ribs.__version__,
            },
        },
        "parameter_names": [f"W[{i},{j}]" for i in range(N_OBS) for j in range(N_ACTIONS)]
        + [f"b[{j}]" for j in range(N_ACTIONS)],
        # Clips: the recorded actions replayed in gymnasium (the lunar-lander plug-in).
        "has_clips": True,
        "stimulus_kind": "video",
        "clip_renderer": "lunar-lander",
        "stimulus": {
            "kind": "video",
            "renderer": "preflab_robots.rq2.clips:lander_clips",
            "source": (
                f"replay: gymnasium.make({ENV_ID!r}, render_mode='rgb_array'), "
                "reset(seed=generation.env_seed), then step extras.actions[i, :extras.lengths[i]] "
                "(or the policy in parameters[i]); 50 frames per second"
            ),
            "action_names": list(ACTION_NAMES),
        },
    }
    return Generated(
        codes=codes,
        metadata=metadata,
        trajectories=states,
        parameters=solutions.astype(np.float64),
        extras={
            "actions": np.stack([r.actions for r in runs]),
            "lengths": lengths,
            "returns": returns,
        },
        seconds=seconds,
    )
