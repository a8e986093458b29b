"""Load: simulated participants doing whole sessions at once, over HTTP, SQLite and PostgreSQL.

For each database and each participant count, starts ``preflab serve`` on a
fresh database, creates a study of one CMA-ES-IG trial of 10 rankings on the
Blossom gesture domain, with the optimizer settings of the shipped study
protocol (k = 3, its particles and belief setting; ``--belief
resample-move`` for the core's default), and runs ``preflab pilot`` with
every participant at once: each plays the candidates, picks favorites, looks
at the predicted best and ranks, pausing before each action like a person
(``--think-ms``, mean of an exponential pause, default 1 s; a real participant
watches three 5-9 s clips per ranking, so this is several times a real
study's pace; 0 submits as fast as the server answers). Prints one markdown
row per run: the ranking round trip (ranking -> next query) p50/p95/p99, how
much of it the server itself spent (its Server-Timing header), the other
requests' p95, the throughput, errors, whether the export holds every
acknowledged ranking exactly once, and the machine's load average; then p50 /
p95 per endpoint, with the ranking's server phases (read, optimizer, write).

    .venv/bin/python benchmarks/load.py                            # 50 and 200, both databases
    .venv/bin/python benchmarks/load.py --participants 50 --belief resample-move
    .venv/bin/python benchmarks/load.py --participants 50 --databases sqlite --think-ms 0
    .venv/bin/python benchmarks/load.py --out benchmarks/results/load.md
    .venv/bin/python benchmarks/load.py --pace real --sweep --databases postgres \
        --participants 500 1000 1500 --iterations 5

``--pace real`` is a real study's pace: each person watches each clip for
about ``--watch-s`` seconds (5.5 by default: the clips last 5-9 s) between the
player's "play" and "ended" records, pauses about 0.5 s before each action,
and people arrive spread over the first 20 s instead of all at once; a
ranking then takes about 20 s, the pace the capacity target speaks of.
``--sweep`` runs the participant counts in order and stops at the first one
that misses the target (ranking p95 <= ``--target-p95-ms``, no errors, every
ranking stored once); the last one that met it is the knee. Every run is
checked afterwards with ``preflab verify`` (each trial replayed from its seed
must reproduce its stored state). CPU per request is the server's process
group's user + system time, and PostgreSQL's own, over the run's requests.

The domain is ``var/domains/blossom-gesture.npz`` when it exists (the study's
own build), else a Blossom domain built here with the PCA representation.
Clips are off unless ``--clips``: then the server renders every clip on
first request into an empty cache, and each simulated participant downloads a
clip before it plays it (the ``GET /clips/...`` row shows how long clips lag).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import secrets
import subprocess
import sys
import tempfile
import time
import uuid
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import httpx

ROOT = Path(__file__).resolve().parents[1]
ADMIN = "load-" + secrets.token_urlsafe(32)
POSTGRES = "postgresql+psycopg://postgres@127.0.0.1:5432"

PROTOCOL = """\
name: load-benchmark
title: Load benchmark
consent: {{title: Consent, text: Simulated participants.}}
instructions: {{title: Instructions, text: Simulated participants.}}
optimizer: {optimizer}
trials: {{min_iterations: {iterations}, max_iterations: {iterations}}}
blocks:
  - name: social
    title: Social
    domain: blossom-gesture
    algorithms: [{algorithm}]
    variants: [happy]
