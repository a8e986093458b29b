"""Hardening of the HTTP layer: size limit, bounded inputs, secrets, tokens, headers."""

from __future__ import annotations

import hashlib
from pathlib import Path

import pytest
from factories import Researcher, app_client, make_settings, protocol_yaml, start_participant
from sqlalchemy import select

from preflab.errors import ConfigurationError


@pytest.fixture
def client(sqlite_database_url: str, tmp_path: Path):
    dist = tmp_path / "dist"
    dist.mkdir()
    (dist / "index.html").write_text("<!doctype html>")
    with app_client(make_settings(sqlite_database_url, tmp_path, frontend_dist=dist)) as c:
        yield c


def test_bodies_over_the_limit_are_413_by_length_and_while_streaming(client) -> None:
    researcher = Researcher(client)
    big = b'{"protocol": "' + b"x" * (1024 * 1024 + 1) + b'"}'
    r = client.post(
        "/api/v1/studies",
        content=big,
        headers={**researcher.headers, "Content-Type": "application/json"},
    )
    assert r.status_code == 413 and r.json()["code"] == "payload_too_large"
    assert "limit of 1024 KiB" in r.json()["detail"]

    def chunks():
        for _ in range(40):
            yield b"y" * 32768

    r = client.post(
        "/api/v1/studies",
        content=chunks(),
        headers={**researcher.headers, "Content-Type": "application/json"},
    )
    assert r.status_code == 413 and r.json()["code"] == "payload_too_large"
    assert researcher.get("/api/v1/studies").json() == []


@pytest.mark.parametrize(
    ("body", "field"),
    [
        ({"labels": ["nul\x00"]}, "labels.0"),
        ({"labels": ["x" * 101]}, "labels.0"),
        ({"labels": []}, "labels"),
        ({"count": 10**12}, "count"),
    ],
)
def test_participant_creation_inputs_are_bounded(client, body, field) -> None:
    researcher = Researcher(client)
    study = researcher.create_study(protocol_yaml())
    r = researcher.post(f"/api/v1/studies/{study['id']}/participants", json=body)
    assert r.status_code == 422 and field in r.json()["detail"]
    assert researcher.get(f"/api/v1/studies/{study['id']}/participants").json() == []


def test_ids_and_numbers_beyond_column_range_are_422_not_500(client) -> None:
    researcher = Researcher(client)
    for path in [
        "/api/v1/studies/99999999999999999999",
        "/api/v1/studies/0",
        "/api/v1/studies/3000000000/summary",
    ]:
        assert researcher.get(path).status_code == 422, path
    study = researcher.create_study(protocol_yaml())
    (created,) = researcher.add_participants(study["id"], count=1)
    p = start_participant(client, created["token"])
    p.consent()
    doc = p.instructions_done()
    ids = [c["id"] for c in doc["query"]["candidates"]]
    for extra, field in [
        ({"elapsed_ms": 10**30}, "elapsed_ms"),
        ({"plays": {ids[0]: 10**9}}, "plays"),
        ({"client_event_id": "a\tb"}, "client_event_id"),
    ]:
        body = {"query_id": doc["query"]["id"], "ranking": ids, "client_event_id": "e", **extra}
        r = p.post("/api/v1/session/rankings", body)
        assert r.status_code == 422 and field in r.json()["detail"], r.text
    r = p.post("/api/v1/session/plays", {"kind": "candidate", "trajectory_id": 10**30})
    assert r.status_code == 422 and "trajectory_id" in r.json()["detail"]
    assert p.session()["trial"]["iteration"] == 0


def test_unparseable_json_gets_the_error_shape(client) -> None:
    researcher = Researcher(client)
    for raw in (b'{"protocol": ', b"[" * 20000 + b"]" * 20000):
        r = client.post(
            "/api/v1/studies",
            content=raw,
            headers={**researcher.headers, "Content-Type": "application/json"},
        )
        assert r.status_code in (400, 422)
        assert (
            r.json()["code"] in ("bad_request", "invalid_request") and "JSON" in r.json()["detail"]
        )
    missing = client.get("/api/v1/nothing-here")
    assert missing.status_code == 404 and missing.json() == {
        "detail": "Not Found",
        "code": "not_found",
    }


