"""The researcher API: authentication, studies, participants, counterbalancing, domains,
protocol validation, export safety, summary and timeline."""

from __future__ import annotations

import csv
import io
import itertools
import json
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from factories import (
    ADMIN_TOKEN,
    Researcher,
    app_client,
    make_settings,
    protocol_yaml,
    start_participant,
)

# The database matters here: every test runs on SQLite and on PostgreSQL.
pytestmark = pytest.mark.both_backends


@pytest.fixture(scope="module")
def client(database_url: str, tmp_path_factory: pytest.TempPathFactory):
    with app_client(make_settings(database_url, tmp_path_factory.mktemp("work"))) as c:
        yield c


@pytest.fixture(scope="module")
def researcher(client) -> Researcher:
    return Researcher(client)


def _researcher_routes(client) -> list[tuple[str, str]]:
    """Every researcher operation, from the OpenAPI document (so new ones are covered too)."""
    routes = []
    for path, operations in client.app.openapi()["paths"].items():
        for method, op in operations.items():
            if "researcher" not in op.get("tags", []):
                continue
            concrete = (
                path.replace("{study_id}", "1")
                .replace("{participant_id}", "1")
                .replace("{name}", "synthetic-d4")
                .replace("{table}", "trials")
            )
            routes.append((method.upper(), concrete))
    return routes


def test_every_researcher_endpoint_needs_a_valid_token(client) -> None:
    routes = _researcher_routes(client)
    assert len(routes) >= 12  # every endpoint is found, so a new one is covered too
    for headers in (
        {},
        {"Authorization": "Bearer wrong"},
        {"Authorization": "Basic x"},
        {"Authorization": f"Bearer {ADMIN_TOKEN}x"},
    ):
        for method, path in routes:
            r = client.request(method, path, headers=headers, json={})
            assert r.status_code == 401, (method, path, headers, r.status_code)
            assert r.json()["code"] == "unauthorized"
            assert r.headers["www-authenticate"] == "Bearer"


def test_tokens_created_by_the_command_work_and_can_be_revoked(client) -> None:
    from preflab.services.auth import create_admin_token, revoke_admin_token

    ctx = client.app.state.context
    token_id, token = create_admin_token(db=ctx.db, name="lab laptop")
    assert token.startswith("pfl_")
    headers = {"Authorization": f"Bearer {token}"}
    assert client.get("/api/v1/studies", headers=headers).status_code == 200
    revoke_admin_token(db=ctx.db, token_id=token_id)
    assert client.get("/api/v1/studies", headers=headers).status_code == 401
    # Only the hash is stored.
    from sqlalchemy import select

    from preflab.db.models import AdminToken

    with ctx.db.read() as s:
        stored = s.scalars(select(AdminToken.token_hash)).all()
    assert token not in stored and all(len(h) == 64 for h in stored)


def test_study_listing_and_detail_with_progress(researcher: Researcher, client) -> None:
    study = researcher.create_study("quick-pilot", name="Pilot A")
    assert study["name"] == "Pilot A" and study["protocol_source"] == "quick-pilot.yaml"
    people = researcher.add_participants(study["id"], count=3)
    p = start_participant(client, people[1]["token"])
    p.consent()
    p.instructions_done()
    p.rank()
    listed = researcher.get("/api/v1/studies").json()
    mine = next(s for s in listed if s["id"] == study["id"])
    assert mine["n_participants"] == 3
    assert mine["participants_by_step"] == {"consent": 2, "ranking": 1}
    detail = researcher.get(f"/api/v1/studies/{study['id']}").json()
    progress = {row["label"]: row for row in detail["participants"]}
    row = progress[people[1]["label"]]
    assert row["step"] == "ranking" and row["iteration"] == 1 and row["trial_index"] == 0
    assert row["algorithm"] in ("cmaes-ig", "cmaes") and row["block_name"] == "pilot"
    assert row["url"].endswith("/p/" + people[1]["token"])
    assert progress[people[0]["label"]]["step"] == "consent"
    assert sum(c["participants"] for c in detail["conditions"]) == 3
    assert researcher.get("/api/v1/studies/99999").status_code == 404


