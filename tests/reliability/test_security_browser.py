"""The security headers in a real browser: the built front end works under its CSP,
participant pages can be framed by the dashboard (same origin) but not by any other
site, and the dashboard cannot be framed at all.
"""

from __future__ import annotations

import http.server
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest
from factories import ADMIN_TOKEN, REPO, free_port, make_settings, serve_in_thread, sqlite_url

pytestmark = pytest.mark.e2e

DIST = REPO / "frontend" / "dist"
# Records every CSP violation the page reports (installed before any page script runs).
RECORD_VIOLATIONS = """
window.__csp = [];
document.addEventListener('securitypolicyviolation', e =>
  window.__csp.push(e.violatedDirective + ' ' + e.blockedURI));
"""


@pytest.fixture(scope="module")
def site(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Any]]:
    if not (DIST / "index.html").is_file():
        pytest.fail("frontend/dist is not built: run `make frontend`")
    work = tmp_path_factory.mktemp("csp")
    settings = make_settings(sqlite_url(work / "csp.db"), work, frontend_dist=DIST)
    with serve_in_thread(settings) as base:
        headers = {"Authorization": f"Bearer {ADMIN_TOKEN}"}
        study = httpx.post(
            f"{base}/api/v1/studies", json={"protocol": "quick-pilot"}, headers=headers
        ).json()
        people = httpx.post(
            f"{base}/api/v1/studies/{study['id']}/participants",
            json={"count": 2},
            headers=headers,
        ).json()
        yield {"base": base, "people": people}


@pytest.fixture
def other_origin(tmp_path: Path) -> Iterator[str]:
    """Another site (another port) whose page frames ours."""
    (tmp_path / "frame.html").write_text("<!doctype html><title>other site</title>")

    class Quiet(http.server.SimpleHTTPRequestHandler):
        def __init__(self, *a: Any, **kw: Any) -> None:
            super().__init__(*a, directory=str(tmp_path), **kw)

        def log_message(self, *args: Any) -> None:
            pass

    server = http.server.ThreadingHTTPServer(("127.0.0.1", free_port()), Quiet)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{server.server_address[1]}"
    finally:
        server.shutdown()


def _frame(page: Any, src: str) -> Any:
    page.evaluate(
        """src => new Promise(resolve => {
            const f = document.createElement('iframe');
            f.src = src; f.width = 800; f.height = 600;
            f.onload = () => resolve(); document.body.appendChild(f);
            setTimeout(resolve, 5000);
        })""",
        src,
    )
    return page.frames[-1]


def test_participant_app_runs_under_its_csp(page: Any, site: dict[str, Any]) -> None:
    page.add_init_script(RECORD_VIOLATIONS)
    errors: list[str] = []
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    page.goto(f"{site['base']}/p/{site['people'][0]['token']}")
    page.get_by_test_id("consent-agree").click(timeout=20_000)
    page.get_by_text("What to do").first.wait_for(timeout=20_000)
    assert page.evaluate("window.__csp") == []
    assert not [e for e in errors if "Content Security Policy" in e]


def test_dashboard_runs_under_its_csp(page: Any, site: dict[str, Any]) -> None:
    page.add_init_script(RECORD_VIOLATIONS)
    page.goto(f"{site['base']}/admin")
    page.locator("input").first.wait_for(timeout=20_000)  # the token prompt rendered
    assert page.evaluate("window.__csp") == []


def test_only_the_dashboard_may_frame_participant_pages(
    page: Any, site: dict[str, Any], other_origin: str
) -> None:
    participant = f"{site['base']}/p/{site['people'][1]['token']}"
    # Same origin (the dashboard): the participant page renders inside the frame.
    page.goto(f"{site['base']}/admin")
    frame = _frame(page, participant)
    frame.get_by_test_id("consent-agree").wait_for(timeout=20_000)

    # Any other site: the browser refuses to render our pages in its frames.
    for target in (participant, f"{site['base']}/admin"):
        page.goto(f"{other_origin}/frame.html")
        frame = _frame(page, target)
        page.wait_for_timeout(1000)
        assert frame.locator("#root").count() == 0, target
        assert frame.get_by_test_id("consent-agree").count() == 0


def test_api_docs_run_under_the_apps_csp_with_the_researcher_token(
    page: Any, tmp_path: Path
) -> None:
    if not (DIST / "api-docs" / "swagger-ui-bundle.js").is_file():
        pytest.fail("frontend/dist has no api-docs: run `make frontend`")
    settings = make_settings(
        sqlite_url(tmp_path / "docs.db"), tmp_path, frontend_dist=DIST, api_docs="researcher"
    )
    outside: list[str] = []
    with serve_in_thread(settings) as base:
        page.on(
            "request",
            lambda r: None if r.url.startswith(base) else outside.append(r.url),
        )
        page.add_init_script(RECORD_VIOLATIONS)
        page.goto(f"{base}/docs")
        page.get_by_label("Researcher token").fill("not-the-token")
        page.get_by_role("button", name="Show the API").click()
        page.get_by_text("That researcher token is not valid.").wait_for()
        page.get_by_label("Researcher token").fill(ADMIN_TOKEN)
        page.get_by_role("button", name="Show the API").click()
        page.locator(".opblock").first.wait_for(timeout=30_000)
        assert page.locator(".opblock").count() > 10
        assert page.evaluate("window.__csp") == []
    assert outside == []
