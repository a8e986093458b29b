"""Clip rendering speed: a 9-s JACO clip and a 5-s Blossom clip, drawn and encoded.

    .venv/bin/python benchmarks/render.py [--quality default|high] [--repeats 3]
        [--domains-dir var/domains] [--size 320x240]
    .venv/bin/python benchmarks/render.py --throughput 40 [--jobs 2]

``--throughput N`` measures the clip service instead: N distinct clips of
each domain rendered by its pool of ``--jobs`` workers into an empty cache,
as the server renders a cold study's clips, once with the threads the
service gives each worker and once with llvmpipe's and x264's own thread
counts. It prints clips per second and CPU seconds per clip (the workers and
their ffmpeg processes); a cold study's participants can ask for at most that
many new clips a second before its render queue grows.

Renders in this process with a warm renderer (as a clip-service worker does
after its first clip; the one-off scene compile and GL context set-up is
shown apart as "setup s"). Prints the median over the repeats. Targets at the
default settings on a 2-core machine: JACO <= 1.5 s, Blossom <= 1.0 s total.
Uses the built domain files when present, else builds small ones in a
temporary folder (the clip length does not depend on the dataset size).
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
from pathlib import Path

TARGETS = {"jaco-handover": 1.5, "blossom-gesture": 1.0}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quality", choices=("default", "high"), default="default")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--size", default="320x240")
    parser.add_argument("--domains-dir", type=Path, default=Path("var/domains"))
    parser.add_argument("--throughput", type=int, default=0, help="clips per domain and run")
    parser.add_argument("--jobs", type=int, default=2, help="the clip service's workers")
    args = parser.parse_args()
    if args.throughput:
        return throughput(args)

    from preflab_robots import domain as domain_file
    from preflab_robots import robots
    from preflab_robots.build import build_domain
    from preflab_robots.render import ClipRenderer, RenderSettings

    width, height = (int(v) for v in args.size.split("x"))
    settings = RenderSettings(width=width, height=height, quality=args.quality)
    renderer = ClipRenderer()
    scratch = Path(tempfile.mkdtemp(prefix="preflab-render-bench-"))
    print(
        f"GL back end {renderer.backend}, {os.cpu_count()} cores, load average "
        f"{os.getloadavg()[0]:.2f}, {width}x{height} @ {settings.fps} fps, "
        f"quality {settings.quality}, median of {args.repeats}"
    )
    header = (
        f"{'clip':<28} {'frames':>6} {'setup s':>8} {'render s':>9} {'encode s':>9} "
        f"{'total s':>8} {'target s':>9} {'cpu s':>6}"
    )
    print(header)
    print("-" * len(header))
    for name in robots.names():
        robot = robots.get(name)
        path = domain_file.path_for(args.domains_dir, name)
        if not path.is_file():
            path = build_domain(name, seed=0, out_dir=scratch, n=16).path
        loaded = domain_file.read(path)
        assert loaded.trajectories is not None
        variant = robot.variants[0]
        rows, cpu = [], []
        for repeat in range(args.repeats + 1):
            before = os.times()
            timing = renderer.render_clip(
                robot,
                variant,
                loaded.trajectories[repeat],
                scratch / f"{name}-{repeat}.mp4",
                settings,
            )
            after = os.times()
            if repeat == 0:
                setup = timing.setup_s  # the first clip pays for compiling the scene
            else:
                rows.append(timing)
                # CPU seconds of this process and of ffmpeg: what the clip costs whatever
                # else the machine is doing (wall time grows with the load average).
                cpu.append(sum(after[:4]) - sum(before[:4]))
        render = statistics.median(t.render_s for t in rows)
        encode = statistics.median(t.encode_s for t in rows)
        total = statistics.median(t.total_s for t in rows)
        cpu_s = statistics.median(cpu)
        target = f"{TARGETS[name]:.1f}" if settings.quality == "default" else "-"
        label = f"{name} ({robot.duration_s:.0f} s, {variant})"
        print(
            f"{label:<28} {rows[0].frames:>6} {setup:>8.2f} {render:>9.2f} {encode:>9.2f} "
            f"{total:>8.2f} {target:>9} {cpu_s:>6.2f}"
        )
    renderer.close()
    print("render s: drawing frames and handing them to ffmpeg (which encodes alongside);")
    print("encode s: waiting for ffmpeg to finish after the last frame.")
    print("cpu s: CPU time of the renderer and ffmpeg together (llvmpipe uses both cores).")
    return 0


def _cpu_s(pid: int) -> float:
    """CPU seconds of a process, its threads and the children it waited for (ffmpeg)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return sum(int(v) for v in fields[11:15]) / os.sysconf("SC_CLK_TCK")


def _service_run(
    args: argparse.Namespace, name: str, ids: list[int], own: bool
) -> tuple[float, float]:
    """One pool of workers rendering ``ids`` of ``name``: (clips/s, CPU s per clip)."""
    import time

    from preflab_robots import robots
    from preflab_robots.clips import ClipService
    from preflab_robots.render import ENCODER_THREADS

    saved = {k: os.environ.get(k) for k in ("LP_NUM_THREADS", ENCODER_THREADS)}
    if own:  # llvmpipe's default (a thread per core) and x264's own choice
        os.environ["LP_NUM_THREADS"] = str(os.cpu_count() or 1)
        os.environ[ENCODER_THREADS] = "0"
    else:
        for key in saved:
            os.environ.pop(key, None)
    try:
        variant = robots.get(name).variants[0]
        with tempfile.TemporaryDirectory(prefix="preflab-throughput-") as cache:
            service = ClipService(cache_dir=cache, domains_dir=args.domains_dir, jobs=args.jobs)
            with service:
                # Each worker compiles its scene on its first clip: not counted.
                warm = [service.render_clip(name, variant, i)[1] for i in ids[: args.jobs]]
                for future in warm:
                    assert future is not None
                    future.result()
                pids = list(service._pool._processes)  # type: ignore[union-attr]
                cpu = sum(_cpu_s(p) for p in pids)
                started = time.perf_counter()
                futures = [service.render_clip(name, variant, i)[1] for i in ids[args.jobs :]]
                for future in futures:
                    assert future is not None
                    future.result()
                wall = time.perf_counter() - started
                cpu = sum(_cpu_s(p) for p in pids) - cpu
    finally:
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value
    n = len(ids) - args.jobs
    return n / wall, cpu / n


def throughput(args: argparse.Namespace) -> int:
    from preflab_robots import domain as domain_file
    from preflab_robots import robots

    print(
        f"clip service, {args.jobs} workers, {os.cpu_count()} cores, load average "
        f"{os.getloadavg()[0]:.2f}, {args.throughput} clips per run, default settings"
    )
    header = f"{'domain':<18} {'worker threads':<34} {'clips/s':>8} {'cpu s / clip':>13}"
    print(header)
    print("-" * len(header))
    for name in robots.names():
        path = domain_file.path_for(args.domains_dir, name)
        if not path.is_file():
            print(f"{name:<18} not built in {args.domains_dir} (make robot-domains)")
            continue
        n_items = domain_file.read(path).n_items
        start = 0
        for own, label in ((True, "llvmpipe's and x264's own"), (False, "the service's")):
            ids = [(start + i) % n_items for i in range(args.throughput + args.jobs)]
            start += len(ids)  # fresh clips for every run
            rate, cpu = _service_run(args, name, ids, own)
            print(f"{name:<18} {label:<34} {rate:>8.2f} {cpu:>13.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
