"""The clip service: render-on-first-request video clips with a content-addressed cache.

The study server asks :meth:`ClipService.clip_path` for the file of a
(domain, variant, trajectory id) and serves it; after creating a query it
calls :meth:`ClipService.prefetch` with the query's k trajectory ids so the
clips are rendered in the background, usually before the participant clicks.

- Rendering happens in a small pool of worker processes (``spawn``ed, each
  with its own headless GL context); this process never imports MuJoCo.
- A clip's file name is the SHA-256 of everything that determines its pixels
  (renderer version, domain, variant, the trajectory's joint states, the
  render settings), so a rebuilt domain or changed settings can never be
  served a stale clip, and identical clips are rendered once.
- Concurrent requests for the same clip share one render (in-process, a
  table of in-flight futures; across processes, an exclusive lock file).
- Renders wait in a priority queue and at most ``jobs`` run at a time, so a
  clip someone is waiting for (priority 0) goes ahead of a query's prefetch
  (1), which goes ahead of background work (2); within a priority, first
  come first served. Asking again for a queued clip at a higher priority
  moves it up.
- Below all of these, :meth:`ClipService.prerender` fills the cache with a
  study's clips at idle priority (3): an idle render starts only when no
  other render is queued, and idle renders never hold every worker (one
  stays free while ``jobs`` > 1), so a query's clips asked for meanwhile
  start at once instead of waiting behind a domain's thousands of renders.
  The backlog is taken round-robin over what was asked for (each domain and
  variant in turn) and holds no render until one starts.
- An id that is not in the domain raises :class:`KeyError` (the server's
  404); ids are never used as file-system paths.
- What draws a domain's clips is the plug-in its file names
  (``metadata["clip_renderer"]``, else the file's name; see
  :mod:`preflab.domains.plugins`): JACO, Blossom, an imported MuJoCo model,
  Lunar Lander or a lab's own renderer, all found the same way.
"""

from __future__ import annotations

import hashlib
import heapq
import itertools
import json
import os
import re
import threading
from collections import deque
from collections.abc import Callable, Iterable
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from preflab.domains import plugins as domain_plugins
from preflab_robots import RENDERER_VERSION
from preflab_robots import domain as domain_file
from preflab_robots.render import RenderSettings

_ID = re.compile(r"^[0-9]{1,9}$")
# Priorities of a render: lower goes first.
WAITING, LIVE, BACKGROUND, IDLE = 0, 1, 2, 3
_NAME = re.compile(r"^[a-z0-9][a-z0-9_-]{0,63}$")


@dataclass
class ClipStats:
    """Counters of what the service did (read by tests and the benchmark)."""

    cache_hits: int = 0
    renders_submitted: int = 0
    renders_finished: int = 0
    renders_failed: int = 0
    prerenders_started: int = 0


@dataclass
class _Render:
    """A render asked for: queued (``started`` false) or running in the pool."""

    domain: str
    variant: str
    item: dict[str, np.ndarray]
    loaded: _Loaded
    priority: int
    future: Future[dict[str, float]]
    order: int  # when it was first asked for: its place among renders of one priority
    started: bool = False
    idle: bool = False  # started from the pre-render backlog


@dataclass(frozen=True)
class _Loaded:
    arrays: dict[str, np.ndarray]  # the per-item arrays the clips are drawn from
    n_items: int
    variants: tuple[str, ...]
    stamp: tuple[float, int]  # mtime and size of the file it was read from
    renderer: str  # the plug-in's "module:function" clip-source factory
    clip_arrays: tuple[str, ...]
    metadata: dict[str, Any]
    folder: str


@dataclass
class _Backlog:
    """Clips of one domain and variant still to pre-render (uncached when asked for)."""

    domain: str
    variant: str
    loaded: _Loaded
    jobs: deque[tuple[Path, dict[str, np.ndarray]]]


