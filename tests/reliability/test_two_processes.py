"""Two ``preflab serve`` processes behind one address on one PostgreSQL database.

A round-robin proxy sends consecutive requests to alternating processes, so a
participant's every other request lands where the optimizer cache is stale
and only the database's version claim keeps the two correct together. Then
duplicate submits race through the proxy: the same ranking sent four times at
once is applied once and answered identically; four different rankings of
one query at once apply exactly one (no lost update), the others get 409.
"""

from __future__ import annotations

import os
import subprocess
import sys
import uuid
from collections import Counter
from collections.abc import Iterator
from typing import Any

import httpx
import pytest
from factories import ADMIN_TOKEN, require_postgres, temporary_postgres_database
from reliability_support import (
    Alternator,
    create_study,
    pilot_config,
    post_all_at_once,
    serve_asgi,
    two_trial_protocol,
)

pytestmark = [pytest.mark.postgres, pytest.mark.slow]

RESEARCHER = {"Authorization": f"Bearer {ADMIN_TOKEN}"}


@pytest.fixture
def postgres_url() -> Iterator[str]:
    require_postgres()
    with temporary_postgres_database("preflab_two") as url:
        yield url


def test_two_processes_on_one_postgres_lose_and_double_nothing(
    postgres_url: str, start_server: Any
) -> None:
    from preflab.pilot import PilotRun, summarise
    from preflab.pilot.runner import export_rows

    first = start_server(postgres_url)
    second = start_server(postgres_url)
    proxy = Alternator([first.url, second.url])
    with serve_asgi(proxy) as url:
        study = create_study(url, two_trial_protocol(min_iterations=2, max_iterations=4))

        # A pilot through the proxy: every participant alternates between processes.
        result = PilotRun(
            pilot_config(
                url,
                study["id"],
                participants=10,
                concurrency=10,
                noise="plackett-luce",
                finish="never",
                seed=9,
            )
        ).run()
        summary = summarise(result)
        assert result.errors == []
        assert all(p.done for p in result.participants)
        check = summary["data_check"]
        assert check["ok"] and check["acknowledged"] == 10 * 2 * 4
        assert check["stored_unacknowledged"] == []
        assert min(proxy.counts) >= 0.4 * sum(proxy.counts), proxy.counts

        # Racing duplicates, each request of a race on alternating processes.
        created = httpx.post(
            f"{url}/api/v1/studies/{study['id']}/participants",
            json={"labels": [f"dup-{i}" for i in range(6)]},
            headers=RESEARCHER,
        ).json()
        for person in created:
            _race_one_participant(url, person["token"])

        rows = export_rows(url, ADMIN_TOKEN, study["id"], "rankings")
        dup_ids = {str(p["id"]) for p in created}
        responses = Counter(
            (r["participant_id"], r["client_event_id"])
            for r in rows
            if r["participant_id"] in dup_ids and r["rank"] == "1"
        )
        assert len(responses) == 6 * 2 and set(responses.values()) == {1}

    verify = subprocess.run(
        [sys.executable, "-m", "preflab.cli", "verify", str(study["id"])],
        env={**os.environ, **first.environment()},
        cwd=first.workdir,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert verify.returncode == 0, verify.stdout + verify.stderr
    n_trials = 10 * 2 + 6  # the racing participants are still in their first trial
    assert f"{n_trials} of {n_trials} trials reproduce" in verify.stdout


def _race_one_participant(url: str, token: str) -> None:
    headers = {"X-Participant-Token": token}
    with httpx.Client(base_url=url, timeout=60) as client:
        assert client.post("/api/v1/session/consent", json={"agree": True}, headers=headers)
        doc = client.post("/api/v1/session/instructions/done", headers=headers).json()
    cands = [c["id"] for c in doc["query"]["candidates"]]

    # The same ranking four times at once: applied once, the same answer to all.
    same = {"query_id": doc["query"]["id"], "ranking": cands, "client_event_id": str(uuid.uuid4())}
    replies = post_all_at_once(url, "/api/v1/session/rankings", [same] * 4, headers)
    assert [r.status_code for r in replies] == [200] * 4, [r.text for r in replies]
    answers = [r.json() for r in replies]
    assert all(a == answers[0] for a in answers)
    after = answers[0]
    assert after["trial"]["iteration"] == 1

    # Four different rankings of the next query at once: exactly one wins.
    nxt = [c["id"] for c in after["query"]["candidates"]]
    orders = [nxt, nxt[::-1], [nxt[1], nxt[0], nxt[2]], [nxt[2], nxt[0], nxt[1]]]
    bodies = [
        {"query_id": after["query"]["id"], "ranking": o, "client_event_id": str(uuid.uuid4())}
        for o in orders
    ]
    replies = post_all_at_once(url, "/api/v1/session/rankings", bodies, headers)
    statuses = sorted(r.status_code for r in replies)
    assert statuses == [200, 409, 409, 409], [r.text for r in replies]
    winner = next(r for r in replies if r.status_code == 200).json()
    for loser in (r for r in replies if r.status_code == 409):
        body = loser.json()
        assert body["code"] in ("stale_query", "concurrent_update")
        if body["code"] == "stale_query":
            assert body["query"] == winner["query"]  # the loser is shown the current query
    with httpx.Client(base_url=url, timeout=60) as client:
        now = client.get("/api/v1/session", headers=headers).json()
    assert now == winner and now["trial"]["iteration"] == 2
