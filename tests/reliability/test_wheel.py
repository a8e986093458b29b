"""The wheel serves from any folder: built, installed into a fresh environment, started
in an empty folder with ``preflab serve --dev --demo``, driven to the ranking screen.

The wheel is built from a copy of the sources (so the repository's tree gets no build
folders) with ``pip wheel --no-deps --no-build-isolation``, as ``make dist`` does. The
fresh environment is a venv without pip whose only PrefLab is the wheel's; its
dependencies (numpy, MuJoCo, FastAPI, ...) come from this test's own environment
through a ``.pth`` line naming its site-packages, added after the wheel is installed,
so nothing is downloaded. That line is a plain folder, whose ``.pth`` files Python
does not run: the editable install there (a finder mapping ``preflab`` to
``backend/``) stays inert, which the test checks by asking where ``preflab`` comes from.
"""

from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import sys
import sysconfig
import time
import zipfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest
from factories import REPO, free_port

pytestmark = [pytest.mark.slow, pytest.mark.timeout(900)]

# What the wheel is built from (pyproject.toml, setup.py and MANIFEST.in name the rest).
SOURCES = (
    "pyproject.toml",
    "setup.py",
    "MANIFEST.in",
    "README.md",
    "alembic.ini",
    "backend",
    "robots",
    "migrations",
    "study_protocols",
    "frontend/dist",
)
SERVE_WAIT_S = 120.0


def _run(args: list[str], *, timeout: float, **kwargs: Any) -> subprocess.CompletedProcess[str]:
    result = subprocess.run(args, capture_output=True, text=True, timeout=timeout, **kwargs)
    assert result.returncode == 0, (
        f"{args} exited {result.returncode}:\n{result.stdout}{result.stderr}"
    )
    return result


@pytest.fixture(scope="module")
def wheel(tmp_path_factory: pytest.TempPathFactory) -> Path:
    index = REPO / "frontend" / "dist" / "index.html"
    if not index.is_file():
        pytest.fail(
            f"{index} is missing: the wheel carries the built front end, so build it first "
            "(`make frontend`; `make test` does)"
        )
    src = tmp_path_factory.mktemp("wheel-src")
    for name in SOURCES:
        source = REPO / name
        if source.is_dir():
            ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info", "_data")
            shutil.copytree(source, src / name, ignore=ignore)
        else:
            shutil.copy2(source, src / name)
    out = tmp_path_factory.mktemp("wheels")
    _run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation",
         "--disable-pip-version-check", "--quiet", "-w", str(out), str(src)],
        timeout=300,
    )  # fmt: skip
    (built,) = out.glob("preflab-*.whl")
    return built


def test_the_wheel_is_pure_and_carries_the_shipped_files(wheel: Path) -> None:
    assert re.fullmatch(r"preflab-[^-]+-py3-none-any\.whl", wheel.name), wheel.name
    with zipfile.ZipFile(wheel) as z:
        names = set(z.namelist())
        tags = z.read(next(n for n in names if n.endswith(".dist-info/WHEEL"))).decode()
    assert "Root-Is-Purelib: true" in tags and "Tag: py3-none-any" in tags
    compiled = [n for n in names if n.endswith((".so", ".pyd", ".dylib", ".pyc"))]
    assert not compiled, f"compiled parts in a pure wheel: {compiled}"
    for folder, repo_folder in (
        ("migrations", "migrations"),
        ("study_protocols", "study_protocols"),
        ("frontend_dist", "frontend/dist"),
    ):
        expected = {
            f"preflab/_data/{folder}/{p.relative_to(REPO / repo_folder).as_posix()}"
            for p in (REPO / repo_folder).rglob("*")
            if p.is_file() and "__pycache__" not in p.parts
        }
        assert expected and expected <= names, f"{folder}: missing {sorted(expected - names)}"
    assert "preflab_robots/__init__.py" in names
    print(f"wheel {wheel.name}: {wheel.stat().st_size / 1e6:.1f} MB, {len(names)} files")


