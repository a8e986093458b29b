"""What a researcher controls about a study's data: previews, exclusions, withdrawals and
archiving, end to end through the researcher API (on SQLite and PostgreSQL)."""

from __future__ import annotations

import io
import uuid
import zipfile
from typing import Any

import pytest
from factories import Researcher, app_client, make_settings, protocol_yaml, start_participant

from preflab.services.export import TABLE_NAMES

# The database matters here: every test runs on SQLite and on PostgreSQL.
pytestmark = pytest.mark.both_backends


@pytest.fixture(scope="module")
def client(database_url: str, tmp_path_factory: pytest.TempPathFactory):
    with app_client(make_settings(database_url, tmp_path_factory.mktemp("work"))) as c:
        yield c


@pytest.fixture
def researcher(client) -> Researcher:
    return Researcher(client)


def _study(researcher: Researcher) -> dict[str, Any]:
    return researcher.create_study(protocol_yaml(), name=f"s-{uuid.uuid4().hex[:8]}")


def _all_rows(
    researcher: Researcher, study_id: int, **params: str
) -> dict[str, list[dict[str, str]]]:
    r = researcher.get(f"/api/v1/studies/{study_id}/export.zip", params=params)
    assert r.status_code == 200
    import csv

    with zipfile.ZipFile(io.BytesIO(r.content)) as zf:
        return {
            name.rsplit("/", 1)[1][:-4]: list(csv.DictReader(io.StringIO(zf.read(name).decode())))
            for name in zf.namelist()
            if name.endswith(".csv")
        }


def test_a_preview_is_tried_like_a_participant_and_never_counts(client, researcher) -> None:
    study = _study(researcher)
    r = researcher.post(f"/api/v1/studies/{study['id']}/preview")
    assert r.status_code == 201 and r.json()["label"] == "preview-1"
    preview = start_participant(client, r.json()["token"])
    preview.complete()
    # The first real participant gets the first condition order: the preview held none.
    (real,) = researcher.add_participants(study["id"], count=1)
    assert real["condition_index"] == 0 == r.json()["condition_index"]
    listed = researcher.get(f"/api/v1/studies/{study['id']}/participants").json()
    assert [p["preview"] for p in listed] == [True, False]
    detail = researcher.get(f"/api/v1/studies/{study['id']}").json()
    assert detail["n_participants"] == 1
    # Not in the balance table either: only the real participant is assigned.
    assert sum(c["participants"] for c in detail["conditions"]) == 1
    # Left out of every exported table unless asked for.
    default = _all_rows(researcher, study["id"])
    assert [p["label"] for p in default["participants"]] == [real["label"]]
    assert default["rankings"] == [] and default["questionnaire"] == []
    asked = _all_rows(researcher, study["id"], include_preview="true")
    assert {p["label"]: p["preview"] for p in asked["participants"]} == {
        "preview-1": "true", real["label"]: "false"}  # fmt: skip
    assert asked["rankings"]
    summary = researcher.get(f"/api/v1/studies/{study['id']}/summary").json()
    assert summary["n_participants"] == 1  # the real one; the preview is never a result
    assert all(a["n_trials_started"] == 0 for a in summary["algorithms"])


def test_exclusion_keeps_the_data_and_records_why(client, researcher) -> None:
    study = _study(researcher)
    (person,) = researcher.add_participants(study["id"], count=1)
    start_participant(client, person["token"]).complete()
    url = f"/api/v1/studies/{study['id']}/participants/{person['id']}/exclusion"
    put = lambda body: researcher.client.put(url, json=body, headers=researcher.headers)  # noqa: E731
    assert put({"excluded": True}).status_code == 422  # a reason is required
    r = put({"excluded": True, "reason": "fell asleep in trial 2"})
    assert r.status_code == 200 and r.json()["exclusion_reason"] == "fell asleep in trial 2"
    (row,) = researcher.export_rows(study["id"], "participants")
    assert (row["excluded"], row["exclusion_reason"]) == ("true", "fell asleep in trial 2")
    assert researcher.export_rows(study["id"], "rankings")  # nothing deleted
    analysis = researcher.get(f"/api/v1/studies/{study['id']}/analysis").json()
    (excluded,) = analysis["n"]["excluded"]
    assert "excluded on the dashboard: fell asleep in trial 2" in excluded["reasons"]
    # The dashboard's results leave them out too, unless asked for.
    summary_url = f"/api/v1/studies/{study['id']}/summary"
    summary = researcher.get(summary_url, params={"participants": "real"}).json()
    assert (summary["n_participants"], summary["n_excluded"]) == (0, 1)
    assert all(a["n_trials_started"] == 0 for a in summary["algorithms"])
    assert summary["scale"] == {"min": 0, "max": 8}  # the protocol's scale
    asked = researcher.get(summary_url, params={"include_excluded": "true"}).json()
    assert asked["n_participants"] == 1 and asked["include_excluded"] is True
    assert any(a["n_trials_started"] > 0 for a in asked["algorithms"])
    assert put({"excluded": False}).json()["excluded_at"] is None
    assert researcher.get(summary_url).json()["n_excluded"] == 0


