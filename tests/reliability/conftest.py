"""Shared set-up of the reliability tests: a real robot domain and real server processes.

The domain is the Blossom gesture dataset built by the robots package (1,500
gestures, the same generator as the study's) with its PCA representation,
which builds in seconds; the learned autoencoder only changes the features'
values, not anything the server does with them. Servers are ``preflab serve``
child processes (``preflab.pilot.local.LocalServer``) so that they can be
killed with SIGKILL and restarted on the same database.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from factories import ADMIN_TOKEN, PROTOCOLS_DIR
from reliability_support import BLOSSOM, BLOSSOM_ITEMS

os.environ.setdefault("MUJOCO_GL", "egl")


@pytest.fixture(scope="session")
def robot_domains(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A domains folder holding a real Blossom domain file (1,500 gestures, 6-D features)."""
    from preflab_robots.build import build_domain

    folder = tmp_path_factory.mktemp("robot-domains")
    build_domain(BLOSSOM, seed=11, out_dir=folder, n=BLOSSOM_ITEMS, representation_kind="pca")
    return folder


@pytest.fixture
def start_server(tmp_path: Path, robot_domains: Path) -> Iterator[Callable[..., Any]]:
    """Start ``preflab serve`` processes for this test; all are stopped when it ends."""
    from preflab.pilot.local import LocalServer

    started: list[LocalServer] = []

    def start(database_url: str, **kwargs: Any) -> LocalServer:
        kwargs.setdefault("domains_dir", robot_domains)
        kwargs.setdefault("protocols_dir", PROTOCOLS_DIR)
        server = LocalServer(
            database_url=database_url,
            workdir=tmp_path / f"server{len(started)}",
            admin_token=ADMIN_TOKEN,
            **kwargs,
        )
        started.append(server)
        return server.start()

    yield start
    for server in started:
        server.stop()


@pytest.fixture(scope="session")
def browser_type_launch_args(browser_type_launch_args: dict[str, Any]) -> dict[str, Any]:
    """Debian's Chromium with the flags a headless, shared, offline machine needs."""
    chromium = Path("/usr/bin/chromium")
    if not chromium.exists():
        pytest.fail("Chromium is missing: `apt-get install -y chromium`")
    args = ["--no-sandbox", "--disable-gpu", "--disable-background-networking"]
    args += ["--disable-component-update", "--disable-sync", "--no-first-run"]
    return {**browser_type_launch_args, "executable_path": str(chromium), "args": args}
