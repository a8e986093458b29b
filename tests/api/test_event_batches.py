"""Plays and viewing records sent in batches: stored together in order, or not at all;
resends are stored once; the per-participant limits count the whole batch."""

from __future__ import annotations

import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pytest
from factories import Researcher, app_client, make_settings, protocol_yaml, start_participant

# The database matters here: every test runs on SQLite and on PostgreSQL.
pytestmark = pytest.mark.both_backends

BATCH = "/api/v1/session/events"


@pytest.fixture
def client(database_url: str, tmp_path: Path):
    with app_client(make_settings(database_url, tmp_path)) as c:
        yield c


def _record(candidate_id: str, kind: str, fraction: float, **extra: Any) -> dict[str, Any]:
    return {
        "client_event_id": str(uuid.uuid4()),
        "clip_kind": "candidate",
        "candidate_id": candidate_id,
        "kind": kind,
        "position_s": 4.0 * fraction,
        "duration_s": 4.0,
        "watched_fraction": fraction,
        "client_time_ms": 100.0 + 1000 * fraction,
        **extra,
    }


def _play(candidate_id: str, **extra: Any) -> dict[str, Any]:
    return {
        "client_event_id": str(uuid.uuid4()),
        "kind": "candidate",
        "candidate_id": candidate_id,
        **extra,
    }


def _started(client: Any) -> tuple[Researcher, dict[str, Any], Any]:
    researcher = Researcher(client)
    study = researcher.create_study(protocol_yaml())
    (created,) = researcher.add_participants(study["id"], count=1)
    p = start_participant(client, created["token"])
    p.consent()
    p.instructions_done()
    return researcher, study, p


def test_a_batch_is_stored_in_order_and_a_resend_stores_nothing_new(client) -> None:
    researcher, study, p = _started(client)
    query = p.doc["query"]
    records = [
        _record(c["id"], kind, fraction, query_id=query["id"])
        for c in query["candidates"]
        for kind, fraction in (("play", 0.0), ("ended", 1.0))
    ]
    r = p.post(BATCH, {"views": records})
    assert r.status_code == 201, r.text
    answered = r.json()["views"]
    assert [a["client_event_id"] for a in answered] == [e["client_event_id"] for e in records]
    ids = [a["id"] for a in answered]
    assert ids == sorted(ids) and len(set(ids)) == len(ids)
    assert {a["iteration"] for a in answered} == {0}

    again = p.post(BATCH, {"views": records})
    assert again.status_code == 201 and again.json() == r.json()
    # A batch that mixes a stored record with a new one stores only the new one.
    extra = _record(query["candidates"][0]["id"], "pause", 0.5)
    mixed = p.post(BATCH, {"views": [records[0], extra]})
    assert mixed.status_code == 201, mixed.text
    assert mixed.json()["views"][0] == answered[0]

    rows = researcher.export_rows(study["id"], "views")
    assert [row["id"] for row in rows] == [str(i) for i in ids] + [
        str(mixed.json()["views"][1]["id"])
    ]
    assert [row["kind"] for row in rows] == ["play", "ended"] * len(query["candidates"]) + ["pause"]
    assert float(rows[1]["watched_fraction"]) == 1.0
    assert float(rows[1]["client_time_ms"]) == 1100.0
    # The ranking after the batch still goes through, with the records before it.
    p.rank()
    assert p.doc["trial"]["iteration"] == 1


def test_one_bad_record_refuses_the_batch_and_names_it(client) -> None:
    researcher, study, p = _started(client)
    query = p.doc["query"]
    cid = query["candidates"][0]["id"]
    good = _record(cid, "play", 0.0)

    unknown = p.post(BATCH, {"views": [good, _record("no-such-candidate", "ended", 1.0)]})
    assert unknown.status_code == 422
    assert unknown.json()["detail"].startswith("views[1]: candidate 'no-such-candidate'")

    both = {**_record(cid, "ended", 1.0), "trajectory_id": 3}
    named_twice = p.post(BATCH, {"views": [good, good, both]})
    assert named_twice.status_code == 422
    assert (
        "views[2]: send exactly one of candidate_id and trajectory_id"
        in (named_twice.json()["detail"])
    )

    reused = {**good, "kind": "pause"}
    clash = p.post(BATCH, {"views": [good, reused]})
    assert clash.status_code == 422
    assert "views[1]: client_event_id" in clash.json()["detail"]

    stale = p.post(BATCH, {"views": [good, _record(cid, "ended", 1.0, query_id="q-old")]})
    assert stale.status_code == 409 and stale.json()["code"] == "stale_query"
    assert stale.json()["detail"].startswith("views[1]: query 'q-old'")
    assert stale.json()["step"] == "ranking"  # the current document comes with it

    for body, message in (
        ({"views": []}, "send at least one play or viewing record"),
        ({}, "send at least one play or viewing record"),
        ({"views": [good] * 65}, "views"),
        ({"plays": [_play(cid)] * 65}, "plays"),
    ):
        bounded = p.post(BATCH, body)
        assert bounded.status_code == 422 and message in bounded.json()["detail"]
    assert researcher.export_rows(study["id"], "views") == []

    # The same good record, resent inside a batch of identical copies, is stored once.
    ok = p.post(BATCH, {"views": [good, good]})
    assert ok.status_code == 201, ok.text
    assert ok.json()["views"][0] == ok.json()["views"][1]
    assert len(researcher.export_rows(study["id"], "views")) == 1


