"""Projection of query points onto a dataset of real trajectories.

A generator proposes points in the representation space; a study can only
show trajectories it has, so each point is replaced by its nearest dataset
item (Euclidean, in feature space). Two points may share a nearest item; the
reference code then showed the same trajectory twice. Here the pairs are
assigned greedily by increasing distance, so each point gets its nearest
item that no closer point has already taken, and the k items are distinct.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from ._validation import IntArray, check_features


def project_to_dataset(query: ArrayLike, features: ArrayLike) -> IntArray:
    """k distinct row indices of ``features`` nearest to the rows of ``query``.

    >>> import numpy as np
    >>> feats = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    >>> project_to_dataset([[0.1, 0.0], [0.2, 0.0]], feats).tolist()  # both nearest to row 0
    [0, 1]
    """
    f = check_features(features)
    q = np.asarray(query, dtype=np.float64)
    if q.ndim != 2 or q.shape[1] != f.shape[1]:
        raise ValueError(
            f"query must have shape (k, {f.shape[1]}) to match the dataset's features, "
            f"got {q.shape}"
        )
    if not np.all(np.isfinite(q)):
        raise ValueError("query contains NaN or infinite values")
    k = q.shape[0]
    if f.shape[0] < k:
        raise ValueError(f"the dataset has {f.shape[0]} items, fewer than the {k} a query needs")
    d2 = (
        np.einsum("ij,ij->i", q, q)[:, None]
        - 2.0 * (q @ f.T)
        + np.einsum("ij,ij->i", f, f)[None, :]
    )
    # Only each row's k nearest items can ever be assigned to it.
    n_cand = min(k, f.shape[0])
    cand = np.argpartition(d2, n_cand - 1, axis=1)[:, :n_cand]
    rows = np.repeat(np.arange(k), n_cand)
    items = cand.ravel()
    dist = d2[rows, items]
    order = np.lexsort((items, rows, dist))  # by distance, ties broken deterministically
    chosen = np.full(k, -1, dtype=np.intp)
    used: set[int] = set()
    for p in order:
        row, item = int(rows[p]), int(items[p])
        if chosen[row] < 0 and item not in used:
            chosen[row] = item
            used.add(item)
    assert np.all(chosen >= 0), "k candidates per row always suffice for k rows"
    return chosen
