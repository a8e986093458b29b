"""docs/own-robot.md: each worked example runs as written, in an empty folder."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
from factories import REPO

DOC = REPO / "docs" / "own-robot.md"
EXAMPLE = re.compile(r"<!-- example: (\w+) -->\s*```sh\n(.*?)```", re.DOTALL)


def examples() -> dict[str, str]:
    return dict(EXAMPLE.findall(DOC.read_text()))


def test_the_doc_has_the_three_paths() -> None:
    assert set(examples()) == {"recordings", "mujoco", "plugin"}


def run_example(name: str, folder: Path) -> str:
    """The example's shell block in ``folder``, with this checkout's preflab; its output."""
    site = folder / "site-packages"  # where the plug-in example's pip install goes
    env = {
        **os.environ,
        "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}",
        "PYTHONPATH": os.pathsep.join(
            [
                str(site),
                str(REPO / "backend"),
                str(REPO / "robots"),
                os.environ.get("PYTHONPATH", ""),
            ]
        ),
        "PIP_TARGET": str(site),
        "PIP_NO_INDEX": "1",
        "PIP_NO_BUILD_ISOLATION": "0",  # pip's spelling of --no-build-isolation
        "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"),
        "PREFLAB_DOMAINS_DIR": "var/domains",
    }
    for key in ("PREFLAB_DATABASE_URL",):
        env.pop(key, None)
    result = subprocess.run(
        ["bash", "-euo", "pipefail", "-c", examples()[name]],
        cwd=folder, env=env, capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert result.returncode == 0, f"{result.stdout}\n{result.stderr}"
    return result.stdout


def _listed(output: str, name: str) -> str:
    line = next((line for line in output.splitlines() if line.startswith(name + " ")), None)
    assert line is not None, output
    return line


def test_recordings_example(tmp_path: Path) -> None:
    out = run_example("recordings", tmp_path)
    assert re.search(r"lab-beeps\s+8 x 2\s+audio", _listed(out, "lab-beeps"))
    assert len(list((tmp_path / "var/domains/lab-beeps.files").glob("*.wav"))) == 8


@pytest.mark.slow
def test_mujoco_example(tmp_path: Path) -> None:
    out = run_example("mujoco", tmp_path)
    assert re.search(r"lab-arm\s+12 x 2\s+video", _listed(out, "lab-arm"))
    assert len(list((tmp_path / "var/clips/lab-arm").glob("*.mp4"))) == 2


@pytest.mark.slow
def test_plugin_example(tmp_path: Path) -> None:
    out = run_example("plugin", tmp_path)
    line = _listed(out, "lab-swatches")
    assert re.search(r"lab-swatches\s+10 x 3\s+image\s+plugin:lab-swatches", line), line
