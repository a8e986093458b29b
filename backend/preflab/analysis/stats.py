"""The statistics of the paper's RQ3 analysis, each as one small, tested function.

Library code does the heavy lifting: scipy for distributions, the Friedman
test, the large-sample Wilcoxon test and the Benjamini-Hochberg correction.
Written here are only what it does not offer in the form the analysis needs,
each checked in ``tests/analysis`` against an independent computation
(pingouin, statsmodels, scipy's permutation test, published examples):

* Cronbach's alpha with Feldt's confidence interval;
* Hedges' g for paired data (g_av) and Cohen's d_z;
* the exact null distribution of the Wilcoxon signed-rank statistic given the
  observed (mid)ranks, which stays exact with tied differences, where the
  classic table does not apply;
* the Holm and Bonferroni corrections: statsmodels' ``multipletests`` runs a
  full garbage collection on every Holm call (tens of milliseconds), which a
  power simulation of ~10^5 tests cannot afford.

Definitions (also in docs/analysis.md):

Cronbach's alpha, n responses x k items (after reverse-keyed items are
recoded): ``alpha = k / (k - 1) * (1 - sum_j s_j^2 / s_T^2)`` with s_j^2 the
item variances and s_T^2 the variance of the sum score (ddof = 1). Its
``1 - gamma`` interval (Feldt 1965): ``[1 - (1 - alpha) F_{1-gamma/2},
1 - (1 - alpha) F_{gamma/2}]`` with F quantiles of the F(n - 1, (n - 1)(k - 1))
distribution.

Hedges' g for paired samples a, b of n pairs: Cohen's d_av (Cumming 2012),
``d_av = (mean_a - mean_b) / sqrt((s_a^2 + s_b^2) / 2)``, times Hedges' small
sample correction ``J = 1 - 3 / (4 df - 1)`` with ``df = 2 (n - 1)``, i.e.
``g = d_av * (1 - 3 / (8 n - 9))`` (Hedges 1981; as pingouin computes it).
Cohen's ``d_z = mean(a - b) / sd(a - b)`` is reported beside it, since the
power of a paired test follows d_z.

Wilcoxon signed-rank test of the differences ``d = a - b``. Zero differences:
``wilcox`` (dropped before ranking, Wilcoxon 1945; scipy's and R's default) or
``pratt`` (ranked with the others, then dropped, Pratt 1959). Ties: equal
|d| get their average rank (midranks). ``W = min(W+, W-)``, the sums of the
ranks of positive and negative differences. p (two-sided): exact, from the
distribution of W+ over all 2^m sign patterns of the m non-zero differences
with the observed midranks (conditional on the ties), for m <= 50; above, the
normal approximation with tie (and Pratt zero) corrections, no continuity
correction (scipy's ``method="asymptotic"``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
from scipy import stats as sps

from preflab.enums import Correction, ZeroMethod, values

# Above this many non-zero differences the Wilcoxon p-value uses the normal
# approximation (scipy's switch-over for its own exact test).
EXACT_MAX_N = 50


# ------------------------------------------------------------------ reliability


@dataclass(frozen=True)
class Alpha:
    alpha: float | None
    ci: tuple[float, float] | None
    n: int  # responses (rows) used
    k: int  # items


def cronbach_alpha(responses: np.ndarray, *, confidence: float = 0.95) -> Alpha:
    """Cronbach's alpha of an (n responses x k items) array with Feldt's interval.

    Rows with a missing value (NaN) are dropped (listwise). With fewer than two
    items or two complete rows, or no variance in the sum score, alpha is
    undefined (None).

    >>> x = np.array([[1, 2, 2], [2, 3, 3], [3, 3, 4], [4, 5, 4]])
    >>> round(cronbach_alpha(x).alpha, 4)
    0.9485
    """
    data = np.asarray(responses, dtype=np.float64)
    if data.ndim != 2:
        raise ValueError(f"responses must be a 2-D array (responses x items), got {data.shape}")
    data = data[~np.isnan(data).any(axis=1)]
    n, k = data.shape
    if k < 2 or n < 2:
        return Alpha(None, None, n, k)
    total_var = data.sum(axis=1).var(ddof=1)
    if total_var == 0:
        return Alpha(None, None, n, k)
    alpha = k / (k - 1) * (1.0 - data.var(axis=0, ddof=1).sum() / total_var)
    gamma = 1.0 - confidence
    df1, df2 = n - 1, (n - 1) * (k - 1)
    lower = 1.0 - (1.0 - alpha) * sps.f.isf(gamma / 2, df1, df2)
    upper = 1.0 - (1.0 - alpha) * sps.f.isf(1.0 - gamma / 2, df1, df2)
    return Alpha(float(alpha), (float(lower), float(upper)), n, k)


# ------------------------------------------------------------------ effect sizes


def hedges_correction(n: int) -> float:
    """Hedges' J for g_av of n pairs: 1 - 3 / (4 df - 1), df = 2 (n - 1)."""
    return 1.0 - 3.0 / (4.0 * 2 * (n - 1) - 1.0)


