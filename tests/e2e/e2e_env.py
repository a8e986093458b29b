"""What the end-to-end tests share besides fixtures: paths, the browser's flags, the server handle.

Kept out of conftest.py so that tests import it by a name no other test folder uses.
"""

from __future__ import annotations

import os
import subprocess
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import httpx

REPO = Path(__file__).resolve().parents[2]
FRONTEND = REPO / "frontend"
CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]
ADMIN_TOKEN = "e2e-researcher-token"
# Screenshots and the server log. pytest-playwright empties test-results/ when a session
# starts, so these are the latest run's; PREFLAB_E2E_ARTIFACTS puts them elsewhere.
ARTIFACTS = Path(os.environ.get("PREFLAB_E2E_ARTIFACTS", REPO / "test-results" / "e2e"))


@dataclass
class Server:
    url: str
    process: subprocess.Popen[bytes]
    log: Path

    def admin(self) -> httpx.Client:
        return httpx.Client(
            base_url=self.url, headers={"Authorization": f"Bearer {ADMIN_TOKEN}"}, timeout=30
        )

    def participant(self, token: str) -> httpx.Client:
        return httpx.Client(base_url=self.url, headers={"X-Participant-Token": token}, timeout=30)


def screenshot(page: Any, name: str) -> Path:
    """Save a full-page screenshot of the current screen under test-results/e2e/."""
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    path = ARTIFACTS / f"screen-{name}.png"
    page.screenshot(path=str(path), full_page=True)
    # A full-page screenshot resizes the viewport and back; the last resize event can arrive
    # after it returns, and a resize cancels a drag in progress. Wait until they are over.
    page.evaluate(
        """() => new Promise(resolve => {
            let timer = setTimeout(done, 200);
            function done() { window.removeEventListener('resize', again); resolve(); }
            function again() { clearTimeout(timer); timer = setTimeout(done, 200); }
            window.addEventListener('resize', again);
        })"""
    )
    return path
