"""The ranking screen fits the screens participants have: a 1366 x 768 laptop and a 390 x 844 phone.

The study is the issue's own variant of the paper's: one block, cmaes-ig vs cmaes, k = 4. Its
synthetic items get clips on the way to the page (a 16:9 H.264 test pattern made here with
ffmpeg), so the viewer holds a real <video> of the size robot clips have.

The screenshots go to test-results/e2e/; with PREFLAB_DOCS_IMAGES=1 they are also written to
docs/images/ranking-1366x768.png and docs/images/ranking-390x844.png (how the committed ones
were made: `PREFLAB_DOCS_IMAGES=1 pytest tests/e2e/test_e2e_layout.py`).
"""

from __future__ import annotations

import itertools
import os
import subprocess
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from e2e_env import ARTIFACTS, REPO, Server, screenshot
from e2e_helpers import (
    answer_questionnaire_by_mouse,
    consent_and_instructions_by_mouse,
    current_query,
    expect_slots,
    finish_trial_by_mouse,
    wait_new_query,
    wait_step,
)
from playwright.sync_api import Browser, BrowserContext, Page, Route, expect

pytestmark = pytest.mark.e2e

CLIP_PREFIX = "/e2e-layout-clips/"
DOCS_IMAGES = REPO / "docs" / "images"
K = 4


@pytest.fixture(scope="module")
def wide_clip(tmp_path_factory: pytest.TempPathFactory) -> bytes:
    import imageio_ffmpeg

    out = tmp_path_factory.mktemp("layout-clips") / "clip.mp4"
    subprocess.run(
        [
            imageio_ffmpeg.get_ffmpeg_exe(),
            "-loglevel", "error",
            "-f", "lavfi", "-i", "testsrc=size=640x360:rate=25",
            "-t", "3", "-c:v", "libx264", "-pix_fmt", "yuv420p",
            "-movflags", "+faststart", "-an", str(out),
        ],
        check=True,
    )  # fmt: skip
    return Path(out).read_bytes()


def _with_clips(value: Any) -> Any:
    if isinstance(value, dict):
        out = {k: _with_clips(v) for k, v in value.items()}
        if "trajectory_id" in out and "clip_url" in out:
            out["clip_url"] = f"{CLIP_PREFIX}{out['trajectory_id']}.mp4"
        return out
    if isinstance(value, list):
        return [_with_clips(v) for v in value]
    return value


def _serve_clips(context: BrowserContext, clip: bytes) -> None:
    def rewrite(route: Route) -> None:
        response = route.fetch()
        if "application/json" in response.headers.get("content-type", ""):
            route.fulfill(response=response, json=_with_clips(response.json()))
        else:
            route.fulfill(response=response)

    context.route(
        f"**{CLIP_PREFIX}*",
        lambda route: route.fulfill(status=200, body=clip, content_type="video/mp4"),
    )
    context.route("**/api/v1/session**", rewrite)


def _k4_protocol() -> str:
    """quick-pilot as a researcher varies it: k = 4, 4 to 6 rankings per trial."""
    text = (REPO / "study_protocols" / "quick-pilot.yaml").read_text()
    text = text.replace("k: 3", f"k: {K}")
    text = text.replace("min_iterations: 2", "min_iterations: 4")
    return text.replace("max_iterations: 3", "max_iterations: 6")


@pytest.fixture(scope="module")
def links(server: Server) -> Iterator[list[str]]:
    with server.admin() as admin:
        r = admin.post("/api/v1/studies", json={"protocol": _k4_protocol(), "name": "Layout k4"})
        assert r.status_code == 201, r.text
        r = admin.post(f"/api/v1/studies/{r.json()['id']}/participants", json={"count": 2})
        assert r.status_code == 201, r.text
        yield [p["url"] for p in r.json()]


def _open_ranking(page: Page, url: str) -> list[str]:
    page.goto(url)
    wait_step(page, "consent")
    page.get_by_test_id("consent-agree").click()
    wait_step(page, "instructions")
    page.get_by_test_id("instructions-done").click()
    wait_step(page, "ranking")
    _, ids = current_query(page)
    assert len(ids) == K
    for cid in ids:
        expect(page.locator(f'[data-candidate-id="{cid}"]')).to_have_attribute(
            "data-rankable", "true", timeout=30_000
        )
    return ids


