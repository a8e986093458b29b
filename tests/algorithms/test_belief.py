"""ParticleBelief: exact posterior in 2-D, stability at d = 32, resample-move."""

from __future__ import annotations

import numpy as np
import pytest

from preflab.algorithms import ParticleBelief
from preflab.algorithms.likelihood import plackett_luce_log_likelihood


def _grid_posterior_mean(queries, rankings, beta, n=401):
    """The exact posterior mean by quadrature on a fine grid over the unit disc."""
    xs = np.linspace(-1, 1, n)
    gx, gy = np.meshgrid(xs, xs)
    pts = np.column_stack([gx.ravel(), gy.ravel()])
    pts = pts[np.einsum("ij,ij->i", pts, pts) <= 1.0]
    log_post = np.zeros(len(pts))
    for q, r in zip(queries, rankings, strict=True):
        log_post += plackett_luce_log_likelihood(q, np.array(r), pts, beta)
    w = np.exp(log_post - log_post.max())
    return (w / w.sum()) @ pts


@pytest.mark.parametrize("ess_threshold", [0.0, 0.5])
def test_posterior_mean_matches_exact_grid_posterior_in_2d(ess_threshold):
    rng = np.random.default_rng(0)
    truth = np.array([0.6, -0.3])
    queries, rankings = [], []
    belief = ParticleBelief(
        dim=2, n_particles=20000, rationality=5.0, seed=1, ess_threshold=ess_threshold
    )
    for _ in range(8):
        q = rng.uniform(-1, 1, (3, 2))
        r = np.argsort(-(q @ truth))
        belief.update(q, r)
        queries.append(q)
        rankings.append(r)
    exact = _grid_posterior_mean(queries, rankings, 5.0)
    np.testing.assert_allclose(belief.mean(), exact, atol=0.02)


def test_prior_is_uniform_in_the_unit_ball():
    belief = ParticleBelief(dim=3, n_particles=50000, seed=0)
    norms = np.linalg.norm(belief.particles, axis=1)
    assert norms.max() <= 1.0
    # P(|omega| <= r) = r^d for the uniform ball.
    for r in (0.5, 0.8):
        assert np.mean(norms <= r) == pytest.approx(r**3, abs=0.01)
    np.testing.assert_allclose(belief.mean(), 0.0, atol=0.01)


def test_one_hundred_updates_at_d32_stay_finite_and_keep_particles_alive():
    rng = np.random.default_rng(2)
    truth = rng.standard_normal(32)
    truth /= np.linalg.norm(truth)
    belief = ParticleBelief(dim=32, n_particles=2000, rationality=10.0, seed=3)
    plain = ParticleBelief(dim=32, n_particles=2000, rationality=10.0, seed=3, ess_threshold=0.0)
    for _ in range(100):
        q = rng.uniform(-1, 1, (4, 32))
        r = np.argsort(-(q @ truth))
        belief.update(q, r)
        plain.update(q, r)
    for b in (belief, plain):
        assert np.all(np.isfinite(b.log_weights))
        assert np.all(np.isfinite(b.mean()))
        assert np.exp(b.log_weights).sum() == pytest.approx(1.0)
    # Plain importance sampling collapses onto a few particles; resample-move does not.
    assert plain.ess() < 5
    assert belief.ess() > 100
    assert belief.n_resamples > 0
    assert np.unique(belief.particles, axis=0).shape[0] > 500
    cos = belief.mean() @ truth / np.linalg.norm(belief.mean())
    cos_plain = plain.mean() @ truth / np.linalg.norm(plain.mean())
    assert cos > cos_plain
    assert cos > 0.8


def test_map_and_predicted_best():
    belief = ParticleBelief(dim=2, n_particles=5000, rationality=10.0, seed=0)
    q = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0]])
    for _ in range(5):
        belief.update(q, [0, 2, 1])
    assert belief.map()[0] > 0.5
    features = np.array([[-1.0, 0.0], [0.9, 0.1], [0.0, -1.0]])
    assert belief.predicted_best(features) == 1  # the argmax, never the argmin
    with pytest.raises(ValueError, match="2 columns"):
        belief.predicted_best(np.zeros((3, 3)))


