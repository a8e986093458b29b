"""CMA-ES-IG's belief slots (top-two Thompson) and Hansen's clipping of injected solutions."""

from __future__ import annotations

import copy
import inspect
import json

import numpy as np
import paper_path_record
import pytest

from preflab.algorithms import CMAES, ParticleBelief, make_generator
from preflab.algorithms.belief import sample_unit_ball
from preflab.algorithms.registry import GENERATORS, protocol_options
from preflab.algorithms.slots import nearest_positions, probability_best, recommendation
from preflab.protocols.schema import Optimizer

FIXED_FROM_1 = {"belief_slots": "fixed", "belief_slots_start": 1}


def _concentrated_belief(omega, spread=0.25, n=2000, seed=0):
    """A belief whose particles are a cloud around ``omega`` (inside the unit ball)."""
    belief = ParticleBelief(dim=len(omega), n_particles=n, seed=seed)
    cloud = omega + spread * np.random.default_rng(seed).standard_normal((n, len(omega)))
    norms = np.linalg.norm(cloud, axis=1, keepdims=True)
    belief.particles = np.where(norms > 1.0, cloud / norms, cloud)
    return belief


def _no_duplicates(q):
    return len({tuple(row) for row in np.asarray(q).tolist()}) == len(q)


# ------------------------------------------------------------ (1) paper path
@pytest.mark.parametrize(
    "options",
    [None, {"belief_slots": "none"}, {"belief_slots": "none", "belief_slots_start": 2}],
    ids=["absent", "none", "none-other-start"],
)
def test_option_off_is_bit_identical_to_the_code_before_it(options):
    # paper_path.json was written by the code before the option existed (see
    # paper_path_record.py): every query, projected item set and state must match.
    expected = json.loads(paper_path_record.FIXTURE.read_text())
    assert paper_path_record.record(options) == expected


def test_slots_not_yet_started_leave_queries_and_state_as_before():
    expected = json.loads(paper_path_record.FIXTURE.read_text())
    for options in (
        {"belief_slots": "fixed", "belief_slots_start": 50},
        {"belief_slots": "adaptive", "belief_slots_threshold": 1.0},
    ):
        got = paper_path_record.record(options)
        for name, run in got.items():
            state = dict(run["state"])
            slots = state.pop("belief_slots", None)
            assert (run["queries"], run["items"], state) == (
                expected[name]["queries"],
                expected[name]["items"],
                expected[name]["state"],
            ), name
            if name.startswith("cmaes-"):  # plain CMA-ES has no such option
                assert slots is None
            else:
                assert slots is not None and slots["started"] is False


# --------------------------------------------------------- (2) the slots
def test_recommendation_and_challenger_replace_their_nearest_items_in_a_continuous_query():
    omega = np.array([0.8, -0.3, 0.2, 0.1])
    belief = _concentrated_belief(omega)
    on = make_generator("cmaes-ig", dim=4, k=4, seed=5, **FIXED_FROM_1)
    off = make_generator("cmaes-ig", dim=4, k=4, seed=5)
    # The samples of this query, drawn from a copy of the generator's stream.
    samples = off.clip(off.es.sample(copy.deepcopy(off.rng), off.n_samples))
    centroids = off.ask()
    q = on.ask(belief)

    x_hat = samples[int(np.argmax(samples @ belief.mean()))]
    choice = on.last_slots
    assert choice is not None and choice.candidates == "samples" and choice.challenger is not None
    pos_hat, pos_rival = choice.replaced
    np.testing.assert_array_equal(q[pos_hat], x_hat)
    x_rival = q[pos_rival]
    assert np.any(x_rival != x_hat)
    assert any(np.array_equal(x_rival, s) for s in samples)  # a sample of this query
    # Each replaced the CMA-ES-IG item nearest to it (the challenger: among the others).
    assert pos_hat == int(np.argmin(np.linalg.norm(centroids - x_hat, axis=1)))
    d_rival = np.linalg.norm(centroids - x_rival, axis=1)
    d_rival[pos_hat] = np.inf
    assert pos_rival == int(np.argmin(d_rival))
    others = [i for i in range(4) if i not in choice.replaced]
    np.testing.assert_array_equal(q[others], centroids[others])
    assert _no_duplicates(q)


