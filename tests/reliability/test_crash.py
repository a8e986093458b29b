"""Crash: SIGKILL the server in the middle of a pilot, restart it on the same database.

What must hold afterwards: every ranking the client saw acknowledged is
stored (exactly once); every participant resumes exactly where the server
last told them they were (the same pending query, favorite and step), and a
request that was in flight at the kill is applied at most once when resent;
the optimizer state stored for every trial equals a replay of the stored
responses from the trial's seed (``preflab verify``).
"""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from collections import Counter
from typing import Any

import httpx
import pytest
from factories import ADMIN_TOKEN
from reliability_support import create_study, pilot_config, two_trial_protocol

pytestmark = [pytest.mark.slow, pytest.mark.both_backends]

PARTICIPANTS = 8
KILL_AFTER_ACKS = 20  # of 8 x 2 trials x 6 rankings = 96


def test_kill_9_mid_pilot_loses_nothing_acknowledged_and_resumes_exactly(
    fresh_database_url: str, start_server: Any
) -> None:
    from preflab.pilot import PilotRun
    from preflab.pilot.runner import export_rows

    server = start_server(fresh_database_url)
    study = create_study(server.url, two_trial_protocol(min_iterations=3, max_iterations=6))
    config = pilot_config(
        server.url,
        study["id"],
        participants=PARTICIPANTS,
        concurrency=PARTICIPANTS,
        noise="plackett-luce",
        finish="never",
        seed=5,
        retry_for=600.0,  # keep resending while the server is down, until stopped
    )
    run = PilotRun(config)
    outcome: list[Any] = []
    thread = threading.Thread(target=lambda: outcome.append(_run(run)), daemon=True)
    thread.start()
    deadline = time.monotonic() + 180
    while run.n_acked < KILL_AFTER_ACKS:
        assert time.monotonic() < deadline, "the pilot made no progress"
        assert thread.is_alive(), outcome
        time.sleep(0.01)

    server.kill()  # SIGKILL: no shutdown code, transactions cut wherever they were
    run.stop()
    thread.join(timeout=60)
    assert not thread.is_alive()
    (result,) = outcome
    assert not isinstance(result, BaseException), result
    assert result.stopped and result.errors == []
    acked_before = result.n_acked
    assert acked_before >= KILL_AFTER_ACKS
    in_flight = [p for p in result.participants if p.in_flight is not None]

    server.start()  # same port, same database
    expected: dict[str, list[str]] = {}  # client_event_id -> ranking, for every acknowledged one
    for p in result.participants:
        for a in p.acked:
            expected[a.client_event_id] = a.ranking
    with httpx.Client(base_url=server.url, timeout=60) as client:
        for p in result.participants:
            headers = {"X-Participant-Token": p.token}
            now = client.get("/api/v1/session", headers=headers)
            assert now.status_code == 200, now.text
            doc = now.json()
            if p.in_flight is None:
                # Nothing was on its way: exactly where the server last said.
                assert doc == p.last_doc, p.label
                continue
            path, body = p.in_flight
            if path.endswith("/favorite"):
                # Applied or not, the participant is still on the same query.
                assert doc["query"]["id"] == p.last_doc["query"]["id"], p.label
            if not path.endswith("/rankings"):
                continue  # a step change (consent, finish, answers): the next run carries on
            assert body is not None
            applied = doc != p.last_doc
            if not applied:
                assert doc["query"]["id"] == body["query_id"], p.label
            again = client.post(path, json=body, headers=headers)
            assert again.status_code == 200, again.text
            if applied:
                # Stored before the kill: the resend gets the stored answer, nothing new.
                assert again.json() == doc, p.label
            expected[body["client_event_id"]] = body["ranking"]

    # Rankings that reached the server before the kill but whose answer never came
    # back are stored (they were committed) and were just resent above.
    rows = export_rows(server.url, ADMIN_TOKEN, study["id"], "rankings")
    stored = _stored_rankings(rows)
    assert {e: stored.get(e) for e in expected} == expected
    assert set(Counter(r["client_event_id"] for r in rows).values()) <= {3}

    # The same pilot again (same seed: the same participants) finishes everyone.
    finish = PilotRun(
        pilot_config(
            server.url,
            study["id"],
            participants=PARTICIPANTS,
            concurrency=PARTICIPANTS,
            noise="plackett-luce",
            finish="never",
            seed=5,
        )
    ).run()
    assert finish.errors == []
    assert all(p.done for p in finish.participants)
    for p in finish.participants:
        for a in p.acked:
            expected[a.client_event_id] = a.ranking
    rows = export_rows(server.url, ADMIN_TOKEN, study["id"], "rankings")
    stored = _stored_rankings(rows)
    assert stored == expected  # every acknowledged ranking once, and nothing else
    assert len(stored) == PARTICIPANTS * 2 * 6
    print(
        f"{acked_before} rankings acknowledged before the kill; in flight at the kill: "
        f"{[p.in_flight[0] for p in in_flight if p.in_flight]}"
    )

    verify = subprocess.run(
        [sys.executable, "-m", "preflab.cli", "verify", str(study["id"])],
        env={**os.environ, **server.environment()},
        cwd=server.workdir,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert verify.returncode == 0, verify.stdout + verify.stderr
    assert f"{PARTICIPANTS * 2} of {PARTICIPANTS * 2} trials reproduce" in verify.stdout


def _run(run: Any) -> Any:
    try:
        return run.run()
    except BaseException as exc:  # handed to the test thread
        return exc


def _stored_rankings(rows: list[dict[str, str]]) -> dict[str, list[str]]:
    """client_event_id -> candidate ids by rank, from the long rankings export."""
    by_event: dict[str, list[tuple[int, str]]] = {}
    for r in rows:
        by_event.setdefault(r["client_event_id"], []).append((int(r["rank"]), r["candidate_id"]))
    return {e: [c for _, c in sorted(v)] for e, v in by_event.items()}
