"""The study-server commands, run as a researcher would: `preflab serve`, `export`, `admin`..."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest
from factories import PROTOCOLS_DIR, free_port

from preflab.db.migrate import head_revision

PREFLAB = str(Path(sys.executable).with_name("preflab"))


def env_for(workdir: Path, **extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("PREFLAB_")}
    env.update(
        PREFLAB_PROTOCOLS_DIR=str(PROTOCOLS_DIR),
        PREFLAB_CLIPS_ENABLED="false",
        PREFLAB_DOMAINS_DIR=str(workdir / "domains"),
        **extra,
    )
    return env


def run(args: list[str], workdir: Path, **extra: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [PREFLAB, *args],
        cwd=workdir,
        env=env_for(workdir, **extra),
        capture_output=True,
        text=True,
        timeout=120,
    )


def serve(workdir: Path, *args: str, **extra: str) -> tuple[subprocess.Popen[str], int]:
    port = free_port()
    proc = subprocess.Popen(
        [PREFLAB, "serve", "--port", str(port), *args],
        cwd=workdir,
        env=env_for(workdir, **extra),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise AssertionError(f"serve exited {proc.returncode}: {proc.stdout.read()}")
        try:
            if httpx.get(f"http://127.0.0.1:{port}/api/v1/health", timeout=1).status_code == 200:
                return proc, port
        except httpx.HTTPError:
            time.sleep(0.2)
    proc.kill()
    raise AssertionError("serve did not answer within 60 s")


def stop(proc: subprocess.Popen[str]) -> str:
    proc.send_signal(signal.SIGINT)
    try:
        out, _ = proc.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, _ = proc.communicate()
    return out


def test_serve_refuses_to_start_without_a_researcher_token(tmp_path: Path) -> None:
    result = run(["serve", "--port", str(free_port())], tmp_path)
    assert result.returncode == 2
    assert "no researcher token is configured" in result.stderr
    assert "--dev" in result.stderr


@pytest.mark.slow
def test_serve_dev_demo_creates_the_demo_once_and_prints_working_links(tmp_path: Path) -> None:
    proc, port = serve(tmp_path, "--dev", "--demo")
    first = stop(proc)
    assert "Created demo study 1" in first
    token = re.search(r"Researcher token \(dev\): (\S+)", first).group(1)
    links = re.findall(rf"http://127\.0\.0\.1:{port}/p/(\S+)", first)
    assert len(links) == 3
    assert f"Dashboard: http://127.0.0.1:{port}/admin" in first
    assert (tmp_path / "var" / "preflab.db").is_file()  # the SQLite default

    proc, port = serve(tmp_path, "--dev", "--demo")
    try:
        base = f"http://127.0.0.1:{port}"
        studies = httpx.get(
            f"{base}/api/v1/studies", headers={"Authorization": f"Bearer {token}"}
        ).json()
        assert [s["name"] for s in studies] == ["Demo: quick pilot (synthetic domain)"]
        doc = httpx.get(f"{base}/api/v1/session", headers={"X-Participant-Token": links[0]}).json()
        assert doc["step"] == "consent" and doc["study"]["title"].startswith("Quick pilot")
    finally:
        second = stop(proc)
    assert "Demo study 1" in second and "Created" not in second
    assert f"Researcher token (dev): {token}" in second  # the same token again
    assert re.findall(rf"http://127\.0\.0\.1:{port}/p/(\S+)", second) == links


@pytest.mark.slow
def test_researcher_commands_create_export_verify(tmp_path: Path) -> None:
    made = run(["admin", "create-token", "--name", "ci"], tmp_path)
    assert made.returncode == 0, made.stderr
    token = made.stdout.strip().splitlines()[-1]
    assert token.startswith("pfl_")
    listed = run(["admin", "list-tokens"], tmp_path)
    assert "ci" in listed.stdout and "active" in listed.stdout

    created = run(["study", "create", "quick-pilot", "--name", "CLI study"], tmp_path)
    assert created.returncode == 0 and "created study 1" in created.stdout
    # The links need the address participants reach the server at: never a guess.
    guessed = run(["study", "add-participants", "1", "--labels", "a"], tmp_path)
    assert guessed.returncode == 2 and "--base-url" in guessed.stderr
    table = run(
        ["study", "add-participants", "1", "--labels", "x", "--base-url", "https://lab.example"],
        tmp_path,
    )
    assert table.returncode == 0 and table.stdout.splitlines()[0].startswith("label")
    assert "https://lab.example/p/" in table.stdout
    base = ["--base-url", "http://127.0.0.1:8000", "--tsv"]
    added = run(["study", "add-participants", "1", "--labels", "a", "b", *base], tmp_path)
    assert added.returncode == 0
    assert [line.split("\t")[0] for line in added.stdout.splitlines()] == ["a", "b"]
    listed_studies = run(["study", "list"], tmp_path).stdout.splitlines()
    assert listed_studies[0].split() == ["id", "name", "protocol", "participants"]
    assert listed_studies[1].split()[0] == "1" and "CLI study" in listed_studies[1]

    # Run participant "a" through the pilot in-process on the same database.
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from factories import Researcher, app_client, make_settings, start_participant

    db = f"sqlite:///{tmp_path / 'var' / 'preflab.db'}"
    with app_client(make_settings(db, tmp_path, admin_token=None)) as client:
        tok = added.stdout.splitlines()[0].split("\t")[1].rsplit("/", 1)[1]
        start_participant(client, tok).complete()
        assert Researcher(client, token=token).get("/api/v1/studies").status_code == 200

    out = tmp_path / "export"
    exported = run(["export", "1", "--out", str(out)], tmp_path)
    assert exported.returncode == 0, exported.stderr
    assert (out / "rankings.csv").read_text().count("\n") == 1 + 6 * 3
    assert (out / "quick-pilot.yaml").is_file() and (out / "data_dictionary.md").is_file()
    zipped = run(["export", "1", "--out", str(out), "--zip"], tmp_path)
    assert zipped.returncode == 0 and (out / "study-1.zip").is_file()

    verified = run(["verify", "1"], tmp_path)
    assert verified.returncode == 0, verified.stdout
    assert "2 of 2 trials reproduce their stored state" in verified.stdout

    missing = run(["export", "7", "--out", str(out)], tmp_path)
    assert missing.returncode == 2 and "no study with id 7" in missing.stderr
    bad = run(["study", "create", "no-such"], tmp_path)
    assert bad.returncode == 2 and "no protocol file" in bad.stderr

    revoked = run(["admin", "revoke-token", "1"], tmp_path)
    assert revoked.returncode == 0
    assert "revoked" in run(["admin", "list-tokens"], tmp_path).stdout


@pytest.mark.slow
def test_domain_commands(tmp_path: Path) -> None:
    made = run(["domains", "synthetic", "--dim", "5", "--n-items", "300", "--seed", "3"], tmp_path)
    assert made.returncode == 0, made.stderr
    path = tmp_path / "domains" / "synthetic-d5-n300-s3.npz"
    assert path.is_file()
    listed = run(["domains", "list"], tmp_path)
    assert re.search(r"synthetic-d5-n300-s3\s+300 x 5", listed.stdout)
    assert "synthetic-d6" in listed.stdout
    bad = run(["domains", "synthetic", "--dim", "0"], tmp_path)
    assert bad.returncode == 2 and "dim" in bad.stderr
    named = run(["domains", "synthetic", "--dim", "2", "--name", "robot-x"], tmp_path)
    assert named.returncode == 2 and "synthetic-" in named.stderr


@pytest.mark.slow
def test_db_commands_and_a_database_that_is_not_migrated(tmp_path: Path) -> None:
    before = run(["db", "current"], tmp_path)
    assert "none (empty database)" in before.stdout
    refused = run(["study", "list"], tmp_path, PREFLAB_AUTO_MIGRATE="false")
    assert refused.returncode == 2 and "preflab db upgrade" in refused.stderr
    upgraded = run(["db", "upgrade"], tmp_path)
    assert upgraded.returncode == 0 and f"is at revision {head_revision()}" in upgraded.stdout
    assert run(["study", "list"], tmp_path, PREFLAB_AUTO_MIGRATE="false").returncode == 0
