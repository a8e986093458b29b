"""Input checks shared by the algorithms.

Every public entry point validates what a caller hands it and raises
``ValueError`` with a sentence a researcher can act on; internal
invariants use ``assert``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]


def check_dim(dim: int) -> int:
    if not isinstance(dim, int | np.integer) or isinstance(dim, bool) or dim < 1:
        raise ValueError(f"dim must be a positive integer, got {dim!r}")
    return int(dim)


def check_k(k: int) -> int:
    if not isinstance(k, int | np.integer) or isinstance(k, bool) or k < 2:
        raise ValueError(f"k (items per query) must be an integer >= 2, got {k!r}")
    return int(k)


def check_query(query: ArrayLike, dim: int, k: int | None = None) -> FloatArray:
    """Return ``query`` as a float array of shape (k, dim), or raise."""
    q = np.asarray(query, dtype=np.float64)
    if q.ndim != 2 or q.shape[1] != dim:
        raise ValueError(
            f"query must have shape (k, {dim}) (one row of {dim} features per item), "
            f"got shape {q.shape}"
        )
    if k is not None and q.shape[0] != k:
        raise ValueError(f"query must have {k} rows (one per item), got {q.shape[0]}")
    if q.shape[0] < 2:
        raise ValueError(f"a query needs at least 2 items, got {q.shape[0]}")
    if not np.all(np.isfinite(q)):
        raise ValueError("query features contain NaN or infinite values")
    return q


def check_ranking(ranking: Sequence[int] | ArrayLike, k: int) -> IntArray:
    """Return ``ranking`` (most preferred first) as an index array, or raise.

    A ranking must name every row of the query exactly once.
    """
    r = np.asarray(ranking)
    if r.ndim != 1 or r.shape[0] != k:
        raise ValueError(
            f"ranking must list all {k} query rows (most preferred first), got {r.tolist()!r}"
        )
    if r.size and not np.issubdtype(r.dtype, np.integer):
        if not np.all(np.equal(np.mod(r, 1), 0)):
            raise ValueError(f"ranking must contain integer row indices, got {r.tolist()!r}")
        r = r.astype(np.intp)
    if sorted(r.tolist()) != list(range(k)):
        raise ValueError(
            f"ranking must be a permutation of range({k}) (each query row exactly once), "
            f"got {r.tolist()!r}"
        )
    return r.astype(np.intp)


def check_features(features: ArrayLike, dim: int | None = None) -> FloatArray:
    """Return a dataset's feature matrix (n, d) as floats, or raise."""
    f = np.asarray(features, dtype=np.float64)
    if f.ndim != 2:
        raise ValueError(f"features must be a 2-D array (n items, d), got shape {f.shape}")
    if dim is not None and f.shape[1] != dim:
        raise ValueError(f"features must have {dim} columns, got {f.shape[1]}")
    if f.shape[0] == 0:
        raise ValueError("features must contain at least one item")
    if not np.all(np.isfinite(f)):
        raise ValueError("features contain NaN or infinite values")
    return f


def check_bounds(bounds: tuple[float, float]) -> tuple[float, float]:
    try:
        low, high = (float(b) for b in bounds)
    except (TypeError, ValueError):
        raise ValueError(f"bounds must be a pair (low, high), got {bounds!r}") from None
    if not (np.isfinite(low) and np.isfinite(high) and low < high):
        raise ValueError(f"bounds must be finite with low < high, got {bounds!r}")
    return low, high


def check_positive(name: str, value: float) -> float:
    v = float(value)
    if not np.isfinite(v) or v <= 0:
        raise ValueError(f"{name} must be a positive number, got {value!r}")
    return v
