"""The participant API's rules: what is refused, with which status, and that nothing changes."""

from __future__ import annotations

import uuid

import pytest
from factories import Researcher, app_client, make_settings, protocol_yaml, start_participant


@pytest.fixture(scope="module")
def client(database_url: str, tmp_path_factory: pytest.TempPathFactory):
    with app_client(make_settings(database_url, tmp_path_factory.mktemp("work"))) as c:
        yield c


@pytest.fixture(scope="module")
def study(client) -> dict:
    return Researcher(client).create_study(protocol_yaml(min_iterations=2, max_iterations=4))


def ranking_participant(client, study):
    (created,) = Researcher(client).add_participants(study["id"], count=1)
    p = start_participant(client, created["token"])
    p.consent()
    p.instructions_done()
    assert p.doc["step"] == "ranking"
    return p


def rankings_of(client, study_id: int, trial_id: str) -> list[dict[str, str]]:
    return [
        r for r in Researcher(client).export_rows(study_id, "rankings") if r["trial_id"] == trial_id
    ]


def submit(p, body):
    return p.post("/api/v1/session/rankings", body)


def body_for(doc, order=(0, 1, 2), event=None):
    cands = doc["query"]["candidates"]
    return {
        "query_id": doc["query"]["id"],
        "ranking": [cands[i]["id"] for i in order],
        "client_event_id": event or str(uuid.uuid4()),
    }


def test_same_client_event_id_is_applied_once_and_answered_the_same(client, study) -> None:
    p = ranking_participant(client, study)
    body = body_for(p.doc, event="e-" + uuid.uuid4().hex)
    first = submit(p, body)
    again = submit(p, body)
    assert first.status_code == again.status_code == 200
    assert first.json() == again.json()
    assert first.json()["trial"]["iteration"] == 1
    rows = rankings_of(client, study["id"], p.doc["trial"]["id"])
    assert len(rows) == 3 and {r["client_event_id"] for r in rows} == {body["client_event_id"]}
    # Even after the participant has moved on, the old event id gets its old answer.
    p.doc = first.json()
    submit(p, body_for(p.doc))
    assert submit(p, body).json() == first.json()
    assert len(rankings_of(client, study["id"], p.doc["trial"]["id"])) == 6


def test_reused_client_event_id_with_another_ranking_is_409(client, study) -> None:
    p = ranking_participant(client, study)
    body = body_for(p.doc)
    assert submit(p, body).status_code == 200
    p.session()
    clash = body_for(p.doc, event=body["client_event_id"])
    r = submit(p, clash)
    assert r.status_code == 409 and "already used" in r.json()["detail"]
    assert r.json()["step"] == "ranking"  # the session document comes along
    assert p.session()["trial"]["iteration"] == 1


def test_stale_query_is_409_with_the_current_session_document(client, study) -> None:
    p = ranking_participant(client, study)
    old = body_for(p.doc)
    p.rank()
    r = submit(p, {**old, "client_event_id": str(uuid.uuid4())})
    assert r.status_code == 409
    body = r.json()
    assert body["code"] == "stale_query" and old["query_id"] in body["detail"]
    current = p.session()
    assert body["query"] == current["query"] and body["step"] == "ranking"
    assert {k: body[k] for k in current} == current
    assert current["trial"]["iteration"] == 1


@pytest.mark.parametrize(
    ("make_ranking", "fragment"),
    [
        (lambda ids: ids[:2], "missing candidates"),
        (lambda ids: [ids[0], ids[0], ids[1]], "listed more than once"),
        (lambda ids: [ids[0], ids[1], "c_nope"], "unknown candidate ids"),
        (lambda ids: [*ids, ids[0]], "listed more than once"),
        (lambda ids: [], "missing candidates"),
    ],
)
def test_ranking_that_is_not_a_permutation_is_422(client, study, make_ranking, fragment) -> None:
    p = ranking_participant(client, study)
    ids = [c["id"] for c in p.doc["query"]["candidates"]]
    body = {**body_for(p.doc), "ranking": make_ranking(ids)}
    r = submit(p, body)
    assert r.status_code == 422, r.text
    assert r.json()["code"] == "invalid_ranking" and fragment in r.json()["detail"]
    assert p.session()["trial"]["iteration"] == 0
    assert p.doc["query"]["id"] == body["query_id"]
    assert rankings_of(client, study["id"], p.doc["trial"]["id"]) == []


