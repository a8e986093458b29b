"""benchmarks/peers.py: BoTorch's preference BO meets the simulation's users."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

from preflab.domains.synthetic import synthetic_domain
from preflab.simulation.experiment import ExperimentConfig, ItemSet, participant

_PATH = Path(__file__).resolve().parents[2] / "benchmarks" / "peers.py"


@pytest.fixture(scope="module")
def peers():
    spec = importlib.util.spec_from_file_location("peers_benchmark", _PATH)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def test_a_ranking_becomes_all_its_pairwise_comparisons(peers):
    # Items 7, 3, 9, 5 ranked 9 > 7 > 5 > 3: six (winner, loser) pairs.
    pairs = peers.ranking_to_comparisons([7, 3, 9, 5], [2, 0, 3, 1])
    assert pairs == [(9, 7), (9, 5), (9, 3), (7, 5), (7, 3), (5, 3)]


def test_qeubo_learns_on_the_same_users_as_preflab(peers):
    domain = synthetic_domain(2, n_items=40, seed=3)
    config = ExperimentConfig(
        dims=(2,), users=1, iterations=4,
        domain=ItemSet(domain.name, domain.features, domain.fingerprint),
    )  # fmt: skip
    run = peers.qeubo_user(config, 2, 0)
    assert run.algorithm == "qeubo"
    assert run.shown is not None and run.shown.shape == (4, 4)
    assert all(len(set(s)) == 4 for s in run.shown.tolist())
    # Regret after each ranking is measured over the same items for the same omega*.
    who = participant(config, 2, 0)
    true = domain.features @ who.omega_star
    assert np.all(run.curves["regret"] >= 0) and np.all(run.curves["regret"] <= np.ptp(true))
    np.testing.assert_allclose(
        run.curves["quality_reward"][0], np.mean(domain.features[run.shown[0]] @ who.omega_star)
    )
    summary = peers.describe_runs([run], 4)
    assert set(summary) >= {"quality_reward", "regret_auc", "zero_last", "repeats", "distinct"}
