"""Tokens never reach the server's logs: access lines, error lines and tracebacks.

A real ``preflab serve`` with its access log on serves a participant's page
and API calls (with a valid token, an unknown one, and a malformed request);
its whole log is then searched for the tokens.
"""

from __future__ import annotations

import logging
from pathlib import Path

import httpx
from factories import ADMIN_TOKEN, PROTOCOLS_DIR, protocol_yaml, sqlite_url

from preflab.logs import REDACTED, RedactSecrets, redact
from preflab.pilot.local import LocalServer


def test_participant_and_researcher_tokens_are_redacted_in_the_servers_log(
    tmp_path: Path,
) -> None:
    server = LocalServer(
        database_url=sqlite_url(tmp_path / "logs.db"),
        workdir=tmp_path / "server",
        admin_token=ADMIN_TOKEN,
        protocols_dir=PROTOCOLS_DIR,
        log_level="info",
    )
    with server:
        auth = {"Authorization": f"Bearer {ADMIN_TOKEN}"}
        study = httpx.post(
            f"{server.url}/api/v1/studies", json={"protocol": protocol_yaml()}, headers=auth
        ).json()
        (p,) = httpx.post(
            f"{server.url}/api/v1/studies/{study['id']}/participants",
            json={"count": 1},
            headers=auth,
        ).json()
        token = p["token"]
        httpx.get(f"{server.url}/p/{token}")
        httpx.get(f"{server.url}/p/{token}/anything?x=1")
        httpx.get(f"{server.url}/join/no-such-key?PROLIFIC_PID=pid-5f1a9c&SESSION_ID=s1")
        assert (
            httpx.get(
                f"{server.url}/api/v1/session", headers={"X-Participant-Token": token}
            ).status_code
            == 200
        )
        httpx.get(f"{server.url}/api/v1/session", headers={"X-Participant-Token": token[::-1]})
        httpx.get(f"{server.url}/api/v1/studies", headers={"Authorization": "Bearer pfl_guess1234"})
    log = server.log_path.read_text()
    assert "GET /p/" in log, log[-2000:]
    for secret in (token, token[::-1], ADMIN_TOKEN, "pfl_guess1234", "pid-5f1a9c"):
        assert secret not in log, f"{secret} is in the server log"
    assert f"/p/{REDACTED}" in log


def test_redaction_covers_headers_tracebacks_and_clip_signatures() -> None:
    assert redact("GET /p/abcDEF_123-x/sub?y=1") == f"GET /p/{REDACTED}/sub?y=1"
    assert redact("headers: [(b'x-participant-token', b'sekrit')]") == (
        f"headers: [(b'x-participant-token', b'{REDACTED}')]"
    )
    assert redact("Authorization: Bearer sekrit") == f"Authorization: Bearer {REDACTED}"
    assert "s1gn" not in redact("/clips/d/v/1.mp4?pk=abc&exp=17&sig=s1gn")
    assert redact("GET /join/k3y?PROLIFIC_PID=5f1a&STUDY_ID=9 HTTP/1.1") == (
        f"GET /join/k3y?{REDACTED} HTTP/1.1"
    )
    record = logging.LogRecord("x", logging.ERROR, __file__, 1, "failed for %s", ("/p/tok",), None)
    try:
        raise RuntimeError("X-Participant-Token: tok2")
    except RuntimeError:
        import sys

        record.exc_info = sys.exc_info()
    assert RedactSecrets().filter(record)
    assert record.getMessage() == f"failed for /p/{REDACTED}"
    assert "tok2" not in (record.exc_text or "") and REDACTED in (record.exc_text or "")
