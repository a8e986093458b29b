"""Online studies through the API: the public link, enrolment, outcomes, checks, viewing
records and data-quality flags. Runs on SQLite and on PostgreSQL."""

from __future__ import annotations

import csv
import io
import json
import threading
import uuid
from typing import Any

import pytest
from factories import (
    Participant,
    Researcher,
    age_participant,
    app_client,
    make_settings,
    protocol_yaml,
)

# The database matters here: every test runs on SQLite and on PostgreSQL.
pytestmark = pytest.mark.both_backends

ONLINE = """
entry:
  parameters: [PROLIFIC_PID, STUDY_ID, SESSION_ID]
  external_id: PROLIFIC_PID
assignment: {activity_timeout_minutes: 30}
outcomes:
  completed: {code: DONE-1, redirect_url: "https://app.prolific.com/submissions/complete?cc={code}"}
  declined: {code: NOCONSENT}
  screened_out: {code: SCREENED}
  timed_out: {code: TIMEOUT}
  no_places: {code: FULL, message: No places left.}
device_check: {min_width: 1024, min_height: 600, pointer: [mouse]}
comprehension:
  max_attempts: 2
  questions:
    - {id: q1, text: "Where does the best go?", options: [left, right], correct: right}
    - {id: q2, text: "What do you rank?", options: [videos, words], correct: videos}
survey:
  when: after_trials
  items:
    - {id: age, kind: number, text: Your age, min: 18, max: 99}
    - {id: gender, kind: single, text: Gender, options: [woman, man, non-binary, other]}
    - {id: langs, kind: multiple, text: Languages, options: [en, de, fr], required: false}
    - {id: note, kind: text, text: "Anything else?", max_length: 40, required: false}
viewing: {require_full_view: true}
"""
RIGHT = {"q1": "right", "q2": "videos"}


def online_protocol(extra: str = "", *, questionnaire: bool = True) -> str:
    text_ = protocol_yaml(min_iterations=1, max_iterations=1, questionnaire=False, extra=ONLINE)
    if questionnaire:
        text_ += """questionnaire:
  scale: {min: 1, max: 7}
  items:
    - {id: ba1, construct: BA, text: It adapted.}
    - {id: eou1, construct: EOU, text: It was easy.}
    - {id: att1, attention_check: 2, text: Select 2 for this row.}
"""
    return text_ + extra


@pytest.fixture(scope="module")
def client(database_url: str, tmp_path_factory: pytest.TempPathFactory):
    with app_client(make_settings(database_url, tmp_path_factory.mktemp("work"))) as c:
        yield c


@pytest.fixture
def researcher(client) -> Researcher:
    return Researcher(client)


def _study(researcher: Researcher, protocol: str | None = None) -> dict[str, Any]:
    study = researcher.create_study(protocol or online_protocol(), name=f"s-{uuid.uuid4().hex}")
    detail = researcher.get(f"/api/v1/studies/{study['id']}").json()
    return {**study, "join_url": detail["join_url"], "key": detail["join_url"].rsplit("/", 1)[1]}


def _join(client, study: dict[str, Any], **params: str) -> Any:
    return client.get(f"/join/{study['key']}", params=params, follow_redirects=False)


def _participant(client, response: Any) -> Participant:
    assert response.status_code == 303, response.text
    token = response.headers["location"].rsplit("/", 1)[1]
    p = Participant(client, token)
    p.session()
    return p


