"""Security: tokens, isolation between participants, researcher auth, traversal, CSV, secrets.

- participant tokens carry at least 128 random bits and are compared in constant time;
- one participant's token can never read or change another's data, on every
  participant endpoint (the list comes from the app, so a new endpoint fails
  this test until it is covered);
- researcher endpoints without a valid token are 401 and answer the same
  whether or not the study exists;
- clip, asset and page paths cannot escape their folders;
- every text cell of every CSV export is neutralised against formula injection;
- researcher tokens are stored as hashes only;
- outside development mode the server refuses a missing or default secret;
- pages carry the security headers (see also test_security_browser.py).
"""

from __future__ import annotations

import base64
import csv
import hashlib
import http.client
import io
import os
import sqlite3
import subprocess
import sys
import uuid
from pathlib import Path
from typing import Any

import pytest
from factories import (
    ADMIN_TOKEN,
    PROTOCOLS_DIR,
    Researcher,
    app_client,
    make_settings,
    protocol_yaml,
    serve_in_thread,
    sqlite_url,
    start_participant,
)

from preflab.services.export import TABLE_NAMES

SESSION = "/api/v1/session"


@pytest.fixture(scope="module")
def client(database_url: str, tmp_path_factory: pytest.TempPathFactory) -> Any:
    with app_client(make_settings(database_url, tmp_path_factory.mktemp("work"))) as c:
        yield c


# ----------------------------------------------------------------- tokens


def test_participant_tokens_carry_at_least_128_random_bits(client: Any) -> None:
    researcher = Researcher(client)
    study = researcher.create_study(protocol_yaml())
    people = researcher.add_participants(study["id"], count=200)
    tokens = [p["token"] for p in people]
    assert len(set(tokens)) == len(tokens)
    for token in tokens:
        raw = base64.urlsafe_b64decode(token + "=" * (-len(token) % 4))
        assert len(raw) * 8 >= 128, token
        assert p_url_safe(token)
    # Random, not structured: every position takes many values across tokens, and no
    # token shares a long prefix with another (counters or timestamps would).
    width = min(len(t) for t in tokens)
    for i in range(width):
        assert len({t[i] for t in tokens}) > 20, f"position {i} hardly varies"
    prefixes = {t[:8] for t in tokens}
    assert len(prefixes) == len(tokens)


def p_url_safe(token: str) -> bool:
    return all(c.isalnum() or c in "-_" for c in token)