def test_same_label_returns_the_same_participant(researcher: Researcher) -> None:
    study = researcher.create_study("quick-pilot")
    first = researcher.add_participants(study["id"], labels=["anna", "ben"])
    again = researcher.add_participants(study["id"], labels=["ben", "cleo"])
    assert again[0] == first[1]
    assert again[1]["label"] == "cleo" and again[1]["id"] not in {p["id"] for p in first}
    auto = researcher.add_participants(study["id"], count=2)
    assert [p["label"] for p in auto] == ["P004", "P005"]
    for body, fragment in [
        ({}, "count"),
        ({"labels": ["x", "x"]}, "repeat"),
        ({"labels": ["a"], "count": 2}, "differs"),
        ({"labels": [""]}, "labels.0"),
        ({"count": 0}, "count"),
    ]:
        r = researcher.post(f"/api/v1/studies/{study['id']}/participants", json=body)
        assert r.status_code == 422 and fragment in r.text, (body, r.text)
    assert len(researcher.get(f"/api/v1/studies/{study['id']}/participants").json()) == 5


def test_counterbalancing_is_balanced_over_one_round_of_condition_orders(
    researcher: Researcher,
) -> None:
    study = researcher.create_study("dennler2025-handover-gesture-synthetic")
    # The paper's design: block order x algorithm order x variant position, 2 x 6 x 3 = 36.
    people = researcher.add_participants(study["id"], count=36)
    orders = [p["condition_order"]["blocks"] for p in people]
    assert len({p["condition_key"] for p in people}) == 36
    assert sorted(p["condition_index"] for p in people) == list(range(36))
    # Block order: half physical first.
    assert Counter(o[0]["name"] for o in orders) == {"physical": 18, "social": 18}
    for block in ("physical", "social"):
        trials = [next(b for b in o if b["name"] == block)["trials"] for o in orders]
        position = Counter((t["algorithm"], j) for ts in trials for j, t in enumerate(ts))
        pairing = Counter((t["algorithm"], t["variant"]) for ts in trials for t in ts)
        variant_position = Counter((t["variant"], j) for ts in trials for j, t in enumerate(ts))
        carryover = Counter(
            (a["algorithm"], b["algorithm"]) for ts in trials for a, b in itertools.pairwise(ts)
        )
        assert set(position.values()) == {12} and len(position) == 9
        assert set(pairing.values()) == {12} and len(pairing) == 9
        assert set(variant_position.values()) == {12} and len(variant_position) == 9
        assert set(carryover.values()) == {12} and len(carryover) == 6
    # The researcher sees the fill, the 37th participant starts the next round.
    detail = researcher.get(f"/api/v1/studies/{study['id']}").json()
    assert [c["participants"] for c in detail["conditions"]] == [1] * 36
    (next_round,) = researcher.add_participants(study["id"], count=1)
    assert next_round["condition_index"] == 0
    exported = researcher.export_rows(study["id"], "participants")
    assert Counter(r["condition_key"] for r in exported)[next_round["condition_key"]] == 2
    assert {r["block_order"] for r in exported} == {"physical;social", "social;physical"}


def test_random_counterbalancing_is_reproducible_from_the_seed(researcher: Researcher) -> None:
    proto = protocol_yaml(method="random", extra="seed: 42\n")
    a = researcher.create_study(proto)
    b = researcher.create_study(proto)
    keys_a = [p["condition_key"] for p in researcher.add_participants(a["id"], count=8)]
    keys_b = [p["condition_key"] for p in researcher.add_participants(b["id"], count=8)]
    assert keys_a == keys_b and len(set(keys_a)) > 1
    assert all(
        p["condition_index"] is None
        for p in researcher.get(f"/api/v1/studies/{a['id']}/participants").json()
    )