def test_the_public_link_enrols_once_per_person_and_captures_the_panel_ids(
    client, researcher
) -> None:
    study = _study(researcher)
    assert study["join_url"].endswith(f"/join/{study['key']}") and len(study["key"]) >= 20
    first = _join(client, study, PROLIFIC_PID="pid-1", STUDY_ID="s1", SESSION_ID="x1")
    assert first.headers["location"].startswith("/p/")
    again = _join(client, study, PROLIFIC_PID="pid-1", STUDY_ID="s1", SESSION_ID="x2")
    assert again.headers["location"] == first.headers["location"]  # a reload resumes
    other = _join(client, study, PROLIFIC_PID="pid-2")
    assert other.headers["location"] != first.headers["location"]
    # The same id in another study is another participant there.
    second_study = _study(researcher)
    elsewhere = _join(client, second_study, PROLIFIC_PID="pid-1")
    assert elsewhere.headers["location"] != first.headers["location"]
    people = {p["external_id"]: p for p in researcher.get(
        f"/api/v1/studies/{study['id']}/participants").json()}  # fmt: skip
    assert set(people) == {"pid-1", "pid-2"}
    assert people["pid-1"]["source"] == "join" and people["pid-1"]["label"] == "pid-1"
    rows = {r["external_id"]: r for r in researcher.export_rows(study["id"], "participants")}
    assert json.loads(rows["pid-1"]["entry_params"]) == {
        "PROLIFIC_PID": "pid-1",
        "STUDY_ID": "s1",
        "SESSION_ID": "x1",
    }
    # The first step of this protocol is the device screen.
    assert _participant(client, first).doc["step"] == "device_check"


def test_without_an_external_id_a_cookie_brings_the_browser_back(client, researcher) -> None:
    study = _study(researcher)
    first = _join(client, study)
    cookie = first.cookies.get("preflab_participant")
    assert cookie and f"/join/{study['key']}" in first.headers["set-cookie"]
    assert "httponly" in first.headers["set-cookie"].lower()
    again = client.get(
        f"/join/{study['key']}",
        follow_redirects=False,
        cookies={"preflab_participant": cookie},
    )
    assert again.headers["location"] == first.headers["location"]
    fresh = client.get(
        f"/join/{study['key']}",
        follow_redirects=False,
        cookies={"preflab_participant": "not-a-token"},
    )
    assert fresh.headers["location"] != first.headers["location"]


def test_links_that_cannot_enrol_say_why_and_change_nothing(client, researcher) -> None:
    unknown = client.get("/join/no-such-study-key", follow_redirects=False)
    assert unknown.status_code == 404 and "no study at this link" in unknown.text
    strict_protocol = online_protocol().replace(
        "  external_id: PROLIFIC_PID\n",
        "  external_id: PROLIFIC_PID\n  require_external_id: true\n",
    )
    strict = _study(researcher, strict_protocol)
    missing = _join(client, strict)
    assert missing.status_code == 400 and "PROLIFIC_PID" in missing.text
    bad = _join(client, strict, PROLIFIC_PID="<script>")
    assert bad.status_code == 400 and "not a valid id" in bad.text
    assert researcher.get(f"/api/v1/studies/{strict['id']}/participants").json() == []

    study = _study(researcher)
    kept = _join(client, study, PROLIFIC_PID="early")
    for status in ("paused", "closed"):
        r = researcher.client.put(
            f"/api/v1/studies/{study['id']}/enrolment",
            json={"status": status},
            headers=researcher.headers,
        )
        assert r.status_code == 200 and r.json()["accepting"] is False
        page = _join(client, study, PROLIFIC_PID="late")
        assert page.status_code == 409 and "No places left." in page.text
        assert 'data-testid="outcome-code">FULL<' in page.text
        # Someone already in the study gets back in.
        assert (
            _join(client, study, PROLIFIC_PID="early").headers["location"]
            == (kept.headers["location"])
        )
    ids = [p["external_id"] for p in researcher.get(
        f"/api/v1/studies/{study['id']}/participants").json()]  # fmt: skip
    assert ids == ["early"]
    bad_status = researcher.client.put(
        f"/api/v1/studies/{study['id']}/enrolment", json={"status": "ajar"},
        headers=researcher.headers,
    )  # fmt: skip
    assert bad_status.status_code == 422


