"""Clips: preloaded as soon as a query arrives, ranking blocked until loaded, failures retried.

quick-pilot runs on a synthetic domain without clips, so these tests give its
items clips: the session documents the real server sends are rewritten on the
way to the page to carry clip URLs, and those URLs are answered with a real
H.264 MP4 (made here with ffmpeg) when and how each test decides.
"""

from __future__ import annotations

import csv
import io
import subprocess
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from e2e_env import Server, screenshot
from e2e_helpers import (
    consent_and_instructions_by_mouse,
    current_query,
    drag,
    expect_slots,
    rank_by_mouse,
    wait_new_query,
)
from playwright.sync_api import Error as PlaywrightError
from playwright.sync_api import Page, Route, expect

pytestmark = pytest.mark.e2e

CLIP_PREFIX = "/e2e-clips/"


@pytest.fixture(scope="session")
def clip_bytes(tmp_path_factory: pytest.TempPathFactory) -> bytes:
    import imageio_ffmpeg

    out = tmp_path_factory.mktemp("clips") / "clip.mp4"
    subprocess.run(
        [
            imageio_ffmpeg.get_ffmpeg_exe(),
            "-loglevel", "error",
            "-f", "lavfi", "-i", "testsrc=size=320x180:rate=25",
            "-t", "2", "-c:v", "libx264", "-pix_fmt", "yuv420p",
            "-movflags", "+faststart", "-an", str(out),
        ],
        check=True,
    )  # fmt: skip
    return Path(out).read_bytes()


def _with_clips(value: Any) -> Any:
    """Give every item in a session document (or predicted-best answer) a clip URL."""
    if isinstance(value, dict):
        out = {k: _with_clips(v) for k, v in value.items()}
        if "trajectory_id" in out and "clip_url" in out:
            out["clip_url"] = f"{CLIP_PREFIX}{out['trajectory_id']}.mp4"
        return out
    if isinstance(value, list):
        return [_with_clips(v) for v in value]
    return value


class ClipDesk:
    """Holds clip requests until the test answers them."""

    def __init__(self, page: Page) -> None:
        self.pending: list[Route] = []
        self.requested: list[str] = []
        page.route(f"**{CLIP_PREFIX}*", self._hold)
        page.route("**/api/v1/session**", self._rewrite)

    def _hold(self, route: Route) -> None:
        self.requested.append(route.request.url.rsplit("/", 1)[-1])
        self.pending.append(route)

    @staticmethod
    def _rewrite(route: Route) -> None:
        try:
            response = route.fetch()
            if "application/json" not in response.headers.get("content-type", ""):
                route.fulfill(response=response)
                return
            route.fulfill(response=response, json=_with_clips(response.json()))
        except PlaywrightError:
            # The page is closing at teardown while it reports the clips aborted
            # above (POST /api/v1/session/client-events): the response is gone at
            # any point of this, and there is nothing left to rewrite.
            return

    def take(self, trajectory_id: int) -> Route:
        name = f"{trajectory_id}.mp4"
        for route in self.pending:
            if route.request.url.endswith("/" + name):
                self.pending.remove(route)
                return route
        raise AssertionError(f"no pending request for {name}; pending: {self.requested}")


@pytest.fixture
def clip_page(page: Page, server: Server, make_study) -> Iterator[tuple[Page, ClipDesk]]:  # type: ignore[no-untyped-def]
    desk = ClipDesk(page)
    study = make_study("quick-pilot", n=1)
    page.goto(study.participants[0]["url"])
    consent_and_instructions_by_mouse(page)
    yield page, desk
    for route in desk.pending:
        route.abort()


def _box(page: Page, cid: str):  # type: ignore[no-untyped-def]
    return page.locator(f'[data-testid="candidate"][data-candidate-id="{cid}"]')


