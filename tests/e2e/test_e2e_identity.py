"""A panel id alone opens no one's session, in Chromium.

Two people's browsers are two browser contexts (their own cookies). The
victim arrives from the panel and gives consent; a second browser with the
same PROLIFIC_PID and another SESSION_ID (the takeover of the attack report)
sees the page that says the study was started elsewhere, and nothing of the
victim's; the victim's browser still resumes where they were. Then a
squatter claims an id first and leaves at the device screen: the real person,
arriving later, sees the same page instead of the squatter's ending.
"""

from __future__ import annotations

import re
from pathlib import Path

import httpx
import pytest
from e2e_env import Server, screenshot
from e2e_helpers import wait_step
from playwright.sync_api import Browser, Page, expect

pytestmark = pytest.mark.e2e

PROTOCOL = (
    (Path(__file__).resolve().parents[2] / "study_protocols" / "quick-pilot.yaml").read_text()
    + """
device_check: {min_width: 900, min_height: 600, pointer: [mouse, touch]}
outcomes:
  screened_out: {code: C0SCREEN}
"""
)


def _join_url(server: Server) -> str:
    with server.admin() as admin:
        r = admin.post("/api/v1/studies", json={"protocol": PROTOCOL})
        assert r.status_code == 201, r.text
        return str(admin.get(f"/api/v1/studies/{r.json()['id']}").json()["join_url"])


def _refused_without_the_victims_data(page: Page, victim_token: str) -> None:
    expect(page.locator('main[data-page="join-409"]')).to_be_visible()
    expect(page.locator("h1")).to_have_text("Already started elsewhere")
    expect(page.get_by_test_id("conflict-reference")).to_have_text(re.compile(r"^C\d+$"))
    assert "/p/" not in page.url
    assert victim_token not in page.content()
    assert all(victim_token not in c["value"] for c in page.context.cookies())


def test_a_second_browser_with_the_same_panel_id_sees_the_conflict_page(
    server: Server, browser: Browser
) -> None:
    join = _join_url(server)
    victim = browser.new_context().new_page()
    victim.goto(f"{join}?PROLIFIC_PID=5f9e8d7c6b5a4f3e2d1c0b0a&STUDY_ID=S1&SESSION_ID=victim-1")
    assert re.search(r"/p/[^/]+$", victim.url), victim.url
    token = victim.url.rsplit("/", 1)[-1]
    wait_step(victim, "consent")  # the device screen passes this window by itself

    attacker = browser.new_context().new_page()
    attacker.goto(f"{join}?PROLIFIC_PID=5f9e8d7c6b5a4f3e2d1c0b0a&STUDY_ID=S1&SESSION_ID=other")
    _refused_without_the_victims_data(attacker, token)
    screenshot(attacker, "identity-started-elsewhere")

    # The victim's own browser comes back to their session, at the step they reached.
    victim.goto(f"{join}?PROLIFIC_PID=5f9e8d7c6b5a4f3e2d1c0b0a&STUDY_ID=S1&SESSION_ID=victim-1")
    assert victim.url.endswith(f"/p/{token}")
    wait_step(victim, "consent")


def test_a_squatted_panel_id_shows_its_owner_the_conflict_page(
    server: Server, browser: Browser
) -> None:
    join = _join_url(server)
    # The squatter needs no browser: the panel id and the public link are enough.
    squat = httpx.get(f"{join}?PROLIFIC_PID=owner-2", follow_redirects=False)
    assert squat.status_code == 303
    squat_token = squat.headers["location"].rsplit("/", 1)[-1]
    with server.participant(squat_token) as squatter:
        left = squatter.post(
            "/api/v1/session/device-check",
            json={
                "viewport_width": 300,
                "viewport_height": 500,
                "pointer": ["touch"],
                "can_play": True,
                "clip_loaded": True,
                "user_agent": "squatter",
                "leave": True,
            },
        )
        assert left.status_code == 200 and left.json()["step"] == "done", left.text

    owner = browser.new_context().new_page()
    owner.goto(f"{join}?PROLIFIC_PID=owner-2&STUDY_ID=S1&SESSION_ID=owner-attempt")
    _refused_without_the_victims_data(owner, squat_token)
    expect(owner.locator("body")).not_to_contain_text("C0SCREEN")