@pytest.mark.parametrize(
    ("patch", "field"),
    [
        ({"ranking": "c1,c2,c3"}, "ranking"),
        ({"ranking": [1, 2, 3]}, "ranking"),
        ({"client_event_id": ""}, "client_event_id"),
        ({"plays": {"x": "two"}}, "plays"),
        ({"elapsed_ms": -5}, "elapsed_ms"),
        ({"surprise": 1}, "surprise"),
    ],
)
def test_malformed_ranking_body_is_422_naming_the_field(client, study, patch, field) -> None:
    p = ranking_participant(client, study)
    r = submit(p, {**body_for(p.doc), **patch})
    assert r.status_code == 422
    assert r.json()["code"] == "invalid_request" and field in r.json()["detail"]
    assert p.session()["trial"]["iteration"] == 0


def test_plays_for_unknown_candidates_are_422(client, study) -> None:
    p = ranking_participant(client, study)
    r = submit(p, {**body_for(p.doc), "plays": {"c_other": 1}})
    assert r.status_code == 422 and "c_other" in r.json()["detail"]


def test_finish_trial_before_min_iterations_is_409_then_allowed(client, study) -> None:
    p = ranking_participant(client, study)
    r = p.post("/api/v1/session/finish-trial")
    assert r.status_code == 409 and r.json()["code"] == "too_early_to_finish"
    assert r.json()["trial"]["can_finish"] is False
    p.rank()
    assert p.post("/api/v1/session/finish-trial").status_code == 409
    p.rank()
    assert p.doc["trial"]["can_finish"] is True
    assert p.finish_trial()["step"] == "questionnaire"


def test_trial_ends_by_itself_at_max_iterations(client, study) -> None:
    p = ranking_participant(client, study)
    for _ in range(3):
        p.rank()
        assert p.doc["step"] == "ranking"
    p.rank()
    assert p.doc["step"] == "questionnaire" and p.doc["query"] is None
    assert p.doc["trial"]["iteration"] == 4 and p.doc["trial"]["can_finish"] is False


def test_actions_of_another_step_are_409_with_the_document(client, study) -> None:
    (created,) = Researcher(client).add_participants(study["id"], count=1)
    p = start_participant(client, created["token"])
    for path, body in [
        ("/api/v1/session/rankings", {"query_id": "q", "ranking": [], "client_event_id": "x"}),
        ("/api/v1/session/instructions/done", {}),
        ("/api/v1/session/questionnaire", {"answers": {}}),
        ("/api/v1/session/block-ranking", {"ranking": []}),
        ("/api/v1/session/finish-trial", {}),
        ("/api/v1/session/favorite", {"candidate_id": None}),
    ]:
        r = p.post(path, body)
        assert r.status_code == 409, (path, r.text)
        assert r.json()["code"] == "wrong_step" and r.json()["step"] == "consent"
    assert p.get("/api/v1/session/predicted-best").status_code == 409
    assert p.session()["step"] == "consent"


def test_declined_consent_ends_the_session(client, study) -> None:
    (created,) = Researcher(client).add_participants(study["id"], count=1)
    p = start_participant(client, created["token"])
    doc = p.consent(agree=False)
    assert doc["step"] == "done" and doc["completion"]["status"] == "declined"
    assert doc["completion"]["code"] is None
    rows = [
        r
        for r in Researcher(client).export_rows(study["id"], "participants")
        if r["participant_id"] == str(created["id"])
    ]
    assert rows[0]["consent"] == "declined" and rows[0]["completed_at"] == ""