def test_slots_over_a_dataset_are_its_best_items_and_are_told_as_injected():
    rng = np.random.default_rng(3)
    features = rng.standard_normal((400, 4))
    omega = np.array([0.0, 0.7, -0.5, 0.2])
    belief = _concentrated_belief(omega, seed=1)
    on = make_generator("cmaes-ig", dim=4, k=4, seed=9, **FIXED_FROM_1)
    off = make_generator("cmaes-ig", dim=4, k=4, seed=9)
    plain = off.project(off.ask(), features)
    rows = on.project(on.ask(belief), features)

    choice = on.last_slots
    assert choice is not None and choice.candidates == "dataset" and choice.challenger is not None
    assert choice.recommendation == belief.predicted_best(features)  # "View Predicted Best"
    assert choice.challenger != choice.recommendation
    pos_hat, pos_rival = choice.replaced
    assert rows[pos_hat] == choice.recommendation and rows[pos_rival] == choice.challenger
    d_hat = np.linalg.norm(features[plain] - features[choice.recommendation], axis=1)
    assert pos_hat == int(np.argmin(d_hat))
    d_rival = np.linalg.norm(features[plain] - features[choice.challenger], axis=1)
    d_rival[pos_hat] = np.inf
    assert pos_rival == int(np.argmin(d_rival))
    others = [i for i in range(4) if i not in choice.replaced]
    assert rows[others].tolist() == plain[others].tolist()
    assert len(set(rows.tolist())) == 4

    # CMA-ES learns from the shown items, the two slots as injected solutions, in
    # whatever order the caller lists them.
    told = []
    update = on.es.tell
    on.es.tell = lambda x, r, injected=(): (
        told.append((x, list(injected))),
        update(x, r, injected=injected),
    )
    order = np.array([2, 0, 3, 1])
    on.tell(features[rows[order]], [0, 1, 2, 3])
    [(x, injected)] = told
    np.testing.assert_array_equal(x, features[rows[order]])
    assert sorted(order[injected].tolist()) == sorted(choice.replaced)


def test_a_set_already_shown_is_renewed_outside_the_slots():
    rng = np.random.default_rng(4)
    features = rng.standard_normal((300, 3))
    belief = _concentrated_belief(np.array([0.6, 0.6, 0.0]), seed=2)
    twin = make_generator("cmaes-ig", dim=3, k=3, seed=1, **FIXED_FROM_1)
    first = twin.project(twin.ask(belief), features)  # the set this query shows when new
    gen = make_generator("cmaes-ig", dim=3, k=3, seed=1, **FIXED_FROM_1)
    rows = gen.project(gen.ask(belief), features, shown=[first.tolist()])
    assert set(rows.tolist()) != set(first.tolist())
    assert len(set(rows.tolist())) == 3
    choice = gen.last_slots
    assert choice is not None and choice.challenger is not None
    # The substitution was made outside the slots.
    assert rows[list(choice.replaced)].tolist() == [choice.recommendation, choice.challenger]


# -------------------------------------------------------- (3) adaptive start
def test_adaptive_slots_wait_for_a_sure_belief_and_then_stay_on():
    uniform = ParticleBelief(dim=4, n_particles=3000, seed=0)
    sure = _concentrated_belief(np.array([0.9, 0.0, 0.3, 0.0]), spread=0.05, seed=3)
    gen = make_generator("cmaes-ig", dim=4, k=4, seed=2, belief_slots="adaptive")
    twin = make_generator("cmaes-ig", dim=4, k=4, seed=2)
    omega = np.array([1.0, 0.5, 0.0, -0.5])
    for _ in range(3):  # the prior: the recommendation is no more likely best than others
        q = gen.ask(uniform)
        np.testing.assert_array_equal(q, twin.ask())
        assert gen.last_slots is None
        gen.tell(q, np.argsort(-(q @ omega)))
        twin.tell(q, np.argsort(-(q @ omega)))
    samples = gen.clip(gen.es.sample(copy.deepcopy(gen.rng), gen.n_samples))
    assert probability_best(uniform, samples, recommendation(uniform, samples)) < 0.5
    assert gen.state_dict()["belief_slots"]["started"] is False

    q = gen.ask(sure)
    assert gen.last_slots is not None and gen.last_slots.probability >= 0.5
    gen.tell(q, np.argsort(-(q @ omega)))
    assert gen.slots_started and gen.state_dict()["belief_slots"]["started"] is True
    gen.ask(uniform)  # started: on from now on, whatever the belief says
    assert gen.last_slots is not None and gen.last_slots.probability is None