"""


CLIP_JOBS = 2  # the server's default PREFLAB_CLIP_JOBS
STUDY_PROTOCOL = ROOT / "study_protocols" / "dennler2025-handover-gesture.yaml"


def optimizer_settings(args: argparse.Namespace) -> dict[str, Any]:
    """The shipped study protocol's optimizer block, so the benchmark runs what a study runs.

    ``--belief resample-move`` drops its belief setting for the numerical
    core's default (resample and move when the effective sample size halves).
    """
    import yaml

    settings = dict(yaml.safe_load(STUDY_PROTOCOL.read_text(encoding="utf-8"))["optimizer"])
    if args.n_particles is not None:
        settings["n_particles"] = args.n_particles
    if args.belief == "resample-move":
        settings.pop("ess_threshold", None)
        settings.pop("mh_steps", None)
    return settings


def belief_label(settings: dict[str, Any]) -> str:
    if settings.get("ess_threshold") == 0:
        return "importance weights (the study protocol's)"
    return "resample-move (the core's default)"


def domains_dir(workdir: Path) -> tuple[Path, str]:
    built = ROOT / "var" / "domains" / "blossom-gesture.npz"
    if built.is_file():
        return built.parent, f"{built.relative_to(ROOT)} (the study's build)"
    from preflab_robots.build import build_domain

    folder = workdir / "domains"
    build_domain("blossom-gesture", seed=0, out_dir=folder, n=1500, representation_kind="pca")
    return folder, "blossom-gesture built here (1500 gestures, PCA features)"


def cpu_seconds(match: Any) -> float:
    """User + system CPU of the live processes for which ``match(pgid, name)`` holds, and of
    their children that have exited and been waited for.

    The children count because PostgreSQL's backends come and go: a connection
    the pool opens beyond its size is closed when it is returned, and its
    backend's CPU then lives on only in the postmaster's children's times.
    """
    tick = os.sysconf("SC_CLK_TCK")
    total = 0
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_text()
        except OSError:
            continue
        name = stat[stat.index("(") + 1 : stat.rindex(")")]
        fields = stat[stat.rindex(")") + 2 :].split()
        if match(int(fields[2]), name):  # field 5 of stat: the process group
            total += sum(int(x) for x in fields[11:15])  # utime, stime, cutime, cstime
    return total / tick


def machine_busy_seconds() -> float:
    """CPU seconds the whole machine has spent not idle since boot (all cores, /proc/stat)."""
    fields = [int(x) for x in Path("/proc/stat").read_text().split("\n")[0].split()[1:]]
    idle = fields[3] + fields[4]  # idle, iowait
    return (sum(fields[:8]) - idle) / os.sysconf("SC_CLK_TCK")


def _own_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def verify(server: Any, study_id: int) -> str:
    """``preflab verify`` on the run's study: how many trials replay their stored state."""
    done = subprocess.run(
        [sys.executable, "-m", "preflab.cli", "verify", str(study_id)],
        env={**os.environ, **server.environment()},
        capture_output=True,
        text=True,
        check=False,
    )
    last = (done.stdout.strip().splitlines() or [done.stderr.strip()])[-1]
    return last.split(" trials")[0] if done.returncode == 0 else f"FAILED: {last}"


@contextmanager
def database(kind: str, workdir: Path, tag: str) -> Any:
    if kind == "sqlite":
        yield f"sqlite:///{workdir / f'{tag}.db'}"
        return
    import psycopg

    name = f"preflab_load_{uuid.uuid4().hex[:10]}"
    maintenance = "host=127.0.0.1 port=5432 user=postgres dbname=test"
    with psycopg.connect(maintenance, autocommit=True) as conn:
        conn.execute(f'CREATE DATABASE "{name}"')
    try:
        yield f"{POSTGRES}/{name}"
    finally:
        with psycopg.connect(maintenance, autocommit=True) as conn:
            conn.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')