def test_questionnaire_answers_must_be_complete_and_in_range(client, study) -> None:
    p = ranking_participant(client, study)
    p.rank()
    p.rank()
    p.finish_trial()
    items = [i["id"] for i in p.doc["questionnaire"]["items"]]
    assert items == ["ba1", "eou1"]
    cases = [
        ({"ba1": 3}, "missing answers for items ['eou1']"),
        ({"ba1": 3, "eou1": 9}, "outside the scale 0..8"),
        ({"ba1": -1, "eou1": 2}, "outside the scale 0..8"),
        ({"ba1": 3, "eou1": 2, "xx": 1}, "unknown items ['xx']"),
    ]
    for answers, fragment in cases:
        r = p.post("/api/v1/session/questionnaire", {"answers": answers})
        assert r.status_code == 422, r.text
        assert fragment in r.json()["detail"]
    r = p.post("/api/v1/session/questionnaire", {"answers": {"ba1": 2.5, "eou1": 1}})
    assert r.status_code == 422
    assert p.session()["step"] == "questionnaire"
    assert Researcher(client).export_rows(study["id"], "questionnaire") == [] or all(
        r["trial_id"] != p.doc["questionnaire"]["trial_id"]
        for r in Researcher(client).export_rows(study["id"], "questionnaire")
    )
    assert p.answer_questionnaire(value=8)["step"] == "ranking"
    assert p.doc["trial"]["index"] == 1


def test_block_ranking_must_order_the_blocks_trials(client, study) -> None:
    p = ranking_participant(client, study)
    kept: list[int] = []
    variants: list[tuple[str, str]] = []
    for n in range(2):
        variants.append((p.doc["trial"]["variant"], p.doc["trial"]["prompt"]))
        if n == 0:
            kept.append(p.doc["query"]["candidates"][1]["trajectory_id"])
            p.favorite(1)
        p.rank()
        p.rank()
        p.finish_trial()
        p.answer_questionnaire()
    assert p.doc["step"] == "block_ranking"
    trials = [t["id"] for t in p.doc["block_ranking"]["trials"]]
    assert [t["label"] for t in p.doc["block_ranking"]["trials"]] == ["Trial 1", "Trial 2"]
    # Each trial comes with what reminds the participant of it: its variant, its prompt, how
    # many rankings they made and the favorite they kept (never the algorithm).
    first, second = p.doc["block_ranking"]["trials"]
    assert [(t["variant"], t["prompt"]) for t in (first, second)] == variants
    assert first["rankings"] == 2 == second["rankings"]
    assert first["favorite"]["trajectory_id"] == kept[0] and second["favorite"] is None
    assert "algorithm" not in first
    for ranking in ([trials[0]], [trials[0], trials[0]], [trials[0], "t_other"], []):
        r = p.post("/api/v1/session/block-ranking", {"ranking": ranking})
        assert r.status_code == 422, r.text
        assert r.json()["code"] == "invalid_ranking"
    assert p.rank_block()["step"] == "done"
    assert p.doc["completion"]["code"] == "TEST-CODE"


def test_favorite_is_one_at_a_time_and_persists_across_queries(client, study) -> None:
    p = ranking_participant(client, study)
    first = p.doc["query"]["candidates"][0]
    p.favorite(0)
    assert p.doc["favorite"]["trajectory_id"] == first["trajectory_id"]
    p.rank()
    assert p.doc["favorite"]["trajectory_id"] == first["trajectory_id"]  # kept
    p.favorite(2)
    assert p.doc["favorite"]["candidate_id"] == p.doc["query"]["candidates"][2]["id"]
    # The same favorite again changes nothing and logs nothing.
    p.post("/api/v1/session/favorite", {"candidate_id": p.doc["query"]["candidates"][2]["id"]})
    r = p.post("/api/v1/session/favorite", {"candidate_id": first["id"]})
    assert r.status_code == 422  # not a candidate of the current query
    rows = [
        f
        for f in Researcher(client).export_rows(study["id"], "favorites")
        if f["trial_id"] == p.doc["trial"]["id"]
    ]
    assert [int(f["trajectory_id"]) for f in rows] == [t for _, _, t in p.favorites]
    cleared = p.post("/api/v1/session/favorite", {"candidate_id": None})
    assert cleared.status_code == 200 and cleared.json()["favorite"] is None


