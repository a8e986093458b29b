"""The JACO handover trajectory dataset.

Each trajectory is 50 joint states of the arm's 6 joints over 9 s (the
paper's study: 1,000 sampled handover trajectories of 50 states over 9 s).
A trajectory leaves a fixed home pose holding the object, passes a via
point and arrives at a handover pose near the seated person's open hand,
where it holds still until the end. The handover pose varies its height above
the hand, its distance short of the hand, its lateral offset, the approach
direction and the object's orientation (roll about the approach); the timing
varies the start delay, the arrival time and when the via point is passed,
which together give each trajectory its speed profile.

Poses are reached by damped-least-squares IK on MuJoCo's Jacobians, joined
by a clamped cubic spline in joint space, and the motion a clip shows (the
states' B-spline at 30 fps) is rejected if it leaves the joint ranges or makes
the arm, hand or held object touch the table, the room, the person or itself,
for every one of the three held objects.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from preflab_robots.gl import headless_mujoco
from preflab_robots.jaco import scene
from preflab_robots.jaco.kinematics import IKResult, approach_rotation, solve_ik
from preflab_robots.trajectory import frame_times, interpolate

DURATION_S = 9.0
N_STATES = 50
CHECK_FPS = 30  # the clips' frame rate: every frame a participant can see is checked

#: Ranges of the sampled parameters (uniform). Units: metres, radians, seconds.
PARAMETER_RANGES: dict[str, tuple[float, float]] = {
    "height": (0.05, 0.22),  # grip point above the palm
    "distance": (0.03, 0.20),  # grip point short of the palm, toward the robot
    "lateral": (-0.14, 0.14),  # sideways offset from the palm
    "pitch": (0.0, 0.6),  # approach tilted down from horizontal
    "yaw": (-0.35, 0.35),  # approach turned sideways
    "roll": (-1.05, 1.05),  # object orientation about the approach axis
    "via_fraction": (0.35, 0.65),  # via point's position along home -> handover
    "via_lift": (0.0, 0.25),  # via point raised above that line
    "via_lateral": (-0.2, 0.2),  # via point swung sideways
    "start_s": (0.0, 1.0),  # the arm waits this long before moving
    "arrival_s": (4.0, 8.0),  # reaches the handover pose at this time
    "via_time_fraction": (0.3, 0.7),  # of the moving time, when the via point is passed
}
PARAMETER_NAMES: tuple[str, ...] = tuple(PARAMETER_RANGES)

#: Contacts closer than these clearances (metres) count as collisions.
PERSON_CLEARANCE = 0.015
TABLE_CLEARANCE = 0.005
#: Limited joints keep this far (radians) inside their ranges.
LIMIT_MARGIN = np.deg2rad(2.0)
#: Continuous joints (1, 4, 5, 6) stay within half a turn of the home pose.
CONTINUOUS_SPAN = np.pi

HOME_TARGET = (np.array([0.30, -0.10, scene.TABLE_TOP_Z + 0.40]), np.array([1.0, 0.0, -0.2]), 0.0)
HOME_GUESS = np.array([0.0, 2.8, 4.5, 0.0, 0.0, 0.0])  # elbow up, above the table


@dataclass
class GenerationReport:
    """What generation cost: candidates drawn and why the rejected ones failed."""

    attempts: int = 0
    accepted: int = 0
    rejections: Counter[str] = field(default_factory=Counter)

    def as_dict(self) -> dict[str, Any]:
        return {
            "attempts": self.attempts,
            "accepted": self.accepted,
            "rejections": dict(sorted(self.rejections.items())),
        }


@dataclass
class JacoDataset:
    trajectories: np.ndarray  # (n, 50, 6) radians
    parameters: np.ndarray  # (n, len(PARAMETER_NAMES))
    home: np.ndarray  # (6,)
    report: GenerationReport


class SceneChecker:
    """Collision and joint-range checks of arm motions in all three object scenes."""

    def __init__(self) -> None:
        self.models = {v: scene.load(v) for v in scene.VARIANTS}
        self._groups = {v: self._body_groups(j) for v, j in self.models.items()}
        for jaco in self.models.values():
            self._set_margins(jaco)

    @staticmethod
    def _body_groups(jaco: scene.JacoModel) -> np.ndarray:
        """Per body: 0 room, 1 table, 2 person, 3 arm base, 4 arm link, 5 hand and object."""
        model = jaco.model
        groups = np.zeros(model.nbody, dtype=int)
        for b in range(model.nbody):
            name = model.body(b).name
            if name == "table":
                groups[b] = 1
            elif name == "person":
                groups[b] = 2
            elif name == scene.PREFIX + "b_base":
                groups[b] = 3
            elif name.startswith(scene.PREFIX + "hand") or name == scene.PREFIX + "held_object":
                groups[b] = 5
            elif name.startswith(scene.PREFIX):
                groups[b] = 4
        return groups

    @staticmethod
    def _set_margins(jaco: scene.JacoModel) -> None:
        model = jaco.model
        for g in range(model.ngeom):
            body = model.body(model.geom_bodyid[g]).name
            if body == "person":
                model.geom_margin[g] = PERSON_CLEARANCE
            elif body == "table":
                model.geom_margin[g] = TABLE_CLEARANCE

    def joint_violation(self, states: np.ndarray, home: np.ndarray) -> bool:
        jaco = self.models[scene.VARIANTS[0]]
        low = jaco.ranges[:, 0] + LIMIT_MARGIN
        high = jaco.ranges[:, 1] - LIMIT_MARGIN
        limited = jaco.limited
        out_of_range = (states < low) | (states > high)
        too_far = np.abs(states - home) > CONTINUOUS_SPAN
        return bool(np.any(np.where(limited, out_of_range, too_far)))

    def collision(self, states: np.ndarray) -> str | None:
        """The first kind of collision along ``states`` in any scene, or None."""
        mujoco = headless_mujoco()

        for variant, jaco in self.models.items():
            groups = self._groups[variant]
            model, data = jaco.model, jaco.data
            for q in states:
                jaco.set_arm(q)
                mujoco.mj_collision(model, data)
                if data.ncon:
                    kind = self._classify(groups, model, data.contact)
                    if kind is not None:
                        return kind
        return None

    @staticmethod
    def _classify(groups: np.ndarray, model: Any, contacts: Any) -> str | None:
        """The kind of the first real collision among the contacts, or None."""
        ga = groups[model.geom_bodyid[contacts.geom1]]
        gb = groups[model.geom_bodyid[contacts.geom2]]
        a, b = np.minimum(ga, gb), np.maximum(ga, gb)
        dist = contacts.dist
        robot = b >= 3  # scenery against scenery is not our concern
        kinds = (
            ("person", robot & (a == 2) & (dist < PERSON_CLEARANCE)),
            # the base stands on the table
            ("table", robot & (a == 1) & (b != 3) & (dist < TABLE_CLEARANCE)),
            ("room", robot & (a == 0) & (dist < 0)),
            # fingers closed on the object do not count
            ("self", (a >= 3) & ~((a == 5) & (b == 5)) & (dist < 0)),
        )
        for kind, hit in kinds:
            if np.any(hit):
                return kind
        return None


def home_pose(checker: SceneChecker) -> np.ndarray:
    """The fixed home pose: object held up in front of the robot, elbow up."""
    position, approach, roll = HOME_TARGET
    jaco = checker.models[scene.VARIANTS[0]]
    result = solve_ik(
        jaco,
        target_position=position,
        target_rotation=approach_rotation(approach, roll),
        q_start=HOME_GUESS,
    )
    if not result.reached(position_tol=1e-3, rotation_tol=1e-2):
        raise RuntimeError(f"the home pose is unreachable: {result}")
    return result.q


def sample_parameters(rng: np.random.Generator) -> dict[str, float]:
    return {name: float(rng.uniform(lo, hi)) for name, (lo, hi) in PARAMETER_RANGES.items()}


def handover_target(p: dict[str, float]) -> tuple[np.ndarray, np.ndarray]:
    """Grip-site position and rotation of the handover pose described by ``p``."""
    position = scene.PERSON_HAND + np.array([-p["distance"], p["lateral"], p["height"]])
    approach = np.array([
        np.cos(p["pitch"]) * np.cos(p["yaw"]),
        np.cos(p["pitch"]) * np.sin(p["yaw"]),
        -np.sin(p["pitch"]),
    ])  # fmt: skip
    return position, approach_rotation(approach, p["roll"])


def joint_path(
    q_home: np.ndarray, q_via: np.ndarray, q_hand: np.ndarray, p: dict[str, float]
) -> np.ndarray:
    """The 50 states: hold home, clamped cubic through the via point, hold the handover."""
    from scipy.interpolate import CubicSpline

    start, arrival = p["start_s"], p["arrival_s"]
    via_time = start + p["via_time_fraction"] * (arrival - start)
    spline = CubicSpline(
        [start, via_time, arrival], np.vstack([q_home, q_via, q_hand]), axis=0, bc_type="clamped"
    )
    t = np.linspace(0.0, DURATION_S, N_STATES)
    states = spline(np.clip(t, start, arrival))
    return np.asarray(states)


def plan(
    checker: SceneChecker, q_home: np.ndarray, p: dict[str, float]
) -> tuple[np.ndarray | None, str | None]:
    """The trajectory for parameters ``p``, or the reason it is rejected."""
    jaco = checker.models[scene.VARIANTS[0]]
    position, rotation = handover_target(p)
    home_position = HOME_TARGET[0]
    line = home_position + p["via_fraction"] * (position - home_position)
    via_position = line + np.array([0.0, p["via_lateral"], p["via_lift"]])
    via: IKResult = solve_ik(
        jaco, target_position=via_position, target_rotation=rotation, q_start=q_home
    )
    if not via.reached(position_tol=2e-3, rotation_tol=2e-2):
        return None, "ik_via"
    hand = solve_ik(jaco, target_position=position, target_rotation=rotation, q_start=via.q)
    if not hand.reached(position_tol=1e-3, rotation_tol=1e-2):
        return None, "ik_handover"
    states = joint_path(q_home, via.q, hand.q, p)
    shown = interpolate(
        states, duration_s=DURATION_S, times=frame_times(DURATION_S, CHECK_FPS), kind="cubic"
    )
    if checker.joint_violation(shown, q_home):
        return None, "joint_limits"
    collision = checker.collision(shown)
    if collision is not None:
        return None, f"collision_{collision}"
    return states, None


def generate(
    n: int,
    *,
    seed: int,
    progress: Callable[[int], None] | None = None,
    max_attempts_factor: int = 20,
) -> JacoDataset:
    """Draw candidates from ``seed`` until ``n`` pass every check (deterministic)."""
    if n < 1:
        raise ValueError(f"n must be at least 1, not {n}")
    rng = np.random.default_rng(seed)
    checker = SceneChecker()
    q_home = home_pose(checker)
    if checker.collision(q_home[None, :]) is not None:
        raise RuntimeError("the home pose collides; the scene layout is broken")
    report = GenerationReport()
    trajectories, parameters = [], []
    while len(trajectories) < n:
        if report.attempts >= max_attempts_factor * n:
            raise RuntimeError(
                f"only {len(trajectories)} of {n} JACO trajectories passed the checks in "
                f"{report.attempts} attempts: {report.as_dict()['rejections']}"
            )
        report.attempts += 1
        p = sample_parameters(rng)
        states, reason = plan(checker, q_home, p)
        if states is None:
            report.rejections[str(reason)] += 1
            continue
        trajectories.append(states)
        parameters.append([p[k] for k in PARAMETER_NAMES])
        report.accepted += 1
        if progress is not None:
            progress(1)
    return JacoDataset(
        trajectories=np.asarray(trajectories, dtype=np.float64),
        parameters=np.asarray(parameters, dtype=np.float64),
        home=q_home,
        report=report,
    )
