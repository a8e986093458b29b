from __future__ import annotations

import numpy as np
import pytest

from preflab.simulation import SimulatedUser, alignment, auc, quality, regret


def test_metrics_follow_the_paper_definitions():
    omega = np.array([1.0, 0.0])
    assert alignment(np.array([2.0, 0.0]), omega) == pytest.approx(1.0)
    assert alignment(np.array([0.0, 3.0]), omega) == pytest.approx(0.0)
    assert alignment(np.zeros(2), omega) == 0.0
    dataset = np.array([[1.0, 0.0], [0.5, 0.5], [-1.0, 0.0]])
    assert regret(np.array([1.0, 0.0]), omega, dataset) == 0.0
    assert regret(np.array([-1.0, 0.0]), omega, dataset) == pytest.approx(2.0)
    q = np.array([[1.0, 0.0], [0.0, 1.0]])
    assert quality(q, omega) == pytest.approx(0.5)
    # Trapezoid with dx = 1/T: a curve 0 -> 1 linear over T steps has area 1/2.
    assert auc(np.linspace(0, 1, 31), 30) == pytest.approx(0.5)
    assert auc(np.ones(31), 30) == pytest.approx(1.0)


def test_deterministic_user_ranks_by_true_reward():
    user = SimulatedUser(np.array([0.0, 1.0]), rng=np.random.default_rng(0))
    q = np.array([[0.0, 0.2], [0.0, -1.0], [1.0, 0.9]])
    assert user.rank(q).tolist() == [2, 0, 1]


def test_plackett_luce_user_follows_the_model_frequencies():
    rng = np.random.default_rng(0)
    user = SimulatedUser(np.array([1.0]), rng=rng, noise="plackett-luce", rationality=1.0)
    q = np.array([[0.0], [1.0]])
    firsts = [user.rank(q)[0] for _ in range(4000)]
    # P(item 1 first) = e^1 / (e^0 + e^1) = 0.731
    assert np.mean(np.array(firsts) == 1) == pytest.approx(np.e / (1 + np.e), abs=0.02)


def test_user_rejects_bad_noise_and_queries():
    with pytest.raises(ValueError, match="noise"):
        SimulatedUser(np.ones(2), rng=np.random.default_rng(0), noise="gaussian")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="shape"):
        SimulatedUser(np.ones(2), rng=np.random.default_rng(0)).rank(np.ones((3, 3)))