# ------------------------------------------------------ (4) Hansen clipping
def test_an_injected_far_item_moves_the_mean_a_bounded_step():
    dim, k = 4, 4

    def told(injected):
        es = CMAES(mean=np.zeros(dim), sigma=0.1, population_size=k)
        x = es.sample(np.random.default_rng(0), k)
        x[0] = 3.0  # 60 sigmas from the mean in every coordinate
        es.tell(x, [0, 1, 2, 3], injected=injected)
        return es

    clipped, unclipped = told([0]), told(())
    c_y = clipped.injection_bound
    assert c_y == pytest.approx(np.sqrt(dim) + 2 * dim / (dim + 2))
    # The injected step is clipped to c_y; with the second-best (sampled) step, whose
    # weight makes the positive weights sum to 1, the mean moves at most this far:
    second = np.linalg.norm(CMAES(np.zeros(dim), 0.1, k).sample(np.random.default_rng(0), k)[1])
    assert np.linalg.norm(clipped.mean) / 0.1 <= max(c_y, second / 0.1) + 1e-12
    assert np.linalg.norm(unclipped.mean) / 0.1 > 10 * c_y
    assert clipped.sigma < 2 * 0.1 < unclipped.sigma


def test_clipping_shortens_only_steps_longer_than_the_bound():
    es = CMAES(mean=np.array([0.5, -0.2, 0.1]), sigma=0.3, population_size=4)
    es.C = np.diag([4.0, 1.0, 0.25])  # the Mahalanobis norm, not the Euclidean one
    near = es.mean + 0.3 * np.array([2.0, 0.5, 0.2])  # ||C^-1/2 y|| ~ 1.1 < c_y
    np.testing.assert_array_equal(es.clip_injected(near), near)
    far = es.mean + np.array([0.0, 0.0, 3.0])
    y = (es.clip_injected(far) - es.mean) / es.sigma
    assert np.linalg.norm(y / np.sqrt(np.diag(es.C))) == pytest.approx(es.injection_bound)
    np.testing.assert_allclose(y / np.linalg.norm(y), [0.0, 0.0, 1.0])


def test_injected_rows_must_be_distinct_rows():
    es = CMAES(mean=np.zeros(2), sigma=0.5, population_size=3)
    x = es.sample(np.random.default_rng(0), 3)
    with pytest.raises(ValueError, match="injected must list distinct rows"):
        es.tell(x, [0, 1, 2], injected=[1, 1])
    with pytest.raises(ValueError, match="injected must list distinct rows"):
        es.tell(x, [0, 1, 2], injected=[3])


# ----------------------------------------------------- (5) state and replay
@pytest.mark.parametrize(
    "options",
    [FIXED_FROM_1, {"belief_slots": "adaptive", "belief_slots_threshold": 0.2}],
    ids=["fixed", "adaptive"],
)
def test_a_state_saved_between_query_and_ranking_continues_bit_identically(options):
    rng = np.random.default_rng(8)
    features = rng.standard_normal((500, 4))
    omega = sample_unit_ball(rng, 1, 4)[0]

    def run(gen, belief, rounds, shown, restore_at=None):
        out = []
        for t in range(rounds):
            rows = gen.project(gen.ask(belief), features, shown=shown)
            shown.append(rows.tolist())
            out.append(rows.tolist())
            if t == restore_at:  # the server stores the state while the query is shown
                state = json.loads(json.dumps(gen.state_dict()))
                gen = make_generator("cmaes-ig", dim=4, k=4, seed=0)
                gen.load_state_dict(state)
            ranking = np.argsort(-(features[rows] @ omega))
            gen.tell(features[rows], ranking)
            belief.update(features[rows], ranking)
        return out, gen

    def fresh():
        return (
            make_generator("cmaes-ig", dim=4, k=4, seed=21, **options),
            ParticleBelief(dim=4, n_particles=1000, seed=22),
        )

    straight, g1 = run(*fresh(), rounds=10, shown=[])
    resumed, g2 = run(*fresh(), rounds=10, shown=[], restore_at=4)
    assert straight == resumed
    assert g1.state_dict() == g2.state_dict()
    slots = g1.state_dict()["belief_slots"]
    assert slots["mode"] == options["belief_slots"]
    if options["belief_slots"] == "adaptive":
        assert slots["started"] is True  # the restore happened with the slots on


# ------------------------------------------------- (6) simulated users
def _final_regret(user, options):
    """A noise-free user (omega* in the unit ball, d = 4), 2000 N(0, I) items, 20 rankings."""
    rng = np.random.default_rng([2025, user])
    omega = sample_unit_ball(rng, 1, 4)[0]
    items = rng.standard_normal((2000, 4))
    reward = items @ omega
    gen = make_generator("cmaes-ig", dim=4, k=4, seed=10_000 + user, **options)
    belief = ParticleBelief(dim=4, n_particles=2000, seed=20_000 + user)
    shown: list[list[int]] = []
    for _ in range(20):
        rows = gen.project(gen.ask(belief), items, shown=shown)
        shown.append(rows.tolist())
        ranking = np.argsort(-reward[rows], kind="stable")
        gen.tell(items[rows], ranking)
        belief.update(items[rows], ranking)
    return float(reward.max() - reward[belief.predicted_best(items)])