def test_update_rejects_bad_input():
    belief = ParticleBelief(dim=2, n_particles=100, seed=0)
    q = np.eye(2)
    with pytest.raises(ValueError, match="permutation"):
        belief.update(q, [1, 1])
    with pytest.raises(ValueError, match="shape"):
        belief.update(np.eye(3), [0, 1, 2])
    with pytest.raises(ValueError, match="NaN"):
        belief.update(np.array([[np.nan, 0], [0, 1]]), [0, 1])
    with pytest.raises(ValueError, match="at least 2 items"):
        belief.update(np.ones((1, 2)), [0])
    before = belief.state_dict()
    with pytest.raises(ValueError):
        belief.update(q, [0, 2])
    assert belief.state_dict() == before  # a rejected update changes nothing


def test_constructor_rejects_bad_parameters():
    with pytest.raises(ValueError, match="dim"):
        ParticleBelief(dim=0)
    with pytest.raises(ValueError, match="n_particles"):
        ParticleBelief(dim=2, n_particles=1)
    with pytest.raises(ValueError, match="rationality"):
        ParticleBelief(dim=2, rationality=0.0)
    with pytest.raises(ValueError, match="ess_threshold"):
        ParticleBelief(dim=2, ess_threshold=1.5)
    with pytest.raises(ValueError, match="not a ParticleBelief"):
        ParticleBelief.from_state_dict({"kind": "x", "dim": 2, "n_particles": 10})


def test_history_likelihood_scores_every_past_ranking_whatever_the_query_sizes():
    # The Metropolis-Hastings moves score all past rankings at once, grouped by
    # query size; that must equal the sum of each ranking's own likelihood.
    rng = np.random.default_rng(11)
    belief = ParticleBelief(dim=4, n_particles=300, rationality=7.0, seed=2, ess_threshold=0.0)
    for k in (3, 2, 4, 3, 5, 2):
        q = rng.uniform(-1, 1, (k, 4))
        belief.update(q, list(rng.permutation(k)))
    omegas = rng.uniform(-0.5, 0.5, (50, 4))
    expected = np.zeros(50)
    for q, r in zip(belief.queries, belief.rankings, strict=True):
        expected += plackett_luce_log_likelihood(q, r, omegas, 7.0)
    np.testing.assert_allclose(belief._history_log_likelihood(omegas), expected, rtol=1e-12)
    # ... and the cached grouping follows the history as it grows.
    q = rng.uniform(-1, 1, (3, 4))
    belief.update(q, [2, 0, 1])
    expected += plackett_luce_log_likelihood(q, np.array([2, 0, 1]), omegas, 7.0)
    np.testing.assert_allclose(belief._history_log_likelihood(omegas), expected, rtol=1e-12)


def test_top_choice_belief_learns_from_the_first_pick_only():
    # The reference code's update: log P = beta R_top - LSE(beta R) over the whole query;
    # how the other items were ordered changes nothing.
    from preflab.algorithms.belief import TopChoiceBelief

    rng = np.random.default_rng(5)
    q = rng.uniform(-1, 1, (4, 3))
    a = TopChoiceBelief(dim=3, n_particles=500, rationality=10.0, seed=1, ess_threshold=0.0)
    b = TopChoiceBelief(dim=3, n_particles=500, rationality=10.0, seed=1, ess_threshold=0.0)
    a.update(q, [2, 0, 1, 3])
    b.update(q, [2, 3, 1, 0])
    np.testing.assert_allclose(a.log_weights, b.log_weights, rtol=1e-12)
    rewards = 10.0 * (a.particles @ q.T)
    top = rewards[:, 2] - np.log(np.exp(rewards).sum(axis=1))
    np.testing.assert_allclose(a.log_likelihood, top, rtol=1e-12)
    full = ParticleBelief(dim=3, n_particles=500, rationality=10.0, seed=1, ess_threshold=0.0)
    full.update(q, [2, 0, 1, 3])
    assert not np.allclose(full.log_weights, a.log_weights)
    # Its Metropolis-Hastings moves score the history with the same likelihood.
    omegas = rng.uniform(-0.5, 0.5, (20, 3))
    expected = 10.0 * (omegas @ q[2]) - np.log(np.exp(10.0 * (omegas @ q.T)).sum(axis=1))
    np.testing.assert_allclose(a._history_log_likelihood(omegas), expected, rtol=1e-12)


