"""The live analysis through the researcher API, on SQLite and PostgreSQL."""

from __future__ import annotations

import io
import json
import zipfile
from typing import Any

import jsonschema
import pytest
from factories import (
    REPO,
    Researcher,
    app_client,
    make_settings,
    protocol_yaml,
    start_participant,
)

SCHEMA = json.loads((REPO / "docs" / "analysis.schema.json").read_text())
EXTRA_ITEMS = "    - {id: ba2, construct: BA, text: It changed., reverse: true}\n"


@pytest.fixture(scope="module")
def running(database_url: str, tmp_path_factory: pytest.TempPathFactory) -> Any:
    with app_client(make_settings(database_url, tmp_path_factory.mktemp("work"))) as client:
        researcher = Researcher(client)
        text = protocol_yaml(name="live-analysis", max_iterations=2).replace(
            "    - {id: eou1", EXTRA_ITEMS + "    - {id: eou1"
        )
        study = researcher.create_study(text)
        people = researcher.add_participants(study["id"], count=7)
        for p in people[:6]:
            start_participant(client, p["token"]).complete(extras=False)
        start_participant(client, people[6]["token"]).consent()
        yield researcher, study, people


def test_the_analysis_of_a_running_study(running: Any) -> None:
    researcher, study, people = running
    r = researcher.get(f"/api/v1/studies/{study['id']}/analysis")
    assert r.status_code == 200, r.text
    doc = r.json()
    jsonschema.validate(doc, SCHEMA)
    assert doc["n"]["analysed"] == 6 and doc["n"]["in_progress"] == 1
    (left_out,) = doc["n"]["excluded"]
    assert left_out["label"] == people[6]["label"]
    assert left_out["reasons"] == ["incomplete (at step instructions)"]
    # An interim look is called one.
    assert any("interim look" in note for note in doc["notes"])
    assert doc["scales"]["BA"]["items"] == ["ba1", "ba2"]
    assert doc["scales"]["BA"]["reverse_keyed"] == ["ba2"]
    (pair,) = [c for c in doc["comparisons"] if c["measure"] == "BA"]
    assert (pair["a"], pair["b"], pair["n"]) == ("cmaes-ig", "cmaes", 6)
    assert doc["block_rank"]["means"].keys() == {"cmaes-ig", "cmaes"}
    # One block: the pooled unit only, and no Friedman test with two algorithms.
    assert doc["design"]["units"] == ["pooled"]
    assert all(o["chi2"] is None for o in doc["omnibus"])


def test_the_same_numbers_as_the_command_on_the_export(running: Any, tmp_path: Any) -> None:
    researcher, study, _ = running
    from preflab.analysis.analyze import analyse
    from preflab.analysis.data import StudyExport

    zipped = researcher.get(f"/api/v1/studies/{study['id']}/export.zip")
    path = tmp_path / "export.zip"
    path.write_bytes(zipped.content)
    offline = analyse(StudyExport.from_path(path))
    live = researcher.get(f"/api/v1/studies/{study['id']}/analysis").json()
    for doc in (offline, live):
        doc.pop("generated_at")
        doc["study"].pop("exported_at")
    assert live == json.loads(json.dumps(offline))


def test_options_and_the_report_download(running: Any) -> None:
    researcher, study, _ = running
    base = f"/api/v1/studies/{study['id']}"
    doc = researcher.get(f"{base}/analysis?correction=none&include_incomplete=true").json()
    assert doc["settings"]["correction"] == "none"
    assert all(c["p_adjusted"] == c["p"] for c in doc["comparisons"])
    (left_out,) = doc["n"]["excluded"]
    assert left_out["reasons"] == ["no answers yet (at step instructions)"]

    r = researcher.get(f"{base}/analysis.zip")
    assert r.status_code == 200
    assert r.headers["content-type"] == "application/zip"
    names = set(zipfile.ZipFile(io.BytesIO(r.content)).namelist())
    prefix = f"study-{study['id']}-analysis"
    assert {f"{prefix}/analysis.json", f"{prefix}/report.md", f"{prefix}/report.html"} <= names
    assert f"{prefix}/figures/scales.svg" in names and f"{prefix}/figures/flow.png" in names


@pytest.mark.parametrize(
    ("path", "status", "fragment"),
    [
        ("/api/v1/studies/999999/analysis", 404, "no study with id 999999"),
        ("/api/v1/studies/{id}/analysis?correction=tukey", 422, "correction"),
        ("/api/v1/studies/{id}/analysis.zip?include_simulated=perhaps", 422, "include_simulated"),
    ],
)
def test_bad_requests_name_the_problem(running: Any, path: str, status: int, fragment: str) -> None:
    researcher, study, _ = running
    r = researcher.get(path.format(id=study["id"]))
    assert r.status_code == status, r.text
    assert fragment in r.text


def test_a_study_without_participants_or_questionnaire(running: Any) -> None:
    researcher, _, _ = running
    empty = researcher.create_study(protocol_yaml(name="empty", questionnaire=False))
    doc = researcher.get(f"/api/v1/studies/{empty['id']}/analysis").json()
    jsonschema.validate(doc, SCHEMA)
    assert doc["n"]["enrolled"] == 0 and doc["scales"] == {}
    assert doc["comparisons"] == [] and doc["curves"] is None
    assert any("no questionnaire" in note for note in doc["notes"])
    r = researcher.get(f"/api/v1/studies/{empty['id']}/analysis.zip")
    names = zipfile.ZipFile(io.BytesIO(r.content)).namelist()
    # Only the participant flow has something to draw.
    assert [n for n in names if "/figures/" in n] == [
        f"study-{empty['id']}-analysis/figures/flow.png",
        f"study-{empty['id']}-analysis/figures/flow.svg",
    ]
