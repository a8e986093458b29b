"""Tokens never reach the server's logs: access lines, error lines and tracebacks.

A real ``preflab serve`` with its access log on serves a participant's page
and API calls (with a valid token, an unknown one, and a malformed request);
its whole log is then searched for the tokens.
"""

from __future__ import annotations

import logging
from pathlib import Path

import httpx
import pytest
from factories import ADMIN_TOKEN, PROTOCOLS_DIR, protocol_yaml, sqlite_url

from preflab.logs import REDACTED, RedactSecrets, redact, redact_request_line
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
        # Tokens in URLs the client invents, which no route knows.
        upper = token[::-1].swapcase()
        httpx.get(f"{server.url}/P/{upper}")
        httpx.get(f"{server.url}/api/v1/session", params={"token": token.upper()})
        httpx.get(f"{server.url}/x/{token.lower()}-y/z", params={"q": f"a.{token[2:]}"})
        researcher_like = "pfl_" + token + "Ab1"
        httpx.get(f"{server.url}/api/v1/studies", params={"key": researcher_like})
    log = server.log_path.read_text()
    assert "GET /p/" in log, log[-2000:]
    invented = (upper, token.upper(), token.lower(), token[2:], researcher_like)
    for secret in (token, token[::-1], ADMIN_TOKEN, "pfl_guess1234", "pid-5f1a9c", *invented):
        assert secret not in log, f"{secret} is in the server log"
    assert f"/p/{REDACTED}" in log
    # The lines are still there, with what is not secret.
    assert f"GET /P/{REDACTED} HTTP/1.1" in log
    assert f"GET /api/v1/session?token={REDACTED} HTTP/1.1" in log
    assert "GET /x/" in log and "/z?q=a." in log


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


@pytest.mark.parametrize(
    ("line", "secret"),
    [
        ("GET /P/5f1aB9c_x-Qz0rT7uVwYk2LmN3oPq HTTP/1.1", "5f1aB9c_x-Qz0rT7uVwYk2LmN3oPq"),
        ("GET /api/v1/session?token=abc HTTP/1.1", "abc"),
        ("GET /x?session_token=s3cr3t&y=1 HTTP/1.1", "s3cr3t"),
        ("GET /y?access_key=k3y HTTP/1.1", "k3y"),
        ("GET /y?a=1&secret=k3y HTTP/1.1", "k3y"),
        # A participant key (43 characters) and a signature (22) of a clip link.
        (
            "GET /clips/d/v/1.mp4?p=Wm9vX2Jhcl9iYXpfcXV1eF9xdXV6X2NvcmdlX2dyYXVsdA&exp=17 ",
            "Wm9vX2Jhcl9iYXpfcXV1eF9xdXV6X2NvcmdlX2dyYXVsdA",
        ),
        ("GET /clips/d/v/1.mp4?sig=qL3k9ZpX2vB7nR1tY5wE0A", "qL3k9ZpX2vB7nR1tY5wE0A"),
        ("GET /join/3q2-7VvZt9XcQw0KpLm1aA HTTP/1.1", "3q2-7VvZt9XcQw0KpLm1aA"),  # a study key
        ("GET /a/pfl_" + "Q" * 43 + "/b HTTP/1.1", "Q" * 43),
        ("GET /a/x.0123456789abcdef0123456789abcdef.js HTTP/1.1", "0123456789abcdef01234"),
        ("GET /a?x=%2Fk9Zp%2BX2vB7nR1tY5wE0Aq HTTP/1.1", "k9Zp%2BX2vB7nR1tY5wE0A"),
    ],
)
def test_anything_token_shaped_in_a_request_line_is_redacted(line: str, secret: str) -> None:
    cleaned = redact_request_line(line)
    assert secret not in cleaned and REDACTED in cleaned, cleaned


@pytest.mark.parametrize(
    "line",
    [
        "GET /api/v1/session/predicted-best HTTP/1.1",
        "POST /api/v1/studies/12/participants/withdraw-participant HTTP/1.1",
        "GET /clips/blossom-gesture/happy/159.mp4 HTTP/1.1",
        "GET /clips/jaco-handover-pilot-2024-spring/marker/7.mp4 HTTP/1.1",
        "GET /assets/index-DxK3j2aB.js HTTP/1.1",
        "GET /admin/studies/3?tab=participants&sort=created_at HTTP/1.1",
        "GET /api/v1/studies/3/export/questionnaire_answers.csv HTTP/1.1",
    ],
)
def test_the_words_of_ordinary_request_lines_are_kept(line: str) -> None:
    assert redact_request_line(line) == line


def test_the_run_rule_is_for_request_lines_and_cannot_be_made_slow() -> None:
    import doctest
    import time

    import preflab.logs

    assert doctest.testmod(preflab.logs).failed == 0
    # Messages and tracebacks keep their class names; only secrets PrefLab knows go.
    assert redact("RequestValidationError in ServerErrorMiddleware") == (
        "RequestValidationError in ServerErrorMiddleware"
    )
    # Request lines chosen to make a backtracking pattern take forever (8 KiB targets).
    for target in ["a-" * 4000 + "X", "1-" * 4000 + "a" * 29, "?" + "token" * 1600, "?a" * 4000]:
        started = time.perf_counter()
        redact_request_line(f"GET /{target} HTTP/1.1")
        assert time.perf_counter() - started < 0.5, target[:20]
