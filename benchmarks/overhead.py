"""Overhead: the server's own time per ranking against the optimizer step it wraps.

Starts ``preflab serve`` (SQLite, one worker, by default) on a fresh database
per algorithm, creates a study of one trial of ``--iterations`` rankings on
the Blossom gesture domain with the shipped study protocol's optimizer
settings, and walks ``--participants`` participants through it one request
at a time (low load: nothing else runs in the server). Every ranking's
``Server-Timing`` header gives the server's own time (``app``: from the
request reaching the application to its answer's headers) and its phases:
wait (the participant's lock), read (snapshot and stored state), decode
(stored state -> live optimizer; 0 when the optimizer is cached), tell,
estimate, ask, encode (state -> storable parts), write (the claim, the rows,
the commit, the session document).

The optimizer step is tell + estimate + ask, timed by the server in the same
process on the same state. The overhead ratio is ``app / optimizer``; for
Infogain, whose ask is a numerical search that dwarfs everything else, the
ratio of its non-optimiser part is ``(app - ask) / (tell + estimate)``.

``--cache both`` (the default) runs each algorithm twice: with the server's
optimizer cache (a participant's next ranking finds its optimizer in memory)
and without it (``PREFLAB_OPTIMIZER_CACHE_SIZE=0``: every ranking reads and
decodes the stored state, as a ranking that reaches another worker does).

A second table gives each participant endpoint's server CPU per request
(the server's process group's user + system time over ``--endpoint-requests``
sequential requests) and its round trip.

    .venv/bin/python benchmarks/overhead.py
    .venv/bin/python benchmarks/overhead.py --algorithms cmaes-ig --cache on
    .venv/bin/python benchmarks/overhead.py --database postgres --out benchmarks/results/overhead.md
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import tempfile
import time
import uuid
from pathlib import Path
from typing import Any

import httpx
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from load import ADMIN, PROTOCOL, STUDY_PROTOCOL, database, domains_dir

SESSION = "/api/v1/session"
PHASES = ("wait", "read", "decode", "tell", "estimate", "ask", "encode", "write")


def parse_timing(header: str) -> dict[str, float]:
    out = {}
    for part in header.split(","):
        name, _, dur = part.strip().partition(";dur=")
        if dur:
            out[name] = float(dur)
    return out


def group_cpu_seconds(pgid: int) -> float:
    """User + system CPU of every live process in the process group (the server and workers)."""
    tick = os.sysconf("SC_CLK_TCK")
    total = 0
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_text()
        except OSError:
            continue
        fields = stat[stat.rindex(")") + 2 :].split()
        if int(fields[2]) == pgid:  # field 5 of stat: the process group
            total += int(fields[11]) + int(fields[12])  # utime, stime
    return total / tick


def optimizer_settings(n_particles: int | None, belief: str) -> dict[str, Any]:
    import yaml

    settings = dict(yaml.safe_load(STUDY_PROTOCOL.read_text(encoding="utf-8"))["optimizer"])
    if n_particles is not None:
        settings["n_particles"] = n_particles
    if belief == "resample-move":
        settings.pop("ess_threshold", None)
        settings.pop("mh_steps", None)
    elif belief == "importance-weights":
        settings["ess_threshold"] = 0.0
    return settings


class Client:
    def __init__(self, url: str) -> None:
        self.http = httpx.Client(base_url=url, timeout=120)
        self.admin = {"Authorization": f"Bearer {ADMIN}"}

    def study(self, protocol: str) -> int:
        r = self.http.post("/api/v1/studies", json={"protocol": protocol}, headers=self.admin)
        r.raise_for_status()
        return int(r.json()["id"])

    def participants(self, study_id: int, n: int) -> list[str]:
        r = self.http.post(
            f"/api/v1/studies/{study_id}/participants",
            json={"labels": [f"overhead-{i}" for i in range(n)], "simulated": True},
            headers=self.admin,
        )
        r.raise_for_status()
        return [p["token"] for p in r.json()]

    def call(self, token: str, method: str, path: str, body: Any = None) -> httpx.Response:
        r = self.http.request(method, path, json=body, headers={"X-Participant-Token": token})
        if r.status_code >= 400:
            raise RuntimeError(f"{method} {path} -> {r.status_code}: {r.text[:300]}")
        return r


def walk(client: Client, token: str, rng: np.random.Generator) -> list[dict[str, float]]:
    """One participant's session, one request at a time; the rankings' Server-Timing."""
    doc = client.call(token, "GET", SESSION).json()
    timings = []
    while doc["step"] != "done":
        if doc["step"] == "consent":
            doc = client.call(token, "POST", f"{SESSION}/consent", {"agree": True}).json()
        elif doc["step"] == "instructions":
            doc = client.call(token, "POST", f"{SESSION}/instructions/done").json()
        elif doc["step"] == "ranking":
            ids = [c["id"] for c in doc["query"]["candidates"]]
            body = {
                "query_id": doc["query"]["id"],
                "ranking": [ids[i] for i in rng.permutation(len(ids))],
                "client_event_id": str(uuid.uuid4()),
            }
            r = client.call(token, "POST", f"{SESSION}/rankings", body)
            timings.append(parse_timing(r.headers["server-timing"]))
            doc = r.json()
        else:
            raise RuntimeError(f"unexpected step {doc['step']!r}")
    return timings


def summarise(algorithm: str, cache: str, timings: list[dict[str, float]]) -> dict[str, Any]:
    def med(values: list[float]) -> float:
        return statistics.median(values) if values else float("nan")

    phases = {p: med([t.get(p, 0.0) for t in timings]) for p in (*PHASES, "app")}
    optimizer = [t.get("tell", 0) + t.get("estimate", 0) + t.get("ask", 0) for t in timings]
    if algorithm == "infogain":
        ratios = [
            (t["app"] - t.get("ask", 0)) / (t.get("tell", 0) + t.get("estimate", 0))
            for t in timings
        ]
    else:
        ratios = [t["app"] / o for t, o in zip(timings, optimizer, strict=True)]
    outside = [t["app"] - sum(t.get(p, 0.0) for p in PHASES) for t in timings]
    return {
        "algorithm": algorithm,
        "cache": cache,
        "rankings": len(timings),
        **phases,
        "outside": med(outside),
        "optimizer": med(optimizer),
        "ratio": med(ratios),
        "ratio_p90": float(np.percentile(ratios, 90)),
    }


def endpoint_costs(server_pgid: int, client: Client, token: str, n: int) -> list[dict[str, Any]]:
    """Server CPU and round trip per request for the participant's frequent requests."""
    doc = client.call(token, "GET", SESSION).json()
    ids = [c["id"] for c in doc["query"]["candidates"]]
    # One ranking first: the predicted best exists only after it.
    body = {"query_id": doc["query"]["id"], "ranking": ids, "client_event_id": str(uuid.uuid4())}
    doc = client.call(token, "POST", f"{SESSION}/rankings", body).json()
    cid = doc["query"]["candidates"][0]["id"]
    qid = doc["query"]["id"]

    def view() -> dict[str, Any]:
        return {
            "client_event_id": str(uuid.uuid4()),
            "clip_kind": "candidate",
            "candidate_id": cid,
            "query_id": qid,
            "kind": "ended",
            "position_s": 5.0,
            "watched_fraction": 1.0,
        }

    requests: list[tuple[str, str, str, Any]] = [
        ("GET /session", "GET", SESSION, None),
        ("POST /plays", "POST", f"{SESSION}/plays", {"candidate_id": cid, "kind": "candidate"}),
        ("POST /views", "POST", f"{SESSION}/views", view),
        # A ranking's clip events as the participant app sends them: three plays, and a
        # start and an end record for each, in one request.
        (
            "POST /events (3 plays, 6 records)",
            "POST",
            f"{SESSION}/events",
            lambda: {
                "plays": [
                    {"client_event_id": str(uuid.uuid4()), "candidate_id": cid, "kind": "candidate"}
                    for _ in range(3)
                ],
                "views": [view() for _ in range(6)],
            },
        ),
        ("GET /predicted-best", "GET", f"{SESSION}/predicted-best", None),
    ]
    rows = []
    for label, method, path, body in requests:
        for _ in range(5):  # warm up
            client.call(token, method, path, body() if callable(body) else body)
        cpu0, wall = group_cpu_seconds(server_pgid), []
        for _ in range(n):
            t0 = time.perf_counter()
            r = client.call(token, method, path, body() if callable(body) else body)
            wall.append(time.perf_counter() - t0)
        cpu = group_cpu_seconds(server_pgid) - cpu0
        app = parse_timing(r.headers.get("server-timing", "")).get("app", float("nan"))
        rows.append(
            {
                "endpoint": label,
                "cpu_ms": cpu / n * 1000,
                "p50_ms": statistics.median(wall) * 1000,
                "last_app_ms": app,
            }
        )
    return rows