def one_run(
    args: argparse.Namespace,
    optimizer: dict[str, Any],
    kind: str,
    n: int,
    domains: Path,
    workdir: Path,
) -> dict:
    from preflab.pilot import PilotConfig, PilotRun, summarise
    from preflab.pilot.local import LocalServer

    workers = args.sqlite_workers if kind == "sqlite" else args.postgres_workers
    load_before = os.getloadavg()[0]
    with database(kind, workdir, f"{kind}-{n}") as url:
        server = LocalServer(
            database_url=url,
            workdir=workdir / f"{kind}-{n}",
            admin_token=ADMIN,
            workers=workers,
            domains_dir=domains,
            protocols_dir=ROOT / "study_protocols",
            clips=args.clips,
        )
        with server:
            study = httpx.post(
                f"{server.url}/api/v1/studies",
                json={
                    "protocol": PROTOCOL.format(
                        optimizer=json.dumps(optimizer),
                        iterations=args.iterations,
                        algorithm=args.algorithm,
                    )
                },
                headers={"Authorization": f"Bearer {ADMIN}"},
                timeout=120,
            )
            study.raise_for_status()
            config = PilotConfig(
                url=server.url,
                study_id=study.json()["id"],
                researcher_token=ADMIN,
                participants=n,
                concurrency=n,
                noise="plackett-luce",
                finish="never",
                think_ms=args.think_ms,
                watch_s=args.watch_s,
                arrival_s=args.arrival_s,
                seed=args.seed,
                fetch_clips=args.clips,
                batch_events=args.events == "batched",
                into_study=True,
            )
            assert server.process is not None
            pgid = server.process.pid

            def in_server(group: int, name: str) -> bool:
                return group == pgid

            def in_postgres(group: int, name: str) -> bool:
                return name == "postgres"

            cpu_before = cpu_seconds(in_server), cpu_seconds(in_postgres), _own_cpu()
            busy_before = machine_busy_seconds()
            started = time.perf_counter()
            result = PilotRun(config).run()
            wall = time.perf_counter() - started
            cpu_server = cpu_seconds(in_server) - cpu_before[0]
            cpu_db = cpu_seconds(in_postgres) - cpu_before[1] if kind == "postgres" else 0.0
            # The simulated people run on the same cores: what they cost is not the server's.
            cpu_client = _own_cpu() - cpu_before[2]
            machine_cores = (machine_busy_seconds() - busy_before) / wall
            summary = summarise(result)
            replayed = verify(server, config.study_id)
    table = {row["endpoint"]: row for row in summary["latency"]}
    ranking = table["POST /api/v1/session/rankings"]
    others = [
        row
        for name, row in table.items()
        if name.startswith(("POST /api/v1/session/", "GET /api/v1/session"))
        and not name.endswith("/rankings")
    ]
    other_p95 = max((row["p95_ms"] for row in others), default=float("nan"))
    requests = sum(row["n"] for row in summary["latency"])
    acked = sum(len(p.acked) for p in result.participants)
    return {
        "database": kind,
        "belief": belief_label(optimizer),
        "workers": workers,
        "participants": n,
        "think_ms": args.think_ms,
        "rankings": ranking["n"],
        "requests": requests,
        "errors": len(summary["errors"]),
        "p50": ranking["p50_ms"],
        "p95": ranking["p95_ms"],
        "p99": ranking["p99_ms"],
        "max": ranking["max_ms"],
        "other_p95": other_p95,
        "server_p50": ranking.get("server_p50_ms", float("nan")),
        "server_p95": ranking.get("server_p95_ms", float("nan")),
        "rankings_per_s": ranking["n"] / wall,
        "requests_per_s": requests / wall,
        # Seconds per ranking per person: the pace the run actually had.
        "pace_s": wall * n / max(acked, 1),
        "cpu_ms_per_request": 1000 * cpu_server / max(requests, 1),
        "db_cpu_ms_per_request": 1000 * cpu_db / max(requests, 1),
        "client_cores": cpu_client / wall,
        # Everything the machine did in the run (server, database, the people, the rest):
        # near the core count, the run was limited by CPU.
        "machine_cores": machine_cores,
        "wall_s": wall,
        "verify": replayed,
        "exactly_once": summary["data_check"]["ok"]
        and summary["data_check"]["acknowledged"] == n * args.iterations,
        # The machine's 1-minute load average before and after the run: the
        # figures are only comparable between runs on an equally quiet machine.
        "load": f"{load_before:.1f} / {os.getloadavg()[0]:.1f}",
        "endpoints": table,
    }


