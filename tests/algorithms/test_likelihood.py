"""Plackett-Luce against brute force, and the Infogain gradient against finite differences."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from preflab.algorithms.infogain import infogain_objective
from preflab.algorithms.likelihood import (
    full_rankings,
    outcome_log_probs,
    plackett_luce_log_likelihood,
    ranked_log_likelihood,
    top_choice,
)


def brute_force_probability(rewards, ranking):
    """prod_i exp(r_{p_i}) / sum_{j not yet chosen} exp(r_j), written out longhand."""
    p = 1.0
    remaining = list(range(len(rewards)))
    for item in ranking:
        p *= math.exp(rewards[item]) / sum(math.exp(rewards[j]) for j in remaining)
        remaining.remove(item)
    return p


@pytest.mark.parametrize("k", [2, 3, 4, 5])
def test_plackett_luce_matches_brute_force_and_sums_to_one(k):
    rng = np.random.default_rng(k)
    q = rng.uniform(-1, 1, (k, 3))
    omegas = rng.uniform(-1, 1, (6, 3))
    beta = 2.5
    total = np.zeros(len(omegas))
    for ranking in itertools.permutations(range(k)):
        ll = plackett_luce_log_likelihood(q, np.array(ranking), omegas, beta)
        for o, omega in enumerate(omegas):
            expected = brute_force_probability(beta * (q @ omega), ranking)
            assert math.exp(ll[o]) == pytest.approx(expected, rel=1e-12)
        total += np.exp(ll)
    np.testing.assert_allclose(total, 1.0, atol=1e-12)


def test_outcome_sets_enumerate_rankings_and_top_choices():
    rng = np.random.default_rng(0)
    rewards = rng.normal(size=(7, 4)) * 3
    log_p, _ = outcome_log_probs(rewards, full_rankings(4))
    assert log_p.shape == (7, 24)
    for m, ordering in enumerate(full_rankings(4).orderings):
        for o in range(7):
            assert math.exp(log_p[o, m]) == pytest.approx(
                brute_force_probability(rewards[o], ordering), rel=1e-12
            )
    top, _ = outcome_log_probs(rewards, top_choice(4))
    softmax = np.exp(rewards) / np.exp(rewards).sum(axis=1, keepdims=True)
    np.testing.assert_allclose(np.exp(top), softmax, rtol=1e-12)


def test_huge_reward_gaps_stay_finite_and_exact():
    rewards = np.array([[0.0, -800.0, -1600.0, -2400.0]])
    log_p, _ = outcome_log_probs(rewards, full_rankings(4))
    assert np.all(np.isfinite(log_p))
    best = full_rankings(4).orderings.index((0, 1, 2, 3))
    assert log_p[0, best] == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("order", [(0, 1, 2, 3), (3, 2, 1, 0), (2, 0, 3, 1)])
def test_ranked_likelihood_is_exact_for_huge_reward_gaps_in_any_order(order):
    # Gaps of 800 underflow exp(); the log-probability must still be exact.
    rewards = np.array([0.0, -800.0, -1600.0, -2400.0])
    ll = ranked_log_likelihood([np.array([rewards[i]]) for i in order])
    expected = 0.0
    remaining = list(range(4))
    for item in order:
        top = max(rewards[j] for j in remaining)
        lse = top + math.log(sum(math.exp(rewards[j] - top) for j in remaining))
        expected += rewards[item] - lse
        remaining.remove(item)
    assert np.isfinite(ll[0])
    assert ll[0] == pytest.approx(expected, rel=1e-12, abs=1e-12)


def test_ranked_likelihood_keeps_the_shape_of_its_columns():
    rng = np.random.default_rng(3)
    cols = [rng.normal(size=(5, 7)) for _ in range(3)]
    ll = ranked_log_likelihood(cols)
    assert ll.shape == (5, 7)
    for a in range(5):
        for b in range(7):
            p = brute_force_probability([c[a, b] for c in cols], (0, 1, 2))
            assert math.exp(ll[a, b]) == pytest.approx(p, rel=1e-12)
    with pytest.raises(ValueError, match="at least 2"):
        ranked_log_likelihood(cols[:1])


@pytest.mark.parametrize("objective", ["paper", "mutual-information"])
@pytest.mark.parametrize("k", [3, 4, 5])
def test_infogain_gradient_matches_finite_differences(objective, k):
    rng = np.random.default_rng(k)
    dim = 3
    particles = rng.uniform(-0.6, 0.6, (50, dim))
    weights = rng.random(50)
    weights /= weights.sum()
    outcomes = full_rankings(k) if k <= 4 else top_choice(k)
    q = rng.uniform(-1, 1, (2, k, dim))
    _, grad = infogain_objective(q, particles, weights, 3.0, outcomes, objective)
    eps = 1e-6
    numeric = np.zeros_like(q)
    for idx in np.ndindex(q.shape):
        plus, minus = q.copy(), q.copy()
        plus[idx] += eps
        minus[idx] -= eps
        fp, _ = infogain_objective(plus, particles, weights, 3.0, outcomes, objective)
        fm, _ = infogain_objective(minus, particles, weights, 3.0, outcomes, objective)
        numeric[idx] = (fp[idx[0]] - fm[idx[0]]) / (2 * eps)
    np.testing.assert_allclose(grad, numeric, rtol=1e-5, atol=1e-7)


def test_mutual_information_is_never_negative():
    rng = np.random.default_rng(3)
    particles = rng.uniform(-0.6, 0.6, (200, 4))
    weights = np.full(200, 1 / 200)
    q = rng.uniform(-1, 1, (20, 4, 4))
    values, _ = infogain_objective(
        q, particles, weights, 10.0, full_rankings(4), "mutual-information"
    )
    assert np.all(values >= -1e-12)
