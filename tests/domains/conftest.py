"""Small real builds of the four RQ2 domains, made once per test session."""

from __future__ import annotations

from pathlib import Path

import pytest

SMALL_N = {"lunar-lander": 16, "driving": 24, "robot-face": 40, "robot-voice": 16}
SEED = 3


@pytest.fixture(scope="session")
def rq2_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder with small builds of all four domains (the same code path as full builds)."""
    from preflab_robots import rq2

    folder = tmp_path_factory.mktemp("rq2")
    for name, n in SMALL_N.items():
        rq2.build(name, seed=SEED, out_dir=folder, n_items=n, jobs=1)
    return folder


@pytest.fixture(scope="session")
def rq2_seed() -> int:
    return SEED


@pytest.fixture(scope="session")
def rq2_small_n() -> dict[str, int]:
    return dict(SMALL_N)