class ClipService:
    """Renders and caches clips; see the module docstring.

    >>> service = ClipService(cache_dir="var/clips", domains_dir="var/domains")  # doctest: +SKIP
    >>> service.prefetch("blossom-gesture", "happy", [3, 14, 159])  # doctest: +SKIP
    >>> service.clip_path("blossom-gesture", "happy", 14)  # doctest: +SKIP
    PosixPath('var/clips/blossom-gesture/3f1c...e2.mp4')
    """

    def __init__(
        self,
        *,
        cache_dir: Path | str,
        domains_dir: Path | str,
        jobs: int = 2,
        settings: RenderSettings | None = None,
        render_job: Callable[..., dict[str, float]] | None = None,
        idle_workers: bool = True,
    ) -> None:
        """``render_job`` replaces the function a worker runs per clip (a module-level
        function with ``_render_job``'s arguments; tests of the queue's order pass one that
        writes a placeholder file at once), and ``idle_workers=False`` keeps the workers at
        normal priority (a test beside a busy job must not starve)."""
        if jobs < 1:
            raise ValueError(f"jobs must be at least 1, not {jobs}")
        self.cache_dir = Path(cache_dir)
        self.domains_dir = Path(domains_dir)
        self.jobs = jobs
        self.settings = settings or RenderSettings()
        self._render_job = render_job or _render_job
        self._idle_workers = idle_workers
        self.stats = ClipStats()
        self._lock = threading.Lock()
        self._inflight: dict[Path, _Render] = {}
        self._queue: list[tuple[int, int, Path]] = []  # heap of (priority, order, path)
        self._order = itertools.count()
        self._running = 0
        self._running_idle = 0
        self._backlog: deque[_Backlog] = deque()
        self._domains: dict[str, _Loaded] = {}
        self._plugins: dict[str, domain_plugins.DomainPlugin] | None = None
        self._pool: ProcessPoolExecutor | None = None
        self._closed = False

    # -- lookup -------------------------------------------------------------

    def _domain(self, name: str) -> _Loaded:
        if not isinstance(name, str) or not _NAME.match(name):
            raise KeyError(f"no clips for domain {name!r}")
        path = domain_file.path_for(self.domains_dir, name)
        try:
            stat = path.stat()
        except FileNotFoundError:
            raise KeyError(f"domain {name!r} is not built in {self.domains_dir}") from None
        stamp = (stat.st_mtime, stat.st_size)
        with self._lock:
            loaded = self._domains.get(name)
        if loaded is None or loaded.stamp != stamp:
            domain = domain_file.read(path)
            meta = domain.metadata
            if not meta.get("has_clips") or meta.get("media") is not None:
                raise KeyError(f"domain {name!r} has no clips to render")
            if self._plugins is None:
                self._plugins = domain_plugins.discover()
            plugin = domain_plugins.clip_plugin(self._plugins, meta)
            arrays = {}
            for key in plugin.clip_arrays:
                array = {
                    "trajectories": domain.trajectories,
                    "parameters": domain.parameters,
                }.get(key, domain.extras.get(key))
                if array is None:
                    raise KeyError(f"domain {name!r} lacks {key!r}, which its clips are drawn from")
                arrays[key] = array
            assert plugin.clip_renderer is not None
            loaded = _Loaded(
                arrays=arrays,
                n_items=domain.n_items,
                variants=tuple(domain.variants),
                stamp=stamp,
                renderer=plugin.clip_renderer,
                clip_arrays=plugin.clip_arrays,
                metadata=meta,
                folder=str(path.parent),
            )
            with self._lock:
                self._domains[name] = loaded
        return loaded

    @staticmethod
    def _index(trajectory_id: int | str, n: int) -> int:
        if isinstance(trajectory_id, bool):
            raise KeyError(f"trajectory id {trajectory_id!r} is not an integer")
        numeric = isinstance(trajectory_id, (int, np.integer))
        if numeric or (isinstance(trajectory_id, str) and _ID.match(trajectory_id)):
            index = int(trajectory_id)
        else:
            raise KeyError(f"trajectory id {trajectory_id!r} is not a non-negative integer")
        if not 0 <= index < n:
            raise KeyError(f"trajectory id {index} is outside 0..{n - 1}")
        return index

    def _job(
        self, domain: str, variant: str, trajectory_id: int | str
    ) -> tuple[Path, dict[str, np.ndarray], _Loaded]:
        loaded = self._domain(domain)
        # A domain without variants draws every item the same whatever the task label.
        if loaded.variants and variant not in loaded.variants:
            raise KeyError(f"domain {domain!r} has no variant {variant!r}")
        index = self._index(trajectory_id, loaded.n_items)
        # np.array keeps a 0-d row 0-d (np.ascontiguousarray would make it 1-d).
        item = {key: np.array(a[index], order="C") for key, a in loaded.arrays.items()}
        return self._path(domain, variant, item, loaded), item, loaded

    def _path(
        self, domain: str, variant: str, item: dict[str, np.ndarray], loaded: _Loaded
    ) -> Path:
        key: dict[str, Any] = {
            "renderer": RENDERER_VERSION,
            "domain": domain,
            # Without variants the clip is the same whatever the task label it is asked under.
            "variant": variant if loaded.variants else "",
            "settings": self.settings.as_dict(),
        }
        if loaded.clip_arrays == ("trajectories",):
            # The robots' key as it has always been, so their cached clips stay valid.
            trajectory = np.ascontiguousarray(item["trajectories"], dtype=np.float64)
            key["states"] = hashlib.sha256(trajectory.tobytes()).hexdigest()
            key["shape"] = list(trajectory.shape)
        else:
            key["items"] = {
                name: [hashlib.sha256(a.tobytes()).hexdigest(), a.dtype.str, list(a.shape)]
                for name, a in sorted(item.items())
            }
        model = (loaded.metadata.get("mjcf") or {}).get("sha256")
        if model:
            key["model"] = model  # a re-imported model re-renders
        digest = hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()
        return self.cache_dir / domain / f"{digest}.mp4"

    # -- rendering ----------------------------------------------------------

    def _executor(self) -> ProcessPoolExecutor:
        if self._closed:
            raise RuntimeError("the clip service is closed")
        if self._pool is None:
            import multiprocessing

            # spawn, not fork: the server is multi-threaded, and each worker must
            # pick its GL back end before importing MuJoCo.
            self._pool = ProcessPoolExecutor(
                max_workers=self.jobs,
                mp_context=multiprocessing.get_context("spawn"),
                initializer=_worker_init,
                initargs=(worker_threads(self.jobs, os.cpu_count() or 1), self._idle_workers),
            )
        return self._pool

    def _submit(
        self,
        domain: str,
        variant: str,
        path: Path,
        item: dict[str, np.ndarray],
        loaded: _Loaded,
        priority: int,
    ) -> Future[dict[str, float]]:
        """The render of ``path``, queued if needed. Call with the lock held."""
        render = self._inflight.get(path)
        if render is not None:
            if not render.started and priority < render.priority:
                # Moved up, it keeps its place in line: among the clips someone waits
                # for, those of the query that was asked for first go first (a browser
                # asking for its clips later does not send them behind newer queries').
                render.priority = priority
                heapq.heappush(self._queue, (priority, render.order, path))
            return render.future
        self._executor()  # refuses work once closed
        render = _Render(domain, variant, item, loaded, priority, Future(), next(self._order))
        self._inflight[path] = render
        self.stats.renders_submitted += 1
        heapq.heappush(self._queue, (priority, render.order, path))
        self._start_next()
        return render.future

    def _start_next(self) -> None:
        """Hand queued renders to the pool, best priority first, up to ``jobs`` at once;
        then, with workers to spare, pre-renders from the backlog. Call with the lock held."""
        while self._running < self.jobs and self._queue:
            priority, _, path = heapq.heappop(self._queue)
            render = self._inflight.get(path)
            if render is None or render.started or render.priority != priority:
                continue  # an entry left behind when the render moved up
            self._launch(path, render)
        # One worker stays free for the clips of a query (unless there is only one).
        idle_cap = max(1, self.jobs - 1)
        while (
            self._backlog
            and not self._queue
            and self._running < self.jobs
            and self._running_idle < idle_cap
        ):
            backlog = self._backlog.popleft()
            path, item = backlog.jobs.popleft()
            if backlog.jobs:
                self._backlog.append(backlog)  # round-robin over domains and variants
            if path in self._inflight or path.is_file():
                continue
            render = _Render(
                backlog.domain,
                backlog.variant,
                item,
                backlog.loaded,
                IDLE,
                Future(),
                next(self._order),
                idle=True,
            )
            self._inflight[path] = render
            self.stats.prerenders_started += 1
            self._running_idle += 1
            self._launch(path, render)

    def _launch(self, path: Path, render: _Render) -> None:
        """Start ``render`` in the pool. Call with the lock held."""
        args = (
            self._render_job,
            render.domain,
            render.variant,
            render.item,
            self.settings.as_dict(),
            str(path),
            render.loaded.renderer,
            render.loaded.metadata,
            render.loaded.folder,
        )
        try:
            job = self._executor().submit(*args)
        except BrokenProcessPool:
            # A worker died (e.g. the GL driver crashed); start a fresh pool once.
            self._pool = None
            job = self._executor().submit(*args)
        render.started = True
        self._running += 1
        job.add_done_callback(lambda f, p=path: self._finished(p, f))

    def _finished(self, path: Path, job: Future[Any]) -> None:
        with self._lock:
            self._running -= 1
            render = self._inflight.pop(path, None)
            if render is not None and render.idle:
                self._running_idle -= 1
            failed = job.cancelled() or job.exception() is not None
            if failed:
                self.stats.renders_failed += 1
                if isinstance(job.exception(), BrokenProcessPool):
                    self._pool = None
            else:
                self.stats.renders_finished += 1
            if not self._closed:
                self._start_next()
        if render is None or render.future.done():
            return
        # Outside the lock: waiting callers' callbacks run here.
        if job.cancelled():
            render.future.cancel()
        elif job.exception() is not None:
            render.future.set_exception(job.exception())  # type: ignore[arg-type]
        else:
            render.future.set_result(job.result())

    def clip_path(self, domain: str, variant: str, trajectory_id: int | str) -> Path:
        """The clip's file, rendering it first if it is not cached (blocks until it exists).

        Raises :class:`KeyError` for an unknown domain, variant or trajectory id.
        """
        path, pending = self.render_clip(domain, variant, trajectory_id)
        if pending is not None:
            pending.result()
        return path

    def render_clip(
        self, domain: str, variant: str, trajectory_id: int | str, *, priority: int = WAITING
    ) -> tuple[Path, Future[dict[str, float]] | None]:
        """The clip's file and, when it is not cached yet, its render (queued if needed).

        Returns at once; the file exists when the render has finished. Raises
        :class:`KeyError` for an unknown domain, variant or trajectory id.
        """
        path, item, loaded = self._job(domain, variant, trajectory_id)
        if path.is_file():
            with self._lock:
                self.stats.cache_hits += 1
            return path, None
        with self._lock:
            if path.is_file():  # finished while we waited for the lock
                self.stats.cache_hits += 1
                return path, None
            return path, self._submit(domain, variant, path, item, loaded, priority)

    def cached_clip(self, domain: str, variant: str, trajectory_id: int | str) -> Path | None:
        """The clip's file if it is rendered already, else None; never renders.

        Raises :class:`KeyError` for an unknown domain, variant or trajectory id.
        """
        path = self._job(domain, variant, trajectory_id)[0]
        return path if path.is_file() else None

    def prefetch(
        self, domain: str, variant: str, trajectory_ids: Any, *, priority: int = LIVE
    ) -> None:
        """Queue the clips for rendering and return at once.

        Every id is checked first, so a bad one (KeyError) queues nothing.
        """
        jobs = [self._job(domain, variant, t) for t in trajectory_ids]
        with self._lock:
            for path, item, loaded in jobs:
                if not path.is_file():
                    self._submit(domain, variant, path, item, loaded, priority)

    def prerender(self, domain: str, variant: str, trajectory_ids: Iterable[int | str]) -> int:
        """Render these clips at idle priority, in this order, while nothing else waits.

        Returns how many were not cached (and are now in the backlog). Every
        id is checked first, so a bad one (KeyError) queues nothing.
        """
        jobs: deque[tuple[Path, dict[str, np.ndarray]]] = deque()
        loaded = None
        for t in list(trajectory_ids):
            path, item, loaded = self._job(domain, variant, t)
            if not path.is_file():
                jobs.append((path, item))
        queued = len(jobs)
        if queued:
            assert loaded is not None
            with self._lock:
                self._executor()  # refuses work once closed
                self._backlog.append(_Backlog(domain, variant, loaded, jobs))
                self._start_next()
        return queued

    def prerender_pending(self) -> int:
        """How many clips the pre-render backlog still holds (some may have been cached since)."""
        with self._lock:
            return sum(len(b.jobs) for b in self._backlog)

    def close(self) -> None:
        """Stop the worker processes (queued renders are dropped, running ones finish)."""
        with self._lock:
            self._closed = True
            self._backlog.clear()
            pool, self._pool = self._pool, None
            queued = [path for path, render in self._inflight.items() if not render.started]
            dropped = [self._inflight.pop(path).future for path in queued]
            self._queue.clear()
        for future in dropped:
            future.cancel()
        if pool is not None:
            pool.shutdown(wait=True, cancel_futures=True)

    def __enter__(self) -> ClipService:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# -- worker side ------------------------------------------------------------