COLUMNS = [
    ("database", "{}"), ("belief", "{}"), ("workers", "{}"), ("participants", "{}"),
    ("think_ms", "{:g}"),
    ("rankings", "{}"), ("requests", "{}"), ("errors", "{}"), ("p50", "{:.1f}"),
    ("p95", "{:.1f}"), ("p99", "{:.1f}"), ("max", "{:.1f}"), ("server_p50", "{:.1f}"),
    ("server_p95", "{:.1f}"), ("other_p95", "{:.1f}"),
    ("rankings_per_s", "{:.1f}"), ("requests_per_s", "{:.1f}"), ("pace_s", "{:.1f}"),
    ("cpu_ms_per_request", "{:.2f}"), ("db_cpu_ms_per_request", "{:.2f}"),
    ("client_cores", "{:.2f}"), ("machine_cores", "{:.2f}"), ("wall_s", "{:.0f}"),
    ("exactly_once", "{}"), ("verify", "{}"), ("load", "{}"),
]  # fmt: skip
HEADERS = [
    "database", "belief", "workers", "participants", "think ms", "rankings", "requests", "errors",
    "ranking p50 ms", "ranking p95 ms", "ranking p99 ms", "ranking max ms",
    "in server p50 ms", "in server p95 ms", "other requests p95 ms", "rankings/s",
    "requests/s", "s per ranking", "server CPU ms / request", "PostgreSQL CPU ms / request",
    "simulated people's client, cores", "machine busy, cores",
    "wall s", "every ranking once", "verify (trials replayed exactly)", "load avg before / after",
]  # fmt: skip


