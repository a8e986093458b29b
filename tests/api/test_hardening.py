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