@contextmanager
def _started_with(database_url: str, tmp_path: Path, **limits: int) -> Iterator[Any]:
    """A participant at its first query, on an app with these per-participant limits."""
    with app_client(make_settings(database_url, tmp_path, **limits)) as c:
        yield _started(c)


def test_the_limit_counts_the_whole_batch(fresh_database_url: str, tmp_path: Path) -> None:
    with _started_with(fresh_database_url, tmp_path, max_view_events_per_participant=3) as (
        researcher,
        study,
        p,
    ):
        cid = p.doc["query"]["candidates"][0]["id"]
        first = [_record(cid, "play", 0.0), _record(cid, "ended", 1.0)]
        assert p.post(BATCH, {"views": first}).status_code == 201
        over = p.post(BATCH, {"views": [_record(cid, "play", 0.0), _record(cid, "seek", 0.2)]})
        assert over.status_code == 409 and over.json()["code"] == "event_limit"
        assert len(researcher.export_rows(study["id"], "views")) == 2
        # A resend of stored records is not new, so it is answered at the limit too.
        assert p.post(BATCH, {"views": first}).status_code == 201
        assert p.post(BATCH, {"views": [_record(cid, "pause", 0.5)]}).status_code == 201
        assert len(researcher.export_rows(study["id"], "views")) == 3


def test_a_batch_outside_the_ranking_step_is_refused(client) -> None:
    researcher = Researcher(client)
    study = researcher.create_study(protocol_yaml())
    (created,) = researcher.add_participants(study["id"], count=1)
    p = start_participant(client, created["token"])
    r = p.post(BATCH, {"views": [_record("c", "play", 0.0)]})
    assert r.status_code == 409 and r.json()["step"] == "consent"


def test_plays_go_with_the_viewing_records_and_a_resent_play_is_stored_once(client) -> None:
    researcher, study, p = _started(client)
    query = p.doc["query"]
    a, b = (c["id"] for c in query["candidates"][:2])
    plays = [_play(a, query_id=query["id"]), _play(b)]
    views = [_record(a, "play", 0.0), _record(a, "ended", 1.0), _record(b, "play", 0.0)]
    r = p.post(BATCH, {"plays": plays, "views": views})
    assert r.status_code == 201, r.text
    assert [x["candidate_id"] for x in r.json()["plays"]] == [a, b]
    assert [x["kind"] for x in r.json()["views"]] == ["play", "ended", "play"]
    again = p.post(BATCH, {"plays": plays, "views": views})
    assert again.status_code == 201 and again.json() == r.json()
    stored = researcher.export_rows(study["id"], "plays")
    assert [row["candidate_id"] for row in stored] == [a, b]
    assert len(researcher.export_rows(study["id"], "views")) == 3

    # A play alone with an id is stored once too; without one each request is a new play.
    single = _play(a)
    first = p.post("/api/v1/session/plays", single)
    assert first.status_code == 201
    assert p.post("/api/v1/session/plays", single).json() == first.json()
    bare = {"kind": "candidate", "candidate_id": a}
    assert p.post("/api/v1/session/plays", bare).status_code == 201
    assert p.post("/api/v1/session/plays", bare).status_code == 201
    assert len(researcher.export_rows(study["id"], "plays")) == 5


def test_a_bad_play_refuses_the_batch_with_its_records(client) -> None:
    researcher, study, p = _started(client)
    cid = p.doc["query"]["candidates"][0]["id"]
    view = _record(cid, "play", 0.0)
    unnamed = {"kind": "candidate", "candidate_id": cid}
    r = p.post(BATCH, {"plays": [_play(cid), unnamed], "views": [view]})
    assert r.status_code == 422
    assert "plays[1]: a play in a batch needs its client_event_id" in r.json()["detail"]
    # No favorite yet: a play of "the favorite" names something that was not shown.
    favorite = {"client_event_id": str(uuid.uuid4()), "kind": "favorite", "trajectory_id": 0}
    r = p.post(BATCH, {"plays": [_play(cid), favorite], "views": [view]})
    assert r.status_code == 422
    assert r.json()["detail"].startswith("plays[1]: trajectory_id 0 is not the current favorite")
    assert researcher.export_rows(study["id"], "plays") == []
    assert researcher.export_rows(study["id"], "views") == []


def test_the_play_limit_counts_the_whole_batch(fresh_database_url: str, tmp_path: Path) -> None:
    with _started_with(fresh_database_url, tmp_path, max_plays_per_participant=2) as (
        researcher,
        study,
        p,
    ):
        cid = p.doc["query"]["candidates"][0]["id"]
        over = p.post(BATCH, {"plays": [_play(cid) for _ in range(3)]})
        assert over.status_code == 409 and over.json()["code"] == "event_limit"
        assert "at most 2 clip plays" in over.json()["detail"]
        assert p.post(BATCH, {"plays": [_play(cid), _play(cid)]}).status_code == 201
        assert len(researcher.export_rows(study["id"], "plays")) == 2
