"""Process-wide tuning applied by PrefLab's entry points (never at import time)."""

from __future__ import annotations

import ctypes
import ctypes.util
import sys

# glibc's mallopt parameters (malloc.h).
_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3


def tune_allocator(threshold_bytes: int = 256 * 1024 * 1024) -> bool:
    """Keep numpy's multi-megabyte temporaries on the heap instead of fresh mmaps.

    By default glibc maps every allocation above 128 KiB freshly and unmaps it on
    free, so each array temporary of the Infogain gradient costs page faults:
    measured on a 2-core machine, a d = 32 Infogain query took 282 ms with half of
    it in the kernel, 145 ms with this setting. Returns whether it took effect.
    """
    if not sys.platform.startswith("linux"):
        return False
    name = ctypes.util.find_library("c")
    if name is None:
        return False
    try:
        libc = ctypes.CDLL(name)
        ok_mmap = libc.mallopt(_M_MMAP_THRESHOLD, threshold_bytes)
        ok_trim = libc.mallopt(_M_TRIM_THRESHOLD, 2 * threshold_bytes)
    except (OSError, AttributeError):
        return False
    return bool(ok_mmap and ok_trim)


def limit_blas_threads(n: int = 1) -> None:
    """Run BLAS single-threaded: PrefLab's matrices are small and its parallelism is elsewhere.

    The server answers participants from a thread pool and the simulation from
    worker processes; a multi-threaded BLAS under each of them oversubscribes the
    cores, and its spinning threads then slow every call down. Measured on a busy
    2-core machine (load average 5): a d = 32 Infogain query took 350-440 ms with
    the default BLAS threads and 93 ms with one.
    """
    # threadpoolctl limits the BLAS libraries loaded so far; SciPy bundles its own
    # OpenBLAS, which Infogain's L-BFGS-B uses, so it is loaded first. Left
    # multi-threaded, it made each L-BFGS-B iteration 20 times slower (0.4 vs 8.8 ms).
    import scipy.linalg  # noqa: F401
    from threadpoolctl import threadpool_limits

    threadpool_limits(n, user_api="blas")


def tune_process() -> None:
    """Everything PrefLab's entry points apply before doing numerical work."""
    tune_allocator()
    limit_blas_threads()
