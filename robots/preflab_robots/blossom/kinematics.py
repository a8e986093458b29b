"""Blossom's head kinematics: three tower motors, three strings, one platform.

Blossom's head platform hangs from the tops of three towers by strings. Each
tower motor winds its string on a winch, so a motor angle sets a string
length, and the three lengths set the platform's height, pitch and roll; the
base motor yaws everything above the base. Constants are those of the public
Blossom code (tower attachment radius 42.5 / (2 cos 30 deg) mm, winch radius
5 mm, rest height 82.5 mm); the rest pose is towers at 50 deg, base at 0.

Model (millimetres, degrees for motors, radians for the pose):
- tower i stands at azimuth ``TOWER_AZIMUTHS_DEG[i]`` (tower 1 at the front,
  +x, the direction Blossom faces; towers 2 and 3 at its back left and back
  right), radius ``ATTACH_RADIUS_MM``; its string leaves the tower top at
  height ``TOWER_TOP_MM``;
- the platform is a rigid equilateral triangle with its string attachment
  points at the same radius; pose = (height of its centre, pitch about y,
  roll about x), rotation ``Ry(pitch) @ Rx(roll)``; positive pitch tips the
  front (tower 1) down, positive roll tips the left side (+y) up;
- string length ``l_i = |top_i - attachment_i(pose)|`` (the inverse map,
  closed form); winding: ``l_i = L_rest - r_w * (theta_i - theta_rest)``, so
  a larger motor value shortens the string and raises that corner;
- the forward map (lengths -> pose) solves the three length equations by
  Newton's method from the small-angle plane through the three corners.
"""

from __future__ import annotations

import numpy as np

ATTACH_RADIUS_MM = 42.5 / (2.0 * np.cos(np.deg2rad(30.0)))  # 24.54 mm
WINCH_RADIUS_MM = 5.0
REST_HEIGHT_MM = 82.5
#: String length at rest (our choice: the towers' tops sit 25 mm above the platform).
REST_STRING_MM = 25.0
TOWER_TOP_MM = REST_HEIGHT_MM + REST_STRING_MM
TOWER_AZIMUTHS_DEG = (0.0, 120.0, 240.0)

MOTOR_NAMES = ("base", "tower_1", "tower_2", "tower_3")
TOWER_RANGE_DEG = (-40.0, 140.0)
BASE_RANGE_DEG = (-140.0, 140.0)
REST_MOTORS_DEG = np.array([0.0, 50.0, 50.0, 50.0])
TOWER_REST_DEG = 50.0

_AZ = np.deg2rad(np.asarray(TOWER_AZIMUTHS_DEG))
#: Attachment points in the platform's frame and tower tops in the base's frame, (3, 3) mm.
PLATFORM_POINTS = np.column_stack(
    [ATTACH_RADIUS_MM * np.cos(_AZ), ATTACH_RADIUS_MM * np.sin(_AZ), np.zeros(3)]
)
TOWER_TOPS = PLATFORM_POINTS + np.array([0.0, 0.0, TOWER_TOP_MM])


def rotation(pitch: float, roll: float) -> np.ndarray:
    """``Ry(pitch) @ Rx(roll)``."""
    cp, sp, cr, sr = np.cos(pitch), np.sin(pitch), np.cos(roll), np.sin(roll)
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    return ry @ rx


def string_lengths(height_mm: float, pitch: float, roll: float) -> np.ndarray:
    """The three string lengths (mm) that hold the platform at this pose."""
    points = PLATFORM_POINTS @ rotation(pitch, roll).T + np.array([0.0, 0.0, height_mm])
    return np.linalg.norm(TOWER_TOPS - points, axis=1)


def _lengths_jacobian(x: np.ndarray) -> np.ndarray:
    eps = 1e-6
    base = string_lengths(*x)
    jac = np.empty((3, 3))
    for k in range(3):
        step = x.copy()
        step[k] += eps
        jac[:, k] = (string_lengths(*step) - base) / eps
    return jac


def platform_pose(lengths_mm: np.ndarray, *, tol: float = 1e-10) -> np.ndarray:
    """(height mm, pitch rad, roll rad) of the platform hung on strings of these lengths."""
    lengths_mm = np.asarray(lengths_mm, dtype=float)
    if lengths_mm.shape != (3,) or np.any(lengths_mm <= 0):
        raise ValueError(f"need three positive string lengths, got {lengths_mm}")
    # Small-angle start: corners straight below the tower tops, a plane through them.
    z = TOWER_TOP_MM - lengths_mm
    a = np.column_stack([np.ones(3), PLATFORM_POINTS[:, 0], PLATFORM_POINTS[:, 1]])
    h, gx, gy = np.linalg.solve(a, z)  # z = h + gx x + gy y
    x = np.array([h, -np.arctan(gx), np.arctan(gy)])
    for _ in range(50):
        residual = string_lengths(*x) - lengths_mm
        if np.max(np.abs(residual)) < tol:
            return x
        x = x - np.linalg.solve(_lengths_jacobian(x), residual)
    raise ValueError(f"string lengths {lengths_mm} hold no platform pose (Newton did not converge)")


def towers_to_lengths(towers_deg: np.ndarray) -> np.ndarray:
    """String lengths (mm) for tower motor angles (deg); works on (..., 3) arrays."""
    towers_deg = np.asarray(towers_deg, dtype=float)
    return REST_STRING_MM - WINCH_RADIUS_MM * np.deg2rad(towers_deg - TOWER_REST_DEG)


def lengths_to_towers(lengths_mm: np.ndarray) -> np.ndarray:
    lengths_mm = np.asarray(lengths_mm, dtype=float)
    return TOWER_REST_DEG + np.rad2deg((REST_STRING_MM - lengths_mm) / WINCH_RADIUS_MM)


def motors_to_pose(motors_deg: np.ndarray) -> np.ndarray:
    """(base yaw rad, platform height mm, pitch rad, roll rad) for motors (base, t1, t2, t3)."""
    motors_deg = np.asarray(motors_deg, dtype=float)
    h, pitch, roll = platform_pose(towers_to_lengths(motors_deg[1:4]))
    return np.array([np.deg2rad(motors_deg[0]), h, pitch, roll])


def pose_to_motors(yaw: float, height_mm: float, pitch: float, roll: float) -> np.ndarray:
    """Motor angles (deg: base, t1, t2, t3) for a base yaw (rad) and platform pose."""
    towers = lengths_to_towers(string_lengths(height_mm, pitch, roll))
    return np.concatenate([[np.rad2deg(yaw)], towers])


def motor_ranges() -> np.ndarray:
    """(4, 2) ranges in degrees, in the order of :data:`MOTOR_NAMES`."""
    return np.array([BASE_RANGE_DEG, TOWER_RANGE_DEG, TOWER_RANGE_DEG, TOWER_RANGE_DEG])


def within_ranges(motors_deg: np.ndarray) -> bool:
    ranges = motor_ranges()
    m = np.asarray(motors_deg, dtype=float)
    return bool(np.all((m >= ranges[:, 0] - 1e-9) & (m <= ranges[:, 1] + 1e-9)))
