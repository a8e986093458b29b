"""An online study from the panel's link to the completion code, on real robot clips.

A person arrives the way Prolific sends them (``/join/<key>?PROLIFIC_PID=...``),
passes the device screen (after making a too-small window larger), fails and
then passes the comprehension check, ranks clips that must each be watched to
the end, answers a questionnaire with an attention check and a survey, and
gets the completion code. The export then holds the panel's ids, the viewing
records and the checks' results; the same PID coming back is the same
participant.

The clips are the robots package's real renders: a small Blossom domain is
built here (about 3 s) and the server renders its 5-second clips on request.
"""

from __future__ import annotations

import csv
import io
import json
import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest
from e2e_env import ADMIN_TOKEN, Server, screenshot, serve
from e2e_helpers import (
    STEP_TIMEOUT_MS,
    current_query,
    drag,
    press_button_by_keyboard,
    tab_to,
    wait_new_query,
    wait_step,
)
from playwright.sync_api import Browser, BrowserContext, Page, expect

pytestmark = pytest.mark.e2e

PID = "5f1e2d3c4b5a69788796a5b4"
STUDY_ID = "65ab12cd34ef56ab78cd90ef"
SESSION_ID = "sess-0001"
COMPLETED_CODE = "C1ONLINE"
SCREENED_OUT_CODE = "C0SCREEN"

PROTOCOL = f"""
name: online-e2e
title: Teaching a robot to gesture
consent:
  title: Consent
  text: You will watch short videos of a robot and rank them.
instructions:
  title: What to do
  text: |
    Each round shows three gestures. Watch every one to the end, then drag them
    into the ranking row: the one you like least on the left.
optimizer: {{k: 3, n_particles: 2000, rationality: 10.0, ess_threshold: 0.0}}
trials: {{min_iterations: 1, max_iterations: 2}}
blocks:
  - name: social
    title: Gestures
    domain: blossom-gesture
    algorithms: [cmaes-ig]
    variants:
      - {{name: happy, prompt: Rank the gestures by how happy they look.}}
questionnaire:
  title: About this round
  scale: {{min: 1, max: 5, labels: {{1: Strongly disagree, 5: Strongly agree}}}}
  items:
    - {{id: eou1, construct: EOU, text: I find the robot easy to teach.}}
    - {{id: attn1, text: "Please select 2 for this statement.", attention_check: 2}}
device_check: {{min_width: 900, min_height: 600, pointer: [mouse, touch]}}
comprehension:
  max_attempts: 2
  questions:
    - id: least
      text: Where does the gesture you like least go?
      options: [On the left, On the right]
      correct: On the left
    - id: watch
      text: What do you do before ranking?
      options: [Watch every gesture to the end, Nothing]
      correct: Watch every gesture to the end
survey:
  when: after_trials
  items:
    - {{id: age, kind: number, text: "How old are you?", min: 18, max: 99}}
    - {{id: gender, kind: single, text: Your gender, options: [Woman, Man, Non-binary]}}
    - {{id: comments, kind: text, text: "Any comments?", max_length: 40, required: false}}
viewing: {{require_full_view: true}}
outcomes:
  completed: {{message: Thank you for teaching the robot., code: {COMPLETED_CODE}}}
  screened_out: {{code: {SCREENED_OUT_CODE}}}
"""


@pytest.fixture(scope="module")
def robot_server(tmp_path_factory: pytest.TempPathFactory, frontend_dist: Path) -> Iterator[Server]:
    """A study server whose domains folder holds a small real Blossom build."""
    from preflab_robots.build import build_domain

    domains = tmp_path_factory.mktemp("online-domains")
    build_domain("blossom-gesture", seed=3, out_dir=domains, n=16)
    root = tmp_path_factory.mktemp("online-server")
    with serve(
        root, frontend_dist=frontend_dist, domains_dir=domains, log_name="server-online.log"
    ) as running:
        yield running


