"""Infogain: it optimises eq. 5 under the weighted posterior."""

from __future__ import annotations

import numpy as np

from preflab.algorithms import ParticleBelief, make_generator
from preflab.algorithms.infogain import infogain_objective
from preflab.algorithms.likelihood import full_rankings


def _learned_belief(dim, n_updates=10, seed=0):
    rng = np.random.default_rng(seed)
    truth = rng.standard_normal(dim)
    truth /= np.linalg.norm(truth)
    belief = ParticleBelief(dim=dim, n_particles=3000, seed=seed, ess_threshold=0.0)
    for _ in range(n_updates):
        q = rng.uniform(-1, 1, (4, dim))
        belief.update(q, np.argsort(-(q @ truth)))
    return belief, truth


def test_optimised_query_beats_random_queries_on_the_objective():
    belief, _ = _learned_belief(4)
    gen = make_generator("infogain", dim=4, k=4, seed=0)
    q = gen.ask(belief)
    w = belief.weights()
    value, _ = infogain_objective(q[None], belief.particles, w, 10.0, full_rankings(4))
    random_q = np.random.default_rng(1).uniform(-1, 1, (200, 4, 4))
    random_values, _ = infogain_objective(random_q, belief.particles, w, 10.0, full_rankings(4))
    assert value[0] > np.percentile(random_values, 99)


def test_expectation_uses_posterior_weights_not_the_prior():
    belief, _ = _learned_belief(3)
    q = np.random.default_rng(2).uniform(-1, 1, (5, 4, 3))
    weighted, _ = infogain_objective(q, belief.particles, belief.weights(), 10.0, full_rankings(4))
    uniform = np.full(belief.n_particles, 1 / belief.n_particles)
    unweighted, _ = infogain_objective(q, belief.particles, uniform, 10.0, full_rankings(4))
    assert not np.allclose(weighted, unweighted, atol=1e-3)
    # And the generator's query changes when only the weights change.
    gen_a = make_generator("infogain", dim=3, k=4, seed=5, max_particles=None)
    gen_b = make_generator("infogain", dim=3, k=4, seed=5, max_particles=None)
    prior = ParticleBelief(dim=3, n_particles=3000, seed=0, ess_threshold=0.0)
    assert not np.allclose(gen_a.ask(belief), gen_b.ask(prior))


def test_query_items_tie_under_the_estimate_so_quality_stays_near_zero():
    # The paper's geometric reading of eq. 5: the items lie on a hyperplane
    # orthogonal to omega_hat, so all have about the same (low) estimated reward.
    belief, _ = _learned_belief(4, n_updates=20)
    gen = make_generator("infogain", dim=4, k=4, seed=0)
    q = gen.ask(belief)
    omega_hat = belief.mean() / np.linalg.norm(belief.mean())
    cos = (q @ omega_hat) / np.linalg.norm(q, axis=1)
    assert np.abs(cos).mean() < 0.35
    # The items themselves are far apart (near the box's corners).
    assert np.linalg.norm(q, axis=1).mean() > 1.0


def test_screening_values_equal_the_objective_to_the_last_bit():
    from preflab.algorithms.infogain import infogain_values
    from preflab.algorithms.likelihood import outcome_set

    belief, _ = _learned_belief(5)
    rng = np.random.default_rng(4)
    for k in (3, 4, 5):
        q = rng.uniform(-1, 1, (6, k, 5))
        for objective in ("paper", "mutual-information"):
            args = (q, belief.particles, belief.weights(), 10.0, outcome_set(k), objective)
            np.testing.assert_array_equal(infogain_values(*args), infogain_objective(*args)[0])


def test_the_calibrated_search_finds_better_queries_than_the_cheap_ones():
    # Over several beliefs, multi-start L-BFGS-B to convergence scores higher on eq. 5
    # than one start (the reference code's search) and than 4 x 60 Adam steps.
    totals = {"lbfgs": 0.0, "reference": 0.0, "adam": 0.0}
    for seed in range(3):
        belief, _ = _learned_belief(6, n_updates=8, seed=seed)
        w = belief.weights()
        for search in totals:
            q = make_generator("infogain", dim=6, k=4, seed=seed, search=search).ask(belief)
            value, _ = infogain_objective(q[None], belief.particles, w, 10.0, full_rankings(4))
            totals[search] += float(value[0])
    assert totals["lbfgs"] > totals["reference"]
    assert totals["lbfgs"] > totals["adam"]


def test_map_estimate_changes_the_query_and_search_settings_round_trip():
    import json

    belief, _ = _learned_belief(3, n_updates=6)
    mean = make_generator("infogain", dim=3, k=3, seed=1, search="reference")
    map_ = make_generator("infogain", dim=3, k=3, seed=1, search="reference", omega_hat="map")
    assert not np.allclose(mean.ask(belief), map_.ask(belief))
    state = json.loads(json.dumps(map_.state_dict()))
    assert state["omega_hat"] == "map" and state["search"] == "reference"
    again = make_generator("infogain", dim=3, k=3, seed=7, search="adam")
    again.load_state_dict(state)
    assert (again.search, again.omega_hat, again.n_starts) == ("reference", "map", 1)
    np.testing.assert_array_equal(again.ask(belief), map_.ask(belief))