def test_the_enrol_endpoint_is_the_public_link_for_programs(client, researcher) -> None:
    study = _study(researcher)
    url = f"/api/v1/studies/{study['id']}/enrol"
    made = researcher.post(url, json={"external_id": "api-1", "parameters": {"STUDY_ID": "s"}})
    assert made.status_code == 201 and made.json()["resumed"] is False
    assert made.json()["url"].endswith("/p/" + made.json()["token"])
    again = researcher.post(url, json={"external_id": "api-1"})
    assert again.json()["resumed"] is True and again.json()["token"] == made.json()["token"]
    bad = researcher.post(url, json={"external_id": "a b c"})
    assert bad.status_code == 422 and "not a valid id" in bad.json()["detail"]


def test_a_whole_online_session_with_checks_and_its_export(client, researcher) -> None:
    study = _study(researcher)
    p = _participant(client, _join(client, study, PROLIFIC_PID="full-1"))
    # The device screen: a small window fails with the reason and may be checked again.
    small = p.check_device(viewport_width=800, viewport_height=500)
    assert small["step"] == "device_check"
    assert "1024 × 600" in small["device_check"]["problems"][0]
    assert p.check_device()["step"] == "consent"
    p.consent()
    p.instructions_done()
    assert p.doc["step"] == "comprehension" and p.doc["comprehension"]["attempt"] == 1
    wrong = p.answer_comprehension({"q1": "left", "q2": "videos"})
    assert wrong["step"] == "comprehension" and wrong["comprehension"]["wrong"] == ["q1"]
    bad = p.post("/api/v1/session/comprehension", {"answers": {"q1": "up", "q2": "videos"}})
    assert bad.status_code == 422 and "not one of its options" in bad.json()["detail"]
    assert p.answer_comprehension(RIGHT)["step"] == "ranking"
    assert p.doc["query"]["require_full_view"] is True
    for c in p.doc["query"]["candidates"]:
        for kind, fraction in (("play", 0.0), ("ended", 1.0)):
            r = p.post(
                "/api/v1/session/views",
                {
                    "client_event_id": str(uuid.uuid4()),
                    "clip_kind": "candidate",
                    "candidate_id": c["id"],
                    "kind": kind,
                    "position_s": 5.0 * fraction,
                    "duration_s": 5.0,
                    "watched_fraction": fraction,
                    "client_time_ms": 1234.5,
                },
            )
            assert r.status_code == 201, r.text
    p.rank()
    while p.doc["step"] != "survey":
        if p.doc["step"] == "ranking":
            p.rank()
        elif p.doc["step"] == "questionnaire":
            p.answer_questionnaire()
        else:
            assert p.doc["step"] == "block_ranking", p.doc["step"]
            p.rank_block()
    # Bad survey answers are refused whole: nothing is stored.
    too_long = p.post(
        "/api/v1/session/survey",
        {"answers": {"age": 30, "gender": "woman", "note": "x" * 41}},
    )
    assert too_long.status_code == 422 and "41 characters; at most 40" in too_long.json()["detail"]
    unknown = p.post("/api/v1/session/survey", {"answers": {"age": 30, "gender": "woman", "x": 1}})
    assert unknown.status_code == 422 and "unknown items ['x']" in unknown.json()["detail"]
    young = p.post("/api/v1/session/survey", {"answers": {"age": 12, "gender": "woman"}})
    assert young.status_code == 422 and "below the lowest" in young.json()["detail"]
    assert researcher.export_rows(study["id"], "survey") == []
    done = p.answer_survey({"age": 30, "langs": ["en", "fr"]}, prefer_not_to_say=["gender"])
    assert done["step"] == "done"
    assert done["completion"]["status"] == "completed"
    assert done["completion"]["code"] == "DONE-1"
    assert done["completion"]["redirect_url"].endswith("cc=DONE-1")

    (row,) = researcher.export_rows(study["id"], "participants")
    assert (row["external_id"], row["outcome"], row["outcome_code"]) == (
        "full-1",
        "completed",
        "DONE-1",
    )
    checks = researcher.export_rows(study["id"], "device_checks")
    assert [c["passed"] for c in checks] == ["false", "true"]
    comprehension = researcher.export_rows(study["id"], "comprehension")
    assert [(c["attempt"], c["question_id"], c["correct"]) for c in comprehension] == [
        ("1", "q1", "false"),
        ("1", "q2", "true"),
        ("2", "q1", "true"),
        ("2", "q2", "true"),
    ]
    views = researcher.export_rows(study["id"], "views")
    assert len(views) == 2 * len(p.rankings[0].candidates)
    assert {v["kind"] for v in views} == {"play", "ended"}
    survey = {r["item_id"]: r for r in researcher.export_rows(study["id"], "survey")}
    assert survey["age"]["value"] == "30" and survey["gender"]["prefer_not_to_say"] == "true"
    assert json.loads(survey["langs"]["value"]) == ["en", "fr"]


