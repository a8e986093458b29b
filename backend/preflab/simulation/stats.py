"""The paired tests behind the paper's hypotheses H3 (non-inferiority) and H4 (superiority).

Every algorithm meets the same simulated users, so the tests are paired over
users: the differences d_i = a_i - b_i of two algorithms' AUCs for user i.
Two effect sizes are given because the paper does not say which it used:
Cohen's d with the pooled standard deviation of the two samples, and d_z,
the mean difference over the standard deviation of the differences (the
effect size of the paired test; t = d_z sqrt(n)).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike


@dataclass(frozen=True)
class Comparison:
    """A paired comparison of algorithm ``first`` against ``second`` on one metric."""

    first: str
    second: str
    metric: str
    test: str  # "paired t (two-sided)" or "non-inferiority (one-sided, margin m)"
    diff: float  # mean of first - second
    t: float
    p: float
    cohen_d: float  # (mean_first - mean_second) / pooled SD
    d_z: float  # mean difference / SD of the differences
    n: int


def _paired(a: ArrayLike, b: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    x = np.asarray(a, dtype=np.float64)
    y = np.asarray(b, dtype=np.float64)
    if x.shape != y.shape or x.ndim != 1 or x.shape[0] < 2:
        raise ValueError(
            f"paired samples need equal 1-D shapes of at least 2, got {x.shape}, {y.shape}"
        )
    return x, y, x - y


def _t_statistic(distance: float, d: np.ndarray, n: int) -> float:
    """distance / SE(d); without spread, +-inf (or 0 for no distance), so p is 0 or 1."""
    se = float(d.std(ddof=1)) / math.sqrt(n)
    if se > 0:
        return distance / se
    return 0.0 if distance == 0 else math.copysign(math.inf, distance)


def _effects(x: np.ndarray, y: np.ndarray, d: np.ndarray) -> tuple[float, float]:
    pooled = math.sqrt((x.var(ddof=1) + y.var(ddof=1)) / 2.0)
    sd = float(d.std(ddof=1))
    cohen = float(d.mean() / pooled) if pooled > 0 else 0.0
    d_z = float(d.mean() / sd) if sd > 0 else 0.0
    return cohen, d_z


def paired_t_test(
    a: ArrayLike, b: ArrayLike, *, first: str = "", second: str = "", metric: str = ""
) -> Comparison:
    """Two-sided paired t-test of mean(a - b) = 0."""
    from scipy import stats

    x, y, d = _paired(a, b)
    n = d.shape[0]
    t = _t_statistic(float(d.mean()), d, n)
    p = float(2.0 * stats.t.sf(abs(t), n - 1))
    cohen, d_z = _effects(x, y, d)
    return Comparison(first, second, metric, "paired t (two-sided)", float(d.mean()), t, p,
                      cohen, d_z, n)  # fmt: skip


def non_inferiority_test(
    a: ArrayLike,
    b: ArrayLike,
    *,
    margin: float,
    higher_is_better: bool,
    first: str = "",
    second: str = "",
    metric: str = "",
) -> Comparison:
    """One-sided paired test that ``a`` is no worse than ``b`` by more than ``margin``.

    Higher is better: H0 mean(a - b) <= -margin against mean(a - b) > -margin.
    Lower is better: H0 mean(a - b) >= margin against mean(a - b) < margin.
    A small p rejects inferiority.
    """
    from scipy import stats

    if margin <= 0:
        raise ValueError(f"margin must be positive, got {margin}")
    x, y, d = _paired(a, b)
    n = d.shape[0]
    distance = float(d.mean() + margin if higher_is_better else margin - d.mean())
    t = _t_statistic(distance, d, n)
    p = float(stats.t.sf(t, n - 1))
    cohen, d_z = _effects(x, y, d)
    return Comparison(first, second, metric, f"non-inferiority (one-sided, margin {margin:g})",
                      float(d.mean()), t, p, cohen, d_z, n)  # fmt: skip
