"""The participant version claim, forced into the race it exists for.

Request A computes a ranking step from a snapshot; while it computes, request
B (another "process": separate caches and locks) commits its own ranking of
the same query. A's claim must then fail, and A must decide afresh from the
new state: a different ranking becomes a 409 stale query, the same
client_event_id becomes B's answer. Nothing is stored twice.
"""

from __future__ import annotations

import threading
import uuid
from pathlib import Path

import pytest
from factories import Researcher, app_client, make_settings, protocol_yaml, start_participant

from preflab.errors import StaleQuery
from preflab.services import session
from preflab.services.session import events
from preflab.services.session.ranking import RankingStep

# The database matters here: every test runs on SQLite and on PostgreSQL.
pytestmark = pytest.mark.both_backends


def _at_first_query(client):
    """A study of one 10-ranking trial and a participant at its first query: the researcher,
    the study, the participant as created, its session driver and its document."""
    researcher = Researcher(client)
    study = researcher.create_study(protocol_yaml(max_iterations=10))
    (created,) = researcher.add_participants(study["id"], count=1)
    p = start_participant(client, created["token"])
    p.consent()
    return researcher, study, created, p, p.instructions_done()


def _ranked(doc, order):
    cands = doc["query"]["candidates"]
    return [cands[i]["id"] for i in order]


@pytest.mark.parametrize("same_event", [False, True])
def test_a_step_computed_from_an_old_snapshot_is_never_stored(
    fresh_database_url: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, same_event: bool
) -> None:
    settings = make_settings(fresh_database_url, tmp_path)
    with app_client(settings) as a, app_client(settings) as b:
        researcher, study, created, p, doc = _at_first_query(a)
        ctx_a, ctx_b = a.app.state.context, b.app.state.context

        computing = threading.Event()
        b_done = threading.Event()
        real_compute = RankingStep.compute
        calls: list[str] = []

        def slow_compute(self, lap) -> None:
            calls.append(threading.current_thread().name)
            real_compute(self, lap)
            if threading.current_thread().name == "A" and len(calls) == 1:
                computing.set()
                assert b_done.wait(30)

        monkeypatch.setattr(RankingStep, "compute", slow_compute)
        event_a = str(uuid.uuid4())
        event_b = event_a if same_event else str(uuid.uuid4())
        order_b = [0, 1, 2] if same_event else [2, 1, 0]
        outcome: dict[str, object] = {}

        def run_a() -> None:
            try:
                outcome["a"] = session.submit_ranking(
                    ctx=ctx_a,
                    token=created["token"],
                    query_id=doc["query"]["id"],
                    ranking=_ranked(doc, [0, 1, 2]),
                    client_event_id=event_a,
                )
            except Exception as exc:
                outcome["a"] = exc

        thread = threading.Thread(target=run_a, name="A")
        thread.start()
        assert computing.wait(30)
        outcome["b"] = session.submit_ranking(
            ctx=ctx_b,
            token=created["token"],
            query_id=doc["query"]["id"],
            ranking=_ranked(doc, order_b),
            client_event_id=event_b,
        )
        b_done.set()
        thread.join(30)

        if same_event:
            assert outcome["a"] == outcome["b"]  # the retry found B's stored answer
        else:
            assert isinstance(outcome["a"], StaleQuery)
            b_doc = outcome["b"].model_dump(mode="json", by_alias=True)  # type: ignore[attr-defined]
            assert outcome["a"].extra["query"] == b_doc["query"]
        rows = researcher.export_rows(study["id"], "rankings")
        assert len(rows) == 3
        assert [r["candidate_id"] for r in sorted(rows, key=lambda r: int(r["rank"]))] == (
            _ranked(doc, order_b)
        )
        assert p.session()["trial"]["iteration"] == 1
        from preflab.services.replay import verify_study

        (report,) = verify_study(ctx=ctx_a, study_id=study["id"])
        assert report["match"], report["problems"]


def test_an_event_read_before_a_ranking_is_read_again_before_it_is_stored(
    fresh_database_url: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """An event's snapshot is read outside its write transaction. A ranking stored in
    between moves the session to the next query, so the event must be decided from the
    new state: a play of the answered query is refused, not stored against it."""
    settings = make_settings(fresh_database_url, tmp_path)
    with app_client(settings) as client:
        researcher, study, created, _, doc = _at_first_query(client)
        ctx = client.app.state.context
        real_read = events.read_snapshot
        reads: list[str] = []

        def read_then_rank(s, ctx_, *, token):
            snap = real_read(s, ctx_, token=token)
            reads.append(snap.query.id if snap.query is not None else "")
            if len(reads) == 1:  # the ranking lands between the event's read and its write
                session.submit_ranking(
                    ctx=ctx,
                    token=token,
                    query_id=doc["query"]["id"],
                    ranking=_ranked(doc, [0, 1, 2]),
                    client_event_id=str(uuid.uuid4()),
                )
            return snap

        monkeypatch.setattr(events, "read_snapshot", read_then_rank)
        play = {
            "client_event_id": str(uuid.uuid4()),
            "kind": "candidate",
            "candidate_id": doc["query"]["candidates"][0]["id"],
            "query_id": doc["query"]["id"],
        }
        with pytest.raises(StaleQuery) as refused:
            session.log_events(ctx=ctx, token=created["token"], plays=[play])
        assert reads[0] == doc["query"]["id"] and reads[1] != reads[0]
        assert refused.value.extra["query"]["id"] == reads[1]
        assert researcher.export_rows(study["id"], "plays") == []
