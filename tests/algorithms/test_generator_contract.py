"""One contract over every generator: shapes, bounds, JSON state, bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest

from preflab.algorithms import ALGORITHMS, ParticleBelief, make_generator

DIMS = (1, 4, 8)
# Every registered generator with its defaults, and CMA-ES-IG with its belief slots on
# (fixed from the second ranking; adaptive with a threshold low enough to start early).
CONFIGS = [pytest.param(name, {}, id=name) for name in ALGORITHMS] + [
    pytest.param(
        "cmaes-ig", {"belief_slots": "fixed", "belief_slots_start": 2}, id="cmaes-ig-slots-fixed"
    ),
    pytest.param(
        "cmaes-ig",
        {"belief_slots": "adaptive", "belief_slots_threshold": 0.05},
        id="cmaes-ig-slots-adaptive",
    ),
]


def _session(gen, belief, n, seed=123):
    """Run n ask/tell/update rounds with a fixed simulated user; return the queries."""
    rng = np.random.default_rng(seed)
    omega = rng.standard_normal(gen.dim)
    asked = []
    for _ in range(n):
        q = gen.ask(belief)
        ranking = np.argsort(-(q @ omega))
        gen.tell(q, ranking)
        belief.update(q, ranking)
        asked.append(q)
    return asked


@pytest.mark.parametrize(("name", "options"), CONFIGS)
@pytest.mark.parametrize("dim", DIMS)
@pytest.mark.parametrize("k", [2, 3, 4])
def test_ask_returns_k_points_in_the_box(name, options, dim, k):
    if options.get("belief_slots") and k == 2:  # two belief slots leave no CMA-ES-IG item
        with pytest.raises(ValueError, match=r"belief_slots '\w+' needs k >= 3"):
            make_generator(name, dim=dim, k=k, seed=0, **options)
        return
    gen = make_generator(name, dim=dim, k=k, seed=0, bounds=(-0.5, 0.5), **options)
    belief = ParticleBelief(dim=dim, n_particles=300, seed=1)
    for q in _session(gen, belief, 3):
        assert q.shape == (k, dim)
        assert q.dtype == np.float64
        assert np.all(q >= -0.5) and np.all(q <= 0.5)
        assert np.all(np.isfinite(q))


@pytest.mark.parametrize(("name", "options"), CONFIGS)
def test_state_dict_round_trip_continues_bit_identically(name, options):
    dim, k = 5, 4
    gen = make_generator(name, dim=dim, k=k, seed=7, **options)
    belief = ParticleBelief(dim=dim, n_particles=400, seed=8)
    _session(gen, belief, 4)

    gen_state = json.loads(json.dumps(gen.state_dict()))
    belief_state = json.loads(json.dumps(belief.state_dict()))
    gen2 = make_generator(name, dim=dim, k=k, seed=7)  # the options come from the state
    gen2.load_state_dict(gen_state)
    belief2 = ParticleBelief.from_state_dict(belief_state)

    original = _session(gen, belief, 5, seed=99)
    resumed = _session(gen2, belief2, 5, seed=99)
    for a, b in zip(original, resumed, strict=True):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(belief.mean(), belief2.mean())


@pytest.mark.parametrize(("name", "options"), CONFIGS)
def test_same_seed_same_queries_other_seed_other_queries(name, options):
    def run(seed):
        gen = make_generator(name, dim=3, k=3, seed=seed, **options)
        return _session(gen, ParticleBelief(dim=3, n_particles=200, seed=0), 3)

    np.testing.assert_array_equal(np.stack(run(1)), np.stack(run(1)))
    assert not np.array_equal(np.stack(run(1)), np.stack(run(2)))


@pytest.mark.parametrize(("name", "options"), CONFIGS)
def test_tell_rejects_bad_input(name, options):
    gen = make_generator(name, dim=3, k=3, seed=0, **options)
    q = gen.ask(ParticleBelief(dim=3, n_particles=100, seed=0))
    with pytest.raises(ValueError, match="permutation"):
        gen.tell(q, [0, 0, 1])
    with pytest.raises(ValueError, match="all 3 query rows"):
        gen.tell(q, [0, 1])
    with pytest.raises(ValueError, match="shape"):
        gen.tell(q[:, :2], [0, 1, 2])
    with pytest.raises(ValueError, match="3 rows"):
        gen.tell(np.vstack([q, q[:1]]), [0, 1, 2, 3])
    bad = q.copy()
    bad[0, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        gen.tell(bad, [0, 1, 2])


@pytest.mark.parametrize(("name", "options"), CONFIGS)
def test_load_state_dict_rejects_a_mismatched_state(name, options):
    gen = make_generator(name, dim=3, k=3, seed=0, **options)
    other = make_generator(name, dim=4, k=3, seed=0, **options)
    with pytest.raises(ValueError, match="dim=3"):
        other.load_state_dict(gen.state_dict())
    wrong = "cmaes" if name != "cmaes" else "random"
    with pytest.raises(ValueError, match="algorithm"):
        make_generator(wrong, dim=3, k=3).load_state_dict(gen.state_dict())


def test_make_generator_errors_name_the_problem():
    with pytest.raises(ValueError, match="unknown algorithm 'cma'"):
        make_generator("cma", dim=2, k=3)
    with pytest.raises(ValueError, match="k \\(items per query\\)"):
        make_generator("cmaes-ig", dim=2, k=1)
    with pytest.raises(ValueError, match="dim must be a positive integer"):
        make_generator("cmaes", dim=0, k=3)
    with pytest.raises(ValueError, match="sigma"):
        make_generator("cmaes", dim=2, k=3, sigma=-1.0)
    with pytest.raises(ValueError, match="n_samples"):
        make_generator("cmaes-ig", dim=2, k=3, n_samples=2)
    with pytest.raises(ValueError, match="bounds"):
        make_generator("random", dim=2, k=3, bounds=(1.0, -1.0))
    with pytest.raises(ValueError, match="bad options"):
        make_generator("random", dim=2, k=3, sigma=0.5)
    with pytest.raises(ValueError, match="needs the current belief"):
        make_generator("infogain", dim=2, k=3).ask(None)


def test_cmaes_ig_never_shows_near_duplicates_where_cmaes_does():
    # The point of Algorithm 1: the shown items are distinct. k raw draws from the
    # search distribution are sometimes nearly the same point; k-means centroids of
    # 200 draws sit in different regions of it. Compare the worst-case closeness of
    # a query's items relative to the typical one.
    def min_pairwise(q):
        d = np.linalg.norm(q[:, None] - q[None], axis=-1)
        return d[np.triu_indices(len(q), 1)].min()

    def relative_p05(name):
        gen = make_generator(name, dim=8, k=4, seed=0)
        m = np.array([min_pairwise(gen.ask()) for _ in range(300)])
        return np.percentile(m, 5) / np.median(m)

    assert relative_p05("cmaes-ig") > 1.5 * relative_p05("cmaes")