@pytest.mark.parametrize("token", ["", "changeme", "Change-Me-Please", "secret", "short-token"])
def test_a_default_or_short_researcher_token_is_refused_outside_dev(
    tmp_path: Path, token: str
) -> None:
    from preflab.app import create_app

    settings = make_settings(f"sqlite:///{tmp_path / 'x.db'}", tmp_path, admin_token=token)
    with pytest.raises(ConfigurationError, match="PREFLAB_ADMIN_TOKEN"):
        create_app(settings)
    dev = make_settings(f"sqlite:///{tmp_path / 'x.db'}", tmp_path, admin_token=token, dev=True)
    with app_client(dev) as c:
        assert c.get("/api/v1/health").status_code == 200


def test_participants_are_found_by_token_hash(client) -> None:
    from preflab.db.models import Participant

    researcher = Researcher(client)
    study = researcher.create_study(protocol_yaml())
    (created,) = researcher.add_participants(study["id"], count=1)
    with client.app.state.context.db.read() as s:
        stored = s.scalar(select(Participant.token_hash).where(Participant.id == created["id"]))
    assert stored == hashlib.sha256(created["token"].encode()).hexdigest()
    near = created["token"][:-1] + ("x" if created["token"][-1] != "x" else "y")
    assert client.get("/api/v1/session", headers={"X-Participant-Token": near}).status_code == 401


def test_security_headers(client) -> None:
    page = client.get("/p/token")
    admin = client.get("/admin")
    api = client.get("/api/v1/health")
    for r in (page, admin, api):
        assert r.headers["x-content-type-options"] == "nosniff"
        assert r.headers["referrer-policy"] == "no-referrer"
    assert "frame-ancestors 'self'" in page.headers["content-security-policy"]
    assert page.headers["x-frame-options"] == "SAMEORIGIN"
    assert "frame-ancestors 'none'" in admin.headers["content-security-policy"]
    assert "script-src 'self'" in admin.headers["content-security-policy"]
    assert admin.headers["x-frame-options"] == "DENY"
    assert api.headers["cache-control"] == "no-store"
    join = client.get("/join/no-such-key")
    assert join.status_code == 404 and "<script" not in join.text
    assert join.headers["content-security-policy"].startswith("default-src 'none'")
    assert "frame-ancestors 'none'" in join.headers["content-security-policy"]
    assert api.headers["content-security-policy"] == "default-src 'none'; frame-ancestors 'none'"


def test_a_server_error_is_json_and_carries_the_security_headers(tmp_path: Path) -> None:
    from fastapi.testclient import TestClient

    from preflab.app import create_app

    app = create_app(make_settings(f"sqlite:///{tmp_path / 'e.db'}", tmp_path))

    def broken() -> None:
        raise RuntimeError("a bug, with a secret detail")

    app.add_api_route("/api/v1/broken-for-test", broken)
    with TestClient(app, raise_server_exceptions=False) as c:
        r = c.get("/api/v1/broken-for-test")
    assert r.status_code == 500
    assert r.json() == {"detail": "internal server error", "code": "internal_error"}
    assert r.headers["x-content-type-options"] == "nosniff"
    assert r.headers["content-security-policy"].startswith("default-src 'none'")
    assert r.headers["cache-control"] == "no-store"


# ------------------------------------------------------- API docs and files


def _dist(tmp_path: Path) -> Path:
    dist = tmp_path / "dist"
    (dist / "assets").mkdir(parents=True)
    (dist / "api-docs").mkdir()
    (dist / "index.html").write_text("<!doctype html>")
    (dist / "assets" / "app.js").write_text("console.log(1)")
    (dist / "assets" / "app.js.map").write_text('{"sources": ["src/secret-source.ts"]}')
    for name in ("swagger-ui-bundle.js", "init.js"):
        (dist / "api-docs" / name).write_text("/* js */")
    (dist / "api-docs" / "swagger-ui.css").write_text("/* css */")
    return dist