def test_attention_checks_are_recorded_and_flagged(client, researcher) -> None:
    protocol = online_protocol().replace(
        "device_check: {min_width: 1024, min_height: 600, pointer: [mouse]}\n", ""
    )
    protocol = protocol.replace("comprehension:", "no_comprehension:").split("no_comprehension:")[0]
    protocol += (
        "questionnaire:\n  scale: {min: 1, max: 7}\n  items:\n"
        "    - {id: ba1, construct: BA, text: It adapted.}\n"
        "    - {id: att1, attention_check: 2, text: Select 2 for this row.}\n"
    )
    study = _study(researcher, protocol)
    p = _participant(client, _join(client, study, PROLIFIC_PID="att"))
    p.consent()
    p.instructions_done()
    p.rank()
    assert p.doc["step"] == "questionnaire"
    items = {i["id"]: i for i in p.doc["questionnaire"]["items"]}
    assert items["att1"]["attention_check"] is True and items["ba1"]["attention_check"] is False
    p.answer_questionnaire(value=5)  # 5 is not the instructed 2
    rows = {r["item_id"]: r for r in researcher.export_rows(study["id"], "questionnaire")}
    assert (rows["att1"]["attention_check"], rows["att1"]["attention_passed"]) == ("2", "false")
    assert rows["ba1"]["attention_check"] == "" and rows["ba1"]["attention_passed"] == ""
    flags = researcher.export_rows(study["id"], "quality_flags")
    raised = {f["flag"] for f in flags}
    assert {"attention_failed", "fast_ranking"} <= raised
    assert "unwatched" not in raised  # a synthetic domain has no clips to watch
    listed = researcher.get(f"/api/v1/studies/{study['id']}/participants").json()
    assert "attention_failed" in listed[0]["quality_flags"]


def test_each_way_of_ending_has_its_code(client, researcher) -> None:
    study = _study(researcher)
    declined = _participant(client, _join(client, study, PROLIFIC_PID="no"))
    declined.check_device()
    end = declined.consent(agree=False)["completion"]
    assert (end["status"], end["code"]) == ("declined", "NOCONSENT")
    phone = _participant(client, _join(client, study, PROLIFIC_PID="phone"))
    phone.check_device(viewport_width=390, viewport_height=844, pointer=["touch"])
    end = phone.check_device(
        viewport_width=390, viewport_height=844, pointer=["touch"], leave=True
    )["completion"]
    assert (end["status"], end["code"]) == ("screened_out", "SCREENED")
    assert "mouse" in end["message"] and "1024 × 600" in end["message"]
    confused = _participant(client, _join(client, study, PROLIFIC_PID="confused"))
    confused.check_device()
    confused.consent()
    confused.instructions_done()
    confused.answer_comprehension({"q1": "left", "q2": "words"})
    end = confused.answer_comprehension({"q1": "left", "q2": "videos"})["completion"]
    assert (end["status"], end["code"]) == ("screened_out", "SCREENED")
    assert "comprehension" in end["message"]
    rows = {r["external_id"]: r for r in researcher.export_rows(study["id"], "participants")}
    assert {k: rows[k]["outcome"] for k in rows} == {
        "no": "declined", "phone": "screened_out", "confused": "screened_out"}  # fmt: skip
    # Every step after the end refuses with the end page.
    r = confused.post("/api/v1/session/consent", {"agree": True})
    assert r.status_code == 409 and r.json()["step"] == "done"