def _table(admin: httpx.Client, study_id: int, name: str) -> list[dict[str, str]]:
    r = admin.get(f"/api/v1/studies/{study_id}/export/{name}.csv")
    assert r.status_code == 200, f"{name}.csv: {r.status_code} {r.text[:300]}"
    return list(csv.DictReader(io.StringIO(r.text)))


def _box(page: Page, cid: str):  # type: ignore[no-untyped-def]
    return page.locator(f'[data-testid="candidate"][data-candidate-id="{cid}"]')


def _by_label(page: Page, ids: list[str]) -> list[str]:
    """Candidate ids in the order of their labels (Candidate A, B, C)."""
    return sorted(ids, key=lambda c: _box(page, c).locator(".box-label").inner_text())


def _watch_to_the_end(page: Page, cid: str) -> None:
    """Click a box and let its clip play to its end (5 s), as a participant does."""
    box = _box(page, cid)
    expect(box).to_have_attribute("data-rankable", "true", timeout=STEP_TIMEOUT_MS)
    box.locator(f'[data-box-main="{cid}"]').click()
    viewer = page.get_by_test_id("viewer")
    expect(viewer).to_have_attribute("data-kind", "candidate")
    expect(box.get_by_test_id("clip-watched")).to_be_visible(timeout=20_000)


def _wait_clip_ended(page: Page) -> None:
    page.wait_for_function(
        "() => { const v = document.querySelector('video[data-testid=viewer]');"
        " return v && v.ended; }",
        timeout=20_000,
    )


def _rank_in_view_order(page: Page, lowest_first: list[str]) -> str:
    query_id, _ = current_query(page)
    slots = page.locator('[data-testid="rank-slot"]')
    for position, cid in enumerate(lowest_first):
        drag(page, _box(page, cid), slots.nth(position))
        expect(slots.nth(position).locator('[data-testid="candidate"]')).to_have_attribute(
            "data-candidate-id", cid
        )
    return query_id


