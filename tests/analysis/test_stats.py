"""The analysis statistics against independent computations.

Published examples (with their sources), a second library (pingouin), scipy's
own exact and permutation tests, and brute-force enumeration written here.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pandas as pd
import pingouin as pg
import pytest
from scipy import special
from scipy import stats as sps

from preflab.analysis.stats import (
    EXACT_MAX_N,
    adjust,
    cohens_dz,
    cronbach_alpha,
    friedman,
    hedges_correction,
    hedges_g_paired,
    signed_rank_null,
    wilcoxon_signed_rank,
)

# Hollander & Wolfe (1973), p. 29: Hamilton depression scale before (x) and after (y)
# a tranquilizer. R's wilcox.test(x, y, paired = TRUE, alternative = "greater")
# reports V = 40, p-value = 0.01953.
DEPRESSION_X = np.array([1.83, 0.50, 1.62, 2.48, 1.68, 1.88, 1.55, 3.06, 1.30])
DEPRESSION_Y = np.array([0.878, 0.647, 0.598, 2.05, 1.06, 1.29, 1.06, 3.14, 1.29])

# Darwin's Zea mays height differences (cross- minus self-fertilised, eighths of an
# inch; Fisher 1935), scipy.stats.wilcoxon's documented example: W = 24, p = 0.04126.
ZEA_MAYS = np.array([6, 8, 14, 16, 23, 24, 28, 29, 41, -48, 49, 56, 60, -67, 75], dtype=float)

# Hollander & Wolfe (1973), p. 140: times to round first base with three methods
# (22 players). R's friedman.test reports chi-squared = 11.143, df = 2, p = 0.003805.
ROUNDING_TIMES = np.array(
    [
        [5.40, 5.50, 5.55], [5.85, 5.70, 5.75], [5.20, 5.60, 5.50], [5.55, 5.50, 5.40],
        [5.90, 5.85, 5.70], [5.45, 5.55, 5.60], [5.40, 5.40, 5.35], [5.45, 5.50, 5.35],
        [5.25, 5.15, 5.00], [5.85, 5.80, 5.70], [5.25, 5.20, 5.10], [5.65, 5.55, 5.45],
        [5.60, 5.35, 5.45], [5.05, 5.00, 4.95], [5.50, 5.50, 5.40], [5.45, 5.55, 5.50],
        [5.55, 5.55, 5.35], [5.45, 5.50, 5.55], [5.50, 5.45, 5.25], [5.65, 5.60, 5.40],
        [5.70, 5.65, 5.55], [6.30, 6.30, 6.25],
    ]
)  # fmt: skip


def brute_force_p(d: np.ndarray, zero_method: str) -> tuple[float, float]:
    """W+ and the two-sided p by enumerating every sign pattern of the non-zero differences."""
    if zero_method == "wilcox":
        d = d[d != 0]
        ranks = sps.rankdata(np.abs(d))
    else:
        ranks = sps.rankdata(np.abs(d))[d != 0]
        d = d[d != 0]
    observed = ranks[d > 0].sum()
    totals = [
        sum(r for r, s in zip(ranks, signs, strict=True) if s)
        for signs in itertools.product((False, True), repeat=ranks.size)
    ]
    totals_a = np.array(totals)
    low = np.mean(totals_a <= observed + 1e-9)
    high = np.mean(totals_a >= observed - 1e-9)
    return float(observed), min(1.0, 2 * min(low, high))


# ------------------------------------------------------------------ Wilcoxon


def test_wilcoxon_matches_the_published_depression_example() -> None:
    res = wilcoxon_signed_rank(DEPRESSION_X, DEPRESSION_Y)
    assert res.W_plus == 40.0
    assert res.W == 5.0
    assert res.p_method == "exact"
    assert res.p == pytest.approx(2 * 0.01953, abs=1e-4)  # two-sided: twice R's one-sided
    assert res.p == 20 / 512


def test_wilcoxon_matches_the_published_zea_mays_example() -> None:
    res = wilcoxon_signed_rank(ZEA_MAYS, np.zeros_like(ZEA_MAYS))
    assert res.W == 24.0
    assert res.p == pytest.approx(0.041259765625, abs=1e-12)


@pytest.mark.parametrize("zero_method", ["wilcox", "pratt"])
@pytest.mark.parametrize("seed", range(6))
def test_wilcoxon_with_ties_and_zeros_matches_enumeration_and_scipy(
    zero_method: str, seed: int
) -> None:
    rng = np.random.default_rng(seed)
    # Likert-like means: many ties among |d| and several zero differences.
    a = rng.integers(0, 9, 12) / 2
    shift = rng.choice([-1.5, -1.0, -0.5, 0.0, 0.5, 1.0, 1.0, 1.5], 12)
    shift[rng.choice(12, 2, replace=False)] = 0.0
    b = a + shift
    d = a - b
    assert np.count_nonzero(d == 0) > 0 and len(set(np.abs(d[d != 0]))) < np.count_nonzero(d)
    res = wilcoxon_signed_rank(a, b, zero_method=zero_method)  # type: ignore[arg-type]
    w_plus, p = brute_force_p(d, zero_method)
    assert res.W_plus == pytest.approx(w_plus)
    assert res.p == pytest.approx(p, abs=1e-12)
    assert res.n_zero == np.count_nonzero(d == 0)
    # scipy: the same statistic, and its exact permutation p-value.
    ref = sps.wilcoxon(
        a, b, zero_method=zero_method, method=sps.PermutationMethod(n_resamples=np.inf)
    )
    assert float(ref.statistic) == pytest.approx(res.W)
    assert res.p == pytest.approx(float(ref.pvalue), abs=1e-12)


def test_wilcoxon_statistic_matches_pingouin_with_a_half_rank() -> None:
    # |d| = 1 twice (midrank 1.5), so W ends in .5 as the paper's W = 5.5 does.
    d = np.array([2.0, -3.0, -1.0, 1.0, 4.0, 5.0, 6.0, 7.0, 2.0, 0.0])
    b = np.full(d.size, 4.0)
    res = wilcoxon_signed_rank(b + d, b)
    ref = pg.wilcoxon(b + d, b)
    assert res.W == 6.5
    assert float(ref["W_val"].iloc[0]) == pytest.approx(res.W)


def test_wilcoxon_without_ties_matches_scipys_exact_table() -> None:
    rng = np.random.default_rng(3)
    for n in (5, 9, 16, 25):
        d = rng.permutation(np.arange(1, n + 1)) * rng.choice([-1, 1], n) + 0.1 * rng.random(n)
        res = wilcoxon_signed_rank(d, np.zeros(n))
        ref = sps.wilcoxon(d, method="exact")
        assert res.p == pytest.approx(float(ref.pvalue), rel=1e-9)


def test_wilcoxon_above_the_exact_limit_uses_scipys_normal_approximation() -> None:
    rng = np.random.default_rng(5)
    n = EXACT_MAX_N + 10
    a = rng.integers(0, 9, n).astype(float)
    b = a + rng.choice([-2.0, -1.0, 1.0, 2.0], n)
    res = wilcoxon_signed_rank(a, b)
    ref = sps.wilcoxon(a, b, method="asymptotic", correction=False)
    assert res.p_method == "normal"
    assert res.p == pytest.approx(float(ref.pvalue), rel=1e-12)


def test_signed_rank_null_is_a_symmetric_distribution() -> None:
    support, prob = signed_rank_null(np.array([1.5, 1.5, 3, 4.5, 4.5, 6]))
    assert prob.sum() == pytest.approx(1.0)
    total = 21.0
    np.testing.assert_allclose(support + support[::-1], total)
    np.testing.assert_allclose(prob, prob[::-1])


def test_wilcoxon_with_only_zero_differences_has_no_p() -> None:
    res = wilcoxon_signed_rank(np.ones(5), np.ones(5))
    assert res.p is None and res.W is None and res.n_zero == 5


# ------------------------------------------------------------------ effect sizes


def test_hedges_g_paired_matches_pingouin() -> None:
    rng = np.random.default_rng(11)
    for n in (4, 9, 14, 40):
        a = rng.normal(5, 1.5, n)
        b = 0.6 * a + rng.normal(1.5, 1.0, n)
        ours = hedges_g_paired(a, b)
        ref = pg.compute_effsize(a, b, paired=True, eftype="hedges")
        assert ours == pytest.approx(float(ref), rel=1e-12)
        assert cohens_dz(a, b) == pytest.approx(
            float(pg.compute_effsize(a, b, paired=True, eftype="cohen_dz")), rel=1e-12
        )


@pytest.mark.parametrize("n", [3, 5, 14, 40])
def test_hedges_small_sample_correction(n: int) -> None:
    rng = np.random.default_rng(n)
    a, b = rng.normal(0, 1, n), rng.normal(0.5, 1, n)
    d_av = (a.mean() - b.mean()) / math.sqrt((a.var(ddof=1) + b.var(ddof=1)) / 2)
    g = hedges_g_paired(a, b)
    assert g is not None
    assert g / d_av == pytest.approx(1 - 3 / (8 * n - 9), rel=1e-12)
    # Hedges (1981): the exact factor Gamma(m/2) / (sqrt(m/2) Gamma((m-1)/2)), m = df;
    # the approximation 1 - 3/(4m - 1) is within 0.007 of it from m = 4 on (0.0001 at m = 26).
    m = 2 * (n - 1)
    exact = math.exp(special.gammaln(m / 2) - special.gammaln((m - 1) / 2)) / math.sqrt(m / 2)
    assert hedges_correction(n) == pytest.approx(exact, abs=0.007 if m < 10 else 2e-4)
    assert hedges_correction(n) < 1


# ------------------------------------------------------------------ reliability


def test_cronbach_alpha_matches_pingouins_documented_example() -> None:
    data = pg.read_dataset("cronbach_alpha")
    wide = data.pivot(index="Subj", values="Scores", columns="Items").to_numpy()
    res = cronbach_alpha(wide)
    # pingouin's documentation: (0.5917188485995826, array([0.195, 0.84 ]))
    assert res.alpha == pytest.approx(0.5917188485995826, abs=1e-12)
    assert res.ci is not None
    assert res.ci[0] == pytest.approx(0.195, abs=5e-4)
    assert res.ci[1] == pytest.approx(0.84, abs=5e-4)


def test_cronbach_alpha_with_a_reverse_keyed_item() -> None:
    rng = np.random.default_rng(2)
    true = rng.normal(4, 1.5, 60)
    items = np.clip(np.rint(true[:, None] + rng.normal(0, 0.8, (60, 4))), 0, 8)
    answered = items.copy()
    answered[:, 2] = 8 - items[:, 2]  # the third item is worded the other way round
    recoded = answered.copy()
    recoded[:, 2] = 0 + 8 - answered[:, 2]
    ours = cronbach_alpha(recoded)
    ref, ci = pg.cronbach_alpha(pd.DataFrame(recoded))
    assert ours.alpha == pytest.approx(float(ref), abs=1e-12)
    assert ours.ci == pytest.approx(tuple(ci), abs=5e-4)
    assert ours.alpha > 0.8
    # Left as answered, the reversed item pulls alpha far down.
    raw = cronbach_alpha(answered)
    assert raw.alpha is not None and raw.alpha < ours.alpha - 0.4


def test_cronbach_alpha_is_undefined_for_one_item_or_no_variance() -> None:
    assert cronbach_alpha(np.ones((5, 1))).alpha is None
    assert cronbach_alpha(np.full((5, 3), 4.0)).alpha is None


# ------------------------------------------------------------------ Friedman, corrections


def test_friedman_matches_the_published_rounding_times_example() -> None:
    res = friedman(ROUNDING_TIMES)
    assert res.chi2 == pytest.approx(11.143, abs=5e-4)
    assert res.p == pytest.approx(0.003805, abs=5e-7)
    ref = pg.friedman(pd.DataFrame(ROUNDING_TIMES))
    assert res.kendall_w == pytest.approx(float(ref["W"].iloc[0]), rel=1e-9)


def test_friedman_needs_three_conditions() -> None:
    res = friedman(ROUNDING_TIMES[:, :2])
    assert res.chi2 is None and res.p is None


@pytest.mark.parametrize("method", ["holm", "bonferroni", "fdr_bh"])
def test_corrections_match_statsmodels(method: str) -> None:
    from statsmodels.stats.multitest import multipletests

    rng = np.random.default_rng(8)
    for m in (1, 2, 3, 6, 15):
        p = rng.uniform(0, 0.2, m) ** 2
        p[0] = p[-1]  # a tie
        ref = multipletests(p, method=method)[1]
        assert adjust(list(p), method) == pytest.approx(list(ref), abs=1e-15)  # type: ignore[arg-type]


def test_holm_and_none() -> None:
    assert adjust([0.01, 0.04, 0.03], "holm") == pytest.approx([0.03, 0.06, 0.06])
    assert adjust([0.01, None, 0.04], "none") == [0.01, None, 0.04]
    assert adjust([0.01, None, 0.04], "bonferroni") == pytest.approx([0.02, None, 0.08])
    with pytest.raises(ValueError, match="correction"):
        adjust([0.1], "sidak")  # type: ignore[arg-type]