def test_predicted_best_is_refused_until_the_first_ranking(client, study) -> None:
    p = ranking_participant(client, study)
    assert p.doc["trial"]["iteration"] == 0 and p.doc["trial"]["can_view_predicted_best"] is False
    r = p.get("/api/v1/session/predicted-best")
    assert r.status_code == 409 and r.json()["code"] == "no_prediction_yet"
    assert "after the trial's first ranking" in r.json()["detail"]
    assert r.json()["step"] == "ranking"  # the current document comes along, as with every 409
    assert Researcher(client).export_rows(study["id"], "predicted_best") == []
    p.rank()
    assert p.doc["trial"]["can_view_predicted_best"] is True
    assert isinstance(p.view_predicted_best()["trajectory_id"], int)


def test_predicted_best_is_argmax_of_features_at_the_belief_mean(client, study) -> None:
    import numpy as np

    p = ranking_participant(client, study)
    for _ in range(2):
        p.rank([0, 1, 2])
    best = p.view_predicted_best()
    features = np.asarray(Researcher(client).get("/api/v1/domains/synthetic-d4").json()["features"])
    trial = next(
        t
        for t in Researcher(client).export_rows(study["id"], "trials")
        if t["trial_id"] == p.doc["trial"]["id"]
    )
    import json

    mean = np.asarray(json.loads(trial["belief_mean"]))
    assert best["trajectory_id"] == int(np.argmax(features @ mean))
    # It moves with the belief, and each view is logged with its iteration.
    p.rank([2, 1, 0])
    p.view_predicted_best()
    views = [
        v
        for v in Researcher(client).export_rows(study["id"], "predicted_best")
        if v["trial_id"] == p.doc["trial"]["id"]
    ]
    assert [int(v["iteration"]) for v in views] == [2, 3]


def test_plays_are_checked_against_what_was_shown(client, study) -> None:
    p = ranking_participant(client, study)
    cand = p.doc["query"]["candidates"][0]
    assert (
        p.play(candidate_id=cand["id"], kind="candidate")["trajectory_id"] == cand["trajectory_id"]
    )
    assert (
        p.play(trajectory_id=cand["trajectory_id"], kind="candidate")["candidate_id"] == cand["id"]
    )
    bad = [
        ({"kind": "candidate", "candidate_id": "c_unknown"}, 422),
        ({"kind": "favorite", "trajectory_id": cand["trajectory_id"]}, 422),  # no favorite yet
        ({"kind": "predicted_best", "trajectory_id": 7}, 422),  # never shown
        ({"kind": "candidate"}, 422),
        ({"kind": "dance", "trajectory_id": 1}, 422),
    ]
    for body, status in bad:
        r = p.post("/api/v1/session/plays", body)
        assert r.status_code == status, (body, r.text)
    rows = [
        r
        for r in Researcher(client).export_rows(study["id"], "plays")
        if r["trial_id"] == p.doc["trial"]["id"]
    ]
    assert len(rows) == 2


def test_participant_tokens_are_isolated(client, study) -> None:
    a = ranking_participant(client, study)
    b = ranking_participant(client, study)
    b_doc = b.session()
    # A cannot rank, favorite or play B's query or candidates.
    r = submit(a, body_for(b_doc))
    assert r.status_code == 409 and r.json()["query"]["id"] == a.doc["query"]["id"]
    r = a.post("/api/v1/session/favorite", {"candidate_id": b_doc["query"]["candidates"][0]["id"]})
    assert r.status_code == 422
    r = a.post(
        "/api/v1/session/plays",
        {"candidate_id": b_doc["query"]["candidates"][0]["id"], "kind": "candidate"},
    )
    assert r.status_code == 422
    assert b.session() == b_doc  # B is untouched
    # A's own document never shows B's data.
    assert a.session()["query"]["id"] != b_doc["query"]["id"]
    # No token, or an unknown one: 401.
    assert client.get("/api/v1/session").status_code == 401
    assert client.get("/api/v1/session", headers={"X-Participant-Token": "nope"}).status_code == 401
    r = client.post(
        "/api/v1/session/rankings", json=body_for(b_doc), headers={"X-Participant-Token": "nope"}
    )
    assert r.status_code == 401
    assert b.session() == b_doc


