"""The clip service: render once, cache by content, refuse unknown ids, stay MuJoCo-free.

Real MuJoCo renders where the render itself is the point (one clip rendered once
for eight askers, the render workers' idle priority, a cached JACO clip, the
prerender command); the queue's order and bookkeeping with ``fake_render``'s
stand-in job at normal priority, so they show in seconds on a busy machine.
"""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from concurrent.futures import Future
from pathlib import Path

import pytest

from preflab_robots.clips import ClipService
from preflab_robots.render import RenderSettings


def _render_noting_when_done(
    s: ClipService, variant: str, trajectory_id: int, priority: int, finished: list[int]
) -> Future:
    """Ask for a clip that is not cached; its id goes into ``finished`` when it is rendered."""
    _, future = s.render_clip("blossom-gesture", variant, trajectory_id, priority=priority)
    assert future is not None
    future.add_done_callback(lambda _: finished.append(trajectory_id))
    return future


@pytest.fixture
def service(domains_dir: Path, tmp_path: Path) -> ClipService:
    with ClipService(cache_dir=tmp_path / "clips", domains_dir=domains_dir, jobs=2) as s:
        yield s


def _queue(domains_dir: Path, cache_dir: Path, jobs: int) -> ClipService:
    """A clip service whose workers run the stand-in render job (fake_render)."""
    from fake_render import fake_render_job

    return ClipService(
        cache_dir=cache_dir,
        domains_dir=domains_dir,
        jobs=jobs,
        render_job=fake_render_job,
        idle_workers=False,
    )


def test_concurrent_requests_render_a_clip_once(service: ClipService) -> None:
    results: list[Path] = []
    errors: list[BaseException] = []

    def ask() -> None:
        try:
            results.append(service.clip_path("blossom-gesture", "happy", 3))
        except BaseException as error:  # pragma: no cover - reported below
            errors.append(error)

    threads = [threading.Thread(target=ask) for _ in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=120)
    assert not errors
    assert len(results) == 8 and len(set(results)) == 1
    assert results[0].is_file() and results[0].stat().st_size > 1000
    assert service.stats.renders_submitted == 1
    assert service.stats.renders_finished == 1


@pytest.mark.skipif(not hasattr(os, "SCHED_IDLE"), reason="SCHED_IDLE is Linux-only")
def test_render_workers_yield_the_cpu_to_the_server(service: ClipService) -> None:
    # Rendering runs only on CPU time the server does not want (see lower_priority).
    path, pending = service.render_clip("blossom-gesture", "happy", 4)
    assert pending is not None
    pending.result(timeout=120)
    assert path.is_file()
    workers = list(service._pool._processes)  # type: ignore[union-attr]
    assert workers
    for pid in workers:
        assert os.sched_getscheduler(pid) == os.SCHED_IDLE
    assert os.sched_getscheduler(0) != os.SCHED_IDLE  # the server's own process is untouched
    again, none = service.render_clip("blossom-gesture", "happy", 4)
    assert again == path and none is None  # rendered: nothing to wait for


def test_a_cached_clip_is_served_without_rendering(service: ClipService) -> None:
    first = service.clip_path("jaco-handover", "cup", 2)
    mtime = first.stat().st_mtime_ns
    submitted = service.stats.renders_submitted
    again = service.clip_path("jaco-handover", "cup", "2")  # ids arrive as URL text too
    assert again == first and again.stat().st_mtime_ns == mtime
    assert service.stats.renders_submitted == submitted
    assert service.stats.cache_hits >= 1


def test_clip_names_are_content_addressed(
    service: ClipService, domains_dir: Path, tmp_path: Path
) -> None:
    path = service._job("blossom-gesture", "sad", 5)[0]
    assert path.parent.name == "blossom-gesture"
    assert len(path.stem) == 64 and int(path.stem, 16) >= 0  # a SHA-256, not the id
    assert path.stem != "5" and "sad" not in path.name
    assert service._job("blossom-gesture", "happy", 5)[0] != path
    assert service._job("blossom-gesture", "sad", 6)[0] != path
    larger = ClipService(
        cache_dir=tmp_path / "clips",
        domains_dir=domains_dir,
        settings=RenderSettings(width=640, height=480),
    )
    assert larger._job("blossom-gesture", "sad", 5)[0] != path
    # The same request from another service instance maps to the same file.
    twin = ClipService(cache_dir=service.cache_dir, domains_dir=domains_dir)
    assert twin._job("blossom-gesture", "sad", 5)[0] == path


