"""Where a sweep's simulated users run: this process, a local process pool, or a Dask cluster.

Every task (one algorithm, dimension and user) is seeded from the experiment
seed, the dimension and the user alone, shares nothing with other tasks and
runs with single-threaded BLAS, so its curves are bit-identical whichever
process or machine runs it, provided the software versions agree (checked
for a cluster) and the machines use the same numerical kernels (the same
CPU family; OpenBLAS picks its kernels by CPU).

The cluster engine is Dask's ``distributed`` (an optional extra,
``pip install 'preflab[cluster]'``): a scheduler is one address
(``tcp://host:8786``) that ``dask scheduler`` / ``dask worker``, SLURM or PBS
through dask-jobqueue, or Kubernetes provide; it is pure Python and a few
megabytes, and a local cluster starts in about a second.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator, Sequence
from typing import Any

from .experiment import ExperimentConfig, Task, UserRun, run_user

Progress = Callable[[Iterator[UserRun], int], Iterator[UserRun]]

_tuned = False


def _tune_once() -> None:
    global _tuned
    if not _tuned:
        from preflab._runtime import tune_process

        tune_process()
        _tuned = True


def run_task(config: ExperimentConfig, task: Task) -> UserRun:
    """One simulated user under one algorithm, in whatever process runs it."""
    _tune_once()
    return run_user(config, *task)


def _pool_task(args: tuple[ExperimentConfig, Task]) -> UserRun:
    return run_task(*args)


def software_versions() -> dict[str, str]:
    """The versions that decide a run's numbers (compared between client and cluster workers)."""
    import numpy
    import scipy

    import preflab

    return {
        "preflab": preflab.__version__,
        "numpy": numpy.__version__,
        "scipy": scipy.__version__,
    }


def map_runs(
    config: ExperimentConfig,
    work: Sequence[Task],
    *,
    jobs: int = 1,
    cluster: str | None = None,
    progress: Progress | None = None,
) -> list[UserRun]:
    """Run every task; the order of the returned runs is the order they finished in."""
    results: Iterable[UserRun]
    if cluster is not None:
        return _on_cluster(config, work, cluster, progress)
    if jobs <= 1:
        results = (run_task(config, t) for t in work)
        return list(progress(iter(results), len(work)) if progress else results)
    import multiprocessing

    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(jobs) as pool:
        results = pool.imap_unordered(_pool_task, [(config, t) for t in work], chunksize=1)
        return list(progress(iter(results), len(work)) if progress else results)


def _on_cluster(
    config: ExperimentConfig, work: Sequence[Task], address: str, progress: Progress | None
) -> list[UserRun]:
    import importlib

    try:
        # Typed as Any: the package is an optional extra and ships no type hints.
        distributed: Any = importlib.import_module("distributed")
    except ImportError:
        raise ValueError(
            "--cluster needs Dask's distributed package: pip install 'preflab[cluster]'"
        ) from None
    try:
        client = distributed.Client(address, timeout="20s")
    except (OSError, TimeoutError, ValueError) as exc:
        raise ValueError(f"could not reach the Dask scheduler at {address!r}: {exc}") from None
    with client:
        client.wait_for_workers(1, timeout=60)
        ours = software_versions()
        theirs: dict[str, Any] = client.run(software_versions)
        differing = {w: v for w, v in theirs.items() if v != ours}
        if differing:
            worker, versions = next(iter(differing.items()))
            raise ValueError(
                f"cluster worker {worker} runs {versions}, this client {ours}: results would "
                "not be reproducible; install the same versions on every worker"
            )
        shared = client.scatter(config, broadcast=True)
        futures = client.map(run_task, [shared] * len(work), list(work), pure=False)
        results: Iterator[UserRun] = (f.result() for f in distributed.as_completed(futures))
        return list(progress(results, len(work)) if progress else results)