def endpoint_table(rows: list[dict]) -> list[str]:
    """p50 / p95 per endpoint and run, to see which request is slow when one is."""
    endpoints: list[str] = []
    for r in rows:
        endpoints += [name for name in r["endpoints"] if name not in endpoints]
    runs = [f"{r['database']} {r['participants']}" for r in rows]
    lines = [
        "| endpoint (p50 / p95 ms) | " + " | ".join(runs) + " |",
        "|" + "---|" * (len(runs) + 1),
    ]
    for name in endpoints:
        cells = []
        for r in rows:
            row = r["endpoints"].get(name)
            cells.append(f"{row['p50_ms']:.1f} / {row['p95_ms']:.1f}" if row else "")
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
        phases = list(
            dict.fromkeys(
                p for r in rows for p in r["endpoints"].get(name, {}).get("server_phase_p50_ms", {})
            )
        )
        for phase in phases:
            cells = []
            for r in rows:
                row = r["endpoints"].get(name, {})
                p50 = row.get("server_phase_p50_ms", {}).get(phase)
                p95 = row.get("server_phase_p95_ms", {}).get(phase)
                cells.append("" if p50 is None else f"{p50:.1f} / {p95:.1f}")
            lines.append(f"| &nbsp;&nbsp;in server: {phase} | " + " | ".join(cells) + " |")
    return lines


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--participants", type=int, nargs="+", default=[50, 200])
    parser.add_argument(
        "--databases", nargs="+", choices=("sqlite", "postgres"), default=["sqlite", "postgres"]
    )
    parser.add_argument("--iterations", type=int, default=10, help="rankings per participant")
    parser.add_argument("--algorithm", default="cmaes-ig")
    parser.add_argument(
        "--n-particles", type=int, default=None, help="default: the study protocol's"
    )
    parser.add_argument(
        "--belief",
        choices=("study", "resample-move"),
        default="study",
        help="the study protocol's belief setting, or the core's resample-move default",
    )
    parser.add_argument(
        "--pace",
        choices=("fast", "real"),
        default="fast",
        help="fast: --think-ms pauses only; real: clips watched for --watch-s, 0.5 s pauses, "
        "arrivals spread over 20 s (about 20 s per ranking)",
    )
    parser.add_argument(
        "--think-ms", type=float, default=None, help="mean pause before each action (ms)"
    )
    parser.add_argument("--watch-s", type=float, default=None, help="seconds each clip is watched")
    parser.add_argument(
        "--events",
        choices=("batched", "single"),
        default="batched",
        help="plays and viewing records in batches, as the participant app sends them, or "
        "one request each (as it did before)",
    )
    parser.add_argument(
        "--sweep",
        action="store_true",
        help="stop a database's runs at the first count that misses the target; report the knee",
    )
    parser.add_argument("--target-p95-ms", type=float, default=100.0)
    parser.add_argument("--sqlite-workers", type=int, default=1)
    parser.add_argument("--postgres-workers", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--clips",
        action="store_true",
        help="render clips (into an empty cache) and have every participant fetch each one",
    )
    parser.add_argument("--out", type=Path, help="append the table to this markdown file")
    args = parser.parse_args()

    real = args.pace == "real"
    if args.think_ms is None:
        args.think_ms = 500.0 if real else 1000.0
    if args.watch_s is None:
        args.watch_s = 5.5 if real else 0.0
    args.arrival_s = 20.0 if real else 0.0
    optimizer = optimizer_settings(args)
    rows = []
    knees: dict[str, int | None] = {}
    with tempfile.TemporaryDirectory(prefix="preflab-load-") as tmp:
        workdir = Path(tmp)
        domains, domain_note = domains_dir(workdir)
        for kind in args.databases:
            knees[kind] = None
            for n in args.participants:
                print(f"running {kind}, {n} participants ...", file=sys.stderr, flush=True)
                row = one_run(args, optimizer, kind, n, domains, workdir)
                rows.append(row)
                met = (
                    row["p95"] <= args.target_p95_ms and row["errors"] == 0 and row["exactly_once"]
                )
                if met:
                    knees[kind] = n
                elif args.sweep:
                    break
    lines = [
        f"Load benchmark ({time.strftime('%Y-%m-%d %H:%M')}, {platform.machine()}, "
        f"Python {platform.python_version()}): {args.algorithm}, {args.iterations} rankings per "
        f"participant, optimizer {json.dumps(optimizer)}, domain {domain_note}; "
        + (
            f"real pace (clips watched {args.watch_s:g} s, pauses {args.think_ms:g} ms, "
            f"arrivals over {args.arrival_s:g} s), "
            if real
            else f"all participants at once, pauses {args.think_ms:g} ms, "
        )
        + (
            "plays and viewing records in batches as the participant app sends them, "
            if args.events == "batched"
            else "each play and viewing record in its own request, "
        )
        + (
            f"clips on (rendered on first request, {CLIP_JOBS} render processes at SCHED_IDLE, "
            "each fetched before it is played)."
            if args.clips
            else "clips off."
        ),
        "",
        "| " + " | ".join(HEADERS) + " |",
        "|" + "---|" * len(HEADERS),
    ]
    for r in rows:
        lines.append("| " + " | ".join(fmt.format(r[key]) for key, fmt in COLUMNS) + " |")
    if args.sweep:
        lines += [""] + [
            f"Knee ({kind}, ranking p95 <= {args.target_p95_ms:g} ms, no errors): "
            + (f"{knee} participants" if knee else "not reached at the smallest count")
            for kind, knee in knees.items()
        ]
    lines += ["", *endpoint_table(rows)]
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        with args.out.open("a", encoding="utf-8") as f:
            f.write(text + "\n")
    # Data must hold in every run; a sweep's last run missing the latency target is its result.
    intact = all(r["exactly_once"] and not r["verify"].startswith("FAILED") for r in rows)
    clean = all(r["errors"] == 0 for r in rows)
    return 0 if intact and (clean or args.sweep) else 1


if __name__ == "__main__":
    sys.exit(main())
