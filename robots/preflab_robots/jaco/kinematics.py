"""Inverse kinematics of the JACO's grip site by damped least squares.

The Jacobians come from MuJoCo (``mj_jacSite``) on the assembled scene, so
the solver sees exactly the arm that is rendered and collision-checked.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from preflab_robots.gl import headless_mujoco
from preflab_robots.jaco.scene import JacoModel


@dataclass(frozen=True)
class IKResult:
    q: np.ndarray  # (6,) joint angles, radians
    position_error: float  # metres
    rotation_error: float  # radians
    iterations: int

    def reached(self, *, position_tol: float = 0.01, rotation_tol: float = 0.05) -> bool:
        return self.position_error <= position_tol and self.rotation_error <= rotation_tol


def grip_pose(jaco: JacoModel, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World position (3,) and rotation matrix (3, 3) of the grip site at joint angles ``q``."""
    jaco.set_arm(q)
    data = jaco.data
    return data.site_xpos[jaco.grip_site].copy(), data.site_xmat[jaco.grip_site].reshape(
        3, 3
    ).copy()


def _rotation_error(current: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Axis-angle vector (world frame) rotating ``current`` onto ``target``."""
    delta = target @ current.T
    cos = np.clip((np.trace(delta) - 1.0) / 2.0, -1.0, 1.0)
    angle = float(np.arccos(cos))
    axis = np.array(
        [delta[2, 1] - delta[1, 2], delta[0, 2] - delta[2, 0], delta[1, 0] - delta[0, 1]]
    )
    norm = np.linalg.norm(axis)
    if norm < 1e-9:
        if angle < 1e-6:
            return np.zeros(3)
        # 180 degrees: the axis is the eigenvector of delta with eigenvalue 1.
        values, vectors = np.linalg.eigh((delta + delta.T) / 2)
        return angle * vectors[:, int(np.argmax(values))]
    return angle * axis / norm


def solve_ik(
    jaco: JacoModel,
    *,
    target_position: np.ndarray,
    target_rotation: np.ndarray | None,
    q_start: np.ndarray,
    damping: float = 0.03,
    rotation_weight: float = 0.3,
    max_iterations: int = 300,
    position_tol: float = 5e-4,
    rotation_tol: float = 5e-3,
) -> IKResult:
    """Joint angles that put the grip site at ``target_position`` (and ``target_rotation``).

    Damped least squares: ``dq = J^T (J J^T + lambda^2 I)^-1 e``, with the
    rotation rows weighted (metres and radians are not commensurable) and each
    step capped at 0.2 rad so the solver follows one branch from ``q_start``.
    Limited joints are clamped to their ranges at every step.
    """
    mujoco = headless_mujoco()

    model, data = jaco.model, jaco.data
    q = np.array(q_start, dtype=float)
    jacp = np.zeros((3, model.nv))
    jacr = np.zeros((3, model.nv))
    target_position = np.asarray(target_position, dtype=float)
    low, high = jaco.ranges[:, 0], jaco.ranges[:, 1]
    pos_err = rot_err = np.inf
    iteration = 0
    for iteration in range(1, max_iterations + 1):  # noqa: B007 - reported below
        jaco.set_arm(q)
        mujoco.mj_comPos(model, data)
        position = data.site_xpos[jaco.grip_site]
        e_pos = target_position - position
        pos_err = float(np.linalg.norm(e_pos))
        if target_rotation is not None:
            e_rot = _rotation_error(data.site_xmat[jaco.grip_site].reshape(3, 3), target_rotation)
            rot_err = float(np.linalg.norm(e_rot))
        else:
            e_rot, rot_err = np.zeros(3), 0.0
        if pos_err < position_tol and rot_err < rotation_tol:
            break
        mujoco.mj_jacSite(model, data, jacp, jacr, jaco.grip_site)
        if target_rotation is not None:
            jac = np.vstack([jacp[:, jaco.arm_dof], rotation_weight * jacr[:, jaco.arm_dof]])
            err = np.concatenate([e_pos, rotation_weight * e_rot])
        else:
            jac, err = jacp[:, jaco.arm_dof], e_pos
        dq = jac.T @ np.linalg.solve(jac @ jac.T + damping**2 * np.eye(len(err)), err)
        step = np.max(np.abs(dq))
        if step > 0.2:
            dq *= 0.2 / step
        q = q + dq
        q = np.where(jaco.limited, np.clip(q, low, high), q)
    return IKResult(q=q, position_error=pos_err, rotation_error=rot_err, iterations=iteration)


def approach_rotation(approach: np.ndarray, roll: float) -> np.ndarray:
    """Grip-site rotation whose z axis (the fingers' direction) is ``approach``.

    ``roll`` turns the hand (and the held object) about that axis; roll 0 puts
    the site's x axis as close to world up as the approach allows, so the
    object is held level across the palm's opening.
    """
    z = np.asarray(approach, dtype=float)
    z = z / np.linalg.norm(z)
    up = np.array([0.0, 0.0, 1.0])
    x = up - np.dot(up, z) * z
    if np.linalg.norm(x) < 1e-6:
        x = np.array([1.0, 0.0, 0.0]) - z[0] * z
    x = x / np.linalg.norm(x)
    y = np.cross(z, x)
    c, s = np.cos(roll), np.sin(roll)
    x, y = c * x + s * y, -s * x + c * y
    return np.column_stack([x, y, z])