@pytest.mark.slow
def test_an_online_participant_from_the_panel_link_to_the_completion_code(
    robot_server: Server, browser: Browser
) -> None:
    server = robot_server
    with server.admin() as admin:
        r = admin.post("/api/v1/studies", json={"protocol": PROTOCOL})
        assert r.status_code == 201, r.text
        study_id = r.json()["id"]
        detail = admin.get(f"/api/v1/studies/{study_id}").json()
    join_url = detail["join_url"]
    assert re.fullmatch(rf"{re.escape(server.url)}/join/[A-Za-z0-9_-]{{16,}}", join_url), join_url
    link = f"{join_url}?PROLIFIC_PID={PID}&STUDY_ID={STUDY_ID}&SESSION_ID={SESSION_ID}"

    # A window too small for the protocol (900 x 600).
    context = browser.new_context(viewport={"width": 800, "height": 560})
    page = context.new_page()
    errors: list[str] = []
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    posts: list[str] = []  # the participant API's POSTs, in the order the page sent them
    page.on(
        "request",
        lambda r: (
            posts.append(r.url.rsplit("/api/v1/session", 1)[-1])
            if r.method == "POST" and "/api/v1/session/" in r.url
            else None
        ),
    )
    page.goto(link)
    assert re.search(r"/p/[^/]+$", page.url), page.url
    token = page.url.rsplit("/", 1)[-1]

    # ------------------------------------------------------------ device screen
    wait_step(page, "device_check")
    problems = page.get_by_test_id("device-problems")
    expect(problems).to_contain_text("at least 900 × 600 pixels; this one is 800 × 560")
    expect(page.locator('[data-check="size"]')).to_have_attribute("data-ok", "false")
    # The rest of this browser is fine: pointer, format and the real test clip.
    for check in ("pointer", "format", "clip"):
        expect(page.locator(f'[data-check="{check}"]')).to_have_attribute("data-ok", "true")
    assert page.get_by_test_id("device-test-video").evaluate(
        "v => v.muted && v.playsInline && v.hasAttribute('webkit-playsinline') && v.currentTime > 0"
    )
    screenshot(page, "online-device-check-failed")
    page.set_viewport_size({"width": 1280, "height": 900})
    page.get_by_test_id("device-recheck").click()

    # ------------------------------------------------------------------ consent
    wait_step(page, "consent")
    page.get_by_test_id("consent-agree").click()
    wait_step(page, "instructions")
    page.get_by_test_id("instructions-done").click()

    # ----------------------------------------------- comprehension: fail, then pass
    wait_step(page, "comprehension")
    expect(page.get_by_test_id("attempts-left")).to_contain_text("2 attempts")
    page.get_by_test_id("question-least").get_by_label("On the right").check()
    page.get_by_test_id("question-watch").get_by_label("Watch every gesture to the end").check()
    page.get_by_test_id("submit").click()
    expect(page.get_by_test_id("comprehension-wrong")).to_contain_text("question 1")
    expect(page.locator("main")).to_have_attribute("data-attempt", "2")
    expect(page.get_by_test_id("attempts-left")).to_contain_text("last attempt")
    # The wrong answer is cleared, the right one kept; the instructions can be read again.
    expect(page.get_by_test_id("question-least").locator("input:checked")).to_have_count(0)
    expect(page.get_by_test_id("question-watch").locator("input:checked")).to_have_count(1)
    page.get_by_test_id("reread-instructions").locator("summary").click()
    expect(page.get_by_test_id("reread-instructions")).to_contain_text("the one you like least")
    screenshot(page, "online-comprehension-retry")
    page.get_by_test_id("question-least").get_by_label("On the left").check()
    page.get_by_test_id("submit").click()

    # ------------------------------------- ranking: every clip watched to the end
    wait_step(page, "ranking")
    query_id, ids = current_query(page)
    submit = page.get_by_test_id("submit")
    hint = page.get_by_test_id("submit-hint")
    expect(hint).to_contain_text("watch 3 more clips to the end")
    ordered = _by_label(page, ids)
    _watch_to_the_end(page, ordered[0])
    expect(hint).to_contain_text("watch 2 more clips to the end")
    # Drop all three in place: Submit still waits for the two unwatched clips, and says so.
    _rank_in_view_order(page, ordered)
    expect(hint).to_have_text(
        "Watch 2 more clips to the end to submit (Candidate B and Candidate C)."
    )
    expect(submit).to_be_disabled()
    screenshot(page, "online-ranking-watch-first")
    # Keep the first as the favorite (for the next query).
    page.locator(f'[data-box-main="{ordered[0]}"]').focus()
    page.keyboard.press("f")
    expect(page.get_by_test_id("favorite-item")).to_be_visible()
    _watch_to_the_end(page, ordered[1])
    _watch_to_the_end(page, ordered[2])
    expect(hint).to_have_text("Ready to submit.")
    expect(submit).to_be_enabled()
    submit.click()
    wait_new_query(page, query_id)

    # The second query: the favorite and the predicted best watched whole do not count.
    wait_step(page, "ranking")
    query_id2, ids2 = current_query(page)
    assert query_id2 != query_id
    expect(hint).to_contain_text("watch 3 more clips to the end")
    page.get_by_test_id("play-favorite").click()
    expect(page.get_by_test_id("viewer")).to_have_attribute("data-kind", "favorite")
    _wait_clip_ended(page)
    # The favorite's play and viewing records are held (a batch waits up to 10 s); a reload
    # now sends them as the page goes, and the reloaded page shows the same query.
    page.reload()
    wait_step(page, "ranking")
    assert current_query(page)[0] == query_id2
    with server.admin() as admin:
        for _ in range(100):
            favorite_views = [
                v for v in _table(admin, study_id, "views") if v["clip_kind"] == "favorite"
            ]
            if {v["kind"] for v in favorite_views} >= {"play", "ended"}:
                break
            page.wait_for_timeout(100)
    assert {v["kind"] for v in favorite_views} >= {"play", "ended"}, favorite_views
    assert {v["query_id"] for v in favorite_views} == {query_id2}
    page.get_by_test_id("predicted-best").click()
    expect(page.get_by_test_id("viewer")).to_have_attribute(
        "data-kind", "predicted_best", timeout=STEP_TIMEOUT_MS
    )
    _wait_clip_ended(page)
    expect(hint).to_contain_text("watch 3 more clips to the end")
    ordered2 = _by_label(page, ids2)
    for cid in ordered2:
        _watch_to_the_end(page, cid)
    _rank_in_view_order(page, list(reversed(ordered2)))
    expect(submit).to_be_enabled()
    submit.click()

    # ------------------------------- questionnaire with an attention check, survey
    wait_step(page, "questionnaire")
    attention = page.get_by_test_id("likert-attn1")
    expect(attention).to_contain_text("Please select 2 for this statement.")
    # Rendered like any other item: nothing marks it as a check.
    assert attention.get_attribute("class") == page.get_by_test_id("likert-eou1").get_attribute(
        "class"
    )
    page.get_by_test_id("likert-eou1").locator('input[value="4"]').check()
    attention.locator('input[value="2"]').check()
    page.get_by_test_id("submit").click()

    wait_step(page, "survey")
    page.get_by_test_id("submit").click()  # nothing answered: every required item says so
    expect(page.locator(".question.missing")).to_have_count(2)
    age = page.get_by_label("How old are you?")
    age_problem = page.get_by_test_id("survey-age").locator(".missing-note")
    expect(age_problem).to_have_text("Please answer this question.")
    age.fill("17")
    expect(age_problem).to_have_text("Please enter a whole number from 18 to 99.")
    age.fill("34")
    expect(age_problem).to_have_count(0)
    page.get_by_test_id("survey-gender-prefer-not").check()
    comments = page.get_by_label("Any comments?")
    comments.fill("x" * 45)
    expect(page.get_by_test_id("survey-comments-count")).to_have_text(
        "5 characters too many (at most 40)"
    )
    comments.fill("Smooth gestures 👍")
    expect(page.get_by_test_id("survey-comments-count")).to_have_text("23 of 40 characters left")
    screenshot(page, "online-survey")
    page.get_by_test_id("submit").click()

    # ------------------------------------------------------------------ the end
    wait_step(page, "done")
    expect(page.locator("main")).to_have_attribute("data-outcome", "completed")
    expect(page.get_by_test_id("completion-code")).to_have_text(COMPLETED_CODE)
    expect(page.get_by_test_id("outcome-message")).to_contain_text("Thank you for teaching")
    screenshot(page, "online-done")
    refused = [e for e in errors if "refused" in e]
    assert not refused, refused
    context.close()

    # ------------------------------------- the same PID again: the same participant
    again = browser.new_context()  # no cookie: only the PID can bring them back
    page2 = again.new_page()
    page2.goto(link)
    assert page2.url.rsplit("/", 1)[-1] == token
    wait_step(page2, "done")
    expect(page2.get_by_test_id("completion-code")).to_have_text(COMPLETED_CODE)
    again.close()

    with server.admin() as admin:
        detail = admin.get(f"/api/v1/studies/{study_id}").json()
        assert detail["n_participants"] == 1
        (p,) = detail["participants"]
        assert (p["source"], p["external_id"], p["outcome"]) == ("join", PID, "completed")
        assert "unwatched" not in p["quality_flags"]
        assert "attention_failed" not in p["quality_flags"]
        assert "comprehension_failed" in p["quality_flags"]
        _check_export(admin, study_id, p["id"], {query_id: ordered, query_id2: ordered2})
        # Plays and viewing records went in batches, never one request each.
        n_events = len(_table(admin, study_id, "views")) + len(_table(admin, study_id, "plays"))
    assert "/views" not in posts and "/plays" not in posts
    assert 0 < posts.count("/events") < n_events / 3, (posts, n_events)