def _rect(page: Page, selector: str) -> dict[str, float]:
    rect = page.locator(selector).first.evaluate(
        "e => { const r = e.getBoundingClientRect();"
        " return {top: r.top, bottom: r.bottom, left: r.left, right: r.right}; }"
    )
    assert rect["bottom"] > rect["top"], f"{selector} is not shown"
    return rect


def _save(page: Page, name: str, *, whole_page: bool) -> None:
    """Save the screen to the artifacts (and docs/images/ when asked). The whole page is taken
    in a viewport as tall as the page: Playwright's full-page capture drops the touch
    emulation, so it would show the phone with a mouse's targets and the keyboard hint."""
    viewport = page.viewport_size
    assert viewport is not None
    if whole_page:
        height = page.evaluate("() => document.documentElement.scrollHeight")
        page.set_viewport_size({"width": viewport["width"], "height": height})
    paths = [ARTIFACTS / f"screen-{name}.png"]
    if os.environ.get("PREFLAB_DOCS_IMAGES") == "1":
        paths.append(DOCS_IMAGES / f"{name}.png")
    for path in paths:
        path.parent.mkdir(parents=True, exist_ok=True)
        page.screenshot(path=str(path))
    page.set_viewport_size(viewport)


@pytest.mark.slow
def test_at_1366x768_the_viewer_candidates_ranking_row_and_submit_show_together(
    browser: Browser, links: list[str], wide_clip: bytes
) -> None:
    context = browser.new_context(viewport={"width": 1366, "height": 768})
    _serve_clips(context, wide_clip)
    page = context.new_page()
    try:
        ids = _open_ranking(page, links[0])
        page.locator(f'[data-box-main="{ids[0]}"]').click()
        expect(page.locator('video[data-testid="viewer"]')).to_be_visible()
        # Two candidates ranked with their rank buttons, as in the screenshot.
        page.locator(f'[data-candidate-id="{ids[1]}"] .pos-button', has_text="4").click()
        page.locator(f'[data-candidate-id="{ids[2]}"] .pos-button', has_text="3").click()
        expect_slots(page, [ids[1], ids[2], None, None])

        assert page.evaluate("() => window.scrollY") == 0
        checked = {
            "viewer": '[data-testid="viewer"]',
            "candidates": ".pool",
            "ranking row": ".slots",
            "Submit": '[data-testid="submit"]',
            "Finish this trial": '[data-testid="finish-trial"]',
        }
        for what, selector in checked.items():
            r = _rect(page, selector)
            assert r["top"] >= 0 and r["bottom"] <= 768, f"{what} is outside 0..768: {r}"
            assert r["left"] >= 0 and r["right"] <= 1366, f"{what} is outside 0..1366: {r}"
        for slot in page.locator('[data-testid="rank-slot"]').all():
            assert slot.bounding_box()["y"] + slot.bounding_box()["height"] <= 768  # type: ignore[index]
        # The viewer is still a real viewer, not squeezed to make room.
        video = _rect(page, '[data-testid="viewer"]')
        assert video["bottom"] - video["top"] >= 280 and video["right"] - video["left"] >= 500
        _save(page, "ranking-1366x768", whole_page=False)
    finally:
        context.close()