def test_outside_dev_the_api_schema_and_docs_are_off(tmp_path: Path) -> None:
    settings = make_settings(
        f"sqlite:///{tmp_path / 'd.db'}", tmp_path, frontend_dist=_dist(tmp_path)
    )
    with app_client(settings) as c:
        for path in ("/docs", "/redoc", "/openapi.json", "/docs/swagger-ui-bundle.js"):
            assert c.get(path).status_code == 404, path
            assert c.get(path, headers=Researcher(c).headers).status_code == 404, path


def test_the_api_docs_can_be_put_behind_the_researcher_token(tmp_path: Path) -> None:
    dist = _dist(tmp_path)
    settings = make_settings(
        f"sqlite:///{tmp_path / 'd.db'}", tmp_path, frontend_dist=dist, api_docs="researcher"
    )
    with app_client(settings) as c:
        assert c.get("/openapi.json").status_code == 401
        assert c.get("/openapi.json", headers={"Authorization": "Bearer wrong"}).status_code == 401
        schema = c.get("/openapi.json", headers=Researcher(c).headers)
        assert schema.status_code == 200 and "/api/v1/session" in schema.json()["paths"]
        page = c.get("/docs")
        assert page.status_code == 200 and 'data-schema="researcher"' in page.text
        # Everything from this origin, nothing inline, under the app's policy.
        assert "http" not in page.text and "<script>" not in page.text
        assert "script-src 'self'" in page.headers["content-security-policy"]
        assert "frame-ancestors 'none'" in page.headers["content-security-policy"]
        bundle = c.get("/docs/swagger-ui-bundle.js")
        assert bundle.status_code == 200 and bundle.headers["content-type"].startswith(
            "text/javascript"
        )
        assert c.get("/docs/index.html").status_code == 404
        assert c.get("/redoc").status_code == 404


def test_in_dev_mode_the_api_docs_are_open(tmp_path: Path) -> None:
    settings = make_settings(
        f"sqlite:///{tmp_path / 'd.db'}", tmp_path, frontend_dist=_dist(tmp_path), dev=True
    )
    with app_client(settings) as c:
        assert c.get("/openapi.json").status_code == 200
        assert 'data-schema="open"' in c.get("/docs").text


def test_root_files_are_never_symbolic_links_and_source_maps_stay_in_dev(tmp_path: Path) -> None:
    dist = _dist(tmp_path)
    secret = tmp_path / "secret.txt"
    secret.write_text("root:x:0:0")
    (dist / "favicon.ico").symlink_to(secret)
    (dist / "robots.txt").write_text("User-agent: *")
    settings = make_settings(f"sqlite:///{tmp_path / 'd.db'}", tmp_path, frontend_dist=dist)
    with app_client(settings) as c:
        linked = c.get("/favicon.ico")
        assert linked.status_code == 404 and "root:x" not in linked.text
        assert c.get("/robots.txt").text == "User-agent: *"
        assert c.get("/assets/app.js").status_code == 200
        assert c.get("/assets/app.js.map").status_code == 404
    dev = make_settings(f"sqlite:///{tmp_path / 'e.db'}", tmp_path, frontend_dist=dist, dev=True)
    with app_client(dev) as c:
        assert c.get("/assets/app.js.map").status_code == 200


# ------------------------------------------------- hosts, proxies, failures


def test_links_come_only_from_the_public_url_or_a_trusted_host(tmp_path: Path) -> None:
    settings = make_settings(
        f"sqlite:///{tmp_path / 'h.db'}", tmp_path, allowed_hosts="127.0.0.1,localhost"
    )
    with app_client(settings) as c:
        researcher = Researcher(c)
        study = researcher.create_study(protocol_yaml())
        path = f"/api/v1/studies/{study['id']}/participants"
        evil = {**researcher.headers, "Host": "evil.example"}
        local = {**researcher.headers, "Host": "127.0.0.1:8000"}
        refused = c.post(path, json={"count": 1}, headers=evil)
        assert refused.status_code == 400 and refused.json()["code"] == "untrusted_host"
        assert "PREFLAB_PUBLIC_URL" in refused.json()["detail"]
        assert c.get(path, headers=local).json() == []
        (p,) = c.post(path, json={"count": 1}, headers=local).json()
        assert p["url"].startswith("http://127.0.0.1:8000/p/")
    public = make_settings(
        f"sqlite:///{tmp_path / 'h.db'}", tmp_path, public_url="https://study.example.org/"
    )
    with app_client(public) as c:
        listed = c.get(
            f"/api/v1/studies/{study['id']}/participants",
            headers={**Researcher(c).headers, "Host": "evil.example"},
        )
        assert [q["url"] for q in listed.json()] == [f"https://study.example.org/p/{p['token']}"]