def _check_export(
    admin: httpx.Client, study_id: int, participant_id: int, watched: dict[str, list[str]]
) -> None:
    """The export holds the panel's ids, the viewing records and every check's result."""
    (row,) = _table(admin, study_id, "participants")
    assert int(row["participant_id"]) == participant_id
    assert (row["source"], row["external_id"]) == ("join", PID)
    assert json.loads(row["entry_params"]) == {
        "PROLIFIC_PID": PID,
        "STUDY_ID": STUDY_ID,
        "SESSION_ID": SESSION_ID,
    }
    assert (row["outcome"], row["outcome_code"]) == ("completed", COMPLETED_CODE)
    assert row["outcome_at"]
    assert "comprehension_failed" in row["quality_flags"].split(";")

    views = _table(admin, study_id, "views")
    ended = {
        (v["query_id"], v["candidate_id"])
        for v in views
        if v["kind"] == "ended" and v["clip_kind"] == "candidate"
    }
    for qid, candidates in watched.items():
        assert {(qid, c) for c in candidates} <= ended, (qid, ended)
    for v in views:
        if v["kind"] == "ended":
            assert float(v["watched_fraction"]) > 0.95, v
            assert float(v["duration_s"]) == pytest.approx(5.0, abs=0.2)
        assert float(v["client_time_ms"]) > 0
    kinds = {(v["clip_kind"], v["kind"]) for v in views}
    assert {("candidate", "play"), ("favorite", "ended"), ("predicted_best", "ended")} <= kinds

    checks = _table(admin, study_id, "device_checks")
    assert [c["passed"] for c in checks] == ["false", "true"]
    assert (checks[0]["viewport_width"], checks[0]["viewport_height"]) == ("800", "560")
    assert checks[1]["clip_loaded"] == "true" and checks[1]["can_play"] == "true"
    assert "Chrome" in checks[1]["user_agent"]

    attempts = _table(admin, study_id, "comprehension")
    by_attempt: dict[str, dict[str, Any]] = {}
    for a in attempts:
        by_attempt.setdefault(a["attempt"], {})[a["question_id"]] = a
    assert by_attempt["1"]["least"]["correct"] == "false"
    assert by_attempt["1"]["least"]["attempt_passed"] == "false"
    assert by_attempt["2"]["least"]["answer"] == "On the left"
    assert by_attempt["2"]["watch"]["attempt_passed"] == "true"

    survey = {s["item_id"]: s for s in _table(admin, study_id, "survey")}
    assert survey["age"]["value"] == "34"
    assert survey["gender"]["prefer_not_to_say"] == "true"
    assert survey["comments"]["value"] == "Smooth gestures 👍"

    answers = {q["item_id"]: q for q in _table(admin, study_id, "questionnaire")}
    assert (answers["attn1"]["attention_check"], answers["attn1"]["attention_passed"]) == (
        "2",
        "true",
    )
    flags = _table(admin, study_id, "quality_flags")
    assert {f["flag"] for f in flags} == {"comprehension_failed"}