def run(args: argparse.Namespace, workdir: Path) -> tuple[list[dict], list[dict], str]:
    from preflab.pilot.local import LocalServer

    domains, note = domains_dir(workdir)
    optimizer = optimizer_settings(args.n_particles, args.belief)
    rows, costs = [], []
    caches = ("on", "off") if args.cache == "both" else (args.cache,)
    for algorithm in args.algorithms:
        for cache in caches:
            tag = f"{algorithm}-{cache}"
            print(f"running {tag} ...", file=sys.stderr, flush=True)
            with database(args.database, workdir, tag) as url:
                env = {"PREFLAB_OPTIMIZER_CACHE_SIZE": "64" if cache == "on" else "0"}
                server = LocalServer(
                    database_url=url,
                    workdir=workdir / tag,
                    admin_token=ADMIN,
                    workers=args.workers,
                    domains_dir=domains,
                    env=env,
                )
                with server:
                    client = Client(server.url)
                    protocol = PROTOCOL.format(
                        optimizer=json.dumps(optimizer),
                        iterations=args.iterations,
                        algorithm=algorithm,
                    )
                    study = client.study(protocol)
                    tokens = client.participants(study, args.participants + 1)
                    rng = np.random.default_rng(args.seed)
                    timings: list[dict[str, float]] = []
                    for token in tokens[:-1]:
                        timings += walk(client, token, rng)
                    rows.append(summarise(algorithm, cache, timings))
                    if algorithm == args.algorithms[0] and cache == caches[0]:
                        last = tokens[-1]
                        client.call(last, "POST", f"{SESSION}/consent", {"agree": True})
                        client.call(last, "POST", f"{SESSION}/instructions/done")
                        assert server.process is not None
                        costs = endpoint_costs(
                            server.process.pid, client, last, args.endpoint_requests
                        )
    return rows, costs, f"optimizer {json.dumps(optimizer)}, domain {note}"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--algorithms", nargs="+", default=["cmaes-ig", "cmaes", "infogain"])
    parser.add_argument("--cache", choices=("on", "off", "both"), default="both")
    parser.add_argument("--database", choices=("sqlite", "postgres"), default="sqlite")
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--participants", type=int, default=4)
    parser.add_argument("--iterations", type=int, default=30, help="rankings per participant")
    parser.add_argument("--n-particles", type=int, help="override the protocol's particle count")
    parser.add_argument(
        "--belief",
        choices=("study", "resample-move", "importance-weights"),
        default="study",
        help="the study protocol's belief setting, or one of the two schemes",
    )
    parser.add_argument("--endpoint-requests", type=int, default=200)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, help="append the tables to this markdown file")
    args = parser.parse_args()

    load_before = os.getloadavg()
    with tempfile.TemporaryDirectory(prefix="preflab-overhead-") as tmp:
        rows, costs, setup = run(args, Path(tmp))
    cols = ["app", *PHASES, "outside", "optimizer", "ratio", "ratio_p90"]
    lines = [
        f"Overhead benchmark ({time.strftime('%Y-%m-%d %H:%M')}, {platform.machine()}, "
        f"Python {platform.python_version()}, load average before "
        f"{load_before[0]:.1f} / {load_before[1]:.1f}): {args.database}, {args.workers} "
        f"worker(s), {args.participants} participants one after another, {args.iterations} "
        f"rankings each, one request at a time; {setup}.",
        "",
        "Medians over every ranking, in ms (outside: the app's time not in any phase: body "
        "parsing, validation, routing, serialising the answer).",
        "",
        "| algorithm | optimizer cache | rankings | " + " | ".join(cols) + " |",
        "|" + "---|" * (len(cols) + 3),
    ]
    for r in rows:
        cells = [f"{r[c]:.2f}" for c in cols]
        head = f"| {r['algorithm']} | {r['cache']} | {r['rankings']} | "
        lines.append(head + " | ".join(cells) + " |")
    if costs:
        lines += [
            "",
            f"Server CPU per request ({args.endpoint_requests} sequential requests each, the "
            "server's process group's user + system time; on PostgreSQL the database "
            "server's own CPU is not included):",
            "",
            "| endpoint | server CPU ms / request | round trip p50 ms | app ms (last) |",
            "|---|---|---|---|",
        ]
        for c in costs:
            lines.append(
                f"| {c['endpoint']} | {c['cpu_ms']:.2f} | {c['p50_ms']:.2f} | "
                f"{c['last_app_ms']:.2f} |"
            )
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        with args.out.open("a", encoding="utf-8") as f:
            f.write(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