@pytest.mark.parametrize("trusted", ["", "127.0.0.1"])
def test_forwarded_headers_count_only_from_trusted_proxies(tmp_path: Path, trusted: str) -> None:
    import httpx
    from factories import ADMIN_TOKEN, serve_in_thread

    settings = make_settings(
        f"sqlite:///{tmp_path / 'f.db'}",
        tmp_path,
        trusted_proxies=trusted,
        auth_failure_limit=3,
        auth_failure_window_s=60,
    )
    with serve_in_thread(settings) as base:
        auth = {"Authorization": f"Bearer {ADMIN_TOKEN}"}
        study = httpx.post(
            f"{base}/api/v1/studies", json={"protocol": protocol_yaml()}, headers=auth
        ).json()
        (p,) = httpx.post(
            f"{base}/api/v1/studies/{study['id']}/participants",
            json={"count": 1},
            headers={**auth, "X-Forwarded-Proto": "https"},
        ).json()
        assert p["url"].startswith("https://" if trusted else "http://")
        # Three guesses from "one client", then its guesses are refused; another's are not.
        one = {"X-Forwarded-For": "203.0.113.7"}
        other = {"X-Forwarded-For": "198.51.100.2"}
        bad = {"Authorization": "Bearer wrong-token-guess"}
        for _ in range(3):
            assert httpx.get(f"{base}/api/v1/studies", headers={**one, **bad}).status_code == 401
        assert httpx.get(f"{base}/api/v1/studies", headers={**one, **bad}).status_code == 429
        after = httpx.get(f"{base}/api/v1/studies", headers={**other, **bad}).status_code
        # Behind a trusted proxy the other client is someone else; without one, every
        # request comes from 127.0.0.1 and X-Forwarded-For cannot dodge the limit.
        assert after == (401 if trusted else 429)
        # A valid credential is never refused, from either.
        for client in (one, other):
            assert (
                httpx.get(f"{base}/api/v1/studies", headers={**client, **auth}).status_code == 200
            )


def test_repeated_failed_authentications_from_one_address_get_429(tmp_path: Path) -> None:
    settings = make_settings(
        f"sqlite:///{tmp_path / 'r.db'}", tmp_path, auth_failure_limit=5, auth_failure_window_s=60
    )
    with app_client(settings) as c:
        researcher = Researcher(c)
        for i in range(3):
            assert (
                c.get("/api/v1/studies", headers={"Authorization": f"Bearer x{i}"}).status_code
                == 401
            )
        for i in range(2):
            assert (
                c.get("/api/v1/session", headers={"X-Participant-Token": f"t{i}"}).status_code
                == 401
            )
        assert c.get("/api/v1/health").status_code == 200
        refused = c.get("/api/v1/studies", headers={"Authorization": "Bearer x9"})
        assert refused.status_code == 429 and refused.json()["code"] == "too_many_failures"
        assert 1 <= int(refused.headers["retry-after"]) <= 60
        assert refused.headers["x-content-type-options"] == "nosniff"
        assert researcher.get("/api/v1/studies").status_code == 200  # the right token gets in
        assert c.get("/api/v1/health").status_code == 200


@pytest.mark.parametrize(
    "token",
    ["aaaaaaaaaaaaaaaa", "abababababababab", "abcdefghijklmnopq", "1234567890123456", "x" * 200],
)
def test_a_low_variety_researcher_token_is_refused_outside_dev(tmp_path: Path, token: str) -> None:
    from preflab.app import create_app

    settings = make_settings(f"sqlite:///{tmp_path / 'x.db'}", tmp_path, admin_token=token)
    with pytest.raises(ConfigurationError, match="PREFLAB_ADMIN_TOKEN"):
        create_app(settings)


