"""JACO inverse kinematics on MuJoCo's Jacobians, and the scene it works in."""

from __future__ import annotations

import numpy as np
import pytest

from preflab_robots.jaco import dataset, scene
from preflab_robots.jaco.kinematics import approach_rotation, grip_pose, solve_ik


@pytest.fixture(scope="module")
def checker() -> dataset.SceneChecker:
    return dataset.SceneChecker()


def test_scene_holds_the_dm_control_arm_hand_and_object(checker: dataset.SceneChecker) -> None:
    for variant, jaco in checker.models.items():
        model = jaco.model
        names = {model.joint(j).name for j in range(model.njnt)}
        assert {scene.PREFIX + j for j in scene.ARM_JOINTS} <= names
        assert {scene.PREFIX + j for j in scene.FINGER_JOINTS} <= names
        geoms = {model.geom(g).name for g in range(model.ngeom)}
        assert {"table_top", "head", "torso", "right_palm", scene.PREFIX + "object_main"} <= geoms
        assert (
            model.body(scene.PREFIX + "hand_hand").parentid[0]
            == model.body(scene.PREFIX + "b_6").id
        ), variant  # the hand hangs off the arm's last link (its wrist site)


def test_ik_reaches_sampled_reachable_targets_within_1_cm(
    checker: dataset.SceneChecker,
) -> None:
    jaco = checker.models["marker"]
    rng = np.random.default_rng(3)
    home = dataset.home_pose(checker)
    reached = 0
    for _ in range(25):
        # A target the arm can reach: forward kinematics of a nearby configuration.
        q_true = home + rng.uniform(-0.5, 0.5, size=6)
        q_true = np.where(jaco.limited, np.clip(q_true, *jaco.ranges.T), q_true)
        position, rotation = grip_pose(jaco, q_true)
        result = solve_ik(jaco, target_position=position, target_rotation=rotation, q_start=home)
        achieved, _achieved_rot = grip_pose(jaco, result.q)
        assert np.linalg.norm(achieved - position) < 0.01
        assert result.position_error == pytest.approx(np.linalg.norm(achieved - position), abs=1e-9)
        reached += result.reached(position_tol=0.01, rotation_tol=0.05)
    assert reached == 25


def test_ik_reports_failure_for_an_unreachable_target(checker: dataset.SceneChecker) -> None:
    jaco = checker.models["cup"]
    far = np.array([3.0, 0.0, 1.0])  # 3 m away; the arm reaches about 0.9 m
    result = solve_ik(
        jaco, target_position=far, target_rotation=None, q_start=dataset.home_pose(checker)
    )
    assert not result.reached()
    assert result.position_error > 1.5


def test_approach_rotation_points_the_fingers_along_the_approach() -> None:
    approach = np.array([1.0, 0.2, -0.4])
    rot = approach_rotation(approach, 0.3)
    assert np.allclose(rot.T @ rot, np.eye(3), atol=1e-12)
    assert np.linalg.det(rot) == pytest.approx(1.0)
    assert np.allclose(rot[:, 2], approach / np.linalg.norm(approach))


def test_home_pose_is_collision_free_and_handover_targets_face_the_person(
    checker: dataset.SceneChecker,
) -> None:
    home = dataset.home_pose(checker)
    assert checker.collision(home[None, :]) is None
    rng = np.random.default_rng(0)
    position, rotation = dataset.handover_target(dataset.sample_parameters(rng))
    assert position[0] < scene.PERSON_HAND[0]  # short of the hand, on the robot's side
    assert rotation[0, 2] > 0.7  # fingers point toward the person (+x)