# Clip sources of this worker, by (factory, domain, metadata): scenes and GL contexts are kept.
_sources: dict[tuple[str, str, str], Any] = {}


def lower_priority() -> str:
    """Make this process (and the threads and children it starts) yield the CPU to the server.

    Rendering is background work a study can wait for; a ranking round trip
    is not. SCHED_IDLE runs a process only on CPU time nothing else wants (on
    a 2-core machine, nice 10 still let the render threads delay rankings);
    where it is unavailable, nice 10. MuJoCo's GL threads and ffmpeg inherit
    it. Returns which one took effect.
    """
    import os

    if hasattr(os, "sched_setscheduler") and hasattr(os, "SCHED_IDLE"):
        try:
            os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))
            return "SCHED_IDLE"
        except OSError:
            pass
    if hasattr(os, "nice"):
        os.nice(10)
        return "nice 10"
    return "unchanged"


def worker_threads(jobs: int, cores: int) -> int:
    """Threads each of ``jobs`` render workers may add beside its own on ``cores`` cores.

    The pool runs one clip per worker, so with as many workers as cores every
    core is already drawing a clip; then llvmpipe's rasterizer threads and
    x264's frame threads only add hand-offs (on 2 cores with 2 workers, about
    6% fewer clips a second; ``benchmarks/render.py --throughput``). With cores
    to spare they shorten each clip.
    """
    return max(0, cores // max(1, jobs) - 1)


def _worker_init(threads: int, idle: bool = True) -> None:
    from preflab_robots.gl import configure_headless_gl
    from preflab_robots.render import ENCODER_THREADS

    if idle:
        lower_priority()
    # Before the GL context exists (llvmpipe reads it once); an explicit setting wins.
    # 0 rasterizer threads: the worker's own thread draws.
    os.environ.setdefault("LP_NUM_THREADS", str(threads))
    os.environ.setdefault(ENCODER_THREADS, str(threads + 1))
    configure_headless_gl()


def _render_job(
    domain: str,
    variant: str,
    item: dict[str, np.ndarray],
    settings: dict[str, Any],
    path: str,
    renderer: str,
    metadata: dict[str, Any],
    folder: str,
) -> dict[str, float]:
    """Render one clip in a worker; a lock file makes concurrent processes render it once."""
    import fcntl
    import time

    from preflab_robots.render import RenderTiming, encode_mp4

    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    with open(target.with_name(f".{target.name}.lock"), "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if target.is_file():
            return {"cached": 1.0}
        started = time.perf_counter()
        key = (renderer, domain, json.dumps(metadata, sort_keys=True))
        source = _sources.get(key)
        if source is None:
            factory = domain_plugins.load_clip_renderer(
                domain_plugins.DomainPlugin(name=domain, clip_renderer=renderer)
            )
            source = _sources[key] = factory(metadata, Path(folder))
        render_settings = RenderSettings(**settings)
        timing = RenderTiming()
        frames = source.frames(variant, item, render_settings)
        timing.setup_s = time.perf_counter() - started
        encode_mp4(frames, target, settings=render_settings, timing=timing)
    return {
        "frames": float(timing.frames),
        "render_s": timing.render_s,
        "encode_s": timing.encode_s,
        "setup_s": timing.setup_s,
    }
