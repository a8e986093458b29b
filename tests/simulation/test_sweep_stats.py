"""The paired tests behind H3 and H4 against SciPy and hand computations."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from preflab.simulation.stats import non_inferiority_test, paired_t_test


def _samples(shift: float, n: int = 40, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    b = rng.normal(0.9, 0.05, n)
    return b + shift + rng.normal(0, 0.02, n), b


def test_paired_t_test_matches_scipy_and_its_effect_sizes_are_defined_as_documented():
    a, b = _samples(0.01)
    c = paired_t_test(a, b, first="x", second="y", metric="quality")
    ref = stats.ttest_rel(a, b)
    assert c.t == pytest.approx(ref.statistic, rel=1e-12)
    assert c.p == pytest.approx(ref.pvalue, rel=1e-10)
    d = a - b
    assert c.diff == pytest.approx(d.mean())
    assert c.d_z == pytest.approx(d.mean() / d.std(ddof=1))
    assert c.t == pytest.approx(c.d_z * math.sqrt(len(a)))
    pooled = math.sqrt((a.var(ddof=1) + b.var(ddof=1)) / 2)
    assert c.cohen_d == pytest.approx((a.mean() - b.mean()) / pooled)


def test_non_inferiority_rejects_only_when_the_margin_is_clearly_kept():
    # 0.01 worse than the baseline, margin 0.03: no worse by the margin.
    a, b = _samples(-0.01)
    ok = non_inferiority_test(a, b, margin=0.03, higher_is_better=True)
    d = a - b
    t = (d.mean() + 0.03) / (d.std(ddof=1) / math.sqrt(len(d)))
    assert ok.t == pytest.approx(t)
    assert ok.p == pytest.approx(stats.t.sf(t, len(d) - 1))
    assert ok.p < 0.001
    # 0.05 worse: inferior beyond the margin, the test does not reject.
    a, b = _samples(-0.05)
    assert non_inferiority_test(a, b, margin=0.03, higher_is_better=True).p > 0.5


def test_non_inferiority_for_lower_is_better_mirrors_the_margin():
    a, b = _samples(0.01)  # a's regret 0.01 higher: within the margin
    assert non_inferiority_test(a, b, margin=0.03, higher_is_better=False).p < 0.001
    a, b = _samples(0.05)
    assert non_inferiority_test(a, b, margin=0.03, higher_is_better=False).p > 0.5


def test_identical_samples_and_bad_input():
    a = np.linspace(0, 1, 10)
    same = paired_t_test(a, a)
    assert (same.t, same.p) == (0.0, 1.0)
    assert non_inferiority_test(a, a, margin=0.03, higher_is_better=True).p == 0.0
    with pytest.raises(ValueError, match="equal 1-D shapes"):
        paired_t_test(a, a[:5])
    with pytest.raises(ValueError, match="margin"):
        non_inferiority_test(a, a, margin=0.0, higher_is_better=True)
