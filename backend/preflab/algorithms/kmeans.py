"""k-means (Lloyd 1982) with greedy k-means++ seeding, numpy only.

CMA-ES-IG clusters a few hundred samples into k groups on every query, so this
is a small, allocation-light implementation: deterministic under the caller's
generator, and as good as scikit-learn's KMeans in inertia (a test checks).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ._validation import FloatArray, IntArray


@dataclass(frozen=True)
class KMeansResult:
    centroids: FloatArray  # (k, d)
    labels: IntArray  # (n,)
    inertia: float  # sum of squared distances to the assigned centroid
    n_iter: int


def _squared_distances(x: FloatArray, x_sq: FloatArray, centres: FloatArray) -> FloatArray:
    d2 = x_sq[:, None] - 2.0 * (x @ centres.T) + np.einsum("ij,ij->i", centres, centres)[None, :]
    return np.asarray(np.maximum(d2, 0.0), dtype=np.float64)


def kmeans_plusplus(x: FloatArray, k: int, rng: np.random.Generator) -> FloatArray:
    """Greedy k-means++ (Arthur & Vassilvitskii 2007): 2 + log k candidates per centre."""
    n = x.shape[0]
    n_trials = 2 + int(math.log(k))
    x_sq = np.einsum("ij,ij->i", x, x)
    centres = np.empty((k, x.shape[1]))
    centres[0] = x[rng.integers(n)]
    closest = _squared_distances(x, x_sq, centres[:1])[:, 0]
    for c in range(1, k):
        total = closest.sum()
        if total <= 0.0:  # every point coincides with a centre already
            centres[c:] = x[rng.integers(n, size=k - c)]
            break
        cumulative = np.cumsum(closest)
        candidates = np.searchsorted(cumulative, rng.random(n_trials) * total)
        candidates = np.minimum(candidates, n - 1)
        cand_d2 = _squared_distances(x, x_sq, x[candidates])  # (n, trials)
        new_closest = np.minimum(closest[:, None], cand_d2)
        best = int(np.argmin(new_closest.sum(axis=0)))
        centres[c] = x[candidates[best]]
        closest = new_closest[:, best]
    return centres


def kmeans(
    x: FloatArray,
    k: int,
    rng: np.random.Generator,
    *,
    max_iter: int = 100,
    tol: float = 1e-8,
) -> KMeansResult:
    """Cluster the rows of ``x`` into ``k`` groups; returns centroids, labels, inertia."""
    if x.ndim != 2 or x.shape[0] < k:
        raise ValueError(f"k-means needs at least k={k} points, got array of shape {x.shape}")
    x_sq = np.einsum("ij,ij->i", x, x)
    centres = kmeans_plusplus(x, k, rng)
    labels = np.zeros(x.shape[0], dtype=np.intp)
    n_iter = 0
    for n_iter in range(1, max_iter + 1):  # noqa: B007 (n_iter is reported)
        d2 = _squared_distances(x, x_sq, centres)
        labels = np.argmin(d2, axis=1)
        counts = np.bincount(labels, minlength=k)
        sums = np.zeros_like(centres)
        np.add.at(sums, labels, x)
        new = centres.copy()
        filled = counts > 0
        new[filled] = sums[filled] / counts[filled, None]
        if not np.all(filled):
            # An empty cluster takes the point farthest from its centre, so k stay distinct.
            far = np.argsort(-d2[np.arange(x.shape[0]), labels])
            new[~filled] = x[far[: int(np.sum(~filled))]]
        shift = float(np.sum((new - centres) ** 2))
        centres = new
        if shift <= tol:
            break
    d2 = _squared_distances(x, x_sq, centres)
    labels = np.argmin(d2, axis=1)
    inertia = float(d2[np.arange(x.shape[0]), labels].sum())
    return KMeansResult(centroids=centres, labels=labels, inertia=inertia, n_iter=n_iter)
