"""Who a visit to the public link is: a panel id alone never hands out someone's session.

Each test reproduces a finding of an attack on the hardened server (issue:
panel identity and the failure limits): it failed before the fix. Runs on
SQLite and on PostgreSQL, except the two-process test (SQLite, real
``preflab serve`` processes) and the unit tests of the limits.
"""

from __future__ import annotations

import time
import uuid
from pathlib import Path
from typing import Any

import httpx
import pytest
from factories import (
    ADMIN_TOKEN,
    Participant,
    Researcher,
    app_client,
    make_settings,
    protocol_yaml,
    sqlite_url,
)
from fastapi.testclient import TestClient

# The database matters here: every test runs on SQLite and on PostgreSQL.
pytestmark = pytest.mark.both_backends

ONLINE = """
entry:
  parameters: [PROLIFIC_PID, STUDY_ID, SESSION_ID]
  external_id: PROLIFIC_PID
device_check: {min_width: 1024, min_height: 600, pointer: [mouse]}
outcomes:
  screened_out: {code: SCREENED}
"""


@pytest.fixture(scope="module")
def client(database_url: str, tmp_path_factory: pytest.TempPathFactory):
    with app_client(make_settings(database_url, tmp_path_factory.mktemp("work"))) as c:
        yield c


@pytest.fixture
def researcher(client) -> Researcher:
    return Researcher(client)


def _study(researcher: Researcher) -> dict[str, Any]:
    text = protocol_yaml(min_iterations=1, max_iterations=1, questionnaire=False, extra=ONLINE)
    study = researcher.create_study(text, name=f"s-{uuid.uuid4().hex}")
    detail = researcher.get(f"/api/v1/studies/{study['id']}").json()
    return {**study, "key": detail["join_url"].rsplit("/", 1)[1]}


def _browser(client: TestClient) -> TestClient:
    """Another browser on the same server: its own cookie jar, nothing else shared."""
    return TestClient(client.app)


def _join(browser: TestClient, study: dict[str, Any], **params: str) -> httpx.Response:
    return browser.get(f"/join/{study['key']}", params=params, follow_redirects=False)


def _token(response: httpx.Response) -> str:
    assert response.status_code == 303, response.text
    return response.headers["location"].rsplit("/", 1)[1]


def test_a_panel_id_from_another_browser_gets_no_session(client, researcher) -> None:
    """Finding 1: a fresh client with the victim's PROLIFIC_PID and another SESSION_ID was
    redirected to the victim's participant page."""
    study = _study(researcher)
    victim = _browser(client)
    token = _token(_join(victim, study, PROLIFIC_PID="5f3a9c", STUDY_ID="S1", SESSION_ID="v1"))
    Participant(victim, token).session()

    attacker = _browser(client)
    taken = _join(attacker, study, PROLIFIC_PID="5f3a9c", STUDY_ID="S1", SESSION_ID="other")
    assert taken.status_code == 409
    assert "already started" in taken.text and token not in taken.text
    assert "location" not in taken.headers
    assert token not in taken.headers.get("set-cookie", "")
    assert 'data-testid="conflict-reference"' in taken.text

    # The victim's own browser resumes, and so does the panel attempt on record.
    assert _token(_join(victim, study, PROLIFIC_PID="5f3a9c", SESSION_ID="v2")) == token
    elsewhere = _browser(client)
    assert _token(_join(elsewhere, study, PROLIFIC_PID="5f3a9c", SESSION_ID="v1")) == token

    # The conflict is recorded, flagged on the dashboard's list and in the export.
    arrivals = researcher.export_rows(study["id"], "arrivals")
    assert [(a["outcome"], a["attempt_id"]) for a in arrivals] == [
        ("enrolled", "v1"),
        ("conflict", "other"),
        ("resumed", "v2"),
    ]
    reference = taken.text.split('data-testid="conflict-reference">')[1].split("<")[0]
    assert reference == f"C{arrivals[1]['id']}"
    (listed,) = researcher.get(f"/api/v1/studies/{study['id']}/participants").json()
    assert "started_elsewhere" in listed["quality_flags"]
    (row,) = researcher.export_rows(study["id"], "participants")
    assert row["quality_flags"] == "started_elsewhere"
    flags = researcher.export_rows(study["id"], "quality_flags")
    assert any(f["flag"] == "started_elsewhere" and reference in f["detail"] for f in flags)


def test_a_squatter_cannot_end_the_real_persons_session_for_them(client, researcher) -> None:
    """Finding 2: joining first with someone's id and leaving the device screen made the
    real person land on "done / screened_out"; now they are told it was started elsewhere,
    shown nothing of the squatter's session, and the researcher sees the conflict."""
    study = _study(researcher)
    squatter = _browser(client)
    squat = Participant(squatter, _token(_join(squatter, study, PROLIFIC_PID="owner-1")))
    left = squat.check_device(viewport_width=300, leave=True)
    assert left["step"] == "done" and left["completion"]["status"] == "screened_out"

    owner = _browser(client)
    arrived = _join(owner, study, PROLIFIC_PID="owner-1", SESSION_ID="real-attempt")
    assert arrived.status_code == 409 and "already started" in arrived.text
    assert squat.token not in arrived.text and "SCREENED" not in arrived.text
    (row,) = researcher.export_rows(study["id"], "participants")
    assert row["quality_flags"] == "started_elsewhere"


