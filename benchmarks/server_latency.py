"""Latency of the participant submit round trip (ranking -> next query) over real HTTP.

Starts ``preflab serve`` in a subprocess on a fresh database, creates a study
with one long trial per participant (default: CMA-ES-IG on the built-in
1500-item synthetic 6-D domain, k = 3, 10,000 belief particles weighted
without resampling as in the shipped study protocols) and lets N
participants rank in parallel, each in its own thread with its own HTTP
connection. Every ``POST /api/v1/session/rankings`` is timed from sending the
request to having read the whole answer (the next session document).

Participants pause between rankings ("think time", default uniform 0.5-1.5 s;
a real participant watches three clips of 5-9 s before ranking, so this is
pessimistic). ``--think 0 0`` removes the pause: every participant submits
again as soon as it has its answer, which measures the server saturated.

    .venv/bin/python benchmarks/server_latency.py                      # 20 x 10 rankings
    .venv/bin/python benchmarks/server_latency.py --core-resampling    # the core's belief default
    .venv/bin/python benchmarks/server_latency.py --think 0 0          # saturated
    # on an existing, empty PostgreSQL database:
    .venv/bin/python benchmarks/server_latency.py --database postgresql+psycopg://postgres@127.0.0.1:5432/bench

Prints a table (markdown) and, with ``--out``, appends it to that file.
"""

from __future__ import annotations

import argparse
import os
import random
import secrets
import socket
import subprocess
import sys
import tempfile
import threading
import time
import uuid
from pathlib import Path

import httpx
import numpy as np

from preflab.pilot.http import parse_server_timing

ROOT = Path(__file__).resolve().parents[1]
ADMIN = "benchmark-" + secrets.token_urlsafe(16)

PROTOCOL = """\
name: latency-benchmark
title: Latency benchmark
consent: {{title: Consent, text: Benchmark run.}}
instructions: {{title: Instructions, text: Benchmark run.}}
optimizer: {{k: {k}, n_particles: {n_particles}, rationality: 10.0{resampling}}}
trials: {{min_iterations: 1, max_iterations: {rankings}}}
blocks:
  - name: only
    title: Only
    domain: {domain}
    algorithms: [{algorithm}]
    variants: [benchmark]
"""


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def start_server(
    database_url: str, port: int, workers: int, workdir: Path
) -> subprocess.Popen[bytes]:
    env = {
        **os.environ,
        "PREFLAB_DATABASE_URL": database_url,
        "PREFLAB_ADMIN_TOKEN": ADMIN,
        "PREFLAB_DOMAINS_DIR": str(workdir / "domains"),
        "PREFLAB_FRONTEND_DIST": str(workdir / "dist"),
        "PREFLAB_CLIPS_ENABLED": "false",
    }
    cmd = [
        str(ROOT / ".venv/bin/preflab"),
        "serve",
        "--port",
        str(port),
        "--workers",
        str(workers),
        "--log-level",
        "warning",
    ]
    proc = subprocess.Popen(cmd, env=env, cwd=workdir, stdout=subprocess.DEVNULL)
    deadline = time.time() + 60
    while time.time() < deadline:
        if proc.poll() is not None:
            raise SystemExit(f"the server exited with status {proc.returncode}")
        try:
            if httpx.get(f"http://127.0.0.1:{port}/api/v1/health", timeout=1).status_code == 200:
                return proc
        except httpx.HTTPError:
            time.sleep(0.2)
    proc.terminate()
    raise SystemExit("the server did not become ready within 60 s")


def participant(
    base: str,
    token: str,
    think: tuple[float, float],
    seed: int,
    out: list[float],
    phases: list[dict[str, float]],
    errors: list[str],
) -> None:
    rng = random.Random(seed)
    headers = {"X-Participant-Token": token}
    with httpx.Client(base_url=base, headers=headers, timeout=120) as client:
        client.post("/api/v1/session/consent", json={"agree": True}).raise_for_status()
        doc = client.post("/api/v1/session/instructions/done").json()
        while doc["step"] == "ranking":
            time.sleep(rng.uniform(*think))
            ids = [c["id"] for c in doc["query"]["candidates"]]
            rng.shuffle(ids)
            body = {
                "query_id": doc["query"]["id"],
                "ranking": ids,
                "client_event_id": str(uuid.uuid4()),
                "elapsed_ms": 1000,
            }
            t0 = time.perf_counter()
            response = client.post("/api/v1/session/rankings", json=body)
            elapsed = time.perf_counter() - t0
            if response.status_code != 200:
                errors.append(f"{response.status_code}: {response.text[:200]}")
                return
            out.append(elapsed * 1000)
            phases.append(parse_server_timing(response.headers.get("server-timing", "")))
            doc = response.json()