def test_a_generated_researcher_token_is_accepted(tmp_path: Path) -> None:
    import secrets

    from preflab.services.auth import weak_token_reason

    # 32 random bytes, as `preflab admin token` and docs/deployment.md make them. (16 bytes
    # hold 128 bits, but the estimate cannot know a string is random and prices the
    # words and digit runs it finds in one by their guesses; 24 bytes always pass.)
    for _ in range(40):
        assert weak_token_reason(secrets.token_urlsafe(24)) is None
        assert weak_token_reason(secrets.token_urlsafe(32)) is None
        assert weak_token_reason(secrets.token_hex(32)) is None


@pytest.mark.parametrize("label", ["Ann\u202egpj.exe", "P\u200b001", "\ufeffP002", "a\u2066b"])
def test_labels_with_invisible_or_direction_changing_characters_are_422(client, label: str) -> None:
    researcher = Researcher(client)
    study = researcher.create_study(protocol_yaml())
    r = researcher.post(f"/api/v1/studies/{study['id']}/participants", json={"labels": [label]})
    assert r.status_code == 422 and "labels.0" in r.json()["detail"], r.text
    assert "U+" in r.json()["detail"]
    assert researcher.get(f"/api/v1/studies/{study['id']}/participants").json() == []
    r = researcher.post("/api/v1/studies", json={"protocol": protocol_yaml(), "name": label})
    assert r.status_code == 422 and "name" in r.json()["detail"]


def test_the_study_name_is_plain_text_in_the_data_dictionary(client) -> None:
    import io
    import zipfile

    researcher = Researcher(client)
    name = "Pilot](https://evil.example) <img src=x onerror=alert(1)> # *bold*"
    study = researcher.create_study(protocol_yaml(), name=name)
    data = researcher.get(f"/api/v1/studies/{study['id']}/export.zip").content
    archive = zipfile.ZipFile(io.BytesIO(data))
    dictionary = archive.read(f"study-{study['id']}/data_dictionary.md").decode()
    heading = dictionary.splitlines()[0]
    import re

    for markup in (r"\]\(", r"<img", r"\*bold", r"# \*"):
        assert not re.search(r"(?<!\\)" + markup, heading), (markup, heading)
    assert heading.replace("\\", "").endswith(f"({name})")


def test_plays_and_browser_reports_are_capped_and_reports_end_with_the_study(
    tmp_path: Path,
) -> None:
    settings = make_settings(
        f"sqlite:///{tmp_path / 'c.db'}",
        tmp_path,
        max_plays_per_participant=3,
        max_client_events_per_participant=2,
        max_view_events_per_participant=2,
    )
    with app_client(settings) as c:
        researcher = Researcher(c)
        study = researcher.create_study(protocol_yaml())
        (created,) = researcher.add_participants(study["id"], count=1)
        p = start_participant(c, created["token"])
        p.consent()
        doc = p.instructions_done()
        cid = doc["query"]["candidates"][0]["id"]
        for _ in range(3):
            p.play(candidate_id=cid, kind="candidate")
        r = p.post("/api/v1/session/plays", {"candidate_id": cid, "kind": "candidate"})
        assert r.status_code == 409 and r.json()["code"] == "event_limit"

        def view(i: int) -> int:
            body = {
                "client_event_id": f"v{i}",
                "clip_kind": "candidate",
                "candidate_id": cid,
                "kind": "play",
                "position_s": 0.0,
                "watched_fraction": 0.0,
            }
            return int(p.post("/api/v1/session/views", body).status_code)

        assert [view(0), view(1), view(0), view(2)] == [201, 201, 201, 409]  # a resend is not new

        def report(i: int) -> int:
            body = {"client_event_id": f"e{i}", "kind": "clip_error", "message": "HTTP 500"}
            return int(p.post("/api/v1/session/client-events", body).status_code)

        assert [report(0), report(1), report(2)] == [201, 201, 409]
        assert len(researcher.export_rows(study["id"], "plays")) == 3
        assert len(researcher.export_rows(study["id"], "client_events")) == 2

        (second,) = researcher.add_participants(study["id"], count=1)
        q = start_participant(c, second["token"])
        q.consent(agree=False)
        assert q.doc["step"] == "done"
        body = {"client_event_id": "late", "kind": "clip_error", "message": "late"}
        late = q.post("/api/v1/session/client-events", body)
        assert late.status_code == 409 and late.json()["code"] == "wrong_step"
        assert len(researcher.export_rows(study["id"], "client_events")) == 2