@pytest.mark.slow
def test_ranking_waits_for_clips_and_a_failed_clip_can_be_retried(
    clip_page: tuple[Page, ClipDesk], clip_bytes: bytes, server: Server
) -> None:
    page, desk = clip_page
    errors: list[str] = []
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    query_id, ids = current_query(page)
    tids = {cid: int(_box(page, cid).get_attribute("data-trajectory-id") or -1) for cid in ids}

    # Every clip of the query was requested at once, before anything was clicked.
    expect(page.locator('[data-testid="clip-progress"]')).to_have_count(3)
    assert sorted(desk.requested) == sorted(f"{t}.mp4" for t in tids.values())

    # While loading, nothing can be ranked: not by drag, not by key, not by button.
    slots = page.locator('[data-testid="rank-slot"]')
    for cid in ids:
        expect(_box(page, cid)).to_have_attribute("data-rankable", "false")
    drag(page, _box(page, ids[0]), slots.nth(0))
    expect_slots(page, [None, None, None])
    page.locator(f'[data-box-main="{ids[0]}"]').focus()
    page.keyboard.press("1")
    expect(page.get_by_test_id("live-assertive")).to_contain_text("still loading")
    expect_slots(page, [None, None, None])
    expect(_box(page, ids[0]).locator(".pos-button").first).to_be_disabled()
    screenshot(page, "ranking-clips-loading")

    # Two clips arrive, one fails.
    mp4 = {"status": 200, "body": clip_bytes, "headers": {"Content-Type": "video/mp4"}}
    desk.take(tids[ids[0]]).fulfill(**mp4)
    desk.take(tids[ids[1]]).fulfill(**mp4)
    desk.take(tids[ids[2]]).fulfill(status=500, body="renderer crashed")
    expect(_box(page, ids[0])).to_have_attribute("data-rankable", "true")
    expect(_box(page, ids[1])).to_have_attribute("data-rankable", "true")
    failed = _box(page, ids[2])
    expect(failed).to_contain_text("Clip failed to load")
    expect(failed).to_have_attribute("data-rankable", "false")
    assert any("failed to load" in e for e in errors), errors

    # Ranked boxes can move; the failed one cannot until its retry succeeds.
    drag(page, _box(page, ids[0]), slots.nth(0))
    drag(page, _box(page, ids[1]), slots.nth(1))
    expect_slots(page, [ids[0], ids[1], None])
    expect(page.get_by_test_id("submit")).to_be_disabled()
    failed.get_by_test_id("retry-clip").click()
    page.wait_for_function(
        "n => document.querySelectorAll('[data-testid=candidate]').length === 3", arg=0
    )
    for _ in range(100):
        if any(r.request.url.endswith(f"/{tids[ids[2]]}.mp4") for r in desk.pending):
            break
        page.wait_for_timeout(50)
    desk.take(tids[ids[2]]).fulfill(**mp4)
    expect(failed).to_have_attribute("data-rankable", "true")

    # Clicking a box plays its clip in the viewer: a real video that advances.
    failed.click()
    viewer = page.get_by_test_id("viewer")
    expect(viewer).to_have_attribute("data-kind", "candidate")
    assert viewer.evaluate("v => v.tagName") == "VIDEO"
    page.wait_for_function(
        "() => { const v = document.querySelector('[data-testid=viewer]');"
        " return v.readyState >= 2 && v.currentTime > 0.2; }"
    )
    drag(page, failed, slots.nth(2))
    expect(page.get_by_test_id("submit")).to_be_enabled()
    page.get_by_test_id("submit").click()
    wait_new_query(page, query_id)

    # The failure is in the study's data, not only in the console.
    with server.admin() as admin:
        study_id = max(s["id"] for s in admin.get("/api/v1/studies").json())
        text = admin.get(f"/api/v1/studies/{study_id}/export/client_events.csv").text
    rows = list(csv.DictReader(io.StringIO(text)))
    assert [(r["kind"], r["message"], r["step"]) for r in rows] == [
        ("clip_error", "HTTP 500", "ranking")
    ]
    assert rows[0]["query_id"] == query_id


def test_predicted_best_and_favorite_play_their_clips(
    clip_page: tuple[Page, ClipDesk], clip_bytes: bytes
) -> None:
    page, desk = clip_page
    mp4 = {"status": 200, "body": clip_bytes, "headers": {"Content-Type": "video/mp4"}}

    def serve_all() -> None:
        while desk.pending:
            desk.pending.pop().fulfill(**mp4)

    _, ids = current_query(page)
    expect(page.locator('[data-testid="clip-progress"]')).to_have_count(3)
    serve_all()
    for cid in ids:
        expect(_box(page, cid)).to_have_attribute("data-rankable", "true")
    drag(page, _box(page, ids[0]), page.get_by_test_id("favorite"))
    page.get_by_test_id("play-favorite").click()
    viewer = page.get_by_test_id("viewer")
    expect(viewer).to_have_attribute("data-kind", "favorite")
    assert viewer.evaluate("v => v.tagName") == "VIDEO"

    # Until the first ranking there is no prediction: the button says so and waits.
    expect(page.get_by_test_id("predicted-best")).to_be_disabled()
    expect(page.locator(".predicted-note")).to_contain_text("after your first ranking")
    rank_by_mouse(page, ids)
    _, ids = current_query(page)
    for cid in ids:  # the next query's clips, requested after the ranking
        for _ in range(100):
            serve_all()
            if _box(page, cid).get_attribute("data-rankable") == "true":
                break
            page.wait_for_timeout(50)
        expect(_box(page, cid)).to_have_attribute("data-rankable", "true")
    page.get_by_test_id("predicted-best").click()
    # The predicted best's clip is fetched on demand; the viewer shows its progress meanwhile.
    for _ in range(100):
        if desk.pending:
            break
        page.wait_for_timeout(50)
    expect(viewer).to_have_attribute("data-kind", "loading")
    serve_all()
    expect(viewer).to_have_attribute("data-kind", "predicted_best")
    page.wait_for_function(
        "() => { const v = document.querySelector('[data-testid=viewer]');"
        " return v.tagName === 'VIDEO' && v.readyState >= 2; }"
    )
