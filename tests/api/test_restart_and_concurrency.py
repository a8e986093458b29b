"""Sessions survive restarts; concurrent requests never lose or double an update.

"Two server processes" are two independent apps on one database: each has its
own optimizer cache and its own per-participant locks, so only the database's
version claim keeps them correct together (as it must between processes).
"""

from __future__ import annotations

import threading
import uuid
from pathlib import Path
from typing import Any

import pytest
from factories import Researcher, app_client, make_settings, protocol_yaml, start_participant

# The database matters here: every test runs on SQLite and on PostgreSQL.
pytestmark = pytest.mark.both_backends


def race(calls: list[tuple[Any, dict[str, Any], dict[str, str]]]) -> list[Any]:
    """POST each (client, ranking body, headers) from its own thread, all at once."""
    results: list[Any] = [None] * len(calls)
    barrier = threading.Barrier(len(calls))

    def send(i: int) -> None:
        client, body, headers = calls[i]
        barrier.wait()
        results[i] = client.post("/api/v1/session/rankings", json=body, headers=headers)

    threads = [threading.Thread(target=send, args=(i,)) for i in range(len(calls))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    return results


def _body(doc, order=(2, 0, 1), event=None):
    cands = doc["query"]["candidates"]
    return {
        "query_id": doc["query"]["id"],
        "ranking": [cands[i]["id"] for i in order],
        "client_event_id": event or str(uuid.uuid4()),
    }


def test_restart_mid_trial_resumes_the_same_pending_query(
    fresh_database_url: str, tmp_path: Path
) -> None:
    settings = make_settings(fresh_database_url, tmp_path)
    proto = protocol_yaml(min_iterations=1, max_iterations=5)
    with app_client(settings) as first:
        researcher = Researcher(first)
        study = researcher.create_study(proto)
        (created,) = researcher.add_participants(study["id"], count=1)
        p = start_participant(first, created["token"])
        p.consent()
        p.instructions_done()
        p.rank()
        p.favorite(1)
        p.rank()
        before = p.session()
    assert before["trial"]["iteration"] == 2 and before["favorite"] is not None

    # A new app on the same database: no cached optimizer, nothing in memory.
    with app_client(settings) as second:
        p.client = second
        after = p.session()
        assert after == before
        # Ranking continues from the stored optimizer state, exactly as the first app would.
        p.rank()
        p.rank()
        assert p.doc["trial"]["iteration"] == 4
        from preflab.services.replay import verify_study

        (report, *_) = verify_study(ctx=second.app.state.context, study_id=study["id"])
        assert report["match"], report["problems"]
        assert report["n_rankings"] == 4


def test_replay_from_the_seed_equals_the_stored_state_for_every_algorithm(
    sqlite_database_url: str, tmp_path: Path
) -> None:
    """Every algorithm's stored state is what a replay from its seed gives, and a tampered
    ranking is caught. 300 particles instead of 2,000: replay re-runs Infogain's search,
    whose cost is in the particles; exactness does not depend on their number."""
    proto = protocol_yaml(
        blocks=[
            {
                "name": "b1",
                "domain": "synthetic-d6",
                "algorithms": ["cmaes-ig", "cmaes", "infogain", "random"],
                "variants": ["a", "b", "c", "d"],
            }
        ],
        min_iterations=2,
        max_iterations=4,
        n_particles=300,
    )
    with app_client(make_settings(sqlite_database_url, tmp_path)) as client:
        researcher = Researcher(client)
        study = researcher.create_study(proto)
        (created,) = researcher.add_participants(study["id"], count=1)
        p = start_participant(client, created["token"])
        p.complete(finish_early_after=3)
        from preflab.services.replay import verify_study, verify_trial

        reports = verify_study(ctx=client.app.state.context, study_id=study["id"])
        assert sorted(r["algorithm"] for r in reports) == [
            "cmaes",
            "cmaes-ig",
            "infogain",
            "random",
        ]
        assert all(r["match"] for r in reports), [r["problems"] for r in reports]

        # The check can fail: tamper with one stored ranking and replay disagrees.
        from sqlalchemy import select

        from preflab.db.models import Ranking

        ctx = client.app.state.context
        with ctx.db.write() as s:
            row = s.scalars(select(Ranking).where(Ranking.iteration == 1)).first()
            row.ranking = list(reversed(row.ranking))
            trial_id = row.trial_id
        report = verify_trial(ctx=ctx, trial_id=trial_id)
        assert not report["match"] and report["problems"]


def test_concurrent_submits_of_one_participant_apply_exactly_one(
    fresh_database_url: str, tmp_path: Path
) -> None:
    settings = make_settings(fresh_database_url, tmp_path)
    with app_client(settings) as a, app_client(settings) as b:
        researcher = Researcher(a)
        study = researcher.create_study(protocol_yaml(max_iterations=10))
        people = researcher.add_participants(study["id"], count=6)
        for round_ in range(3):
            for created in people:
                p = start_participant(a, created["token"])
                if p.doc["step"] == "consent":
                    p.consent()
                    p.instructions_done()
                doc = p.session()
                # Two different rankings of the same query, one to each "process".
                results = race(
                    [
                        (a, _body(doc, (0, 1, 2)), p.headers),
                        (b, _body(doc, (2, 1, 0)), p.headers),
                    ]
                )
                statuses = sorted(r.status_code for r in results)
                assert statuses == [200, 409], [r.text for r in results]
                winner = next(r for r in results if r.status_code == 200).json()
                assert winner["trial"]["iteration"] == round_ + 1
                assert p.session()["query"] == winner["query"]
        rows = researcher.export_rows(study["id"], "rankings")
        assert len({r["response_id"] for r in rows}) == 6 * 3
        assert len(rows) == 6 * 3 * 3
        # Both apps stepped optimizers; the stored states still equal a replay.
        from preflab.services.replay import verify_study

        reports = verify_study(ctx=b.app.state.context, study_id=study["id"])
        assert all(r["match"] for r in reports), [r["problems"] for r in reports]


def test_duplicate_submit_racing_in_two_processes_is_stored_once(
    fresh_database_url: str, tmp_path: Path
) -> None:
    settings = make_settings(fresh_database_url, tmp_path)
    with app_client(settings) as a, app_client(settings) as b:
        researcher = Researcher(a)
        study = researcher.create_study(protocol_yaml(max_iterations=10))
        (created,) = researcher.add_participants(study["id"], count=1)
        p = start_participant(a, created["token"])
        p.consent()
        p.instructions_done()
        for _ in range(4):
            body = _body(p.session())
            results = race([((a, b)[i % 2], body, p.headers) for i in range(4)])
            assert [r.status_code for r in results] == [200] * 4, [r.text for r in results]
            answers = [r.json() for r in results]
            assert all(ans == answers[0] for ans in answers)
        rows = researcher.export_rows(study["id"], "rankings")
        assert len(rows) == 4 * 3


def test_many_participants_in_parallel_each_advance_correctly(
    database_url: str, tmp_path: Path
) -> None:
    with app_client(make_settings(database_url, tmp_path)) as client:
        researcher = Researcher(client)
        study = researcher.create_study(protocol_yaml(min_iterations=1, max_iterations=4))
        people = researcher.add_participants(study["id"], count=8)
        errors: list[BaseException] = []

        def run(token: str) -> None:
            try:
                p = start_participant(client, token)
                p.complete(extras=False)
            except BaseException as exc:
                errors.append(exc)

        threads = [threading.Thread(target=run, args=(c["token"],)) for c in people]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        assert not errors, errors
        rows = researcher.export_rows(study["id"], "participants")
        assert [r["step"] for r in rows] == ["done"] * 8
        assert len(researcher.export_rows(study["id"], "rankings")) == 8 * 2 * 4 * 3


@pytest.mark.parametrize("n", [2])
def test_participant_creation_is_serialised_per_study(
    fresh_database_url: str, tmp_path: Path, n: int
) -> None:
    settings = make_settings(fresh_database_url, tmp_path)
    with app_client(settings) as a, app_client(settings) as b:
        researcher_a, researcher_b = Researcher(a), Researcher(b)
        study = researcher_a.create_study("dennler2025-handover-gesture-synthetic")
        out: list = []

        def add(r: Researcher) -> None:
            out.extend(r.add_participants(study["id"], count=6))

        threads = [threading.Thread(target=add, args=(r,)) for r in (researcher_a, researcher_b)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        assert len(out) == 12
        # Twelve distinct condition orders: no two creations read the same fill.
        assert len({p["condition_key"] for p in out}) == 12
        assert len({p["label"] for p in out}) == 12


@pytest.mark.slow
def test_two_server_processes_on_one_database(fresh_database_url: str, tmp_path: Path) -> None:
    """Two real `preflab serve` processes: racing rankings of one participant, over HTTP."""
    import os
    import subprocess
    import sys

    import httpx
    from factories import ADMIN_TOKEN, PROTOCOLS_DIR, free_port, wait_for_http

    env = {k: v for k, v in os.environ.items() if not k.startswith("PREFLAB_")}
    env.update(
        PREFLAB_DATABASE_URL=fresh_database_url,
        PREFLAB_ADMIN_TOKEN=ADMIN_TOKEN,
        PREFLAB_PROTOCOLS_DIR=str(PROTOCOLS_DIR),
        PREFLAB_DOMAINS_DIR=str(tmp_path / "domains"),
        PREFLAB_FRONTEND_DIST=str(tmp_path / "dist"),
        PREFLAB_CLIPS_ENABLED="false",
    )
    preflab = str(Path(sys.executable).with_name("preflab"))
    ports = [free_port(), free_port()]
    procs = [
        subprocess.Popen(
            [preflab, "serve", "--port", str(port), "--log-level", "warning"],
            cwd=tmp_path,
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        for port in ports
    ]
    try:
        bases = [f"http://127.0.0.1:{port}" for port in ports]
        for base in bases:
            wait_for_http(f"{base}/api/v1/health", timeout=60)
        clients = [httpx.Client(base_url=base, timeout=60) for base in bases]
        researcher = Researcher(clients[0])
        study = researcher.create_study(protocol_yaml(max_iterations=12))
        people = researcher.add_participants(study["id"], count=3)
        for created in people:
            p = start_participant(clients[0], created["token"])
            p.consent()
            p.instructions_done()
            for i in range(4):
                doc = p.session()
                if i % 2 == 0:  # two different rankings of the query, one per process
                    calls = [
                        (clients[0], _body(doc, (0, 1, 2)), p.headers),
                        (clients[1], _body(doc, (2, 1, 0)), p.headers),
                    ]
                    statuses = sorted(r.status_code for r in race(calls))
                    assert statuses == [200, 409]
                else:  # the same ranking sent to both processes twice
                    body = _body(doc)
                    results = race([(clients[j % 2], body, p.headers) for j in range(4)])
                    assert {r.status_code for r in results} == {200}
                    assert all(r.json() == results[0].json() for r in results)
            assert p.session()["trial"]["iteration"] == 4
        rows = researcher.export_rows(study["id"], "rankings")
        assert len(rows) == 3 * 4 * 3
        for c in clients:
            c.close()
    finally:
        for proc in procs:
            proc.terminate()
        for proc in procs:
            proc.wait(timeout=30)
    # Both processes stepped optimizers of the same trials: the stored states equal a replay.
    from preflab.services.replay import verify_study

    with app_client(make_settings(fresh_database_url, tmp_path)) as client:
        reports = verify_study(ctx=client.app.state.context, study_id=study["id"])
    assert len(reports) == 3 and all(r["match"] for r in reports), reports