def test_protocol_errors_name_the_field_and_create_nothing(researcher: Researcher) -> None:
    before = len(researcher.get("/api/v1/studies").json())
    good = protocol_yaml()
    cases = [
        (
            good.replace("algorithms: [cmaes-ig, cmaes]", "algorithms: [cmaes-ig, cmaes-xl]"),
            "blocks.0.algorithms.1",
        ),
        (good.replace("min_iterations: 1", "min_iterations: 5"), "exceeds max_iterations"),
        (good.replace("variants: [v1, v2]", "variants: [v1]"), "as many variants"),
        (good.replace("title: Test protocol", "titel: Test protocol"), "titel"),
        (good.replace("domain: synthetic-d4", "domain: mars-rover"), "blocks.0.domain"),
        (
            good.replace("consent: {title: Consent, text: Please agree.}", "consent: ["),
            "not valid YAML",
        ),
        (good + "optimizer: {k: 1}\n", "optimizer"),
    ]
    for text, fragment in cases:
        r = researcher.post("/api/v1/studies", json={"protocol": text})
        assert r.status_code in (404, 422), r.text
        body = r.json()
        assert fragment in body["detail"], (fragment, body["detail"])
        assert body["detail"].startswith("<inline>")
    bad = good.replace("algorithms: [cmaes-ig, cmaes]", "algorithms: [cmaes-ig, cmaes-xl]")
    r = researcher.post("/api/v1/studies", json={"protocol": bad})
    (problem,) = r.json()["problems"]
    line = 1 + next(i for i, text in enumerate(bad.splitlines()) if "cmaes-xl" in text)
    assert problem["field"] == "blocks.0.algorithms.1" and problem["line"] == line
    r = researcher.post("/api/v1/studies", json={"protocol": "no-such-protocol"})
    assert r.status_code == 404 and "quick-pilot.yaml" in r.json()["detail"]
    r = researcher.post("/api/v1/studies", json={"protocol": "../etc/passwd"})
    assert r.status_code in (404, 422)
    assert len(researcher.get("/api/v1/studies").json()) == before


def test_protocol_list_reports_each_file(researcher: Researcher) -> None:
    files = {f["file"]: f for f in researcher.get("/api/v1/protocols").json()}
    assert files["quick-pilot.yaml"]["error"] is None
    synthetic = files["dennler2025-handover-gesture-synthetic.yaml"]
    assert synthetic["error"] is None
    assert synthetic["name"] == "dennler2025-handover-gesture-synthetic"
    # The robot study needs the robot domain files, which this server has not registered:
    # the listing says which domain is missing instead of hiding the file.
    robots = files["dennler2025-handover-gesture.yaml"]
    assert robots["name"] is None
    assert "unknown domain 'jaco-handover'" in robots["error"]


def test_domains(researcher: Researcher) -> None:
    listed = {d["name"]: d for d in researcher.get("/api/v1/domains").json()}
    assert {"synthetic-d4", "synthetic-d6"} <= set(listed)
    d6 = listed["synthetic-d6"]
    assert (d6["dim"], d6["n_items"], d6["synthetic"], d6["has_clips"]) == (6, 1500, True, False)
    assert "Synthetic" in d6["description"]
    detail = researcher.get("/api/v1/domains/synthetic-d6").json()
    features = np.asarray(detail["features"])
    assert features.shape == (1500, 6)
    assert np.linalg.norm(features, axis=1).max() <= 1.0
    assert detail["variants"] == [] and detail["metadata"]["synthetic"] is True
    assert researcher.get("/api/v1/domains/nope").status_code == 404


def test_formula_injection_is_neutralised_in_csv(researcher: Researcher, client) -> None:
    study = researcher.create_study("quick-pilot")
    labels = ['=HYPERLINK("http://x")', "+1+2", "-3+4", "@SUM(A1)", "plain"]
    people = researcher.add_participants(study["id"], labels=labels)
    p = start_participant(client, people[-1]["token"])
    p.consent()
    p.instructions_done()
    doc = p.session()
    cands = doc["query"]["candidates"]
    r = p.post(
        "/api/v1/session/rankings",
        {
            "query_id": doc["query"]["id"],
            "ranking": [c["id"] for c in cands],
            "client_event_id": "=cmd|'/c calc'!A1",
            "elapsed_ms": 10,
        },
    )
    assert r.status_code == 200
    text = researcher.get(f"/api/v1/studies/{study['id']}/export/participants.csv").text
    rows = list(csv.DictReader(io.StringIO(text)))
    got = [r["label"] for r in rows]
    assert got == ['\'=HYPERLINK("http://x")', "'+1+2", "'-3+4", "'@SUM(A1)", "plain"]
    ranking_rows = researcher.export_rows(study["id"], "rankings")
    assert {r["client_event_id"] for r in ranking_rows} == {"'=cmd|'/c calc'!A1"}
    # Numbers stay numbers: negative features are data, not formulas.
    queries = researcher.export_rows(study["id"], "queries")
    values = [v for q in queries for v in json.loads(q["features"])]
    assert any(v < 0 for v in values)
    assert all(not cell.startswith(("=", "+", "@")) for q in queries for cell in q.values())