def test_belief_slots_lower_the_final_regret_of_simulated_users():
    # Measured on these 10 users: off 0.0314 mean final regret, 7 of 10 at zero;
    # fixed from round 6: 0.0000, 10 of 10 (over 100 users: 0.0176 / 78 % vs
    # 0.0005 / 97 %). The bound below leaves a wide margin on both.
    off = np.array([_final_regret(u, {}) for u in range(10)])
    on = np.array(
        [_final_regret(u, {"belief_slots": "fixed", "belief_slots_start": 6}) for u in range(10)]
    )
    print(
        f"final regret off {off.mean():.4f} ({np.mean(off == 0):.0%} at zero), "
        f"on {on.mean():.4f} ({np.mean(on == 0):.0%} at zero)"
    )
    assert on.mean() < 0.25 * off.mean()
    assert np.sum(on == 0) > np.sum(off == 0)


# ------------------------------------------------- options and validation
def test_the_option_is_declared_once_and_reaches_protocols():
    declared = protocol_options()
    for name in ("belief_slots", "belief_slots_start", "belief_slots_threshold"):
        assert name in declared and name in Optimizer.model_fields
    assert declared["belief_slots"].default == "none"
    settings = Optimizer()
    assert settings.generator_options("cmaes-ig")["belief_slots"] == "none"
    assert "belief_slots" not in settings.generator_options("cmaes")
    with pytest.raises(ValueError, match="belief_slots_threshold"):
        Optimizer(belief_slots_threshold=0.0)
    with pytest.raises(ValueError, match="belief_slots_start"):
        Optimizer(belief_slots_start=0)


@pytest.mark.parametrize("name", list(GENERATORS))
def test_constructor_defaults_are_the_declared_defaults(name):
    params = inspect.signature(GENERATORS[name]).parameters
    for option in GENERATORS[name].options:
        assert params[option.name].default == option.default, option.name


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"belief_slots": "always"}, "belief_slots must be one of none, fixed, adaptive"),
        ({"belief_slots_start": 0}, r"belief_slots_start \(the first ranking.*from 1 to 200"),
        ({"belief_slots_start": 2.5}, "belief_slots_start"),
        ({"belief_slots_threshold": 0.0}, "belief_slots_threshold .* above 0 and at most 1"),
        ({"belief_slots_threshold": 1.5}, "belief_slots_threshold"),
    ],
)
def test_bad_settings_are_refused_with_a_sentence_naming_them(options, message):
    with pytest.raises(ValueError, match=message):
        make_generator("cmaes-ig", dim=3, k=3, **options)


def test_two_belief_slots_need_three_items():
    with pytest.raises(ValueError, match=r"belief_slots 'fixed' needs k >= 3 .* got k=2"):
        make_generator("cmaes-ig", dim=3, k=2, belief_slots="fixed")
    make_generator("cmaes-ig", dim=3, k=2, belief_slots="none")


def test_slots_need_the_belief():
    gen = make_generator("cmaes-ig", dim=3, k=3, **FIXED_FROM_1)
    with pytest.raises(ValueError, match="needs the current belief"):
        gen.ask()


def test_items_with_equal_features_never_show_a_slot_twice():
    # Every item has a twin with the same features: the slot must replace the very
    # row it is, not its twin, or the query would list that row twice.
    items = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    assert nearest_positions(items[[1, 2, 3]], [items[2]], item_ids=[1, 2, 3], slot_ids=[2]) == [1]
    assert nearest_positions(items[[1, 2, 3]], [items[2]]) == [0]  # by features alone
    # A run in which both twins of the recommendation are among CMA-ES-IG's items
    # (at ranking 12; with features alone, that query listed a row twice).
    rng = np.random.default_rng(7)
    half = rng.standard_normal((40, 3))
    features = np.vstack([half, half])
    omega = rng.standard_normal(3)
    gen = make_generator("cmaes-ig", dim=3, k=4, seed=7, **FIXED_FROM_1)
    belief = ParticleBelief(dim=3, n_particles=1000, seed=7)
    shown: list[list[int]] = []
    for _ in range(15):
        rows = gen.project(gen.ask(belief), features, shown=shown)
        assert len(set(rows.tolist())) == 4
        shown.append(rows.tolist())
        ranking = np.argsort(-(features[rows] @ omega))
        gen.tell(features[rows], ranking)
        belief.update(features[rows], ranking)
