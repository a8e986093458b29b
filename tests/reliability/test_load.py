"""Load: 50 simulated participants at once, 10 CMA-ES-IG rankings each, on a Blossom domain.

Runs against a real ``preflab serve`` process on SQLite (one worker) and on
PostgreSQL (two workers). Passing means: no request failed, every participant
finished, and the export holds every acknowledged ranking exactly once, as
sent, and nothing else. Clip rendering is off here: it runs in processes of
its own, queued per query, and would only add CPU load to a test of the
server's bookkeeping. How fast it was is measured by benchmarks/load.py, not
asserted here (the machine is shared).
"""

from __future__ import annotations

from collections import Counter
from typing import Any

import pytest
from reliability_support import create_study, pilot_config, single_trial_protocol

PARTICIPANTS = 50
ITERATIONS = 10

pytestmark = [pytest.mark.slow, pytest.mark.both_backends]


def test_fifty_concurrent_participants_lose_and_double_nothing(
    fresh_database_url: str, start_server: Any
) -> None:
    from preflab.pilot import PilotRun, format_summary, summarise
    from preflab.pilot.runner import export_rows

    workers = 1 if fresh_database_url.startswith("sqlite") else 2
    server = start_server(fresh_database_url, workers=workers)
    study = create_study(server.url, single_trial_protocol(iterations=ITERATIONS))
    config = pilot_config(
        server.url,
        study["id"],
        participants=PARTICIPANTS,
        concurrency=PARTICIPANTS,
        noise="plackett-luce",
        finish="never",
        seed=3,
    )
    result = PilotRun(config).run()
    summary = summarise(result)
    print(format_summary(summary))

    assert result.errors == []
    assert [p.label for p in result.participants if not p.done] == []
    # Every answer was a success. (A kept-alive connection the server closed just as
    # the client reused it is resent once, as browsers do; a resend that failed too
    # would be in result.errors.)
    unexpected = {
        row["endpoint"]: row["statuses"]
        for row in summary["latency"]
        if any(not code.startswith("2") for code in row["statuses"])
    }
    assert unexpected == {}

    check = summary["data_check"]
    assert check["acknowledged"] == PARTICIPANTS * ITERATIONS
    assert check["stored_once"] == PARTICIPANTS * ITERATIONS
    assert (check["missing"], check["duplicated"], check["changed"]) == ([], [], [])
    assert check["stored_unacknowledged"] == []

    rows = export_rows(server.url, config.researcher_token, study["id"], "rankings")
    per_response = Counter(r["response_id"] for r in rows)
    assert len(per_response) == PARTICIPANTS * ITERATIONS
    assert set(per_response.values()) == {3}  # k = 3 rows per ranking, one per candidate
    trials = export_rows(server.url, config.researcher_token, study["id"], "trials")
    assert sorted(int(t["n_rankings"]) for t in trials) == [ITERATIONS] * PARTICIPANTS
    assert {t["status"] for t in trials} == {"finished"}
    participants = export_rows(server.url, config.researcher_token, study["id"], "participants")
    assert {p["step"] for p in participants} == {"done"}
    assert summary["exported_as_simulated"] == PARTICIPANTS