@pytest.fixture
def client_on_both(fresh_database_url: str, tmp_path: Path):
    with app_client(make_settings(fresh_database_url, tmp_path)) as c:
        yield c


def test_browser_reports_keep_hidden_characters_only_as_visible_escapes(client_on_both) -> None:
    researcher = Researcher(client_on_both)
    study = researcher.create_study(protocol_yaml())
    (created,) = researcher.add_participants(study["id"], count=1)
    p = start_participant(client_on_both, created["token"])

    def report(event_id: str, message: str) -> int:
        body = {"client_event_id": event_id, "kind": "clip_error", "message": message}
        return int(p.post("/api/v1/session/client-events", body).status_code)

    assert report("e1", "HTTP 503 \u202egpj.exe") == 201
    assert report("e1", "HTTP 503 \u202egpj.exe") == 201  # a resend is the same event
    assert report("e2", "\u2066" * 500) == 201  # six times longer escaped: cut, not a 500
    assert report("e3", "\u05e9\u05d2\u05d9\u05d0\u05d4\u200f 404") == 201  # Hebrew, with RLM
    rows = researcher.export_rows(study["id"], "client_events")
    messages = [r["message"] for r in rows]
    assert messages[0] == "HTTP 503 \\u202egpj.exe"
    assert messages[1].startswith("\\u2066\\u2066") and len(messages[1]) <= 500
    assert "\u2066" not in messages[1]
    assert messages[2] == "\u05e9\u05d2\u05d9\u05d0\u05d4\u200f 404"
    assert len(rows) == 3


SURVEY_FIRST = """survey:
  when: before_trials
  items:
    - {id: note, kind: text, text: "Anything else?", max_length: 200}
"""


def test_survey_text_refuses_direction_changing_characters_but_not_rtl_writing(
    client_on_both,
) -> None:
    researcher = Researcher(client_on_both)
    study = researcher.create_study(protocol_yaml(extra=SURVEY_FIRST))
    (created,) = researcher.add_participants(study["id"], count=1)
    p = start_participant(client_on_both, created["token"])
    p.consent()
    assert p.doc["step"] == "survey"
    for hidden, name in [
        ("\u202e", "U+202E RIGHT-TO-LEFT OVERRIDE"),
        ("\u2067", "U+2067 RIGHT-TO-LEFT ISOLATE"),
        ("\u200b", "U+200B ZERO WIDTH SPACE"),
    ]:
        r = p.post("/api/v1/session/survey", {"answers": {"note": f"fine{hidden}txt.exe"}})
        assert r.status_code == 422 and r.json()["code"] == "invalid_answers", r.text
        assert r.json()["detail"].startswith("survey: note: ") and name in r.json()["detail"]
    assert researcher.export_rows(study["id"], "survey") == []
    # Persian with a zero-width non-joiner, Hebrew with a right-to-left mark, an emoji
    # sequence with a zero-width joiner, two lines.
    persian = "\u0645\u06cc\u200c\u062e\u0648\u0627\u0647\u0645"
    note = f"{persian} \u05db\u05df\u200f \U0001f469\u200d\U0001f4bb\nok"
    assert p.answer_survey({"note": note})["step"] == "instructions"
    (row,) = researcher.export_rows(study["id"], "survey")
    assert row["value"] == note


def test_a_right_to_left_title_with_its_marks_names_the_study(client) -> None:
    # The study's name defaults to the protocol's title, so it follows the title's rule:
    # the marks of right-to-left writing pass, direction overrides do not.
    title = "\u05e0\u05d9\u05e1\u05d5\u05d9 \u200fPrefLab\u200f"
    protocol = protocol_yaml().replace("title: Test protocol", f'title: "{title}"')
    study = Researcher(client).create_study(protocol)
    assert study["name"] == title
    r = Researcher(client).post(
        "/api/v1/studies", json={"protocol": protocol_yaml(), "name": "a\u202eb"}
    )
    assert r.status_code == 422 and "U+202E" in r.json()["detail"]
