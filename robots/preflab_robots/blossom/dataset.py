"""The Blossom gesture dataset.

Each gesture is 50 states of the 4 motors (base, tower 1-3, degrees) over
5 s (the paper's study: 1,500 sampled gestures, 50 states over 5 s), starting
and ending at the rest pose. A gesture is a sequence of 3-9 keyframes at
random times within 0.5-4.5 s; each keyframe is a named head pose (neutral,
up, down, tilts, forward, back, ...) with a small random variation, turned
into tower angles by the kinematic model, and a base yaw (kept at 0 or drawn
within +-100 deg). The keyframes are joined by a clamped cubic B-spline or
linearly (equally often), and every state is kept within the motor ranges.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from preflab_robots.blossom import kinematics as kin

DURATION_S = 5.0
N_STATES = 50
KEYFRAME_COUNT = (3, 9)
KEYFRAME_WINDOW_S = (0.5, 4.5)
MIN_KEYFRAME_GAP_S = 0.2
BASE_YAW_SPAN_DEG = 100.0
BASE_STILL_PROBABILITY = 0.35

#: Named head poses: (height above rest in mm, pitch deg (+ = looks down), roll deg (+ = left up)).
NAMED_POSES: dict[str, tuple[float, float, float]] = {
    "neutral": (0.0, 0.0, 0.0),
    "up": (7.0, 0.0, 0.0),
    "down": (-7.0, 0.0, 0.0),
    "tilt_left": (0.0, 0.0, -18.0),
    "tilt_right": (0.0, 0.0, 18.0),
    "forward": (0.0, 14.0, 0.0),
    "back": (0.0, -14.0, 0.0),
    "really_front": (-2.0, 22.0, 0.0),
    "up_back": (4.0, -10.0, 0.0),
    "down_forward": (-4.0, 10.0, 0.0),
    "up_tilt_left": (3.0, 0.0, -13.0),
    "up_tilt_right": (3.0, 0.0, 13.0),
}
POSE_JITTER = (2.0, 4.0, 4.0)  # uniform +- (mm, deg, deg)
PARAMETER_NAMES = ("n_keyframes", "spline", "max_abs_base_deg")


@dataclass
class BlossomDataset:
    trajectories: np.ndarray  # (n, 50, 4) degrees
    parameters: np.ndarray  # (n, len(PARAMETER_NAMES))
    keyframe_poses: list[list[str]]
    report: dict[str, Any] = field(default_factory=dict)


def keyframe_motors(name: str, rng: np.random.Generator) -> np.ndarray:
    """Tower angles (deg) of a jittered named pose, clipped into the motor ranges."""
    dh, pitch, roll = NAMED_POSES[name]
    jh, jp, jr = POSE_JITTER
    motors = kin.pose_to_motors(
        0.0,
        kin.REST_HEIGHT_MM + dh + rng.uniform(-jh, jh),
        np.deg2rad(pitch + rng.uniform(-jp, jp)),
        np.deg2rad(roll + rng.uniform(-jr, jr)),
    )
    return np.clip(motors[1:], *kin.TOWER_RANGE_DEG)


def gesture(rng: np.random.Generator) -> tuple[np.ndarray, dict[str, Any]]:
    """One gesture's 50 states and what it was made of."""
    count = int(rng.integers(KEYFRAME_COUNT[0], KEYFRAME_COUNT[1] + 1))
    # Uniform times with at least MIN_KEYFRAME_GAP_S between neighbours: draw in the
    # window shrunk by the gaps, then spread the sorted draws apart again.
    lo, hi = KEYFRAME_WINDOW_S
    slack = hi - lo - (count - 1) * MIN_KEYFRAME_GAP_S
    times = (
        lo + np.sort(rng.uniform(0.0, slack, size=count)) + MIN_KEYFRAME_GAP_S * np.arange(count)
    )
    names = [str(n) for n in rng.choice(list(NAMED_POSES), size=count)]
    towers = np.array([keyframe_motors(n, rng) for n in names])
    if rng.random() < BASE_STILL_PROBABILITY:
        base = np.zeros(count)
    else:
        base = rng.uniform(-BASE_YAW_SPAN_DEG, BASE_YAW_SPAN_DEG, size=count)
    spline = bool(rng.random() < 0.5)
    info = {"n_keyframes": count, "spline": spline, "poses": names}
    all_times = np.concatenate([[0.0], times, [DURATION_S]])
    keys = np.vstack([kin.REST_MOTORS_DEG, np.column_stack([base, towers]), kin.REST_MOTORS_DEG])
    t = np.linspace(0.0, DURATION_S, N_STATES)
    if spline:
        from scipy.interpolate import make_interp_spline

        states = make_interp_spline(all_times, keys, k=3, axis=0, bc_type="clamped")(t)
    else:
        states = np.column_stack([np.interp(t, all_times, keys[:, j]) for j in range(4)])
    # A spline can overshoot its keyframes; the motors cannot.
    ranges = kin.motor_ranges()
    states = np.clip(states, ranges[:, 0], ranges[:, 1])
    states[0] = states[-1] = kin.REST_MOTORS_DEG
    info["max_abs_base_deg"] = float(np.max(np.abs(states[:, 0])))
    return states, info


def generate(n: int, *, seed: int, progress: Callable[[int], None] | None = None) -> BlossomDataset:
    """``n`` gestures drawn deterministically from ``seed``."""
    if n < 1:
        raise ValueError(f"n must be at least 1, not {n}")
    rng = np.random.default_rng(seed)
    trajectories, parameters, poses = [], [], []
    for _ in range(n):
        states, info = gesture(rng)
        trajectories.append(states)
        parameters.append([info["n_keyframes"], float(info["spline"]), info["max_abs_base_deg"]])
        poses.append(info["poses"])
        if progress is not None:
            progress(1)
    return BlossomDataset(
        trajectories=np.asarray(trajectories, dtype=np.float64),
        parameters=np.asarray(parameters, dtype=np.float64),
        keyframe_poses=poses,
        report={"attempts": n, "accepted": n, "rejections": {}},
    )