@pytest.mark.parametrize(
    ("domain", "variant", "trajectory_id"),
    [
        ("nope", "happy", 0),
        ("../blossom-gesture", "happy", 0),
        ("blossom-gesture", "marker", 0),
        ("blossom-gesture", "happy", 40),  # the small test domain has ids 0..39
        ("blossom-gesture", "happy", -1),
        ("blossom-gesture", "happy", "../../etc/passwd"),
        ("blossom-gesture", "happy", "1.5"),
        ("blossom-gesture", "happy", True),
    ],
)
def test_unknown_ids_raise_key_error(
    service: ClipService, domain: str, variant: str, trajectory_id: object
) -> None:
    with pytest.raises(KeyError):
        service.clip_path(domain, variant, trajectory_id)  # type: ignore[arg-type]
    assert service.stats.renders_submitted == 0


def test_prefetch_returns_at_once_and_the_clips_appear(domains_dir: Path, tmp_path: Path) -> None:
    with _queue(domains_dir, tmp_path / "clips", 2) as service:
        _prefetch_then_ask(service)


def _prefetch_then_ask(service: ClipService) -> None:
    started = time.perf_counter()
    service.prefetch("blossom-gesture", "sad", [0, 1, 2])
    assert time.perf_counter() - started < 0.5
    assert service.stats.renders_submitted == 3
    paths = [service._job("blossom-gesture", "sad", i)[0] for i in range(3)]
    for path in paths:
        assert service.clip_path("blossom-gesture", "sad", paths.index(path)) == path
    assert all(p.is_file() for p in paths)
    assert service.stats.renders_submitted == 3  # the requests joined the prefetched renders
    with pytest.raises(KeyError):
        service.prefetch("blossom-gesture", "sad", [1, 99])


def test_the_service_process_never_imports_mujoco(domains_dir: Path, tmp_path: Path) -> None:
    script = f"""
import sys
from preflab_robots.clips import ClipService
with ClipService(cache_dir={str(tmp_path)!r}, domains_dir={str(domains_dir)!r}, jobs=1) as s:
    path = s.clip_path("blossom-gesture", "angry", 0)
    assert path.is_file()
assert "mujoco" not in sys.modules, "mujoco was imported by the service process"
print("ok")
"""
    done = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "ok"


def test_cached_clip_names_a_rendered_clip_and_never_renders(
    domains_dir: Path, tmp_path: Path
) -> None:
    # What a server whose clip cache cannot be written serves (services.clips.CachedClipsOnly).
    s = ClipService(cache_dir=tmp_path / "clips", domains_dir=domains_dir)
    assert s.cached_clip("blossom-gesture", "happy", 3) is None
    path = s._job("blossom-gesture", "happy", 3)[0]
    path.parent.mkdir(parents=True)
    path.write_bytes(b"rendered before")
    assert s.cached_clip("blossom-gesture", "happy", "3") == path
    with pytest.raises(KeyError):
        s.cached_clip("blossom-gesture", "happy", 40)
    assert s.stats.renders_submitted == 0 and s._pool is None  # no worker was started


def test_a_closed_service_refuses_work(domains_dir: Path, tmp_path: Path) -> None:
    s = ClipService(cache_dir=tmp_path, domains_dir=domains_dir)
    s.close()
    with pytest.raises(RuntimeError, match="closed"):
        s.clip_path("blossom-gesture", "happy", 0)


