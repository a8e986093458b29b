"""The late-round rules of the CMA-ES generators and their state compatibility."""

from __future__ import annotations

import json

import numpy as np
import pytest

from preflab.algorithms import make_generator
from preflab.algorithms.registry import protocol_options


def test_sigma_floor_widens_sigma_to_the_items_shown():
    gen = make_generator("cmaes-ig", dim=3, k=4, seed=0, sigma=0.01)
    proposed = gen.ask()
    # A coarse dataset: the shown items lie ten times farther from the mean.
    shown = gen.es.mean + 10.0 * (proposed - gen.es.mean)
    seen = []
    update = gen.es.tell
    gen.es.tell = lambda x, r: (seen.append(gen.es.sigma), update(x, r))  # type: ignore[method-assign]
    gen.tell(shown, [0, 1, 2, 3])
    # CMA-ES updated from the shown items with sigma ten times the initial 0.01.
    assert seen == [pytest.approx(0.1, rel=1e-9)]
    off = make_generator("cmaes-ig", dim=3, k=4, seed=0, sigma=0.01, sigma_floor="none")
    off.ask()
    off.tell(shown, [0, 1, 2, 3])
    assert gen.es.sigma > 2 * off.es.sigma
    np.testing.assert_allclose(gen.es.mean, off.es.mean)  # the mean moves the same


def test_sigma_floor_leaves_sigma_alone_when_the_query_is_shown_as_proposed():
    on = make_generator("cmaes", dim=4, k=4, seed=2)
    off = make_generator("cmaes", dim=4, k=4, seed=2, sigma_floor="none")
    for _ in range(5):
        q_on, q_off = on.ask(), off.ask()
        np.testing.assert_array_equal(q_on, q_off)
        on.tell(q_on, [3, 1, 0, 2])
        off.tell(q_off, [3, 1, 0, 2])
    assert on.es.sigma == off.es.sigma


@pytest.mark.parametrize("name", ["cmaes-ig", "cmaes", "infogain", "random"])
def test_legacy_settings_store_exactly_the_keys_stored_before_they_existed(name):
    # A study created before these settings replays with their legacy values; its
    # stored state must then equal the replayed state key for key.
    legacy = {o.name: o.legacy for o in protocol_options().values() if o.legacy is not None}
    options = {k: v for k, v in legacy.items() if k in {"projection", "sigma_floor", "search"}}
    if name != "infogain":
        options.pop("search")
    if name not in ("cmaes-ig", "cmaes"):
        options.pop("sigma_floor")
    state = make_generator(name, dim=3, k=3, seed=0, **options).state_dict()
    before = {"algorithm", "dim", "k", "bounds", "seed", "rng"}
    before |= {
        "cmaes-ig": {"cma", "n_samples"},
        "cmaes": {"cma"},
        "infogain": {"objective", "n_starts", "n_steps", "learning_rate", "max_particles"},
        "random": set(),
    }[name]
    assert set(state) == before


@pytest.mark.parametrize("name", ["cmaes-ig", "cmaes"])
def test_new_settings_survive_a_state_round_trip(name):
    gen = make_generator(name, dim=3, k=4, seed=1)
    q = gen.ask()
    state = json.loads(json.dumps(gen.state_dict()))
    again = make_generator(name, dim=3, k=4, seed=99, sigma_floor="none", projection="nearest")
    again.load_state_dict(state)
    assert (again.projection, again.sigma_floor) == ("novel", "shown-items")
    gen.tell(q * 3, [0, 1, 2, 3])
    again.tell(q * 3, [0, 1, 2, 3])
    assert gen.state_dict() == again.state_dict()


def test_bad_rule_names_are_refused():
    with pytest.raises(ValueError, match="projection must be one of novel, nearest"):
        make_generator("cmaes", dim=2, k=2, projection="far")
    with pytest.raises(ValueError, match="sigma_floor must be one of"):
        make_generator("cmaes-ig", dim=2, k=2, sigma_floor="high")