def run(args: argparse.Namespace) -> dict[str, object]:
    with tempfile.TemporaryDirectory(prefix="preflab-bench-") as tmp:
        workdir = Path(tmp)
        database_url = args.database or f"sqlite:///{workdir / 'bench.db'}"
        port = free_port()
        proc = start_server(database_url, port, args.workers, workdir)
        base = f"http://127.0.0.1:{port}"
        try:
            admin = {"Authorization": f"Bearer {ADMIN}"}
            protocol = PROTOCOL.format(
                k=args.k,
                n_particles=args.n_particles,
                rankings=args.rankings,
                domain=args.domain,
                algorithm=args.algorithm,
                resampling=(
                    "" if args.core_resampling else f", ess_threshold: {args.ess_threshold}"
                ),
            )
            study = httpx.post(
                f"{base}/api/v1/studies",
                headers=admin,
                timeout=60,
                json={"protocol": protocol, "name": "benchmark"},
            )
            study.raise_for_status()
            people = httpx.post(
                f"{base}/api/v1/studies/{study.json()['id']}/participants",
                headers=admin,
                json={"count": args.participants},
                timeout=60,
            )
            people.raise_for_status()
            latencies: list[float] = []
            phases: list[dict[str, float]] = []
            errors: list[str] = []
            threads = [
                threading.Thread(
                    target=participant,
                    args=(base, p["token"], tuple(args.think), i, latencies, phases, errors),
                )
                for i, p in enumerate(people.json())
            ]
            t0 = time.perf_counter()
            for t in threads:
                t.start()
            for t in threads:
                t.join()
            wall = time.perf_counter() - t0
        finally:
            proc.terminate()
            proc.wait(timeout=30)
        db_bytes = None
        if database_url.startswith("sqlite:///"):
            db = Path(database_url.removeprefix("sqlite:///"))
            db_bytes = sum(p.stat().st_size for p in db.parent.glob(db.name + "*"))
    if errors:
        raise SystemExit(f"{len(errors)} participant(s) failed, first: {errors[0]}")
    lat = np.asarray(latencies)

    def median_of(*names: str) -> float:
        return float(np.median([sum(p.get(n, 0.0) for n in names) for p in phases]))

    return {
        "optimizer_p50": median_of("optimizer"),
        "db_p50": median_of("read", "write"),
        "n": lat.size,
        "p50": np.percentile(lat, 50),
        "p95": np.percentile(lat, 95),
        "p99": np.percentile(lat, 99),
        "max": lat.max(),
        "mean": lat.mean(),
        "throughput": lat.size / wall,
        "db_mb": db_bytes / 1e6 if db_bytes else None,
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--participants", type=int, default=20)
    parser.add_argument("--rankings", type=int, default=10, help="rankings per participant")
    parser.add_argument(
        "--think",
        type=float,
        nargs=2,
        default=(0.5, 1.5),
        metavar=("MIN", "MAX"),
        help="pause before each ranking, seconds (uniform)",
    )
    parser.add_argument("--algorithm", default="cmaes-ig")
    parser.add_argument("--domain", default="synthetic-d6")
    parser.add_argument("--k", type=int, default=3)
    parser.add_argument("--n-particles", type=int, default=10_000)
    parser.add_argument(
        "--ess-threshold",
        type=float,
        default=0.0,
        help="the belief's resampling threshold (default 0: never, as in the shipped study "
        "protocols)",
    )
    parser.add_argument(
        "--core-resampling",
        action="store_true",
        help="use the numerical core's default resampling instead of --ess-threshold",
    )
    parser.add_argument("--workers", type=int, default=1, help="server processes")
    parser.add_argument("--database", help="SQLAlchemy URL (default: a fresh SQLite file)")
    parser.add_argument("--out", type=Path, help="append the table to this markdown file")
    args = parser.parse_args()

    r = run(args)
    db = "sqlite" if not args.database else args.database.split(":")[0]
    resampling = "core default" if args.core_resampling else f"ess_threshold {args.ess_threshold:g}"
    columns = [
        "database", "workers", "participants", "think (s)", "algorithm", "belief resampling",
        "rankings", "p50 ms", "p95 ms", "p99 ms", "max ms", "rankings/s",
        "server p50 optimizer / db ms", "db MB",
    ]  # fmt: skip
    cells = [
        db, args.workers, args.participants, f"{args.think[0]:g}-{args.think[1]:g}",
        args.algorithm, resampling, r["n"], f"{r['p50']:.1f}", f"{r['p95']:.1f}",
        f"{r['p99']:.1f}", f"{r['max']:.1f}", f"{r['throughput']:.1f}",
        f"{r['optimizer_p50']:.1f} / {r['db_p50']:.1f}",
        "" if r["db_mb"] is None else f"{r['db_mb']:.1f}",
    ]  # fmt: skip
    header = "| " + " | ".join(columns) + " |"
    line = "| " + " | ".join(str(c) for c in cells) + " |"
    table = f"{header}\n|{'---|' * len(columns)}\n{line}\n"
    print(table)
    if args.out:
        with args.out.open("a") as f:
            f.write(table + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