def test_prerender_command_fills_the_cache(domains_dir: Path, tmp_path: Path) -> None:
    command = [sys.executable, "-m", "preflab.cli", "clips", "prerender", "--domain",
               "blossom-gesture", "--domains-dir", str(domains_dir), "--cache-dir",
               str(tmp_path), "--jobs", "2"]  # fmt: skip
    done = subprocess.run(
        [*command, "--variant", "sad", "--ids", "0-2,5"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    assert "4 clips" in done.stdout and "4 rendered" in done.stdout
    assert len(list((tmp_path / "blossom-gesture").glob("*.mp4"))) == 4
    again = subprocess.run(
        [*command, "--variant", "sad", "--ids", "0-2,5"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert "4 already cached" in again.stdout
    bad = subprocess.run(
        [*command, "--variant", "joyful"], capture_output=True, text=True, timeout=60
    )
    assert bad.returncode == 2 and "no variant 'joyful'" in bad.stderr
    bad_ids = subprocess.run(
        [*command, "--ids", "0-99"], capture_output=True, text=True, timeout=60
    )
    assert bad_ids.returncode == 2 and "outside 0..39" in bad_ids.stderr


def test_a_clip_someone_waits_for_renders_before_queued_background_work(
    domains_dir: Path, tmp_path: Path
) -> None:
    # One render process, six background renders queued, then a clip a participant
    # waits for: it is rendered next, right after the one already running.
    finished: list[int] = []
    with _queue(domains_dir, tmp_path / "clips", 1) as s:
        for i in range(10, 16):
            _render_noting_when_done(s, "happy", i, 2, finished)
        s.prefetch("blossom-gesture", "happy", [20, 21], priority=1)
        _render_noting_when_done(s, "happy", 3, 0, finished).result(timeout=120)
        # A background render asked for again at a higher priority moves up too.
        _, again = s.render_clip("blossom-gesture", "happy", 15, priority=0)
        assert again is not None
        again.result(timeout=120)
        assert finished.index(3) <= 1, finished
        assert finished.index(15) <= 2, finished
        deadline = time.monotonic() + 120
        while len(finished) < 7 and time.monotonic() < deadline:
            time.sleep(0.1)
    assert sorted(finished) == [3, 10, 11, 12, 13, 14, 15]
    assert s.stats.renders_submitted == 9 and s.stats.renders_failed == 0


def test_clips_waited_for_go_in_the_order_their_queries_were_asked_for(
    domains_dir: Path, tmp_path: Path
) -> None:
    # Two participants' next queries are queued as they are created (A's first). B's
    # browser then asks for its clips before A's does: A's query still goes first.
    finished: list[int] = []
    with _queue(domains_dir, tmp_path / "clips", 1) as s:
        _, busy = s.render_clip("blossom-gesture", "happy", 34, priority=2)
        assert busy is not None  # holds the one worker while the rest is queued
        s.prefetch("blossom-gesture", "happy", [35, 36], priority=1)  # A's query
        s.prefetch("blossom-gesture", "happy", [37, 38], priority=1)  # B's query
        # B's browser first, then A's.
        waits = [_render_noting_when_done(s, "happy", i, 0, finished) for i in (37, 38, 35, 36)]
        for f in waits:
            f.result(timeout=120)
    assert finished == [35, 36, 37, 38]


def test_render_workers_add_threads_only_with_cores_to_spare() -> None:
    from preflab_robots.clips import worker_threads

    assert worker_threads(2, 2) == 0  # a clip per core already: draw in the worker's thread
    assert worker_threads(4, 2) == 0
    assert worker_threads(1, 2) == 1
    assert worker_threads(2, 16) == 7


def test_prerendering_keeps_a_worker_free_for_a_querys_clips(
    domains_dir: Path, tmp_path: Path
) -> None:
    with _queue(domains_dir, tmp_path / "clips", 2) as s:
        assert s.prerender("blossom-gesture", "happy", range(10, 16)) == 6
        # One pre-render at a time on two workers: the other stays free.
        assert s._running == 1 and s._running_idle == 1
        _, live = s.render_clip("blossom-gesture", "happy", 3, priority=1)
        assert live is not None
        assert s._running == 2  # started at once, not behind the backlog
        live.result(timeout=120)
        deadline = time.monotonic() + 120
        while (s.prerender_pending() or s._running) and time.monotonic() < deadline:
            assert s._running_idle <= 1
            time.sleep(0.05)
        assert s.stats.prerenders_started == 6 and s.stats.renders_failed == 0
        for i in range(10, 16):
            assert s._job("blossom-gesture", "happy", i)[0].is_file()
        # Everything cached: nothing to do; a bad id queues nothing.
        assert s.prerender("blossom-gesture", "happy", [10, 3]) == 0
        with pytest.raises(KeyError):
            s.prerender("blossom-gesture", "happy", [17, 10_000])
        assert s.prerender_pending() == 0


def test_prerendering_starts_only_when_no_other_render_is_queued(
    domains_dir: Path, tmp_path: Path
) -> None:
    finished: list[int] = []
    with _queue(domains_dir, tmp_path / "clips", 1) as s:
        _, first = s.render_clip("blossom-gesture", "sad", 30, priority=2)
        assert first is not None
        assert s.prerender("blossom-gesture", "sad", [31, 32]) == 2
        assert s._running == 1 and s._running_idle == 0  # the worker is busy
        s.prefetch("blossom-gesture", "sad", [33, 34], priority=1)
        for i in (33, 34):
            _render_noting_when_done(s, "sad", i, 1, finished)
        first.result(timeout=120)
        deadline = time.monotonic() + 120
        while (s.prerender_pending() or s._running) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert finished == [33, 34]
        assert s.stats.prerenders_started == 2
        assert all(s._job("blossom-gesture", "sad", i)[0].is_file() for i in (31, 32))