# A quick protocol on a synthetic domain (no clips) with the screens that can screen out.
SCREENING = f"""
name: online-screening
title: Screening
consent: {{title: Consent, text: Please agree.}}
instructions: {{title: Instructions, text: The one you like least goes on the left.}}
optimizer: {{k: 3, n_particles: 2000, rationality: 10.0}}
trials: {{min_iterations: 1, max_iterations: 2}}
blocks:
  - name: b1
    title: Block
    domain: synthetic-d4
    algorithms: [cmaes-ig, cmaes]
    variants: [v1, v2]
device_check: {{pointer: [touch]}}
comprehension:
  max_attempts: 1
  questions:
    - {{id: least, text: "Least liked goes?", options: [left, right], correct: left}}
outcomes:
  screened_out:
    message: Sorry, this study is not for this device or session.
    code: {SCREENED_OUT_CODE}
    redirect_url: "SERVER_URL/returned?code={{code}}"
  no_places: {{message: The study is full., code: NOPLACES}}
"""


def _study_with(server: Server, protocol: str) -> dict[str, Any]:
    with server.admin() as admin:
        text = protocol.replace("SERVER_URL", server.url)
        r = admin.post("/api/v1/studies", json={"protocol": text})
        assert r.status_code == 201, r.text
        return dict(admin.get(f"/api/v1/studies/{r.json()['id']}").json())


