"""Shared set-up of the robots tests: small real domain files, built once per session."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

# Rendering tests run headless; the package picks EGL itself when this is unset.
os.environ.setdefault("MUJOCO_GL", "egl")

SMALL_N = {"jaco-handover": 24, "blossom-gesture": 40}
SEED = 7


@pytest.fixture(scope="session")
def domains_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder holding small builds of both domains (same code path as the full build)."""
    from preflab_robots.build import build_domain

    folder = tmp_path_factory.mktemp("domains")
    for name, n in SMALL_N.items():
        build_domain(name, seed=SEED, out_dir=folder, n=n)
    return folder


@pytest.fixture(scope="session")
def build_seed() -> int:
    return SEED


@pytest.fixture(scope="session")
def small_n() -> dict[str, int]:
    return dict(SMALL_N)