def test_summary_matches_what_the_exports_say(researcher: Researcher, client) -> None:
    study = researcher.create_study("quick-pilot")
    people = researcher.add_participants(study["id"], count=3)
    for created in people:
        start_participant(client, created["token"]).complete()
    summary = researcher.get(f"/api/v1/studies/{study['id']}/summary").json()
    assert summary["n_participants"] == summary["n_completed"] == 3
    algos = {a["algorithm"]: a for a in summary["algorithms"]}
    assert set(algos) == {"cmaes-ig", "cmaes"}

    trials = {t["trial_id"]: t for t in researcher.export_rows(study["id"], "trials")}
    queries = researcher.export_rows(study["id"], "queries")
    answers = researcher.export_rows(study["id"], "questionnaire")
    blocks = researcher.export_rows(study["id"], "block_rankings")
    for algorithm, got in algos.items():
        mine = {tid: t for tid, t in trials.items() if t["algorithm"] == algorithm}
        # Each participant has one trial of each algorithm in quick-pilot.
        assert len(mine) == 3
        for it in range(3):
            values = []
            for tid, t in mine.items():
                w = np.asarray(json.loads(t["belief_mean"]))
                w = w / np.linalg.norm(w)
                x = np.asarray(
                    [
                        json.loads(q["features"])
                        for q in queries
                        if q["trial_id"] == tid and int(q["iteration"]) == it
                    ]
                )
                values.append(float(np.mean(x @ w)))
            point = got["reward_by_iteration"][it]
            assert point["iteration"] == it and point["n"] == 3
            assert point["mean"] == pytest.approx(np.mean(values))
            assert point["se"] == pytest.approx(np.std(values, ddof=1) / np.sqrt(3))
        for construct in ("EOU", "BA"):
            vals = [
                int(a["value"])
                for a in answers
                if a["algorithm"] == algorithm and a["construct"] == construct
            ]
            score = next(c for c in got["likert"] if c["construct"] == construct)
            assert score["n"] == 3 and score["mean"] == pytest.approx(np.mean(vals))
        ranks = [int(b["paper_rank"]) for b in blocks if b["algorithm"] == algorithm]
        assert got["block_rank"]["mean"] == pytest.approx(np.mean(ranks))
        assert got["block_rank"]["n"] == 3


def test_timeline_lists_what_the_participant_did_in_order(researcher: Researcher, client) -> None:
    study = researcher.create_study("quick-pilot")
    (created,) = researcher.add_participants(study["id"], count=1)
    p = start_participant(client, created["token"])
    p.complete()
    r = researcher.get(f"/api/v1/studies/{study['id']}/participants/{created['id']}/timeline")
    assert r.status_code == 200
    events = r.json()["events"]
    kinds = [e["kind"] for e in events]
    assert kinds[0] == "created" and kinds[-1] == "completed"
    assert [e["at"] for e in events] == sorted(e["at"] for e in events)
    counts = Counter(kinds)
    assert counts["ranking"] == len(p.rankings) == 6
    assert counts["favorite"] == len(p.favorites)
    assert counts["predicted_best"] == len(p.predicted_best)
    assert counts["play"] == len(p.plays)
    assert counts["questionnaire"] == 2 and counts["block_ranking"] == 1
    assert counts["trial_started"] == counts["trial_finished"] == 2
    ranking_events = [e for e in events if e["kind"] == "ranking"]
    assert [e["data"]["ranking"] for e in ranking_events] == [s.ranking for s in p.rankings]
    assert all(e["algorithm"] in ("cmaes-ig", "cmaes") for e in ranking_events)
    other = researcher.create_study("quick-pilot")
    r = researcher.get(f"/api/v1/studies/{other['id']}/participants/{created['id']}/timeline")
    assert r.status_code == 404


