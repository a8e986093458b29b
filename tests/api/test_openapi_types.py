"""The OpenAPI document without a server, and the drift check of the front end's API types.

``frontend/src/generated/openapi.ts`` is generated from the document
(``make api-types``); ``make api-types-check`` fails when a schema changed and
the file was not regenerated. These tests feed the check a document directly.
"""

from __future__ import annotations

import copy
import json
import subprocess
from pathlib import Path
from typing import Any

import pytest
from factories import REPO, app_client, make_settings

from preflab.app import openapi_document
from preflab.cli import build_parser
from preflab.services.export import TABLE_NAMES

FRONTEND = REPO / "frontend"
CHECK = FRONTEND / "scripts" / "api-types.mjs"


@pytest.fixture(scope="module")
def document() -> dict[str, Any]:
    return openapi_document()


def _check(spec: dict[str, Any]) -> subprocess.CompletedProcess[str]:
    if not (FRONTEND / "node_modules" / "openapi-typescript").is_dir():
        pytest.fail("frontend/node_modules is missing: run `make frontend` (npm ci) first")
    return subprocess.run(
        ["node", str(CHECK), "--check", "--from", "-"],
        input=json.dumps(spec),
        capture_output=True,
        text=True,
        cwd=FRONTEND,
        check=False,
    )


def test_the_command_prints_the_document_the_server_serves(
    document: dict[str, Any], sqlite_database_url: str, tmp_path: Path
) -> None:
    out = tmp_path / "openapi.json"
    args = build_parser().parse_args(["openapi", "--out", str(out)])
    assert args.handler(args) == 0
    settings = make_settings(sqlite_database_url, tmp_path, api_docs="open")
    with app_client(settings) as client:
        served = client.get("/openapi.json").json()
    assert json.loads(out.read_text()) == served == document


def test_the_export_table_parameter_lists_the_export_tables(document: dict[str, Any]) -> None:
    operation = document["paths"]["/api/v1/studies/{study_id}/export/{table}.csv"]["get"]
    (table,) = [p for p in operation["parameters"] if p["name"] == "table"]
    assert table["schema"]["enum"] == list(TABLE_NAMES)


def test_the_committed_types_are_what_the_document_gives(document: dict[str, Any]) -> None:
    result = _check(document)
    assert result.returncode == 0, result.stderr


def test_a_renamed_schema_field_fails_the_check_and_names_the_field(
    document: dict[str, Any],
) -> None:
    # What renaming `Progress.trials_completed` in schemas/participant.py gives.
    renamed = copy.deepcopy(document)
    progress = renamed["components"]["schemas"]["Progress"]
    progress["properties"]["trials_done"] = progress["properties"].pop("trials_completed")
    progress["required"] = [
        "trials_done" if name == "trials_completed" else name for name in progress["required"]
    ]
    result = _check(renamed)
    assert result.returncode == 1
    assert "frontend/src/generated/openapi.ts does not match" in result.stderr
    diff = result.stderr.splitlines()
    assert any(line.startswith("-") and "trials_completed: number;" in line for line in diff)
    assert any(line.startswith("+") and "trials_done: number;" in line for line in diff)
    assert "make api-types" in result.stderr
