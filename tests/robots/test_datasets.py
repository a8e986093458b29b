"""Dataset constraints: ranges, start/end poses, no collisions, determinism."""

from __future__ import annotations

import numpy as np
import pytest

from preflab_robots.blossom import dataset as blossom
from preflab_robots.blossom import kinematics as kin
from preflab_robots.jaco import dataset as jaco
from preflab_robots.jaco import scene
from preflab_robots.trajectory import frame_times, interpolate


@pytest.fixture(scope="module")
def jaco_data() -> jaco.JacoDataset:
    return jaco.generate(12, seed=11)


def test_jaco_trajectories_have_the_paper_shape_and_start_home(
    jaco_data: jaco.JacoDataset,
) -> None:
    t = jaco_data.trajectories
    assert t.shape == (12, 50, 6) and t.dtype == np.float64
    assert np.allclose(t[:, 0], jaco_data.home)
    # Every trajectory moves, and ends holding still at its handover pose.
    assert np.all(np.abs(t[:, -1] - t[:, 0]).max(axis=1) > 0.1)
    assert np.allclose(t[:, -1], t[:, -2], atol=1e-9)


def test_jaco_trajectories_stay_in_range_and_never_collide(
    jaco_data: jaco.JacoDataset,
) -> None:
    checker = jaco.SceneChecker()
    model = checker.models["marker"]
    for states in jaco_data.trajectories:
        shown = interpolate(states, duration_s=9.0, times=frame_times(9.0, 30), kind="cubic")
        assert not checker.joint_violation(shown, jaco_data.home)
        assert checker.collision(shown) is None
        limited = shown[:, model.limited]
        assert np.all(limited >= model.ranges[model.limited, 0])
        assert np.all(limited <= model.ranges[model.limited, 1])


def test_jaco_handover_pose_reaches_its_sampled_target(jaco_data: jaco.JacoDataset) -> None:
    from preflab_robots.jaco.kinematics import grip_pose

    checker = jaco.SceneChecker()
    arm = checker.models["spoon"]
    for states, values in zip(jaco_data.trajectories, jaco_data.parameters, strict=True):
        params = dict(zip(jaco.PARAMETER_NAMES, values, strict=True))
        target, _ = jaco.handover_target(params)
        position, _ = grip_pose(arm, states[-1])
        assert np.linalg.norm(position - target) < 0.01


def test_the_collision_check_catches_an_arm_in_the_table() -> None:
    """A positive control: the check that passes the dataset can fail."""
    checker = jaco.SceneChecker()
    home = jaco.home_pose(checker)
    slumped = home.copy()
    slumped[1] = scene.load("marker").ranges[1, 0] + 0.05  # shoulder folded down to the table
    assert checker.collision(np.array([slumped])) in {"table", "self", "room"}
    reached_person = jaco.handover_target(
        {**jaco.sample_parameters(np.random.default_rng(0)), "distance": -0.02, "height": 0.0}
    )[0]
    from preflab_robots.jaco.kinematics import approach_rotation, solve_ik

    result = solve_ik(
        checker.models["cup"],
        target_position=reached_person,
        target_rotation=approach_rotation(np.array([1.0, 0, -0.3]), 0.0),
        q_start=home,
    )
    assert checker.collision(np.array([result.q])) == "person"


def test_jaco_generation_is_deterministic_in_the_seed(jaco_data: jaco.JacoDataset) -> None:
    again = jaco.generate(12, seed=11)
    assert again.trajectories.tobytes() == jaco_data.trajectories.tobytes()
    other = jaco.generate(3, seed=12)
    assert not np.allclose(other.trajectories, jaco_data.trajectories[:3])


def test_blossom_gestures_start_and_end_at_rest_within_range() -> None:
    data = blossom.generate(200, seed=5)
    t = data.trajectories
    assert t.shape == (200, 50, 4)
    assert np.array_equal(t[:, 0], np.tile(kin.REST_MOTORS_DEG, (200, 1)))
    assert np.array_equal(t[:, -1], np.tile(kin.REST_MOTORS_DEG, (200, 1)))
    ranges = kin.motor_ranges()
    assert np.all(t >= ranges[:, 0]) and np.all(t <= ranges[:, 1])
    # Base keyframes lie within +-100 deg; only a spline's overshoot may pass them.
    linear = data.parameters[:, 1] == 0
    assert np.all(np.abs(t[linear, :, 0]) <= blossom.BASE_YAW_SPAN_DEG + 1e-9)
    counts = data.parameters[:, 0]
    assert counts.min() >= 3 and counts.max() <= 9
    # Both interpolations occur, and gestures really move the head and the base.
    assert 0.3 < data.parameters[:, 1].mean() < 0.7
    assert np.mean(np.ptp(t[:, :, 1:], axis=1).max(axis=1) > 20) > 0.9
    assert np.mean(np.ptp(t[:, :, 0], axis=1) > 20) > 0.4
    for gesture in t[:20]:
        for state in gesture:
            kin.motors_to_pose(state)  # every state is a pose the strings can hold


def test_blossom_generation_is_deterministic_in_the_seed() -> None:
    a = blossom.generate(30, seed=9).trajectories
    assert a.tobytes() == blossom.generate(30, seed=9).trajectories.tobytes()
    assert not np.allclose(a, blossom.generate(30, seed=10).trajectories)


def test_generators_refuse_an_empty_dataset() -> None:
    with pytest.raises(ValueError, match="at least 1"):
        blossom.generate(0, seed=0)
    with pytest.raises(ValueError, match="at least 1"):
        jaco.generate(0, seed=0)