@pytest.mark.slow
def test_at_390x844_a_phone_ranks_by_tapping_without_horizontal_scrolling(
    browser: Browser, links: list[str], wide_clip: bytes
) -> None:
    context = browser.new_context(
        viewport={"width": 390, "height": 844}, is_mobile=True, has_touch=True
    )
    _serve_clips(context, wide_clip)
    page = context.new_page()
    try:
        ids = _open_ranking(page, links[1])
        assert page.evaluate("() => matchMedia('(pointer: coarse)').matches")
        # No keyboard hint on a touch screen.
        expect(page.locator(".keys-help")).to_be_hidden()
        # Tap-to-place: a box's rank number puts it at that rank, wherever the slot is.
        page.locator(f'[data-candidate-id="{ids[0]}"] .pos-button', has_text="1").tap()
        page.locator(f'[data-candidate-id="{ids[1]}"] .pos-button', has_text="2").tap()
        expect_slots(page, [None, None, ids[1], ids[0]])

        sizes = page.evaluate(
            """() => ({
                scroll: document.documentElement.scrollWidth,
                client: document.documentElement.clientWidth,
                small: [...document.querySelectorAll('main button')]
                    .filter(b => b.offsetParent !== null)
                    .map(b => [b.textContent.trim(), b.getBoundingClientRect()])
                    .filter(([, r]) => r.width < 44 || r.height < 44)
                    .map(([t, r]) => `${t} ${Math.round(r.width)}x${Math.round(r.height)}`),
                overflowing: [...document.querySelectorAll('.slot-label, .box-label')]
                    .filter(e => e.scrollWidth > e.clientWidth + 1
                        || e.getBoundingClientRect().right > window.innerWidth)
                    .map(e => e.textContent),
            })"""
        )
        assert sizes["scroll"] <= sizes["client"] == 390, sizes
        assert sizes["small"] == [], f"touch targets under 44 px: {sizes['small']}"
        assert sizes["overflowing"] == [], f"labels overflow: {sizes['overflowing']}"
        # The ranks stack with rank 1 on top.
        rank1 = _rect(page, '[data-testid="rank-slot"][data-rank="1"]')
        rank4 = _rect(page, f'[data-testid="rank-slot"][data-rank="{K}"]')
        assert rank1["bottom"] <= rank4["top"]
        _save(page, "ranking-390x844", whole_page=True)
        # Still a phone while it was taken: no keyboard hint in the picture either.
        expect(page.locator(".keys-help")).to_be_hidden()
    finally:
        context.close()


def _rank_by_buttons(page: Page) -> None:
    """Rank the current query with the boxes' rank buttons and submit it."""
    query_id, ids = current_query(page)
    for rank, cid in enumerate(ids, start=1):
        page.locator(f'[data-candidate-id="{cid}"] .pos-button', has_text=str(rank)).click()
    page.get_by_test_id("submit").click()
    wait_new_query(page, query_id)


@pytest.mark.slow
def test_likert_points_are_equally_spaced_and_the_block_ranking_recalls_each_trial(
    page: Page, make_study
) -> None:
    study = make_study("quick-pilot", n=1)
    page.set_viewport_size({"width": 1366, "height": 768})
    page.goto(study.participants[0]["url"])
    consent_and_instructions_by_mouse(page)
    variants = []
    favorites = []
    for trial in range(2):
        variants.append(page.locator("main").get_attribute("data-variant"))
        if trial == 0:
            _, ids = current_query(page)
            page.locator(f'[data-candidate-id="{ids[0]}"]').get_by_test_id("make-favorite").click()
            favorites.append(
                page.get_by_test_id("favorite-item").get_attribute("data-trajectory-id")
            )
        _rank_by_buttons(page)
        _rank_by_buttons(page)
        finish_trial_by_mouse(page)
        wait_step(page, "questionnaire")
        if trial == 0:
            # Labelled ends ("Strongly disagree") and bare middle points take equal columns.
            boxes = page.locator('[data-testid^="likert-"]').first.locator(".likert-option")
            rects = boxes.evaluate_all(
                "els => els.map(e => { const r = e.getBoundingClientRect();"
                " return [r.left, r.width]; })"
            )
            assert len(rects) == 9
            widths = [w for _, w in rects]
            steps = [b[0] - a[0] for a, b in itertools.pairwise(rects)]
            assert max(widths) - min(widths) < 1, widths
            assert max(steps) - min(steps) < 1, steps
            screenshot(page, "questionnaire-1366")
        answer_questionnaire_by_mouse(page)

    wait_step(page, "block_ranking")
    reminders = page.get_by_test_id("trial-reminder")
    expect(reminders).to_have_count(2)
    shown = [reminders.nth(i).get_by_test_id("trial-variant").inner_text() for i in range(2)]
    assert shown == variants
    expect(reminders.nth(0)).to_contain_text("2 rankings")
    expect(reminders.nth(0).get_by_test_id("trial-favorite")).to_contain_text(f"#{favorites[0]}")
    expect(reminders.nth(1).get_by_test_id("trial-favorite")).to_have_text("no favorite kept")
    screenshot(page, "block-ranking-reminders")
