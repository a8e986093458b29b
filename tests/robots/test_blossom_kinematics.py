"""Blossom's string kinematics: motors <-> string lengths <-> head pose."""

from __future__ import annotations

import numpy as np
import pytest

from preflab_robots.blossom import kinematics as kin


def test_constants_are_the_public_blossom_ones() -> None:
    assert pytest.approx(42.5 / (2 * np.cos(np.pi / 6))) == kin.ATTACH_RADIUS_MM
    assert kin.WINCH_RADIUS_MM == 5.0
    assert kin.REST_HEIGHT_MM == 82.5


def test_rest_motors_hold_the_platform_flat_at_rest_height() -> None:
    yaw, height, pitch, roll = kin.motors_to_pose(kin.REST_MOTORS_DEG)
    assert (yaw, pitch, roll) == pytest.approx((0.0, 0.0, 0.0), abs=1e-9)
    assert height == pytest.approx(82.5, abs=1e-9)


def test_motors_pose_motors_round_trip_over_the_whole_range() -> None:
    rng = np.random.default_rng(0)
    ranges = kin.motor_ranges()
    for _ in range(300):
        motors = rng.uniform(ranges[:, 0], ranges[:, 1])
        pose = kin.motors_to_pose(motors)
        assert np.allclose(kin.pose_to_motors(*pose), motors, atol=1e-6)


def test_pose_lengths_pose_round_trip() -> None:
    rng = np.random.default_rng(1)
    for _ in range(200):
        pose = np.array([rng.uniform(76, 89), *np.deg2rad(rng.uniform(-20, 20, size=2))])
        lengths = kin.string_lengths(*pose)
        assert np.allclose(kin.platform_pose(lengths), pose, atol=1e-8)


def test_string_lengths_are_real_distances_to_a_rigid_platform() -> None:
    height, pitch, roll = 84.0, np.deg2rad(12), np.deg2rad(-9)
    points = kin.PLATFORM_POINTS @ kin.rotation(pitch, roll).T + [0, 0, height]
    # The platform stays rigid: its attachment triangle keeps its side length.
    sides = np.linalg.norm(points - np.roll(points, 1, axis=0), axis=1)
    assert np.allclose(sides, 42.5, atol=1e-9)
    assert np.allclose(
        kin.string_lengths(height, pitch, roll), np.linalg.norm(kin.TOWER_TOPS - points, axis=1)
    )


def test_winding_directions() -> None:
    """Raising all towers lifts the head; lowering tower 1 (front) tips it forward."""
    up = kin.motors_to_pose([0, 140, 140, 140])
    assert up[1] > 82.5 + 7 and up[2:] == pytest.approx([0, 0], abs=1e-9)
    # One radian of winch turns shortens the string by the winch radius.
    assert np.allclose(kin.towers_to_lengths([50 + np.rad2deg(1.0)] * 3), 25.0 - 5.0)
    forward = kin.motors_to_pose([0, -40, 140, 140])
    assert forward[2] > np.deg2rad(15)  # positive pitch: the front goes down
    left_up = kin.motors_to_pose([0, 50, 140, -40])
    assert left_up[3] > np.deg2rad(15)


def test_impossible_lengths_are_refused() -> None:
    with pytest.raises(ValueError, match="positive"):
        kin.platform_pose(np.array([25.0, -1.0, 25.0]))
    with pytest.raises(ValueError, match="no platform pose"):
        kin.platform_pose(np.array([1.0, 60.0, 1.0]))
