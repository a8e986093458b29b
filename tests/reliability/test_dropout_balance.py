"""Balance that survives dropouts: 50 arrivals through the enrol endpoint, 30 % of them
abandoning at a random point, arriving two at a time; the participants who complete end
up balanced across the condition orders within 1. On SQLite and PostgreSQL.

Abandoned sessions give their place back once they are idle past the protocol's activity
timeout (30 minutes). As in a real study, whose timeout is short beside its weeks of
recruitment, the people keep arriving for longer than that: each pair arrives after the
last pair's abandoned places were freed (the abandoners' last actions are moved 31
minutes into the past instead of waiting for them), so only abandoners among the very
last arrivals leave a place empty. (With
more people at once, balance within 1 holds in most runs, not all: benchmarks/balance.py;
that two arrivals at once never take one last place is tested in test_online_study.py.)
"""

from __future__ import annotations

import threading
from collections import Counter
from typing import Any

import numpy as np
import pytest
from factories import (
    Participant,
    Researcher,
    age_participant,
    app_client,
    make_settings,
    protocol_yaml,
)

pytestmark = [pytest.mark.slow, pytest.mark.both_backends]

ARRIVALS = 50
ABANDON_SHARE = 0.3
AT_ONCE = 2
TIMEOUT_MINUTES = 30

PROTOCOL = protocol_yaml(
    name="dropouts",
    blocks=[
        {
            "name": "b1",
            "domain": "synthetic-d4",
            "algorithms": ["cmaes-ig", "cmaes", "random"],
            "variants": ["v1", "v2", "v3"],
        }
    ],
    min_iterations=1,
    max_iterations=1,
    questionnaire=False,
    block_ranking=False,
    extra=f"assignment: {{activity_timeout_minutes: {TIMEOUT_MINUTES}, "
    f"unstarted_timeout_minutes: {TIMEOUT_MINUTES}}}\n",
)
# Where a person who abandons stops: before consent, after consent, after the
# instructions, or after their first of the three trials.
STOPS = ("joined", "consented", "instructed", "ranked_once")


def _walk(p: Participant, stop: str | None) -> bool:
    """Go through the session, or stop at ``stop``; True if the session completed."""
    p.session()
    if stop == "joined":
        return False
    p.consent()
    if stop == "consented":
        return False
    p.instructions_done()
    if stop == "instructed":
        return False
    p.rank()
    if stop == "ranked_once":
        return False
    while p.doc["step"] != "done":
        p.rank()
    return True


def test_completed_participants_stay_balanced_when_30_percent_abandon(
    fresh_database_url: str, tmp_path: Any
) -> None:
    rng = np.random.default_rng(2026)
    abandons = rng.random(ARRIVALS) < ABANDON_SHARE
    stops = [STOPS[int(i)] for i in rng.integers(len(STOPS), size=ARRIVALS)]
    with app_client(make_settings(fresh_database_url, tmp_path)) as client:
        researcher = Researcher(client)
        study = researcher.create_study(PROTOCOL)
        n_orders = len(researcher.get(f"/api/v1/studies/{study['id']}").json()["conditions"])
        outcomes: dict[int, bool] = {}
        tokens: dict[int, str] = {}
        errors: list[BaseException] = []
        lock = threading.Lock()

        def arrive(i: int) -> None:
            try:
                r = researcher.post(
                    f"/api/v1/studies/{study['id']}/enrol", json={"external_id": f"panel-{i}"}
                )
                assert r.status_code == 201, r.text
                tokens[i] = r.json()["token"]
                done = _walk(
                    Participant(client, r.json()["token"]), stops[i] if abandons[i] else None
                )
                with lock:
                    outcomes[i] = done
            except BaseException as exc:  # reported below, with its arrival
                errors.append(exc)

        for wave in range(0, ARRIVALS, AT_ONCE):
            threads = [
                threading.Thread(target=arrive, args=(i,))
                for i in range(wave, min(wave + AT_ONCE, ARRIVALS))
            ]
            for t in threads:
                t.start()
            for t in threads:
                t.join(120)
            # The next people arrive after this wave's abandoners went quiet for good.
            for i in range(wave, min(wave + AT_ONCE, ARRIVALS)):
                if abandons[i] and i in tokens:
                    age_participant(client, tokens[i], TIMEOUT_MINUTES + 1)
        assert not errors, errors

        rows = researcher.export_rows(study["id"], "participants")
        completed = Counter(r["condition_key"] for r in rows if r["outcome"] == "completed")
        dropped = [r for r in rows if r["outcome"] == "timed_out"]
        assert len(rows) == ARRIVALS
        assert sum(outcomes.values()) == sum(completed.values()) == ARRIVALS - int(abandons.sum())
        assert len(dropped) == int(abandons.sum())
        counts = [completed.get(c["key"], 0) for c in researcher.get(
            f"/api/v1/studies/{study['id']}").json()["conditions"]]  # fmt: skip
        assert len(counts) == n_orders
        assert max(counts) - min(counts) <= 1, counts
        # Without giving places back, orders would be filled by arrivals, not completions:
        # the same arrivals round-robin over the orders leave the completions uneven.
        by_arrival = Counter(i % n_orders for i in range(ARRIVALS) if not abandons[i])
        assert max(by_arrival.values()) - min(by_arrival.values()) > 1