def test_participant_documents_never_name_the_algorithm(client, study) -> None:
    p = ranking_participant(client, study)
    texts = [p.session()]
    p.favorite(0)
    texts.append(p.doc)
    p.rank()
    texts.append(p.view_predicted_best())
    p.rank()
    p.finish_trial()
    texts.append(p.doc)
    blob = str(texts).lower()
    for name in ("cmaes", "cma-es", "infogain", "random"):
        assert name not in blob


def test_a_ranking_answer_says_where_its_time_went(client, study) -> None:
    p = ranking_participant(client, study)
    r = submit(p, body_for(p.doc))
    phases = dict(part.strip().split(";dur=") for part in r.headers["server-timing"].split(","))
    # The optimizer's step in its parts, beside the server's own work and the whole
    # answer's time ("app", added by the middleware around everything else).
    assert set(phases) == {
        "wait",
        "read",
        "decode",
        "tell",
        "estimate",
        "ask",
        "encode",
        "write",
        "app",
    }
    assert all(float(v) >= 0 for v in phases.values())
    inside = sum(float(v) for name, v in phases.items() if name != "app")
    assert float(phases["app"]) >= inside - 0.05  # rounding of each entry to 0.01 ms


# ----------------------------------------------------------------- client events


def client_events_of(client, study_id: int, participant_id: int) -> list[dict[str, str]]:
    rows = Researcher(client).export_rows(study_id, "client_events")
    return [r for r in rows if r["participant_id"] == str(participant_id)]


def test_client_events_are_stored_once_with_where_the_session_was(client, study) -> None:
    (created,) = Researcher(client).add_participants(study["id"], count=1)
    p = start_participant(client, created["token"])
    early = {"client_event_id": "e-consent", "kind": "clip_error", "message": "HTTP 503"}
    r = p.post("/api/v1/session/client-events", early)
    assert r.status_code == 201, r.text
    assert r.json()["step"] == "consent" and r.json()["trial_id"] is None
    p.consent()
    p.instructions_done()
    clip = p.doc["query"]["candidates"][1]["clip_url"] or "/clips/synthetic-d4/v1/3.mp4"
    body = {
        "client_event_id": "e-ranking",
        "kind": "clip_error",
        "message": "the clip is still being prepared (HTTP 503)",
        "clip_url": clip,
    }
    first = p.post("/api/v1/session/client-events", body)
    again = p.post("/api/v1/session/client-events", body)  # a resend after a lost answer
    assert first.status_code == again.status_code == 201
    assert first.json() == again.json()
    assert first.json()["trial_id"] == p.doc["trial"]["id"] and first.json()["iteration"] == 0

    rows = client_events_of(client, study["id"], created["id"])
    assert [(r["client_event_id"], r["step"]) for r in rows] == [
        ("e-consent", "consent"),
        ("e-ranking", "ranking"),
    ]
    assert rows[1]["query_id"] == p.doc["query"]["id"]
    assert (rows[1]["clip_url"], rows[1]["message"]) == (clip, body["message"])

    # The same id for a different event is refused, with the session document.
    other = p.post("/api/v1/session/client-events", {**body, "message": "HTTP 500"})
    assert other.status_code == 409 and other.json()["step"] == "ranking"
    assert "already used" in other.json()["detail"]
    assert len(client_events_of(client, study["id"], created["id"])) == 2


@pytest.mark.parametrize(
    ("change", "field"),
    [
        ({"kind": "crash"}, "kind"),
        ({"message": ""}, "message"),
        ({"message": "x" * 501}, "message"),
        ({"message": "line\nbreak"}, "message"),
        ({"clip_url": "https://elsewhere.example/x.mp4"}, "clip_url"),
        ({"client_event_id": ""}, "client_event_id"),
        ({"extra": 1}, "extra"),
    ],
)
def test_bad_client_events_are_refused_naming_the_field(client, study, change, field) -> None:
    (created,) = Researcher(client).add_participants(study["id"], count=1)
    p = start_participant(client, created["token"])
    body = {"client_event_id": str(uuid.uuid4()), "kind": "clip_error", "message": "HTTP 404"}
    r = p.post("/api/v1/session/client-events", {**body, **change})
    assert r.status_code == 422, r.text
    assert field in r.text
    assert client_events_of(client, study["id"], created["id"]) == []
