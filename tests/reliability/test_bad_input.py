"""Bad input gets a clear 4xx that names the problem, and changes nothing stored.

Malformed and non-UTF-8 JSON, bodies over the size limit (with and without a
Content-Length), wrong types, unknown fields, negative and huge numbers,
over-long and control-character strings, out-of-range ids, deep nesting; and
unicode where text is allowed, which must round-trip intact.
"""

from __future__ import annotations

import uuid
from typing import Any

import pytest
from factories import Researcher, make_settings, start_participant

from preflab.services.export import TABLE_NAMES as TABLES

# The database matters here: every test runs on SQLite and on PostgreSQL.
pytestmark = pytest.mark.both_backends


@pytest.fixture(scope="module")
def client(database_url: str, tmp_path_factory: pytest.TempPathFactory) -> Any:
    from fastapi.testclient import TestClient

    from preflab.app import create_app

    app = create_app(make_settings(database_url, tmp_path_factory.mktemp("work")))
    # A server error must show as the 500 a real client would get, not as an exception.
    with TestClient(app, raise_server_exceptions=False) as c:
        yield c


@pytest.fixture(scope="module")
def setup(client: Any) -> dict[str, Any]:
    """A study with one participant two rankings into a trial (with a favorite)."""
    researcher = Researcher(client)
    study = researcher.create_study("quick-pilot")
    (created,) = researcher.add_participants(study["id"], labels=["P-bad-input"])
    p = start_participant(client, created["token"])
    p.consent()
    p.instructions_done()
    p.rank()
    p.favorite(0)
    return {"study": study, "participant": p, "researcher": researcher}


def _snapshot(setup: dict[str, Any]) -> dict[str, Any]:
    researcher, p, study = setup["researcher"], setup["participant"], setup["study"]
    tables = {
        t: researcher.get(f"/api/v1/studies/{study['id']}/export/{t}.csv").text for t in TABLES
    }
    return {"tables": tables, "session": p.get().json()}


def _query_body(p: Any, **overrides: Any) -> dict[str, Any]:
    doc = p.get().json()
    cands = [c["id"] for c in doc["query"]["candidates"]]
    body = {"query_id": doc["query"]["id"], "ranking": cands, "client_event_id": str(uuid.uuid4())}
    body.update(overrides)
    return body


def _problem(response: Any, status: set[int], *fragments: str) -> str | None:
    """Why this answer is not a clear 4xx naming the problem (None if it is)."""
    if response.status_code not in status:
        return f"status {response.status_code} (want {sorted(status)}): {response.text[:300]}"
    try:
        body = response.json()
    except ValueError:
        return f"not JSON: {response.text[:300]}"
    if not (isinstance(body.get("detail"), str) and body.get("code")):
        return f"no detail and code: {body}"
    missing = [f for f in fragments if f not in body["detail"]]
    return f"message does not name {missing}: {body['detail']}" if missing else None


def _assert_clear(response: Any, status: set[int], *fragments: str) -> None:
    problem = _problem(response, status, *fragments)
    assert problem is None, problem


P = "participant"
R = "researcher"

