"""End-to-end fixtures: the real study server on a free port, Debian's Chromium.

One server process serves the whole session (a temporary SQLite database,
the built front end from ``frontend/dist``); each test creates its own study,
so tests never see each other's participants.
"""

from __future__ import annotations

import subprocess
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
from e2e_env import CHROMIUM, CHROMIUM_ARGS, FRONTEND, Server, serve


def _frontend_is_stale(dist_index: Path) -> bool:
    if not dist_index.exists():
        return True
    built = dist_index.stat().st_mtime
    sources = [FRONTEND / "index.html", FRONTEND / "vite.config.ts", FRONTEND / "tsconfig.json"]
    sources += list((FRONTEND / "src").rglob("*"))
    return any(p.is_file() and p.stat().st_mtime > built for p in sources)


@pytest.fixture(scope="session")
def frontend_dist() -> Path:
    """The built front end; rebuilt here when a source is newer than the build."""
    from filelock import FileLock

    index = FRONTEND / "dist" / "index.html"
    # Test processes (pytest-xdist workers) build it one at a time, the first only.
    with FileLock(FRONTEND / ".e2e-build.lock"):
        if _frontend_is_stale(index):
            if not (FRONTEND / "node_modules").exists():
                pytest.fail("frontend/node_modules is missing: run `make frontend` (npm ci) first")
            subprocess.run(["npm", "run", "build"], cwd=FRONTEND, check=True, capture_output=True)
    return index.parent


@pytest.fixture(scope="session")
def server(tmp_path_factory: pytest.TempPathFactory, frontend_dist: Path) -> Iterator[Server]:
    with serve(tmp_path_factory.mktemp("e2e-server"), frontend_dist=frontend_dist) as running:
        yield running


@pytest.fixture(scope="session")
def browser_type_launch_args(browser_type_launch_args: dict[str, Any]) -> dict[str, Any]:
    """Debian's Chromium with the flags a headless, shared, offline machine needs."""
    if not CHROMIUM.exists():
        pytest.fail(
            "Chromium is missing: `apt-get install -y chromium` (never `playwright install`)"
        )
    return {**browser_type_launch_args, "executable_path": str(CHROMIUM), "args": CHROMIUM_ARGS}


@pytest.fixture(scope="session")
def browser_context_args(browser_context_args: dict[str, Any]) -> dict[str, Any]:
    return {**browser_context_args, "viewport": {"width": 1280, "height": 1000}}


@dataclass
class Study:
    id: int
    participants: list[dict[str, Any]]


@pytest.fixture
def make_study(server: Server):  # type: ignore[no-untyped-def]
    """Create a study from a protocol file and `n` participants through the researcher API."""

    def make(protocol: str = "quick-pilot", n: int = 1, name: str | None = None) -> Study:
        with server.admin() as admin:
            r = admin.post("/api/v1/studies", json={"protocol": protocol, "name": name})
            assert r.status_code == 201, r.text
            study_id = r.json()["id"]
            r = admin.post(f"/api/v1/studies/{study_id}/participants", json={"count": n})
            assert r.status_code == 201, r.text
            return Study(id=study_id, participants=r.json())

    return make