def test_panel_ids_are_one_person_whatever_their_case(client, researcher) -> None:
    """Finding 10: the upper-case form of an enrolled id made a second participant."""
    study = _study(researcher)
    person = _browser(client)
    token = _token(_join(person, study, PROLIFIC_PID="abc123def", SESSION_ID="a"))
    assert _token(_join(person, study, PROLIFIC_PID="ABC123DEF", SESSION_ID="a")) == token
    assert _join(_browser(client), study, PROLIFIC_PID="Abc123Def").status_code == 409
    listed = researcher.get(f"/api/v1/studies/{study['id']}/participants").json()
    assert [p["external_id"] for p in listed] == ["abc123def"]


def test_every_attempt_id_a_participant_arrives_with_is_kept(client, researcher) -> None:
    """Finding 10 (and the panels issue): only the first SESSION_ID was kept."""
    study = _study(researcher)
    person = _browser(client)
    for attempt in ("first", "second", "second", "third"):
        _token(_join(person, study, PROLIFIC_PID="returner", SESSION_ID=attempt))
    arrivals = researcher.export_rows(study["id"], "arrivals")
    assert [a["attempt_id"] for a in arrivals] == ["first", "second", "third"]
    assert [a["outcome"] for a in arrivals] == ["enrolled", "resumed", "resumed"]


