"""Fuzzing both APIs from their OpenAPI schema with schemathesis (SQLite and PostgreSQL).

Every operation gets schema-valid and schema-violating requests, sent with a
valid researcher token and a valid participant token (one in the middle of a
trial), to a real server on a real database. Passing means: no 5xx, every
status code is one the schema documents, every response body matches the
schema documented for its status, and every schema-violating request is
refused with a 4xx.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import httpx
import pytest
from factories import ADMIN_TOKEN, make_settings, serve_in_thread

pytestmark = [pytest.mark.slow, pytest.mark.both_backends]

# Per operation and mode: bounded so the suite stays fast. For a deeper local run:
#   PREFLAB_FUZZ_EXAMPLES=500 PREFLAB_FUZZ_RANDOM=1 pytest tests/reliability/test_fuzz.py
EXAMPLES = int(os.environ.get("PREFLAB_FUZZ_EXAMPLES", "30"))
DERANDOMIZE = os.environ.get("PREFLAB_FUZZ_RANDOM", "") == ""


def _participant_mid_trial(base: str) -> str:
    researcher = {"Authorization": f"Bearer {ADMIN_TOKEN}"}
    study = httpx.post(
        f"{base}/api/v1/studies", json={"protocol": "quick-pilot"}, headers=researcher
    ).json()
    (person,) = httpx.post(
        f"{base}/api/v1/studies/{study['id']}/participants",
        json={"count": 1},
        headers=researcher,
    ).json()
    headers = {"X-Participant-Token": person["token"]}
    httpx.post(f"{base}/api/v1/session/consent", json={"agree": True}, headers=headers)
    httpx.post(f"{base}/api/v1/session/instructions/done", headers=headers)
    return str(person["token"])


def test_no_operation_answers_5xx_or_breaks_its_schema(database_url: str, tmp_path: Path) -> None:
    import schemathesis
    from hypothesis import HealthCheck, Phase, given, settings
    from hypothesis.errors import Unsatisfiable
    from schemathesis import GenerationMode
    from schemathesis.checks import not_a_server_error
    from schemathesis.specs.openapi.checks import (
        content_type_conformance,
        negative_data_rejection,
        response_schema_conformance,
        status_code_conformance,
    )

    def refused(ctx: Any, response: Any, case: Any) -> bool | None:
        # 413 (the body limit) refuses a request as surely as 422 does; schemathesis's
        # own list of refusal statuses leaves it out.
        if response.status_code == 413:
            return True
        result: bool | None = negative_data_rejection(ctx, response, case)
        return result

    checks = [
        not_a_server_error,
        status_code_conformance,
        content_type_conformance,
        response_schema_conformance,
        refused,  # a request that breaks the schema must get a 4xx
    ]
    with serve_in_thread(make_settings(database_url, tmp_path, api_docs="open")) as base:
        token = _participant_mid_trial(base)
        headers = {"Authorization": f"Bearer {ADMIN_TOKEN}", "X-Participant-Token": token}
        schema = schemathesis.openapi.from_url(f"{base}/openapi.json")
        failures: dict[str, str] = {}
        operations = 0
        for result in schema.get_all_operations():
            operation = result.ok()
            operations += 1
            for mode in (GenerationMode.POSITIVE, GenerationMode.NEGATIVE):

                @settings(
                    max_examples=EXAMPLES,
                    deadline=None,
                    database=None,
                    derandomize=DERANDOMIZE,  # the same requests every run: failures reproduce
                    phases=[Phase.explicit, Phase.generate],
                    suppress_health_check=list(HealthCheck),
                )
                @given(case=operation.as_strategy(generation_mode=mode))
                def exercise(case: Any) -> None:
                    case.call_and_validate(base_url=base, headers=headers, checks=checks)

                try:
                    exercise()
                except Unsatisfiable:
                    pass  # nothing in this operation can be made invalid (e.g. no parameters)
                except BaseException as exc:  # schemathesis raises failure groups
                    failures[f"{mode.value} {operation.label}"] = str(exc)[:2000]
        assert operations >= 20  # both APIs were in the schema
        assert failures == {}, "\n\n".join(f"{k}:\n{v}" for k, v in failures.items())
