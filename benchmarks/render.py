"""Clip rendering speed: a 9-s JACO clip and a 5-s Blossom clip, drawn and encoded.

    .venv/bin/python benchmarks/render.py [--quality default|high] [--repeats 3]
        [--domains-dir var/domains] [--size 320x240]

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
    args = parser.parse_args()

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


if __name__ == "__main__":
    raise SystemExit(main())