def test_top_choice_state_round_trips_and_is_not_mistaken_for_the_full_belief():
    from preflab.algorithms.belief import TopChoiceBelief

    belief = TopChoiceBelief(dim=2, n_particles=200, seed=0)
    belief.update(np.eye(2), [1, 0])
    state = belief.state_dict()
    assert state["kind"] == "particle-belief-top-choice"
    again = TopChoiceBelief.from_state_dict(state)
    np.testing.assert_array_equal(again.log_weights, belief.log_weights)
    with pytest.raises(ValueError, match="not a ParticleBelief"):
        ParticleBelief.from_state_dict(state)


def _ranked_queries(n, dim, seed=0):
    rng = np.random.default_rng(seed)
    truth = rng.standard_normal(dim)
    queries = [rng.uniform(-1, 1, (3, dim)) for _ in range(n)]
    return [(q, np.argsort(-(q @ truth))) for q in queries]


@pytest.mark.parametrize("ess_threshold", [0.0, 0.5])
def test_a_stored_state_continues_bit_identically_after_any_ranking(ess_threshold):
    import json

    history = _ranked_queries(20, 4)
    kwargs = {"dim": 4, "n_particles": 3000, "seed": 3, "ess_threshold": ess_threshold}
    straight = ParticleBelief(**kwargs)
    for q, r in history:
        straight.update(q, r)
    assert (straight.n_resamples > 0) == (ess_threshold > 0)
    for cut in range(len(history) + 1):
        belief = ParticleBelief(**kwargs)
        for q, r in history[:cut]:
            belief.update(q, r)
        stored = json.loads(json.dumps(belief.state_dict()))
        resumed = ParticleBelief.from_state_dict(stored)
        for name in ("particles", "log_weights", "log_likelihood"):
            np.testing.assert_array_equal(getattr(resumed, name), getattr(belief, name))
        for q, r in history[cut:]:
            resumed.update(q, r)
        for name in ("particles", "log_weights", "log_likelihood"):
            np.testing.assert_array_equal(getattr(resumed, name), getattr(straight, name))
        assert resumed.state_dict() == straight.state_dict()


def test_the_stored_arrays_change_only_at_a_checkpoint_or_a_move():
    every = ParticleBelief.CHECKPOINT_EVERY
    history = _ranked_queries(3 * every, 4)
    belief = ParticleBelief(dim=4, n_particles=1000, seed=0, ess_threshold=0.0)
    before = belief.state_dict()
    changed = []
    for t, (q, r) in enumerate(history, start=1):
        belief.update(q, r)
        state = belief.state_dict()
        if state["log_weights"] != before["log_weights"]:
            changed.append(t)
        assert state["particles"] == before["particles"]  # importance weights never move them
        before = state
    assert changed == [every, 2 * every, 3 * every]
    moving = ParticleBelief(dim=4, n_particles=1000, seed=0, ess_threshold=0.9)
    for q, r in history[:4]:
        moving.update(q, r)
    assert moving.n_resamples > 0
    assert moving.state_dict()["checkpoint"] == len(moving.queries)  # a move checkpoints at once


def test_a_state_without_a_checkpoint_is_read_as_the_arrays_after_its_last_ranking():
    from preflab.algorithms._serial import pack_array

    belief = ParticleBelief(dim=3, n_particles=500, seed=0, ess_threshold=0.0)
    for q, r in _ranked_queries(5, 3):
        belief.update(q, r)
    state = belief.state_dict()
    del state["checkpoint"]
    for name in ("particles", "log_weights", "log_likelihood"):
        state[name] = pack_array(getattr(belief, name))
    again = ParticleBelief.from_state_dict(state)
    np.testing.assert_array_equal(again.log_weights, belief.log_weights)
    state["checkpoint"] = 9
    with pytest.raises(ValueError, match="checkpoint 9"):
        ParticleBelief.from_state_dict(state)
