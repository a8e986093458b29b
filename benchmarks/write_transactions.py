"""Write transactions: how long each hot action holds one, in process, one at a time.

On SQLite only one transaction of the process writes at a time (the
process's write lock, ``Database.write``), so at a real pace the number of
participants one worker serves is bounded by how long the actions of a
ranking hold it: the favorite, the ranking itself and the batch of clip
events (three plays and their six viewing records, as the participant app
sends them). This benchmark times exactly that span (taking the lock, the
statements, the commit) for each action, calling the session services
directly on a fresh database, and also gives each action's whole time.

Participants are walked through a study of one CMA-ES-IG trial with the
shipped study protocol's optimizer settings on the Blossom gesture domain.

    .venv/bin/python benchmarks/write_transactions.py
    .venv/bin/python benchmarks/write_transactions.py --database postgres --rankings 20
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
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from load import ADMIN, PROTOCOL, database, domains_dir
from overhead import optimizer_settings

ACTIONS = ("favorite", "ranking", "events")


class WriteClock:
    """Records how long each ``Database.write`` block took, entering it included."""

    def __init__(self) -> None:
        self.spans: list[float] = []

    @contextmanager
    def installed(self) -> Iterator[None]:
        from preflab.db.engine import Database

        real = Database.write
        clock = self

        @contextmanager
        def timed(db: Database) -> Iterator[Any]:
            started = time.perf_counter()
            with real(db) as s:
                yield s
            clock.spans.append(time.perf_counter() - started)

        Database.write = timed  # type: ignore[method-assign]
        try:
            yield
        finally:
            Database.write = real  # type: ignore[method-assign]

    def timed(
        self,
        times: dict[str, dict[str, list[float]]],
        action: str,
        service: Any,
        ctx: Any,
        token: str,
        **kwargs: Any,
    ) -> Any:
        """Call a session service; record its whole time and its time in write transactions."""
        self.spans.clear()
        started = time.perf_counter()
        out = service(ctx=ctx, token=token, **kwargs)
        times[action]["whole"].append(time.perf_counter() - started)
        times[action]["held"].append(sum(self.spans))
        return out


def clip_events(doc: dict[str, Any]) -> tuple[list[dict], list[dict]]:
    """A ranking's clip events as the participant app sends them: each candidate played
    once, with the player's start and end records."""
    query = doc["query"]
    plays, views = [], []
    for c in query["candidates"]:
        plays.append(
            {
                "client_event_id": str(uuid.uuid4()),
                "kind": "candidate",
                "candidate_id": c["id"],
                "trajectory_id": None,
                "query_id": query["id"],
            }
        )
        for kind, fraction in (("play", 0.0), ("ended", 1.0)):
            views.append(
                {
                    "client_event_id": str(uuid.uuid4()),
                    "clip_kind": "candidate",
                    "candidate_id": c["id"],
                    "trajectory_id": None,
                    "query_id": query["id"],
                    "kind": kind,
                    "position_s": 5.0 * fraction,
                    "duration_s": 5.0,
                    "watched_fraction": fraction,
                    "client_time_ms": 1000.0 * (1 + fraction),
                }
            )
    return plays, views


def run(args: argparse.Namespace, workdir: Path) -> dict[str, dict[str, list[float]]]:
    from fastapi.testclient import TestClient

    from preflab.app import create_app
    from preflab.services import session
    from preflab.settings import Settings

    domains, _ = domains_dir(workdir)
    optimizer = optimizer_settings(None, "study")
    protocol = PROTOCOL.format(
        optimizer=json.dumps(optimizer), iterations=args.rankings, algorithm="cmaes-ig"
    )
    times: dict[str, dict[str, list[float]]] = {a: {"held": [], "whole": []} for a in ACTIONS}
    rng = np.random.default_rng(args.seed)
    clock = WriteClock()
    with database(args.database, workdir, "writes") as url:
        settings = Settings(
            database_url=url,
            admin_token=ADMIN,
            domains_dir=domains,
            frontend_dist=workdir / "dist",
            clips_enabled=False,
            clip_cache_dir=workdir / "clips",
            allowed_hosts="testserver",
        )
        app = create_app(settings)
        with TestClient(app) as http:
            admin = {"Authorization": f"Bearer {ADMIN}"}
            study = http.post("/api/v1/studies", json={"protocol": protocol}, headers=admin)
            study.raise_for_status()
            created = http.post(
                f"/api/v1/studies/{study.json()['id']}/participants",
                json={"labels": [f"w-{i}" for i in range(args.participants)], "simulated": True},
                headers=admin,
            )
            created.raise_for_status()
            ctx = app.state.context
            docs = {}
            for p in created.json():
                token = p["token"]
                for step in ("consent", "instructions/done"):
                    body = {"agree": True} if step == "consent" else {}
                    r = http.post(
                        f"/api/v1/session/{step}", json=body, headers={"X-Participant-Token": token}
                    )
                    r.raise_for_status()
                docs[token] = r.json()
            with clock.installed():
                for _ in range(args.rankings):
                    for token, doc in docs.items():
                        candidates = doc["query"]["candidates"]
                        plays, views = clip_events(doc)
                        clock.timed(times, "events", session.log_events, ctx, token,
                                    plays=plays, views=views)  # fmt: skip
                        # A favorite that changes the item (choosing the current one stores
                        # nothing and takes no write transaction).
                        current = (doc.get("favorite") or {}).get("trajectory_id")
                        pick = next(c["id"] for c in candidates if c["trajectory_id"] != current)
                        clock.timed(times, "favorite", session.set_favorite, ctx, token,
                                    candidate_id=pick)  # fmt: skip
                        order = [c["id"] for c in candidates]
                        answer = clock.timed(
                            times, "ranking", session.submit_ranking, ctx, token,
                            query_id=doc["query"]["id"],
                            ranking=[order[i] for i in rng.permutation(len(order))],
                            client_event_id=str(uuid.uuid4()),
                        )  # fmt: skip
                        docs[token] = answer.model_dump(mode="json", by_alias=True)
    return times


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--database", choices=("sqlite", "postgres"), default="sqlite")
    parser.add_argument("--participants", type=int, default=10)
    parser.add_argument("--rankings", type=int, default=25, help="rankings per participant")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, help="append the table to this markdown file")
    args = parser.parse_args()

    load_before = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as tmp:
        times = run(args, Path(tmp))
    lines = [
        f"Write transactions ({time.strftime('%Y-%m-%d %H:%M')}, {platform.machine()}, "
        f"Python {platform.python_version()}, load average before {load_before:.1f}): "
        f"{args.database}, {args.participants} participants x {args.rankings} rankings, one "
        "action at a time, cmaes-ig with the study protocol's optimizer; events: 3 plays and "
        "6 viewing records in one batch.",
        "",
        "| action | n | in the write transaction, median ms | p90 ms | whole action, median ms |",
        "|---|---|---|---|---|",
    ]
    for action in ACTIONS:
        held, whole = times[action]["held"], times[action]["whole"]
        p90 = float(np.percentile(held, 90)) * 1000
        lines.append(
            f"| {action} | {len(held)} | {statistics.median(held) * 1000:.2f} | {p90:.2f} | "
            f"{statistics.median(whole) * 1000:.2f} |"
        )
    text = "\n".join(lines)
    print(text)
    if args.out is not None:
        with args.out.open("a", encoding="utf-8") as f:
            f.write("\n" + text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