def _age(client, participant_token: str, minutes: float) -> None:
    age_participant(client, participant_token, minutes)


def test_idle_participants_time_out_give_their_place_back_and_may_resume(
    client, researcher
) -> None:
    protocol = online_protocol("assignment: {activity_timeout_minutes: 30, per_condition_cap: 1}\n")
    protocol = protocol.replace("assignment: {activity_timeout_minutes: 30}\n", "")
    study = _study(researcher, protocol)
    n_conditions = len(researcher.get(f"/api/v1/studies/{study['id']}").json()["conditions"])
    people = [
        _participant(client, _join(client, study, PROLIFIC_PID=f"t{i}"))
        for i in range(n_conditions)
    ]
    assert _join(client, study, PROLIFIC_PID="extra").status_code == 409  # every order taken
    _age(client, people[0].token, 45)
    late = _participant(client, _join(client, study, PROLIFIC_PID="extra"))
    rows = {r["external_id"]: r for r in researcher.export_rows(study["id"], "participants")}
    assert rows["t0"]["outcome"] == "timed_out"
    assert rows["extra"]["condition_key"] == rows["t0"]["condition_key"]  # its place went on
    detail = researcher.get(f"/api/v1/studies/{study['id']}").json()
    (cond,) = [c for c in detail["conditions"] if c["key"] == rows["t0"]["condition_key"]]
    assert (cond["active"], cond["dropped"], cond["participants"]) == (1, 1, 2)
    # The protocol lets a timed-out participant resume: they act, and are active again.
    assert people[0].check_device()["step"] == "consent"
    rows = {r["external_id"]: r for r in researcher.export_rows(study["id"], "participants")}
    assert rows["t0"]["outcome"] == ""
    assert late.doc["step"] == "device_check"


def test_a_protocol_can_forbid_resuming_after_a_timeout(client, researcher) -> None:
    protocol = online_protocol().replace(
        "assignment: {activity_timeout_minutes: 30}",
        "assignment: {activity_timeout_minutes: 30, resume_after_timeout: false}",
    )
    study = _study(researcher, protocol)
    p = _participant(client, _join(client, study, PROLIFIC_PID="gone"))
    p.check_device()
    _age(client, p.token, 31)
    doc = p.session()
    assert doc["step"] == "done" and doc["completion"]["code"] == "TIMEOUT"
    r = p.post("/api/v1/session/consent", {"agree": True})
    assert r.status_code == 409 and r.json()["completion"]["status"] == "timed_out"


