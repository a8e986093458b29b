"""A trial's optimizer: seeds, stored parts, restore, and the in-process cache."""

from __future__ import annotations

import json

import numpy as np
import pytest

from preflab.domains import synthetic_domain
from preflab.protocols.schema import Optimizer
from preflab.services.optimizer import (
    CachedOptimizer,
    OptimizerCache,
    TrialOptimizer,
    component_seeds,
    join_parts,
    replay,
    split_parts,
    trial_seed,
)

FEATURES = synthetic_domain(6).features
SETTINGS = Optimizer(n_particles=3000)


def _step(opt: TrialOptimizer, order=(2, 0, 1)):
    points, items = opt.ask(FEATURES)
    opt.tell(FEATURES[items], list(order))
    return points, items


@pytest.mark.parametrize("algorithm", ["cmaes-ig", "cmaes", "infogain", "random"])
def test_restoring_from_parts_continues_bit_identically(algorithm: str) -> None:
    original = TrialOptimizer.fresh(algorithm=algorithm, dim=6, settings=SETTINGS, seed=11)
    for _ in range(3):
        _step(original)
    parts = split_parts(original.state_dicts())
    assert set(parts) >= {"generator", "belief", "belief.particles"}
    restored = TrialOptimizer.from_parts(algorithm=algorithm, dim=6, k=3, parts=parts)
    assert join_parts(parts) == json.loads(json.dumps(original.state_dicts()))
    for _ in range(2):
        a_points, a_items = _step(original)
        b_points, b_items = _step(restored)
        assert a_items == b_items and np.array_equal(a_points, b_points)
    assert np.array_equal(original.belief.mean(), restored.belief.mean())


def test_parts_are_byte_identical_json_of_the_state() -> None:
    opt = TrialOptimizer.fresh(algorithm="cmaes-ig", dim=6, settings=SETTINGS, seed=1)
    _step(opt)
    states = opt.state_dicts()
    parts = split_parts(states)
    for name, data in parts.items():
        owner, _, key = name.partition(".")
        if key:
            assert json.loads(data) == json.loads(json.dumps(states[owner][key]))
    # Small entries share one part per owner; the particles are a part of their own.
    assert len(parts["belief.particles"]) > 100_000 and len(parts["generator"]) < 8192


def test_seeds_are_derived_reproducibly_and_separately() -> None:
    a = trial_seed(study_seed=5, participant_number=0, position=0)
    assert a == trial_seed(study_seed=5, participant_number=0, position=0)
    others = {
        trial_seed(study_seed=5, participant_number=n, position=p)
        for n in range(4)
        for p in range(6)
    }
    assert len(others) == 24 and all(0 <= s < 2**53 for s in others)
    gen_seed, belief_seed = component_seeds(a)
    assert gen_seed != belief_seed


def test_replay_reproduces_a_live_trial() -> None:
    live = TrialOptimizer.fresh(algorithm="cmaes-ig", dim=6, settings=SETTINGS, seed=3)
    shown, rankings = [], []
    for order in ([0, 1, 2], [2, 1, 0], [1, 0, 2]):
        _, items = live.ask(FEATURES)
        live.tell(FEATURES[items], order)
        shown.append(items)
        rankings.append(order)
    _, pending = live.ask(FEATURES)
    again = replay(
        algorithm="cmaes-ig",
        dim=6,
        settings=SETTINGS,
        seed=3,
        features=FEATURES,
        rankings=rankings,
        n_queries=4,
    )
    assert again.queries == [*shown, pending]
    assert json.dumps(again.optimizer.state_dicts()) == json.dumps(live.state_dicts())
    other = replay(
        algorithm="cmaes-ig",
        dim=6,
        settings=SETTINGS,
        seed=3,
        features=FEATURES,
        rankings=[[0, 1, 2], [0, 1, 2], [1, 0, 2]],
        n_queries=4,
    )
    assert json.dumps(other.optimizer.state_dicts()) != json.dumps(live.state_dicts())


def test_cache_hands_out_an_entry_once_and_only_at_its_version() -> None:
    cache = OptimizerCache(size=2)
    opt = TrialOptimizer.fresh(algorithm="random", dim=6, settings=SETTINGS, seed=0)
    cache.put("t1", CachedOptimizer(3, opt, {}))
    assert cache.take("t1", version=2) is None  # stale: another process moved on
    assert cache.take("t1", version=3) is None  # and the stale take removed it
    cache.put("t1", CachedOptimizer(3, opt, {}))
    assert cache.take("t1", version=3).optimizer is opt
    assert cache.take("t1", version=3) is None  # taken: nobody else steps it
    for name in ("a", "b", "c"):
        cache.put(name, CachedOptimizer(1, opt, {}))
    assert len(cache) == 2 and cache.take("a", 1) is None  # least recent evicted
    disabled = OptimizerCache(size=0)
    disabled.put("x", CachedOptimizer(1, opt, {}))
    assert len(disabled) == 0


def test_protocol_resampling_settings_reach_the_belief() -> None:
    from preflab.algorithms import ParticleBelief

    default = TrialOptimizer.fresh(algorithm="cmaes", dim=6, settings=SETTINGS, seed=0)
    core = ParticleBelief(dim=6, n_particles=100)
    assert default.belief.ess_threshold == core.ess_threshold
    assert default.belief.mh_steps == core.mh_steps
    plain = TrialOptimizer.fresh(
        algorithm="cmaes",
        dim=6,
        settings=Optimizer(n_particles=3000, ess_threshold=0.0, mh_steps=2),
        seed=0,
    )
    assert (plain.belief.ess_threshold, plain.belief.mh_steps) == (0.0, 2)
    for order in ([0, 1, 2], [2, 1, 0], [1, 2, 0], [0, 2, 1]):
        _, items = plain.ask(FEATURES)
        plain.tell(FEATURES[items], order)
    assert plain.belief.n_resamples == 0  # never resamples, whatever the ESS
