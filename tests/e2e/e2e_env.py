"""What the end-to-end tests share besides fixtures: paths, the browser's flags, the server handle.

Kept out of conftest.py so that tests import it by a name no other test folder uses.
"""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import httpx
import pytest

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
ADMIN_TOKEN = "e2e-Wm3Zq8Lr5Tx1Vb7Nk2Hs9Fd4Jc6Gp0Ya8Ue5Ro1Qt"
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


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@contextmanager
def serve(
    root: Path,
    *,
    frontend_dist: Path,
    domains_dir: Path | None = None,
    log_name: str = "server.log",
) -> Iterator[Server]:
    """Run `preflab serve --dev` on a free port with its own SQLite database under `root`.

    The server registers the domain files in `domains_dir` (default: an empty folder) when
    it starts, and renders their clips on request. Its log is copied to the artifacts as
    `log_name` when it stops.
    """
    port = _free_port()
    log = root / "server.log"
    if domains_dir is None:
        domains_dir = root / "domains"
        domains_dir.mkdir()
    env = {
        **os.environ,
        "PREFLAB_DATABASE_URL": f"sqlite:///{root / 'e2e.db'}",
        "PREFLAB_ADMIN_TOKEN": ADMIN_TOKEN,
        "PREFLAB_DOMAINS_DIR": str(domains_dir),
        "PREFLAB_CLIP_CACHE_DIR": str(root / "clips"),
        "PREFLAB_FRONTEND_DIST": str(frontend_dist),
        "PREFLAB_PROTOCOLS_DIR": str(REPO / "study_protocols"),
    }
    preflab = Path(sys.executable).with_name("preflab")
    with log.open("wb") as out:
        process = subprocess.Popen(
            [str(preflab), "serve", "--dev", "--host", "127.0.0.1", "--port", str(port)],
            cwd=REPO,
            env=env,
            stdout=out,
            stderr=subprocess.STDOUT,
        )
    url = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 60
    while True:
        if process.poll() is not None:
            pytest.fail(f"the server exited with {process.returncode}:\n{log.read_text()}")
        try:
            if httpx.get(f"{url}/openapi.json", timeout=2).status_code == 200:
                break
        except httpx.HTTPError:
            pass
        if time.monotonic() > deadline:
            process.kill()
            pytest.fail(f"the server did not answer within 60 s:\n{log.read_text()}")
        time.sleep(0.2)
    try:
        yield Server(url=url, process=process, log=log)
    finally:
        process.terminate()
        try:
            process.wait(timeout=15)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()
        ARTIFACTS.mkdir(parents=True, exist_ok=True)
        shutil.copy(log, ARTIFACTS / log_name)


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