def test_the_returning_cookie_is_compared_in_constant_time(
    client, researcher, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Finding 10: enrolment compared returning tokens with ``==``."""
    import hmac

    from preflab.services import enrolment

    compared: list[tuple[Any, Any]] = []
    real = hmac.compare_digest

    def spy(a: Any, b: Any) -> bool:
        compared.append((a, b))
        return real(a, b)

    monkeypatch.setattr(enrolment.hmac, "compare_digest", spy)
    study = _study(researcher)
    person = _browser(client)
    token = _token(_join(person, study))  # no panel id: the cookie is the way back
    assert _token(_join(person, study)) == token
    assert (token, token) in compared


def test_a_withdrawal_deletes_the_participants_arrivals(client, researcher) -> None:
    study = _study(researcher)
    person = _browser(client)
    token = _token(_join(person, study, PROLIFIC_PID="leaving", SESSION_ID="x"))
    _join(_browser(client), study, PROLIFIC_PID="leaving", SESSION_ID="y")
    (p,) = researcher.get(f"/api/v1/studies/{study['id']}/participants").json()
    done = researcher.post(
        f"/api/v1/studies/{study['id']}/participants/{p['id']}/withdraw",
        json={"confirm_label": p["label"]},
    )
    assert done.status_code == 200, done.text
    assert done.json()["rows_deleted"]["arrivals"] == 2
    assert researcher.export_rows(study["id"], "arrivals") == []
    assert person.get("/api/v1/session", headers={"X-Participant-Token": token}).status_code == 401


# ------------------------------------------------------------------ failure limits


def test_own_expired_clip_links_never_lock_a_participant_out(tmp_path: Path) -> None:
    """Finding 3: 20 fetches of one's own expired clip links (403 clip_link_expired) made the
    next request with a valid token get 429 for 300 s."""
    from preflab.services.clips import signed_clip_url

    settings = make_settings(
        sqlite_url(tmp_path / "c.db"), tmp_path, auth_failure_limit=3, auth_failure_window_s=300
    )
    with app_client(settings) as c:
        researcher = Researcher(c)
        study = researcher.create_study(protocol_yaml())
        (person,) = researcher.add_participants(study["id"], count=1)
        expired = signed_clip_url(
            "blossom-gesture", "happy", 7, token=person["token"], now=time.time() - 7200, ttl_s=60
        )
        for _ in range(10):
            answer = c.get(expired)
            assert answer.status_code == 403 and answer.json()["code"] == "clip_link_expired"
        headers = {"X-Participant-Token": person["token"]}
        assert c.get("/api/v1/session", headers=headers).status_code == 200


def test_guesses_are_limited_but_a_valid_credential_always_gets_in(tmp_path: Path) -> None:
    """Finding 3: a network's failures locked out every valid credential behind it too."""
    settings = make_settings(
        sqlite_url(tmp_path / "g.db"), tmp_path, auth_failure_limit=3, auth_failure_window_s=60
    )
    with app_client(settings) as c:
        researcher = Researcher(c)
        study = researcher.create_study(protocol_yaml())
        (person,) = researcher.add_participants(study["id"], count=1)
        # Missing credentials are no guesses: they do not count.
        for _ in range(5):
            assert c.get("/api/v1/session").status_code == 401
        for i in range(3):
            guess = c.get("/api/v1/session", headers={"X-Participant-Token": f"guess{i}"})
            assert guess.status_code == 401
        refused = c.get("/api/v1/studies", headers={"Authorization": "Bearer another-guess"})
        assert refused.status_code == 429 and refused.json()["code"] == "too_many_failures"
        assert 1 <= int(refused.headers["retry-after"]) <= 60
        forged = c.get(f"/clips/blossom-gesture/happy/1.mp4?p={'A' * 43}&exp=1&sig=x")
        assert forged.status_code == 429
        # The right credentials from the same network are served all along.
        assert researcher.get("/api/v1/studies").status_code == 200
        headers = {"X-Participant-Token": person["token"]}
        assert c.get("/api/v1/session", headers=headers).status_code == 200


def test_a_time_window_lets_a_network_try_again(tmp_path: Path) -> None:
    """The limit is a sliding window on a clock the test sets (no sleeping)."""
    settings = make_settings(
        sqlite_url(tmp_path / "w.db"), tmp_path, auth_failure_limit=2, auth_failure_window_s=60
    )
    with app_client(settings) as c:
        now = [1_000_000.0]
        c.app.state.guess_limit.clock = lambda: now[0]
        bad = {"X-Participant-Token": "not-a-token"}
        assert [c.get("/api/v1/session", headers=bad).status_code for _ in range(3)] == [
            401,
            401,
            429,
        ]
        now[0] += 30  # the wait does not grow with the refused request
        assert c.get("/api/v1/session", headers=bad).status_code == 429
        now[0] += 31
        assert c.get("/api/v1/session", headers=bad).status_code == 401


def test_networks_are_ipv4_addresses_and_ipv6_slash_64s() -> None:
    from preflab.services.limits import network_of

    assert network_of("2001:db8:1:2:aaaa::1") == network_of("2001:db8:1:2:ffff:1:2:3")
    assert network_of("2001:db8:1:2::1") != network_of("2001:db8:1:3::1")
    assert network_of("::ffff:192.0.2.7") == network_of("192.0.2.7")
    assert network_of("192.0.2.7") != network_of("192.0.2.8")
    assert "192.0.2.7" not in network_of("192.0.2.7")  # only a hash is stored


def test_the_limits_hold_across_server_processes(tmp_path: Path) -> None:
    """Findings 3 and 4: the limiter counted per process, so N workers allowed N times the
    guesses. Two ``preflab serve`` processes on one database share one count."""
    from preflab.pilot.local import LocalServer

    url = sqlite_url(tmp_path / "shared.db")
    servers = [
        LocalServer(
            database_url=url,
            workdir=tmp_path / f"server{i}",
            admin_token=ADMIN_TOKEN,
            env={"PREFLAB_AUTH_FAILURE_LIMIT": "6", "PREFLAB_AUTH_FAILURE_WINDOW_S": "300"},
        )
        for i in range(2)
    ]
    try:
        first, second = (s.start() for s in servers)
        bad = {"Authorization": "Bearer wrong-guess"}
        for server in (first, second):
            for _ in range(3):
                assert httpx.get(f"{server.url}/api/v1/studies", headers=bad).status_code == 401
        for server in (first, second):
            assert httpx.get(f"{server.url}/api/v1/studies", headers=bad).status_code == 429
            good = {"Authorization": f"Bearer {ADMIN_TOKEN}"}
            assert httpx.get(f"{server.url}/api/v1/studies", headers=good).status_code == 200
    finally:
        for server in servers:
            server.stop()


# ------------------------------------------------------------------ researcher tokens


@pytest.mark.parametrize(
    "token",
    [
        "password12345678",
        "PrefLab-Admin-Token",
        "secret-token-2024",
        "qwertyuiopasdfgh",
        "1q2w3e4r5t6y7u8i",
        "correcthorsebatterystaple",
        "Summer2026!Summer2026!",
    ],
)
def test_a_guessable_researcher_token_is_refused_outside_dev(tmp_path: Path, token: str) -> None:
    """Finding 4: these passed the low-variety check and guarded the studies."""
    from preflab.app import create_app
    from preflab.errors import ConfigurationError

    settings = make_settings(sqlite_url(tmp_path / "t.db"), tmp_path, admin_token=token)
    with pytest.raises(ConfigurationError) as refused:
        create_app(settings)
    assert "bits of estimated entropy" in refused.value.message
    assert "preflab admin token" in refused.value.message


def test_preflab_admin_token_prints_a_token_the_server_accepts(
    capsys: pytest.CaptureFixture[str],
) -> None:
    from preflab.cli import main
    from preflab.services.auth import MIN_TOKEN_BITS, estimated_entropy_bits, weak_token_reason

    tokens = set()
    for _ in range(3):
        assert main(["admin", "token"]) == 0
        token = capsys.readouterr().out.strip()
        assert weak_token_reason(token) is None
        assert estimated_entropy_bits(token) >= MIN_TOKEN_BITS
        tokens.add(token)
    assert len(tokens) == 3