# (who, method, path, kind, payload, statuses, fragments the message must contain)
# kind: "json" sends payload as JSON; "raw" sends payload bytes as application/json.
BAD: list[tuple[str, str, str, str, Any, set[int], tuple[str, ...]]] = [
    (P, "POST", "/api/v1/session/rankings", "raw", b'{"query_id": ', {400, 422}, ("JSON",)),
    (P, "POST", "/api/v1/session/rankings", "raw", b"\xff\xfe\x00garbage", {400, 422}, ()),
    (P, "POST", "/api/v1/session/rankings", "raw", b"[" * 50_000 + b"]" * 50_000, {400, 422}, ()),
    (P, "POST", "/api/v1/session/rankings", "json", [], {422}, ()),
    (P, "POST", "/api/v1/session/rankings", "json", {"ranking": "abc"}, {422}, ("ranking",)),
    (P, "POST", "/api/v1/session/consent", "json", {"agree": "yes please"}, {422}, ("agree",)),
    (P, "POST", "/api/v1/session/consent", "json", {"agree": True, "x": 1}, {422}, ("x",)),
    (P, "POST", "/api/v1/session/favorite", "json", {"candidate_id": 7}, {422}, ("candidate_id",)),
    (P, "POST", "/api/v1/session/plays", "json", {"kind": "x", "trajectory_id": 1}, {422}, ()),
    (
        P,
        "POST",
        "/api/v1/session/plays",
        "json",
        {"kind": "candidate", "trajectory_id": 10**30},
        {422},
        ("trajectory_id",),
    ),
    (
        P,
        "POST",
        "/api/v1/session/plays",
        "json",
        {"kind": "candidate", "trajectory_id": -3},
        {422},
        (),
    ),
    (
        P,
        "POST",
        "/api/v1/session/questionnaire",
        "json",
        {"answers": {"eou3": 10**20}},
        {409, 422},
        (),
    ),
    (R, "POST", "/api/v1/studies/{study}/participants", "json", {"count": -1}, {422}, ("count",)),
    (R, "POST", "/api/v1/studies/{study}/participants", "json", {"count": 0}, {422}, ("count",)),
    (
        R,
        "POST",
        "/api/v1/studies/{study}/participants",
        "json",
        {"count": 10**12},
        {422},
        ("count",),
    ),
    (
        R,
        "POST",
        "/api/v1/studies/{study}/participants",
        "json",
        {"count": "ten"},
        {422},
        ("count",),
    ),
    (
        R,
        "POST",
        "/api/v1/studies/{study}/participants",
        "json",
        {"labels": ["x" * 5000]},
        {422},
        ("labels",),
    ),
    (
        R,
        "POST",
        "/api/v1/studies/{study}/participants",
        "json",
        {"labels": ["nul\x00byte"]},
        {422},
        ("labels",),
    ),
    (
        R,
        "POST",
        "/api/v1/studies/{study}/participants",
        "json",
        {"labels": [f"L{i}" for i in range(1001)]},
        {422},
        ("labels",),
    ),
    (R, "POST", "/api/v1/studies/{study}/participants", "json", {"labels": []}, {422}, ()),
    (R, "POST", "/api/v1/studies", "json", {"protocol": ""}, {422}, ("protocol",)),
    (R, "POST", "/api/v1/studies", "json", {"protocol": "- a\n- b\n"}, {422}, ()),
    (
        R,
        "POST",
        "/api/v1/studies",
        "json",
        {"protocol": "quick-pilot", "name": "n" * 5000},
        {422},
        ("name",),
    ),
    (
        R,
        "POST",
        "/api/v1/studies",
        "json",
        {"protocol": "quick-pilot", "name": "a\x00b"},
        {422},
        ("name",),
    ),
    (R, "GET", "/api/v1/studies/99999999999999999999999999", "json", None, {404, 422}, ()),
    (R, "GET", "/api/v1/studies/-1", "json", None, {404, 422}, ()),
    (
        R,
        "GET",
        "/api/v1/studies/{study}/participants/10000000000000000000000/timeline",
        "json",
        None,
        {404, 422},
        (),
    ),
    (R, "GET", "/api/v1/studies/{study}/export/nope.csv", "json", None, {404}, ("nope",)),
]

