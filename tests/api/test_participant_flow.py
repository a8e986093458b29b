"""A complete participant through the shipped protocols, then every export table row by row.

Runs on SQLite and on PostgreSQL (see tests/conftest.py).
"""

from __future__ import annotations

import csv
import io
import zipfile
from pathlib import Path

import pytest
from factories import (
    Researcher,
    app_client,
    check_export_matches,
    make_settings,
    start_participant,
)

from preflab.services.export import TABLE_NAMES

# The database matters here: every test runs on SQLite and on PostgreSQL.
pytestmark = pytest.mark.both_backends


@pytest.fixture(scope="module")
def client(database_url: str, tmp_path_factory: pytest.TempPathFactory):
    with app_client(make_settings(database_url, tmp_path_factory.mktemp("work"))) as c:
        yield c


def test_quick_pilot_complete_participant_and_exports(client) -> None:
    researcher = Researcher(client)
    study = researcher.create_study("quick-pilot")
    (created,) = researcher.add_participants(study["id"], labels=["alice"])
    p = start_participant(client, created["token"])
    assert p.doc["step"] == "consent"
    assert p.doc["consent"]["text"].startswith("This is a short pilot")

    p.complete()

    assert p.doc["completion"] == {
        "status": "completed",
        "message": "Thank you, the pilot is complete.",
        "code": "PILOT-OK",
        "redirect_url": None,
    }
    # quick-pilot: 2 trials of max 3 rankings each, nobody finished early.
    assert len(p.rankings) == 6
    assert len(p.questionnaires) == 2 and len(p.block_rankings) == 1
    check_export_matches(researcher, study["id"], p, created)


def test_quick_pilot_finish_early(client) -> None:
    researcher = Researcher(client)
    study = researcher.create_study("quick-pilot")
    (created,) = researcher.add_participants(study["id"], count=1)
    p = start_participant(client, created["token"])
    p.complete(finish_early_after=2)
    assert len(p.finished_early) == 2 and len(p.rankings) == 4
    check_export_matches(researcher, study["id"], p, created)


@pytest.mark.slow
def test_dennler2025_full_protocol(client) -> None:
    researcher = Researcher(client)
    study = researcher.create_study("dennler2025-handover-gesture-synthetic")
    assert [b["domain"] for b in study["blocks"]] == ["synthetic-d4", "synthetic-d6"]
    (created,) = researcher.add_participants(study["id"], labels=["p-full"])
    p = start_participant(client, created["token"])
    # The first participant runs every trial to max_iterations, the second finishes
    # every trial at min_iterations: both endings of a trial appear in the export.
    p.complete()
    assert len(p.rankings) == 6 * 10
    assert len(p.questionnaires) == 6
    assert all(len(a) == 8 for a in p.questionnaires.values())
    assert len(p.block_rankings) == 2
    check_export_matches(researcher, study["id"], p, created)

    (second,) = researcher.add_participants(study["id"], labels=["p-early"])
    q = start_participant(client, second["token"])
    q.complete(finish_early_after=6)
    assert len(q.rankings) == 6 * 6 and len(q.finished_early) == 6
    check_export_matches(researcher, study["id"], q, second)
    # The two participants got different condition orders (least-filled first).
    assert created["condition_key"] != second["condition_key"]

    from preflab.services.replay import verify_study

    reports = verify_study(ctx=client.app.state.context, study_id=study["id"])
    assert len(reports) == 12
    assert all(r["match"] for r in reports), [r["problems"] for r in reports if not r["match"]]
    assert {r["algorithm"] for r in reports} == {"cmaes-ig", "cmaes", "infogain"}


def test_zip_export_holds_every_table_dictionary_and_protocol(client) -> None:
    researcher = Researcher(client)
    study = researcher.create_study("quick-pilot")
    (created,) = researcher.add_participants(study["id"], count=1)
    p = start_participant(client, created["token"])
    p.complete()
    r = researcher.get(f"/api/v1/studies/{study['id']}/export.zip")
    assert r.status_code == 200 and r.headers["content-type"] == "application/zip"
    zf = zipfile.ZipFile(io.BytesIO(r.content))
    names = {Path(n).name for n in zf.namelist()}
    assert names == {f"{t}.csv" for t in TABLE_NAMES} | {
        "data_dictionary.md",
        "quick-pilot.yaml",
        "study.json",
        "items-synthetic-d6.csv",  # the items of the study's domain
    }
    prefix = f"study-{study['id']}/"
    dictionary = zf.read(prefix + "data_dictionary.md").decode()
    for t in TABLE_NAMES:
        header = next(csv.reader(io.StringIO(zf.read(f"{prefix}{t}.csv").decode())))
        for column in header:
            assert f"| `{column}` |" in dictionary, (t, column)
        # The zip's tables are the same as the single-table endpoint's.
        single = researcher.get(f"/api/v1/studies/{study['id']}/export/{t}.csv").text
        assert zf.read(f"{prefix}{t}.csv").decode() == single
    protocol_text = (Path("study_protocols") / "quick-pilot.yaml").read_text()
    assert zf.read(prefix + "quick-pilot.yaml").decode() == protocol_text


def test_unknown_export_table_is_404(client) -> None:
    researcher = Researcher(client)
    study = researcher.create_study("quick-pilot")
    r = researcher.get(f"/api/v1/studies/{study['id']}/export/passwords.csv")
    assert r.status_code == 404
    assert "rankings" in r.json()["detail"]