def test_a_device_that_cannot_meet_the_protocol_leaves_with_the_screened_out_code(
    server: Server, page: Page
) -> None:
    study = _study_with(server, SCREENING)
    page.goto(f"{study['join_url']}?PROLIFIC_PID=mouse-only&STUDY_ID=s&SESSION_ID=1")
    wait_step(page, "device_check")
    # This browser has a mouse; the protocol asks for a touch screen.
    expect(page.get_by_test_id("device-problems")).to_contain_text("needs a touch screen")
    expect(page.locator('[data-check="pointer"]')).to_have_attribute("data-ok", "false")
    # Checking again changes nothing; leaving asks once more, then ends the session.
    page.get_by_test_id("device-recheck").click()
    expect(page.get_by_test_id("device-problems")).to_contain_text("needs a touch screen")
    page.get_by_test_id("device-leave").click()
    page.get_by_test_id("device-leave-confirm").click()
    wait_step(page, "done")
    expect(page.locator("main")).to_have_attribute("data-outcome", "screened_out")
    expect(page.get_by_role("heading", level=1)).to_have_text("Thank you for your interest")
    expect(page.get_by_test_id("outcome-message")).to_contain_text("not for this device")
    expect(page.get_by_test_id("outcome-message")).to_contain_text("needs a touch screen")
    expect(page.get_by_test_id("completion-code")).to_have_text(SCREENED_OUT_CODE)
    with server.admin() as admin:
        detail = admin.get(f"/api/v1/studies/{study['id']}").json()
    (p,) = detail["participants"]
    assert (p["external_id"], p["outcome"]) == ("mouse-only", "screened_out")
    # Then back to the panel with the code, after the countdown (or at once by the link).
    link = page.get_by_test_id("completion-redirect")
    assert link.get_attribute("href") == f"{server.url}/returned?code={SCREENED_OUT_CODE}"
    expect(page.locator("main")).to_contain_text("You will be taken back in")
    page.wait_for_url(f"**/returned?code={SCREENED_OUT_CODE}", timeout=20_000)


def test_a_phone_passes_a_device_check_that_allows_touch(server: Server, browser: Browser) -> None:
    protocol = SCREENING.replace("pointer: [touch]", "pointer: [touch], min_width: 360")
    study = _study_with(server, protocol)
    phone = browser.new_context(
        viewport={"width": 390, "height": 844}, has_touch=True, is_mobile=True
    )
    page = phone.new_page()
    page.goto(f"{study['join_url']}?PROLIFIC_PID=phone&STUDY_ID=s&SESSION_ID=1")
    wait_step(page, "consent")
    phone.close()
    with server.admin() as admin:
        r = admin.get(f"/api/v1/studies/{study['id']}/export/device_checks.csv")
    (check,) = list(csv.DictReader(io.StringIO(r.text)))
    assert check["passed"] == "true"
    assert json.loads(check["pointer"]) == ["touch"]
    assert (check["viewport_width"], check["clip_loaded"]) == ("390", "true")


def test_a_wrong_last_comprehension_answer_screens_out_by_keyboard(
    server: Server, page: Page
) -> None:
    protocol = SCREENING.replace("pointer: [touch]", "pointer: [mouse, touch]")
    study = _study_with(server, protocol)
    page.goto(f"{study['join_url']}?PROLIFIC_PID=keyboard&STUDY_ID=s&SESSION_ID=1")
    wait_step(page, "consent")  # the device check passes by itself
    press_button_by_keyboard(page, "consent-agree")
    wait_step(page, "instructions")
    press_button_by_keyboard(page, "instructions-done")
    wait_step(page, "comprehension")
    expect(page.get_by_test_id("attempts-left")).to_contain_text("one attempt")
    # Tab into the radio group, an arrow key moves to (and picks) "right".
    tab_to(page, '[data-testid="question-least"] input[type="radio"]')
    page.keyboard.press("ArrowDown")
    expect(page.get_by_test_id("question-least").get_by_label("right")).to_be_checked()
    press_button_by_keyboard(page, "submit")
    wait_step(page, "done")
    expect(page.locator("main")).to_have_attribute("data-outcome", "screened_out")
    expect(page.get_by_test_id("outcome-message")).to_contain_text("comprehension questions")
    expect(page.get_by_test_id("completion-code")).to_have_text(SCREENED_OUT_CODE)


