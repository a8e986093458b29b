"""Our CMA-ES against the `cmaes` package (the one the paper's code used)."""

from __future__ import annotations

import cmaes
import numpy as np
import pytest

from preflab.algorithms import CMAES

# The package divides by cmu = 0 for populations of 2-3 (numpy returns inf and warns).
pytestmark = pytest.mark.filterwarnings("ignore:divide by zero:RuntimeWarning")


@pytest.mark.parametrize("dim", [4, 32])
@pytest.mark.parametrize("k", [3, 4])
def test_update_matches_the_cmaes_package_for_50_generations(dim, k):
    rng = np.random.default_rng(dim * 10 + k)
    ours = CMAES(mean=np.zeros(dim), sigma=0.5, population_size=k)
    oracle = cmaes.CMA(mean=np.zeros(dim), sigma=0.5, population_size=k, seed=0)
    target = rng.standard_normal(dim)
    for generation in range(50):
        x = ours.sample(rng, k)
        # Ranks only: the best item gets value 0, the next 1, ...
        ranking = np.argsort(-(x @ target))
        values = np.empty(k)
        values[ranking] = np.arange(k)
        ours.tell(x, ranking)
        oracle.tell([(x[i].copy(), float(values[i])) for i in range(k)])

        np.testing.assert_allclose(ours.mean, oracle._mean, rtol=0, atol=1e-9)
        assert ours.sigma == pytest.approx(oracle._sigma, abs=1e-9)
        np.testing.assert_allclose(ours.C, oracle._C, rtol=0, atol=1e-9)
        np.testing.assert_allclose(ours.p_sigma, oracle._p_sigma, rtol=0, atol=1e-9)
        np.testing.assert_allclose(ours.p_c, oracle._pc, rtol=0, atol=1e-9)
        assert ours.generation == oracle.generation == generation + 1


def test_strategy_parameters_match_the_package():
    for dim, k in [(2, 2), (4, 3), (32, 4), (8, 10)]:
        ours = CMAES(mean=np.zeros(dim), sigma=1.0, population_size=k)
        oracle = cmaes.CMA(mean=np.zeros(dim), sigma=1.0, population_size=k)
        np.testing.assert_allclose(ours.weights, oracle._weights, atol=1e-15)
        for a, b in [
            (ours.mu_eff, oracle._mu_eff),
            (ours.c1, oracle._c1),
            (ours.cmu, oracle._cmu),
            (ours.c_sigma, oracle._c_sigma),
            (ours.d_sigma, oracle._d_sigma),
            (ours.cc, oracle._cc),
            (ours.chi_n, oracle._chi_n),
        ]:
            assert a == pytest.approx(b, abs=1e-15)


def test_population_of_three_moves_the_mean_onto_the_best_item():
    es = CMAES(mean=np.zeros(3), sigma=0.5, population_size=3)
    x = es.sample(np.random.default_rng(0), 3)
    es.tell(x, [1, 2, 0])
    np.testing.assert_allclose(es.mean, x[1])


def test_tell_rejects_wrong_population():
    es = CMAES(mean=np.zeros(3), sigma=0.5, population_size=3)
    with pytest.raises(ValueError, match="all 3 solutions"):
        es.tell(np.zeros((2, 3)), [0, 1])
    with pytest.raises(ValueError, match="sigma"):
        CMAES(mean=np.zeros(3), sigma=0.0, population_size=3)