@pytest.fixture(scope="module")
def venv(wheel: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A fresh venv with PrefLab from the wheel only, the rest from this environment."""
    root = tmp_path_factory.mktemp("wheel-venv") / "venv"
    _run([sys.executable, "-m", "venv", "--without-pip", str(root)], timeout=120)
    python = root / "bin" / "python"
    # Installed before the .pth exists, so pip sees nothing of this environment.
    _run(
        [sys.executable, "-m", "pip", "--python", str(python), "install", "--no-deps",
         "--no-index", "--disable-pip-version-check", "--quiet", str(wheel)],
        timeout=300,
    )  # fmt: skip
    site = _run(
        [str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        timeout=60,
    ).stdout.strip()
    ours = sysconfig.get_paths()["purelib"]
    Path(site, "zz-preflab-test-dependencies.pth").write_text(ours + "\n")
    return root


def _clean_env(home: Path, user_home: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PREFLAB_", "XDG_"))}
    env.pop("PYTHONPATH", None)
    env.update(HOME=str(user_home), PREFLAB_HOME=str(home), MUJOCO_GL="egl")
    return env


def test_the_venv_imports_preflab_from_the_wheel(venv: Path, tmp_path: Path) -> None:
    empty = tmp_path / "cwd"
    empty.mkdir()
    user_home = tmp_path / "user"
    user_home.mkdir()
    env = _clean_env(tmp_path / "home", user_home)
    del env["PREFLAB_HOME"]
    code = (
        "import preflab, preflab_robots, importlib.metadata as m\n"
        "from preflab import resources\n"
        "from preflab.settings import Settings\n"
        "s = Settings()\n"
        "print(preflab.__file__); print(preflab_robots.__file__)\n"
        "print(m.distribution('preflab').locate_file(''))\n"
        "print(resources.checkout_root()); print(s.home); print(s.database_url)\n"
        "print(s.protocols_dir); print(s.frontend_dist); print(resources.shipped('migrations'))\n"
    )
    out = _run([str(venv / "bin" / "python"), "-c", code], timeout=120, cwd=empty, env=env)
    lines = out.stdout.splitlines()
    assert len(lines) == 9, out.stdout
    package, robots, dist, checkout, home, url, protocols, frontend, migrations = lines
    for path in (package, robots, dist, protocols, frontend, migrations):
        assert Path(path).resolve().is_relative_to(venv.resolve()), (path, "not from the wheel")
    assert not Path(package).resolve().is_relative_to(REPO)
    assert checkout == "None"
    # Without PREFLAB_HOME an install keeps its data in the user's data folder.
    expected_home = user_home / ".local" / "share" / "preflab"
    assert Path(home) == expected_home
    assert url == f"sqlite:///{expected_home / 'preflab.db'}"
    assert Path(protocols, "quick-pilot.yaml").is_file()
    assert Path(frontend, "index.html").is_file()
    assert Path(migrations, "env.py").is_file()
    assert list(empty.iterdir()) == []


@pytest.fixture
def served(venv: Path, tmp_path: Path) -> Iterator[tuple[str, str, list[str], Path, Path]]:
    """``preflab serve --dev --demo`` of the wheel in an empty folder: (base URL, researcher
    token, participant tokens, the working folder, PREFLAB_HOME)."""
    empty = tmp_path / "cwd"
    empty.mkdir()
    home = tmp_path / "preflab-home"
    user_home = tmp_path / "user"
    user_home.mkdir()
    port = free_port()
    log_path = tmp_path / "serve.log"
    with log_path.open("wb") as log:
        proc = subprocess.Popen(
            [str(venv / "bin" / "preflab"), "serve", "--demo", "--dev", "--port", str(port)],
            cwd=empty,
            env=_clean_env(home, user_home),
            stdout=log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
    base = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + SERVE_WAIT_S
        while True:
            text = log_path.read_text(errors="replace")
            if proc.poll() is not None:
                raise AssertionError(f"serve exited {proc.returncode}:\n{text}")
            if time.monotonic() > deadline:
                raise AssertionError(f"serve did not answer within {SERVE_WAIT_S:.0f} s:\n{text}")
            try:
                if httpx.get(f"{base}/api/v1/health", timeout=2).status_code == 200:
                    break
            except httpx.HTTPError:
                pass
            time.sleep(0.3)
        text = log_path.read_text(errors="replace")
        token = re.search(r"Researcher token \(dev\): (\S+)", text)
        links = re.findall(rf"{re.escape(base)}/p/(\S+)", text)
        assert token and len(links) == 3, text
        assert f"Dashboard: {base}/admin" in text, text
        yield base, token.group(1), links, empty, home
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGINT)
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait(timeout=30)


def test_the_installed_wheel_serves_the_demo_from_an_empty_folder(
    served: tuple[str, str, list[str], Path, Path],
) -> None:
    base, token, links, cwd, home = served
    with httpx.Client(base_url=base, timeout=30) as http:
        page = http.get("/", follow_redirects=True)
        assert page.status_code == 200 and '<div id="root">' in page.text, page.text[:500]
        asset = re.search(r'src="(/assets/[^"]+\.js)"', page.text)
        assert asset and http.get(asset.group(1)).status_code == 200

        studies = http.get("/api/v1/studies", headers={"Authorization": f"Bearer {token}"})
        assert studies.status_code == 200, studies.text
        assert [s["name"] for s in studies.json()] == ["Demo: quick pilot (synthetic domain)"]

        participant = http.get(f"/p/{links[0]}")
        assert participant.status_code == 200 and '<div id="root">' in participant.text
        headers = {"X-Participant-Token": links[0]}
        doc = http.get("/api/v1/session", headers=headers).json()
        assert doc["step"] == "consent", doc
        doc = http.post("/api/v1/session/consent", json={"agree": True}, headers=headers).json()
        assert doc["step"] == "instructions", doc
        doc = http.post("/api/v1/session/instructions/done", json={}, headers=headers).json()
        assert doc["step"] == "ranking", doc
        assert len(doc["query"]["candidates"]) == 3, doc["query"]

    assert list(cwd.iterdir()) == [], "serve wrote into its working folder"
    assert (home / "preflab.db").is_file()
    assert (home / "dev-admin-token").read_text().strip() == token