def test_the_dashboard_shows_the_public_link_enrolment_and_balance(
    server: Server, page: Page, context: BrowserContext
) -> None:
    context.grant_permissions(["clipboard-read", "clipboard-write"])
    protocol = SCREENING.replace("pointer: [touch]", "pointer: [mouse, touch]")
    study = _study_with(server, protocol)
    page.goto(f"{server.url}/admin/studies/{study['id']}")
    if page.get_by_test_id("admin-token").is_visible():
        page.get_by_test_id("admin-token").fill(ADMIN_TOKEN)
        page.get_by_test_id("admin-login").click()
    wait_step(page, "admin-study")
    section = page.get_by_test_id("online-section")
    expect(section.get_by_test_id("join-url")).to_have_text(study["join_url"])
    section.get_by_role("button", name="Copy the link").click()
    assert page.evaluate("() => navigator.clipboard.readText()") == study["join_url"]
    section.get_by_role("button", name="QR code").click()
    expect(section.get_by_test_id("qr-code")).to_be_visible()
    status = section.get_by_test_id("enrolment-status")
    expect(status).to_have_attribute("data-accepting", "true")
    rows = section.get_by_test_id("balance-row")
    n_orders = len(study["conditions"])
    assert n_orders >= 2  # cmaes-ig and cmaes, in both orders at least
    expect(rows).to_have_count(n_orders)

    # Paused: the link turns people away with the no-places page and code.
    section.get_by_test_id("enrolment-paused").click()
    expect(status).to_have_attribute("data-status", "paused")
    expect(status).to_have_attribute("data-accepting", "false")
    expect(section.get_by_test_id("enrolment-paused")).to_have_attribute("aria-pressed", "true")
    visitor = context.new_page()
    visitor.goto(f"{study['join_url']}?PROLIFIC_PID=late&STUDY_ID=s&SESSION_ID=1")
    expect(visitor.locator('[data-page="join-409"]')).to_contain_text("The study is full.")
    expect(visitor.get_by_test_id("outcome-code")).to_have_text("NOPLACES")

    # Open again: the visitor is enrolled, shown with their panel id, and counted as active.
    section.get_by_test_id("enrolment-open").click()
    expect(status).to_have_attribute("data-accepting", "true")
    visitor.goto(f"{study['join_url']}?PROLIFIC_PID=late&STUDY_ID=s&SESSION_ID=1")
    wait_step(visitor, "consent")
    row = page.get_by_test_id("participant-row")
    expect(row).to_have_count(1, timeout=15_000)
    expect(row.get_by_test_id("participant-source")).to_contain_text("public link")
    expect(row.get_by_test_id("participant-external-id")).to_have_text("late")
    expect(row.get_by_test_id("participant-outcome")).to_have_text("under way")
    cells = section.get_by_test_id("balance-row")

    def counting(column: str, value: int):  # type: ignore[no-untyped-def]
        return cells.locator(f'[data-col="{column}"]').filter(has_text=re.compile(f"^{value}$"))

    expect(counting("active", 1)).to_have_count(1, timeout=15_000)
    expect(counting("participants", 1)).to_have_count(1)
    screenshot(page, "admin-online")

    # Declining gives the place back: dropped, and the outcome shows.
    visitor.get_by_test_id("consent-decline").click()
    visitor.get_by_test_id("consent-decline-confirm").click()
    wait_step(visitor, "done")
    expect(row.get_by_test_id("participant-outcome")).to_have_text(
        "declined consent", timeout=15_000
    )
    expect(counting("dropped", 1)).to_have_count(1, timeout=15_000)
    expect(counting("active", 0)).to_have_count(n_orders)
