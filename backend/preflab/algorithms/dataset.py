"""Projection of query points onto a dataset of real trajectories.

A generator proposes points in the representation space; a study can only
show trajectories it has, so each point is replaced by its nearest dataset
item (Euclidean, in feature space). Two points may share a nearest item; the
reference code then showed the same trajectory twice. Here the pairs are
assigned greedily by increasing distance, so each point gets its nearest
item that no closer point has already taken, and the k items are distinct.

With ``avoid`` (the item sets a trial has already shown) a query is never
one of them: when the nearest items form a set already shown, the single
substitution (one point, one other item) that adds the least distance and
gives a new set is made instead. Without it, a search distribution narrower
than the gaps between items maps every query onto the same few items and
the participant is shown the same set again and again (measured in
``benchmarks/late_rounds.py``).
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
from numpy.typing import ArrayLike

from ._validation import FloatArray, IntArray, check_features


def _squared_distances(q: FloatArray, f: FloatArray) -> FloatArray:
    d2 = (
        np.einsum("ij,ij->i", q, q)[:, None]
        - 2.0 * (q @ f.T)
        + np.einsum("ij,ij->i", f, f)[None, :]
    )
    return np.asarray(d2, dtype=np.float64)


def _nearest_distinct(d2: FloatArray, k: int) -> IntArray:
    # Only each row's k nearest items can ever be assigned to it.
    n_cand = min(k, d2.shape[1])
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


def _substitute(
    d2: FloatArray,
    chosen: IntArray,
    avoid: set[frozenset[int]],
    frozen: frozenset[int] = frozenset(),
) -> IntArray:
    """The cheapest single substitution of ``chosen`` whose item set is not in ``avoid``.

    Each row's k + |avoid| + 1 nearest items hold at least |avoid| + 1 items
    outside ``chosen``, so one row alone offers more new sets than there are
    sets to avoid: a substitution is always found when the dataset has that
    many items. In a smaller dataset that has shown every set within reach,
    ``chosen`` is returned as it is. Rows in ``frozen`` keep their item.
    """
    k, n = d2.shape
    m = min(n, k + len(avoid) + 1)
    cand = np.argpartition(d2, m - 1, axis=1)[:, :m]
    rows = np.repeat(np.arange(k), m)
    items = cand.ravel()
    added = d2[rows, items] - d2[rows, chosen[rows]]
    taken = set(chosen.tolist())
    for p in np.lexsort((items, rows, added)):
        row, item = int(rows[p]), int(items[p])
        if item in taken or row in frozen:
            continue
        trial = chosen.copy()
        trial[row] = item
        if frozenset(trial.tolist()) not in avoid:
            return trial
    return chosen


def project_to_dataset(
    query: ArrayLike, features: ArrayLike, *, avoid: Iterable[Iterable[int]] = ()
) -> IntArray:
    """k distinct row indices of ``features`` nearest to the rows of ``query``.

    ``avoid``: item sets (rows of ``features``) the result must not equal as a set.

    >>> import numpy as np
    >>> feats = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    >>> project_to_dataset([[0.1, 0.0], [0.2, 0.0]], feats).tolist()  # both nearest to row 0
    [0, 1]
    >>> project_to_dataset([[0.1, 0.0], [0.2, 0.0]], feats, avoid=[[0, 1]]).tolist()
    [0, 2]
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
    d2 = _squared_distances(q, f)
    chosen = _nearest_distinct(d2, k)
    shown = {frozenset(int(i) for i in s) for s in avoid}
    if shown and frozenset(chosen.tolist()) in shown:
        chosen = _substitute(d2, chosen, shown)
    return chosen


def renew_shown_set(
    query: ArrayLike,
    features: ArrayLike,
    chosen: ArrayLike,
    *,
    avoid: Iterable[Iterable[int]],
    keep: Iterable[int] = (),
) -> IntArray:
    """``chosen`` (distinct rows of ``features`` shown for the rows of ``query``), made new.

    When ``chosen`` is one of the ``avoid`` sets, the cheapest single
    substitution that gives a set not in ``avoid`` is made, as
    ``project_to_dataset`` does, but never in the query rows listed in ``keep``
    (items placed there on purpose, e.g. CMA-ES-IG's belief slots). Otherwise
    ``chosen`` is returned as it is.

    >>> import numpy as np
    >>> feats = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [2.0, 0.0]])
    >>> q = [[0.1, 0.0], [0.9, 0.0]]
    >>> renew_shown_set(q, feats, [0, 1], avoid=[[0, 1]]).tolist()  # cheapest: row 0 -> 2
    [2, 1]
    >>> renew_shown_set(q, feats, [0, 1], avoid=[[0, 1]], keep=[0]).tolist()  # row 1 -> 3
    [0, 3]
    """
    f = check_features(features)
    q = np.asarray(query, dtype=np.float64)
    rows = np.asarray(chosen, dtype=np.intp)
    if q.ndim != 2 or q.shape[1] != f.shape[1] or rows.shape != (q.shape[0],):
        raise ValueError(
            f"query must have shape (k, {f.shape[1]}) and chosen one row per query row, "
            f"got {q.shape} and {rows.shape}"
        )
    shown = {frozenset(int(i) for i in s) for s in avoid}
    if not shown or frozenset(rows.tolist()) not in shown:
        return rows
    return _substitute(_squared_distances(q, f), rows, shown, frozenset(int(i) for i in keep))