def test_concurrent_arrivals_never_pass_a_cap(client, researcher) -> None:
    protocol = online_protocol("assignment: {total_cap: 4}\n")
    protocol = protocol.replace("assignment: {activity_timeout_minutes: 30}\n", "")
    study = _study(researcher, protocol)
    statuses: list[int] = []
    lock = threading.Lock()

    def arrive(i: int) -> None:
        r = researcher.post(f"/api/v1/studies/{study['id']}/enrol", json={"external_id": f"c{i}"})
        with lock:
            statuses.append(r.status_code)

    threads = [threading.Thread(target=arrive, args=(i,)) for i in range(12)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    assert sorted(statuses) == [201] * 4 + [409] * 8
    assert len(researcher.get(f"/api/v1/studies/{study['id']}/participants").json()) == 4
    detail = researcher.get(f"/api/v1/studies/{study['id']}").json()
    assert (
        detail["enrolment"]["accepting"] is False
        and "4 participants" in detail["enrolment"]["reason"]
    )


def test_the_data_dictionary_documents_every_new_table(researcher) -> None:
    study = _study(researcher)
    r = researcher.get(f"/api/v1/studies/{study['id']}/export.zip")
    assert r.status_code == 200
    import zipfile

    with zipfile.ZipFile(io.BytesIO(r.content)) as zf:
        names = {n.rsplit("/", 1)[1] for n in zf.namelist()}
        dictionary = zf.read(next(n for n in zf.namelist() if n.endswith("data_dictionary.md")))
    for table in ("views", "device_checks", "comprehension", "survey", "quality_flags"):
        assert f"{table}.csv" in names and f"## {table}.csv" in dictionary.decode()
    assert "`straight_lined`" in dictionary.decode()
    header = next(csv.reader(io.StringIO(researcher.get(
        f"/api/v1/studies/{study['id']}/export/participants.csv").text)))  # fmt: skip
    assert {"external_id", "entry_params", "outcome", "outcome_code", "quality_flags"} <= set(
        header
    )


def test_a_late_event_for_a_query_that_moved_on_is_refused(client, researcher) -> None:
    study = _study(researcher, online_protocol().replace("max_iterations: 1", "max_iterations: 3"))
    p = _participant(client, _join(client, study, PROLIFIC_PID="late-events"))
    p.check_device()
    p.consent()
    p.instructions_done()
    p.answer_comprehension(RIGHT)
    old = p.doc["query"]
    p.rank()
    assert p.doc["query"]["id"] != old["id"]
    play = p.post(
        "/api/v1/session/plays",
        {"kind": "candidate", "candidate_id": old["candidates"][0]["id"], "query_id": old["id"]},
    )
    assert play.status_code == 409 and play.json()["code"] == "stale_query"
    view = p.post(
        "/api/v1/session/views",
        {
            "client_event_id": str(uuid.uuid4()),
            "query_id": old["id"],
            "clip_kind": "candidate",
            "candidate_id": old["candidates"][0]["id"],
            "kind": "ended",
            "position_s": 5.0,
            "watched_fraction": 1.0,
        },
    )
    assert view.status_code == 409 and view.json()["query"]["id"] == p.doc["query"]["id"]
    assert researcher.export_rows(study["id"], "views") == []
    assert researcher.export_rows(study["id"], "plays") == []


def test_one_address_cannot_flood_a_public_link(fresh_database_url: str, tmp_path) -> None:
    # A database of its own: the limit counts what every test of the module enrolled.
    settings = make_settings(fresh_database_url, tmp_path, join_limit=3, join_window_s=600)
    with app_client(settings) as c:
        researcher = Researcher(c)
        study = _study(researcher)
        made = [_join(c, study, PROLIFIC_PID=f"f{i}", SESSION_ID=f"s{i}") for i in range(3)]
        assert all(r.status_code == 303 for r in made)
        flood = _join(c, study, PROLIFIC_PID="f3")
        assert flood.status_code == 429 and "try again" in flood.text
        assert int(flood.headers["retry-after"]) > 0
        # Someone already enrolled still gets back in (here by their panel attempt).
        back = _join(c, study, PROLIFIC_PID="f0", SESSION_ID="s0")
        assert back.headers["location"] == made[0].headers["location"]
        # Trying enrolled ids from elsewhere counts too: a list of ids cannot be walked.
        assert _join(c, study, PROLIFIC_PID="f1", SESSION_ID="other").status_code == 429
        listed = researcher.get(f"/api/v1/studies/{study['id']}/participants").json()
        assert len(listed) == 3


def test_a_visit_that_never_starts_holds_its_place_only_briefly(client, researcher) -> None:
    protocol = online_protocol().replace(
        "assignment: {activity_timeout_minutes: 30}",
        "assignment: {activity_timeout_minutes: 30, unstarted_timeout_minutes: 5, total_cap: 1}",
    )
    study = _study(researcher, protocol)
    quiet = _participant(client, _join(client, study, PROLIFIC_PID="never-starts"))
    assert _join(client, study, PROLIFIC_PID="second").status_code == 409  # the one place
    _age(client, quiet.token, 6)  # 6 minutes since arriving, nothing done
    assert _join(client, study, PROLIFIC_PID="second").status_code == 303
    rows = {r["external_id"]: r for r in researcher.export_rows(study["id"], "participants")}
    assert rows["never-starts"]["outcome"] == "timed_out"
    assert "did not start within 5 minutes" in rows["never-starts"]["outcome_reason"]