# Each builds bad overrides of a valid ranking body from the query's candidate ids.
RANKING_BAD: list[tuple[Any, tuple[str, ...]]] = [
    (lambda c: {"ranking": [1, 2, 3]}, ("ranking",)),
    (lambda c: {"ranking": c[:2]}, ("ranking",)),
    (lambda c: {"ranking": [c[0], c[0], c[1]]}, ("ranking",)),
    (lambda c: {"unknown_field": True}, ("unknown_field",)),
    (lambda c: {"plays": {"c_x": 1}}, ("plays",)),
    (lambda c: {"plays": {c[0]: -1}}, ("plays",)),
    (lambda c: {"plays": {c[0]: 10**40}}, ("plays",)),
    (lambda c: {"plays": {c[0]: 1.5}}, ("plays",)),
    (lambda c: {"elapsed_ms": -5}, ("elapsed_ms",)),
    (lambda c: {"elapsed_ms": 10**30}, ("elapsed_ms",)),
    (lambda c: {"client_event_id": ""}, ("client_event_id",)),
    (lambda c: {"client_event_id": "e" * 1000}, ("client_event_id",)),
    (lambda c: {"client_event_id": "tab\tand\x00nul"}, ("client_event_id",)),
    (lambda c: {"query_id": 12}, ("query_id",)),
]


def _send(client: Any, setup: dict[str, Any], who: str, method: str, path: str, kind: str, payload):
    p, researcher = setup["participant"], setup["researcher"]
    headers = dict(p.headers if who == P else researcher.headers)
    path = path.replace("{study}", str(setup["study"]["id"]))
    if method == "GET":
        return client.get(path, headers=headers)
    if kind == "raw":
        headers["Content-Type"] = "application/json"
        return client.post(path, content=payload, headers=headers)
    return client.post(path, json=payload, headers=headers)


def test_bad_requests_get_clear_4xx_and_change_nothing(client: Any, setup: dict[str, Any]) -> None:
    before = _snapshot(setup)
    p = setup["participant"]
    problems = []
    for who, method, path, kind, payload, statuses, fragments in BAD:
        response = _send(client, setup, who, method, path, kind, payload)
        if problem := _problem(response, statuses, *fragments):
            problems.append(f"{method} {path} {str(payload)[:60]!r}: {problem}")
    for make, fragments in RANKING_BAD:
        body = _query_body(p)
        body.update(make(body["ranking"]))
        if problem := _problem(p.post("/api/v1/session/rankings", body), {422}, *fragments):
            problems.append(f"ranking {make(body['ranking'])!r:.60}: {problem}")
    assert problems == [], "\n".join(problems)
    assert _snapshot(setup) == before


def test_oversized_bodies_are_413_with_or_without_a_length(client: Any, setup: dict[str, Any]):
    before = _snapshot(setup)
    p, researcher = setup["participant"], setup["researcher"]
    big = b'{"protocol": "' + b"x" * (2 * 1024 * 1024) + b'"}'
    response = client.post(
        "/api/v1/studies",
        content=big,
        headers={**researcher.headers, "Content-Type": "application/json"},
    )
    _assert_clear(response, {413}, "limit")

    def chunks():  # no Content-Length: the limit must hold while reading
        yield b'{"query_id": "'
        for _ in range(64):
            yield b"y" * 32768
        yield b'"}'

    response = client.post(
        "/api/v1/session/rankings",
        content=chunks(),
        headers={**p.headers, "Content-Type": "application/json"},
    )
    _assert_clear(response, {413}, "limit")
    assert _snapshot(setup) == before
    # The limit leaves room for every real request: the paper's protocol as YAML text.
    from factories import PROTOCOLS_DIR

    text = (PROTOCOLS_DIR / "dennler2025-handover-gesture.yaml").read_text()
    assert len(text.encode()) < 256 * 1024


def test_unicode_labels_and_names_round_trip(client: Any, setup: dict[str, Any]) -> None:
    researcher, study = setup["researcher"], setup["study"]
    labels = ["Zoë Ångström", "参加者-7", "🤖 robot fan", "=cmd|' /C calc'!A0"]
    created = researcher.add_participants(study["id"], labels=labels)
    assert [c["label"] for c in created] == labels
    rows = {r["label"]: r for r in researcher.export_rows(study["id"], "participants")}
    for label in labels[:3]:
        assert label in rows
    assert "'=cmd|' /C calc'!A0" in rows  # neutralised for spreadsheets, not lost
    named = researcher.create_study("quick-pilot", name="Étude pilote — 日本語 ✓")
    assert named["name"] == "Étude pilote — 日本語 ✓"