def test_participant_tokens_are_compared_in_constant_time(
    client: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    import hmac

    from preflab.services import auth

    researcher = Researcher(client)
    study = researcher.create_study(protocol_yaml())
    (person,) = researcher.add_participants(study["id"], count=1)
    compared: list[tuple[Any, Any]] = []
    real = hmac.compare_digest

    def spy(a: Any, b: Any) -> bool:
        compared.append((a, b))
        return real(a, b)

    monkeypatch.setattr(auth.hmac, "compare_digest", spy)
    assert client.get(SESSION, headers={"X-Participant-Token": person["token"]}).status_code == 200
    assert any(person["token"] in (_text(a), _text(b)) for a, b in compared), compared
    # A token that differs only in its last character is refused.
    wrong = person["token"][:-1] + ("A" if person["token"][-1] != "A" else "B")
    assert client.get(SESSION, headers={"X-Participant-Token": wrong}).status_code == 401


def _text(value: Any) -> str:
    return value.decode() if isinstance(value, bytes) else str(value)


def test_researcher_tokens_are_stored_only_as_hashes(tmp_path: Path) -> None:
    db = tmp_path / "tokens.db"
    env = {**os.environ, "PREFLAB_DATABASE_URL": sqlite_url(db)}
    out = subprocess.run(
        [sys.executable, "-m", "preflab.cli", "admin", "create-token", "--name", "lab"],
        env=env,
        cwd=tmp_path,
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    token = out.strip().splitlines()[-1]
    assert len(token) >= 32
    with sqlite3.connect(db) as conn:
        rows = conn.execute("SELECT * FROM admin_tokens").fetchall()
        dump = "\n".join(conn.iterdump())
    assert len(rows) == 1
    assert token not in dump
    assert hashlib.sha256(token.encode()).hexdigest() in dump


# ----------------------------------------------------------------- isolation


def _participant_routes(client: Any) -> set[tuple[str, str]]:
    routes = set()
    for path, operations in client.app.openapi()["paths"].items():
        if path == SESSION or path.startswith(SESSION + "/"):
            routes |= {(method.upper(), path) for method in operations}
    return routes


def _own_data(researcher: Researcher, study_id: int, pid: int) -> dict[str, list[dict[str, str]]]:
    tables = ("participants", "trials", "queries", "rankings", "plays", "favorites")
    tables += ("predicted_best", "client_events", "questionnaire", "block_rankings")
    return {
        t: [r for r in researcher.export_rows(study_id, t) if r["participant_id"] == str(pid)]
        for t in tables
    }


def test_one_participant_can_never_read_or_change_another(client: Any) -> None:
    researcher = Researcher(client)
    study = researcher.create_study(protocol_yaml(min_iterations=1, max_iterations=4))
    victim_rank, victim_block, attacker, attacker_block = researcher.add_participants(
        study["id"], labels=["victim-ranking", "victim-block", "attacker", "attacker-block"]
    )
    # The victims: one in the middle of a trial (its query and candidates are
    # the target), one at the block ranking (its trial ids are the target).
    v = start_participant(client, victim_rank["token"])
    v.consent()
    v.instructions_done()
    v.rank()
    v.favorite(0)
    vb = start_participant(client, victim_block["token"])
    _walk_to(vb, "block_ranking")
    # The attackers are at the same steps with their own sessions.
    a = start_participant(client, attacker["token"])
    a.consent()
    a.instructions_done()
    ab = start_participant(client, attacker_block["token"])
    _walk_to(ab, "block_ranking")

    victim_ids = {v.doc["query"]["id"], v.doc["trial"]["id"]}
    victim_ids |= {c["id"] for c in v.doc["query"]["candidates"]}
    victim_ids |= {t["id"] for t in vb.doc["block_ranking"]["trials"]}
    before = {
        "v": (v.get().json(), _own_data(researcher, study["id"], victim_rank["id"])),
        "vb": (vb.get().json(), _own_data(researcher, study["id"], victim_block["id"])),
    }
    vq = v.doc["query"]
    vc = [c["id"] for c in vq["candidates"]]
    attempts: list[tuple[str, str, Any, Any, set[int]]] = [
        # (method, path, who, body, acceptable statuses)
        ("GET", SESSION, a, None, {200}),
        # The attacker's own trial has no ranking yet: no prediction (and nothing of B's).
        ("GET", f"{SESSION}/predicted-best", a, None, {409}),
        ("POST", f"{SESSION}/rankings", a,
         {"query_id": vq["id"], "ranking": vc, "client_event_id": str(uuid.uuid4())}, {409}),
        ("POST", f"{SESSION}/rankings", a,
         {"query_id": a.doc["query"]["id"], "ranking": vc, "client_event_id": str(uuid.uuid4())},
         {422}),
        ("POST", f"{SESSION}/plays", a, {"candidate_id": vc[0], "kind": "candidate"}, {422}),
        ("POST", f"{SESSION}/events", a,
         {"plays": [{"client_event_id": str(uuid.uuid4()), "kind": "candidate",
                     "candidate_id": vc[0]}]}, {422}),
        ("POST", f"{SESSION}/plays", a,
         {"trajectory_id": vq["candidates"][0]["trajectory_id"], "kind": "favorite"}, {422}),
        ("POST", f"{SESSION}/favorite", a, {"candidate_id": vc[1]}, {422}),
        ("POST", f"{SESSION}/client-events", a,
         {"client_event_id": str(uuid.uuid4()), "kind": "clip_error", "message": "HTTP 503",
          "clip_url": f"/clips/synthetic-d4/v1/{vq['candidates'][0]['trajectory_id']}.mp4"},
         {201}),
        ("POST", f"{SESSION}/block-ranking", ab,
         {"ranking": [t["id"] for t in vb.doc["block_ranking"]["trials"]]}, {422}),
        ("POST", f"{SESSION}/questionnaire", a, {"answers": {"ba1": 3, "eou1": 4}}, {409}),
        ("POST", f"{SESSION}/consent", a, {"agree": False}, {409}),
        ("POST", f"{SESSION}/instructions/done", a, None, {409}),
        ("POST", f"{SESSION}/finish-trial", a, None, {409}),  # the attacker's own: too early
        ("POST", f"{SESSION}/views", a,
         {"client_event_id": str(uuid.uuid4()), "clip_kind": "candidate", "candidate_id": vc[0],
          "kind": "ended", "position_s": 1.0, "watched_fraction": 1.0}, {422}),
        ("POST", f"{SESSION}/views", a,
         {"client_event_id": str(uuid.uuid4()), "query_id": vq["id"], "clip_kind": "candidate",
          "candidate_id": vc[0], "kind": "play", "position_s": 0.0, "watched_fraction": 0.0},
         {409}),
        # In a batch: the victim's candidate refuses the whole batch, the attacker's own too.
        ("POST", f"{SESSION}/events", a,
         {"plays": [{"client_event_id": str(uuid.uuid4()), "kind": "candidate",
                     "candidate_id": a.doc["query"]["candidates"][0]["id"]}],
          "views": [
             {"client_event_id": str(uuid.uuid4()), "clip_kind": "candidate",
              "candidate_id": a.doc["query"]["candidates"][0]["id"], "kind": "play",
              "position_s": 0.0, "watched_fraction": 0.0},
             {"client_event_id": str(uuid.uuid4()), "clip_kind": "candidate",
              "candidate_id": vc[0], "kind": "ended", "position_s": 1.0,
              "watched_fraction": 1.0}]}, {422}),
        ("POST", f"{SESSION}/device-check", a,
         {"viewport_width": 1400, "viewport_height": 900, "pointer": ["mouse"],
          "can_play": True}, {409}),
        ("POST", f"{SESSION}/comprehension", a, {"answers": {"q1": "x"}}, {409}),
        ("POST", f"{SESSION}/survey", a, {"answers": {"age": 30}}, {409}),
    ]  # fmt: skip
    covered = set()
    for method, path, who, body, statuses in attempts:
        covered.add((method, path))
        r = who.get(path) if method == "GET" else who.post(path, body)
        assert r.status_code in statuses, (method, path, r.status_code, r.text)
        # Nothing of the victim's comes back, beyond what the attacker itself sent.
        sent = str(body)
        leaked = [i for i in victim_ids if i in r.text and i not in sent]
        assert leaked == [], (method, path, leaked)
        for bad_token in ("", "x", v.token[:-2], v.token + "x", v.token.upper()):
            headers = {"X-Participant-Token": bad_token} if bad_token else {}
            if method == "GET":
                r = client.get(path, headers=headers)
            else:
                r = client.post(path, json=body or {}, headers=headers)
            assert r.status_code == 401, (method, path, bad_token, r.text)
            assert not [i for i in victim_ids if i in r.text]
    assert covered == _participant_routes(client)  # every participant endpoint was tried
    after = {
        "v": (v.get().json(), _own_data(researcher, study["id"], victim_rank["id"])),
        "vb": (vb.get().json(), _own_data(researcher, study["id"], victim_block["id"])),
    }
    assert after == before


def _walk_to(p: Any, step: str) -> None:
    while p.doc["step"] != step:
        current = p.doc["step"]
        if current == "consent":
            p.consent()
        elif current == "instructions":
            p.instructions_done()
        elif current == "ranking":
            p.rank()
        elif current == "questionnaire":
            p.answer_questionnaire()
        else:
            raise AssertionError(f"{step} not reached (at {current})")


# ----------------------------------------------------------------- researcher auth


def test_researcher_endpoints_do_not_reveal_whether_a_study_exists(client: Any) -> None:
    researcher = Researcher(client)
    study = researcher.create_study(protocol_yaml())
    (person,) = researcher.add_participants(study["id"], count=1)
    paths = client.app.openapi()["paths"]
    checked = 0
    for path, operations in paths.items():
        for method, op in operations.items():
            if "researcher" not in op.get("tags", []):
                continue
            answers = []
            for study_id in (study["id"], 987654):
                concrete = (
                    path.replace("{study_id}", str(study_id))
                    .replace("{participant_id}", str(person["id"]))
                    .replace("{name}", "synthetic-d4")
                    .replace("{table}", "trials")
                )
                for headers in ({}, {"Authorization": "Bearer not-a-token"}):
                    r = client.request(method.upper(), concrete, headers=headers, json={})
                    assert r.status_code == 401, (method, concrete, r.text)
                    answers.append((r.status_code, r.json(), r.headers.get("www-authenticate")))
            assert answers[0] == answers[2] and answers[1] == answers[3], (method, path, answers)
            checked += 1
    assert checked >= 12


# ----------------------------------------------------------------- traversal


def _raw_get(base: str, path: str, headers: dict[str, str] | None = None) -> tuple[int, bytes]:
    """Send the path exactly as written (no client-side normalisation of .. or %2e)."""
    host, port = base.removeprefix("http://").split(":")
    conn = http.client.HTTPConnection(host, int(port), timeout=30)
    try:
        conn.putrequest("GET", path, skip_accept_encoding=True)
        for name, value in (headers or {}).items():
            conn.putheader(name, value)
        conn.endheaders()
        response = conn.getresponse()
        return response.status, response.read()
    finally:
        conn.close()


TRAVERSALS = [
    "/assets/../../secret.txt",
    "/assets/../secret.txt",
    "/assets/%2e%2e/%2e%2e/secret.txt",
    "/assets/%2e%2e%2fsecret.txt",
    "/assets/..%2f..%2fsecret.txt",
    "/assets/..%5c..%5csecret.txt",
    "/assets/%252e%252e/secret.txt",
    "/assets//etc/passwd",
    "/../secret.txt",
    "/%2e%2e/secret.txt",
    "/..%2fsecret.txt",
    "/.secret",
    "/p/tok/../../secret.txt",
    "/admin/%2e%2e/%2e%2e/secret.txt",
    "/clips/../../secret.txt",
    "/clips/blossom-gesture/happy/..%2f..%2fsecret.txt.mp4",
    "/clips/blossom-gesture/%2e%2e/1.mp4",
    "/clips/%2e%2e/happy/1.mp4",
    "/clips/..%2f..%2f/happy/1.mp4",
    "/clips/blossom-gesture/happy/1.mp4/../../../secret.txt",
    "/clips/blossom-gesture/..%2f..%2fclips/0.mp4",
    "/etc/passwd",
]


class _CacheClips:
    """A clip provider with a cache folder holding one clip (the route must guard the rest)."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self.asked: list[tuple[str, str, int]] = []

    def clip_path(self, domain: str, variant: str, trajectory_id: int) -> Path:
        self.asked.append((domain, variant, trajectory_id))
        return self.folder / f"{domain}-{variant}-{int(trajectory_id)}.mp4"

    def render_clip(
        self, domain: str, variant: str, trajectory_id: int, *, priority: int
    ) -> tuple[Path, None]:
        return self.clip_path(domain, variant, trajectory_id), None

    def prefetch(self, domain: str, variant: str, trajectory_ids: Any, *, priority: int) -> None:
        pass

    def prerender(self, domain: str, variant: str, trajectory_ids: Any) -> int:
        return 0

    def close(self) -> None:
        pass


def test_paths_cannot_escape_the_asset_page_and_clip_folders(
    tmp_path: Path, robot_domains: Path
) -> None:
    secret = b"TOP-SECRET-CONTENT"
    index = b"<!doctype html><title>app</title>"
    (tmp_path / "secret.txt").write_bytes(secret)
    (tmp_path / ".secret").write_bytes(secret)
    dist = tmp_path / "dist"
    (dist / "assets").mkdir(parents=True)
    (dist / "index.html").write_bytes(index)
    (dist / "assets" / "app.js").write_text("console.log(1)")
    (dist / "secret.txt").write_bytes(secret)  # beside index.html but not a public file
    cache = tmp_path / "clips"
    cache.mkdir()
    (cache / "blossom-gesture-happy-1.mp4").write_bytes(b"\x00\x00\x00\x18ftypmp42")
    clips = _CacheClips(cache)
    settings = make_settings(
        sqlite_url(tmp_path / "t.db"),
        tmp_path,
        frontend_dist=dist,
        domains_dir=robot_domains,
        clips_enabled=True,
    )
    with serve_in_thread(settings, clip_provider=clips) as base:
        assert _raw_get(base, "/assets/app.js") == (200, b"console.log(1)")
        researcher = {"Authorization": f"Bearer {ADMIN_TOKEN}"}
        assert _raw_get(base, "/clips/blossom-gesture/happy/1.mp4", researcher)[0] == 200
        for path in TRAVERSALS:
            for headers in ({}, researcher):
                status, body = _raw_get(base, path, headers)
                assert secret not in body, path
                # Refused, or (under /p/ and /admin/) the single-page app's own index page.
                assert status in (400, 403, 404, 422) or (status, body) == (200, index), (
                    path,
                    status,
                )
    # The clip service was only ever asked for real (domain, variant, id) triples.
    assert set(clips.asked) == {("blossom-gesture", "happy", 1)}


# ----------------------------------------------------------------- CSV


def test_every_exported_text_cell_is_neutralised(client: Any) -> None:
    researcher = Researcher(client)
    study = researcher.create_study(protocol_yaml(min_iterations=1, max_iterations=2))
    dangerous = ["=1+1", "+SUM(A1)", "-2+3", "@cmd", '=HYPERLINK("x")', "-"]
    people = researcher.add_participants(study["id"], labels=dangerous)
    for n, person in enumerate(people[:2]):
        p = start_participant(client, person["token"])
        if n == 1:
            # A client event's text comes from the browser: it is neutralised too.
            reported = p.post(
                "/api/v1/session/client-events",
                {"client_event_id": "=evt", "kind": "clip_error", "message": '=HYPERLINK("x")'},
            )
            assert reported.status_code == 201, reported.text
        p.complete()
    for table in TABLE_NAMES:
        text = researcher.get(f"/api/v1/studies/{study['id']}/export/{table}.csv").text
        for row in csv.reader(io.StringIO(text)):
            for cell in row:
                if cell.startswith(("=", "+", "-", "@", "\t", "\r")):
                    _number(cell, table)
    labels = [r["label"] for r in researcher.export_rows(study["id"], "participants")]
    assert labels == ["'" + d for d in dangerous]
    (event,) = researcher.export_rows(study["id"], "client_events")
    assert (event["client_event_id"], event["message"]) == ("'=evt", '\'=HYPERLINK("x")')


def _number(cell: str, table: str) -> None:
    try:
        float(cell)
    except ValueError:
        raise AssertionError(f"{table}: text cell {cell!r} would run as a formula") from None


# ----------------------------------------------------------------- secrets


@pytest.mark.parametrize(
    "token",
    [None, "", "changeme", "change-me", "CHANGE_ME", "please-change-me-now", "secret", "admin"],
)
def test_outside_dev_mode_a_missing_or_default_secret_is_refused(
    tmp_path: Path, token: str | None
) -> None:
    from preflab.app import create_app
    from preflab.errors import ConfigurationError

    settings = make_settings(sqlite_url(tmp_path / "s.db"), tmp_path, admin_token=token)
    with pytest.raises(ConfigurationError) as caught:
        create_app(settings)
    assert "PREFLAB_ADMIN_TOKEN" in caught.value.message
    # In development mode the same settings start.
    dev = make_settings(sqlite_url(tmp_path / "s.db"), tmp_path, admin_token=token, dev=True)
    with app_client(dev) as c:
        assert c.get("/api/v1/health").status_code == 200


def test_serve_refuses_a_default_secret_with_a_clear_message(tmp_path: Path) -> None:
    env = {k: v for k, v in os.environ.items() if not k.startswith("PREFLAB_")}
    env.update(
        {
            "PREFLAB_DATABASE_URL": sqlite_url(tmp_path / "s.db"),
            "PREFLAB_ADMIN_TOKEN": "change-me",
            "PREFLAB_PROTOCOLS_DIR": str(PROTOCOLS_DIR),
        }
    )
    done = subprocess.run(
        [sys.executable, "-m", "preflab.cli", "serve", "--port", "1"],
        env=env,
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode != 0
    assert "PREFLAB_ADMIN_TOKEN" in done.stderr and "default" in done.stderr, done.stderr


# ----------------------------------------------------------------- headers


def test_pages_and_api_answers_carry_security_headers(tmp_path: Path) -> None:
    dist = tmp_path / "dist"
    (dist / "assets").mkdir(parents=True)
    (dist / "index.html").write_text("<!doctype html><title>app</title>")
    settings = make_settings(sqlite_url(tmp_path / "h.db"), tmp_path, frontend_dist=dist)
    with app_client(settings) as c:
        participant = c.get("/p/some-token")
        admin = c.get("/admin")
        api = c.get("/api/v1/health")
        refused = c.get(SESSION)
    for page in (participant, admin):
        assert page.status_code == 200
        csp = _csp(page.headers["content-security-policy"])
        assert csp["default-src"] == ["'self'"]
        assert csp["script-src"] == ["'self'"]
        assert csp["object-src"] == ["'none'"]
        assert csp["base-uri"] == ["'self'"]
        for directive, sources in csp.items():
            allowed = {"'self'", "'none'", "data:", "blob:"}
            assert set(sources) <= allowed, (directive, sources)  # nothing from elsewhere
        assert page.headers["x-content-type-options"] == "nosniff"
        assert page.headers["referrer-policy"] == "no-referrer"
    # Participant pages may be framed only by the dashboard (same origin); the
    # dashboard by nobody.
    assert _csp(participant.headers["content-security-policy"])["frame-ancestors"] == ["'self'"]
    assert participant.headers["x-frame-options"] == "SAMEORIGIN"
    assert _csp(admin.headers["content-security-policy"])["frame-ancestors"] == ["'none'"]
    assert admin.headers["x-frame-options"] == "DENY"
    for answer in (api, refused):
        assert answer.headers["x-content-type-options"] == "nosniff"
        assert answer.headers["referrer-policy"] == "no-referrer"
        assert "frame-ancestors 'none'" in answer.headers["content-security-policy"]
        assert answer.headers["cache-control"] == "no-store"


def _csp(header: str) -> dict[str, list[str]]:
    out = {}
    for part in header.split(";"):
        words = part.split()
        if words:
            out[words[0]] = words[1:]
    return out