def hedges_g_paired(a: np.ndarray, b: np.ndarray) -> float | None:
    """Hedges' g (bias-corrected d_av) of paired samples; positive when a is higher."""
    a, b = _pairs(a, b)
    n = a.size
    if n < 2:
        return None
    s_av = np.sqrt((a.var(ddof=1) + b.var(ddof=1)) / 2.0)
    if s_av == 0:
        return None
    return float((a.mean() - b.mean()) / s_av * hedges_correction(n))


def cohens_dz(a: np.ndarray, b: np.ndarray) -> float | None:
    """Cohen's d_z: mean of the differences over their standard deviation."""
    a, b = _pairs(a, b)
    if a.size < 2:
        return None
    d = a - b
    sd = d.std(ddof=1)
    return float(d.mean() / sd) if sd > 0 else None


def _pairs(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if a.shape != b.shape or a.ndim != 1:
        raise ValueError(
            f"paired samples need two 1-D arrays of one length, got {a.shape}, {b.shape}"
        )
    return a, b


# ------------------------------------------------------------------ Wilcoxon


@dataclass(frozen=True)
class SignedRank:
    n: int  # pairs
    n_zero: int  # pairs with a zero difference
    W: float | None  # min(W+, W-)
    W_plus: float | None
    p: float | None
    p_method: Literal["exact", "normal"] | None


def signed_rank_null(ranks: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The null distribution of W+ = sum of the ranks with a positive sign.

    Under H0 each rank's sign is + or - with probability 1/2, independently;
    ``ranks`` may hold midranks (multiples of 1/2). Returns the support (the
    attainable W+ values) and their probabilities. Built by convolution over
    doubled ranks, which are integers: P(t) = prod_i (1 + x^(2 r_i)) / 2.
    """
    doubled = np.rint(2 * np.asarray(ranks, dtype=np.float64)).astype(np.int64)
    if not np.allclose(doubled, 2 * np.asarray(ranks, dtype=np.float64)):
        raise ValueError("ranks must be multiples of 1/2 (ranks or midranks)")
    if np.any(doubled < 1):
        raise ValueError("ranks must be positive")
    counts = np.zeros(int(doubled.sum()) + 1, dtype=np.float64)
    counts[0] = 1.0
    top = 0
    for r in doubled:
        shifted = counts.copy()
        shifted[r : top + r + 1] += counts[: top + 1]
        counts = shifted / 2.0
        top += r
    support = np.nonzero(counts)[0]
    return support / 2.0, counts[support]


def wilcoxon_signed_rank(
    a: np.ndarray, b: np.ndarray, *, zero_method: ZeroMethod = ZeroMethod.wilcox
) -> SignedRank:
    """Two-sided Wilcoxon signed-rank test of paired samples (see the module docstring)."""
    a, b = _pairs(a, b)
    if zero_method not in values(ZeroMethod):
        raise ValueError(f"zero_method must be 'wilcox' or 'pratt', got {zero_method!r}")
    d = a - b
    n, n_zero = int(d.size), int(np.count_nonzero(d == 0))
    if n - n_zero == 0:
        return SignedRank(n, n_zero, None, None, None, None)
    if zero_method == "wilcox":
        ranks = sps.rankdata(np.abs(d[d != 0]))
        signs = np.sign(d[d != 0])
    else:
        all_ranks = sps.rankdata(np.abs(d))
        ranks, signs = all_ranks[d != 0], np.sign(d[d != 0])
    w_plus = float(ranks[signs > 0].sum())
    w_minus = float(ranks[signs < 0].sum())
    m = ranks.size
    method: Literal["exact", "normal"]
    if m <= EXACT_MAX_N:
        support, prob = signed_rank_null(ranks)
        # A tolerance keeps float midrank sums from missing their own atom.
        low = prob[support <= w_plus + 1e-9].sum()
        high = prob[support >= w_plus - 1e-9].sum()
        p, method = min(1.0, 2.0 * min(low, high)), "exact"
    else:
        res = sps.wilcoxon(d, zero_method=zero_method, method="asymptotic", correction=False)
        p, method = float(res.pvalue), "normal"
    return SignedRank(n, n_zero, min(w_plus, w_minus), w_plus, float(p), method)


# ------------------------------------------------------------------ Friedman


@dataclass(frozen=True)
class Friedman:
    n: int
    k: int
    chi2: float | None
    df: int
    p: float | None
    kendall_w: float | None


def friedman(table: np.ndarray) -> Friedman:
    """Friedman's test over an (n participants x k conditions) table of complete rows.

    chi2 is tie-corrected (scipy); Kendall's W = chi2 / (n (k - 1)).
    """
    data = np.asarray(table, dtype=np.float64)
    data = data[~np.isnan(data).any(axis=1)]
    n, k = data.shape
    if k < 3 or n < 2:
        # scipy's test needs three conditions; with two, the signed-rank test is the test.
        return Friedman(n, k, None, k - 1, None, None)
    if np.all(data == data[:, :1]):
        # Every participant tied all conditions: no ranking to test.
        return Friedman(n, k, None, k - 1, None, None)
    res = sps.friedmanchisquare(*data.T)
    chi2 = float(res.statistic)
    return Friedman(n, k, chi2, k - 1, float(res.pvalue), chi2 / (n * (k - 1)))


# ------------------------------------------------------------------ corrections


def adjust(p_values: Sequence[float | None], method: Correction) -> list[float | None]:
    """Adjusted p-values over one family of tests (None stays None and does not count).

    holm: step-down, ``p_(i) * (m - i + 1)`` made monotone (Holm 1979);
    bonferroni: ``p * m``; fdr_bh: Benjamini-Hochberg (scipy). Capped at 1.
    """
    if method not in values(Correction):
        raise ValueError(f"correction must be holm, bonferroni, fdr_bh or none, got {method!r}")
    present = [i for i, p in enumerate(p_values) if p is not None]
    out: list[float | None] = [None] * len(p_values)
    if not present:
        return out
    p = np.array([p_values[i] for i in present], dtype=np.float64)
    m = p.size
    if method == "holm":
        order = np.argsort(p, kind="stable")
        stepped = np.maximum.accumulate(p[order] * np.arange(m, 0, -1))
        adjusted = np.empty(m)
        adjusted[order] = np.minimum(stepped, 1.0)
    elif method == "bonferroni":
        adjusted = np.minimum(p * m, 1.0)
    elif method == "fdr_bh":
        adjusted = sps.false_discovery_control(p, method="bh")
    else:
        adjusted = p
    for i, value in zip(present, adjusted, strict=True):
        out[i] = float(value)
    return out