def test_withdrawal_deletes_every_row_and_gives_the_place_back(client, researcher) -> None:
    study = _study(researcher)
    first, second = researcher.add_participants(study["id"], count=2)
    start_participant(client, first["token"]).complete()
    p2 = start_participant(client, second["token"])
    p2.consent()
    p2.instructions_done()
    p2.rank()
    before = _all_rows(researcher, study["id"])
    assert any(r["participant_id"] == str(first["id"]) for r in before["rankings"])
    fill = lambda: {  # noqa: E731
        c["key"]: (c["participants"], c["completed"], c["active"])
        for c in researcher.get(f"/api/v1/studies/{study['id']}").json()["conditions"]
    }
    balance_before = fill()
    assert balance_before[first["condition_key"]][:2] == (1, 1)
    url = f"/api/v1/studies/{study['id']}/participants/{first['id']}/withdraw"
    wrong = researcher.post(url, json={"confirm_label": "someone else"})
    assert wrong.status_code == 422 and first["label"] in wrong.json()["detail"]
    assert _all_rows(researcher, study["id"]) == before  # nothing changed
    done = researcher.post(url, json={"confirm_label": first["label"], "reason": "asked by email"})
    assert done.status_code == 200, done.text
    body = done.json()
    assert body["participant_label"] == first["label"] and body["rows_deleted"]["rankings"] > 0
    assert "configured researcher token" in body["withdrawn_by"]
    after = _all_rows(researcher, study["id"])
    for table in TABLE_NAMES:
        if table == "withdrawals":
            continue
        ids = {r.get("participant_id") for r in after[table]}
        assert str(first["id"]) not in ids, table
    assert any(r["participant_id"] == str(second["id"]) for r in after["rankings"])
    # The balance counts no longer hold the withdrawn participant.
    balance_after = fill()
    assert balance_after[first["condition_key"]][:2] == (0, 0)
    assert {k: v for k, v in balance_after.items() if k != first["condition_key"]} == {
        k: v for k, v in balance_before.items() if k != first["condition_key"]
    }
    (record,) = after["withdrawals"]
    assert (record["participant_label"], record["reason"]) == (first["label"], "asked by email")
    # The withdrawn participant's condition order is free again: the next person gets it.
    (third,) = researcher.add_participants(study["id"], count=1)
    assert third["condition_key"] == first["condition_key"]
    gone = client.get("/api/v1/session", headers={"X-Participant-Token": first["token"]})
    assert gone.status_code == 401


def test_an_archived_study_is_read_only_but_still_honours_withdrawals(client, researcher) -> None:
    study = _study(researcher)
    a, b = researcher.add_participants(study["id"], count=2)
    p = start_participant(client, a["token"])
    p.consent()
    put = researcher.client.put(
        f"/api/v1/studies/{study['id']}/archive",
        json={"archived": True},
        headers=researcher.headers,
    )
    assert put.status_code == 200 and put.json()["archived_at"]
    refused = p.post("/api/v1/session/instructions/done")
    assert refused.status_code == 409 and refused.json()["code"] == "study_archived"
    more = researcher.post(f"/api/v1/studies/{study['id']}/participants", json={"count": 1})
    assert more.status_code == 409 and "archived" in more.json()["detail"]
    withdrawn = researcher.post(
        f"/api/v1/studies/{study['id']}/participants/{b['id']}/withdraw",
        json={"confirm_label": b["label"]},
    )
    assert withdrawn.status_code == 200
    researcher.client.put(
        f"/api/v1/studies/{study['id']}/archive",
        json={"archived": False},
        headers=researcher.headers,
    )
    assert p.instructions_done()["step"] == "ranking"


def test_the_export_times_each_ranking_on_both_clocks(client, researcher) -> None:
    study = _study(researcher)
    (person,) = researcher.add_participants(study["id"], count=1)
    p = start_participant(client, person["token"])
    p.consent()
    p.instructions_done()
    cands = p.doc["query"]["candidates"]
    p.play(candidate_id=cands[0]["id"], kind="candidate")
    timing = {
        "query_shown_ms": 1000.0,
        "clips_ready_ms": 2500.5,
        "first_play_ms": 3000.0,
        "submitted_ms": 9000.0,
    }
    body = {
        "query_id": p.doc["query"]["id"],
        "ranking": [c["id"] for c in cands],
        "client_event_id": str(uuid.uuid4()),
        "elapsed_ms": 8000,
        "timing": timing,
    }
    assert p.post("/api/v1/session/rankings", body).status_code == 200
    row = researcher.export_rows(study["id"], "rankings")[0]
    assert float(row["client_query_shown_ms"]) == 1000.0
    assert float(row["client_clip_wait_ms"]) == 1500.5
    assert float(row["client_decision_ms"]) == 6499.5
    assert row["query_created_at"] <= row["first_play_at"] <= row["received_at"]
    bad = dict(body, client_event_id=str(uuid.uuid4()), timing={"query_shown_ms": -1})
    assert p.post("/api/v1/session/rankings", bad).status_code == 422