def test_health_and_openapi_document_the_fixed_participant_api(client) -> None:
    assert client.get("/api/v1/health").json()["status"] == "ok"
    spec = client.app.openapi()
    paths = spec["paths"]
    for path in [
        "/api/v1/session",
        "/api/v1/session/consent",
        "/api/v1/session/instructions/done",
        "/api/v1/session/rankings",
        "/api/v1/session/plays",
        "/api/v1/session/favorite",
        "/api/v1/session/predicted-best",
        "/api/v1/session/finish-trial",
        "/api/v1/session/questionnaire",
        "/api/v1/session/block-ranking",
        "/api/v1/studies/{study_id}/summary",
        "/api/v1/studies/{study_id}/participants/{participant_id}/timeline",
    ]:
        assert path in paths, path
    doc = spec["components"]["schemas"]["SessionDocument"]["properties"]
    assert {
        "step",
        "block",
        "trial",
        "query",
        "favorite",
        "questionnaire",
        "block_ranking",
        "completion",
    } <= set(doc)
    trial = spec["components"]["schemas"]["TrialInfo"]["properties"]
    assert {
        "id",
        "index",
        "variant",
        "domain",
        "iteration",
        "min_iterations",
        "max_iterations",
        "can_finish",
    } <= set(trial)
    item = spec["components"]["schemas"]["QuestionnaireItem"]["properties"]
    assert set(item) == {"id", "text", "construct", "attention_check"}


def test_export_cli_writes_the_same_files(researcher: Researcher, client, tmp_path: Path) -> None:
    from preflab.services.export import export_to_dir

    study = researcher.create_study("quick-pilot")
    (created,) = researcher.add_participants(study["id"], count=1)
    start_participant(client, created["token"]).complete()
    written = export_to_dir(ctx=client.app.state.context, study_id=study["id"], out=tmp_path)
    names = sorted(p.name for p in written)
    assert "rankings.csv" in names and "data_dictionary.md" in names
    assert (tmp_path / "rankings.csv").read_bytes().decode() == researcher.get(
        f"/api/v1/studies/{study['id']}/export/rankings.csv"
    ).text


def test_simulated_participants_are_flagged_and_kept_apart(researcher: Researcher, client) -> None:
    """Simulated participants are balanced, exported and summarised apart from real ones.

    The paper's synthetic protocol gives the design (6 condition orders); one pilot
    participant ranks once, which is enough for the summary to tell the kinds apart
    (a whole participant of that protocol, 6 trials of Infogain and CMA-ES, took 45 s
    and is walked by the pilot and load tests)."""
    study = researcher.create_study("dennler2025-handover-gesture-synthetic")
    r = researcher.post(
        f"/api/v1/studies/{study['id']}/participants",
        json={"labels": ["pilot-1", "pilot-2", "pilot-3"], "simulated": True},
    )
    assert r.status_code == 201
    pilots = r.json()
    assert {p["simulated"] for p in pilots} == {True}
    real = researcher.add_participants(study["id"], count=3)
    assert {p["simulated"] for p in real} == {False}
    # Counterbalancing counts each kind on its own: the real participants start at the
    # first condition order as if no pilot had run.
    assert [p["condition_index"] for p in pilots] == [0, 1, 2]
    assert [p["condition_index"] for p in real] == [0, 1, 2]
    # A label cannot switch kind.
    r = researcher.post(f"/api/v1/studies/{study['id']}/participants", json={"labels": ["pilot-1"]})
    assert r.status_code == 409 and "simulated participant" in r.json()["detail"]
    again = researcher.post(
        f"/api/v1/studies/{study['id']}/participants",
        json={"labels": ["pilot-1"], "simulated": True},
    ).json()
    assert again == [pilots[0]]
    rows = {row["label"]: row for row in researcher.export_rows(study["id"], "participants")}
    assert rows["pilot-2"]["simulated"] == "true" and rows[real[0]["label"]]["simulated"] == "false"
    pilot = start_participant(client, pilots[0]["token"])
    pilot.consent()
    pilot.instructions_done()
    pilot.rank()
    for whose, n, n_sim in (("all", 6, 3), ("real", 3, 0), ("simulated", 3, 3)):
        got = researcher.get(
            f"/api/v1/studies/{study['id']}/summary", params={"participants": whose}
        ).json()
        assert (got["participants"], got["n_participants"], got["n_simulated"]) == (whose, n, n_sim)
    real_only = researcher.get(
        f"/api/v1/studies/{study['id']}/summary", params={"participants": "real"}
    ).json()
    assert all(a["n_trials_started"] == 0 for a in real_only["algorithms"])
    bad = researcher.get(f"/api/v1/studies/{study['id']}/summary", params={"participants": "x"})
    assert bad.status_code == 422
    timeline = researcher.get(
        f"/api/v1/studies/{study['id']}/participants/{pilots[0]['id']}/timeline"
    ).json()
    assert timeline["simulated"] is True
