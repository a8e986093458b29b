"""``preflab pilot``: the command researchers run, its summary, and the simulated person.

The command runs against a real server on the quick-pilot protocol; the
export must then hold the simulated participants like real ones (complete,
every table filled) and flag them as simulated. Running it again with the
same seed finds the same participants. The person model is checked on its
own: seeded, its rankings follow its hidden reward, its answers stay on the
protocol's scale.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from factories import ADMIN_TOKEN, Researcher, make_settings, serve_in_thread, sqlite_url

from preflab.pilot.http import parse_server_timing

pytestmark = pytest.mark.slow


def _pilot(*args: str, token: str | None = ADMIN_TOKEN) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if k != "PREFLAB_ADMIN_TOKEN"}
    if token is not None:
        env["PREFLAB_ADMIN_TOKEN"] = token
    return subprocess.run(
        [sys.executable, "-m", "preflab.cli", "pilot", *args],
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Any:
    work = tmp_path_factory.mktemp("pilot")
    with serve_in_thread(make_settings(sqlite_url(work / "pilot.db"), work)) as base:
        yield base


def test_pilot_command_runs_a_study_and_the_export_holds_it(server: str, tmp_path: Path) -> None:
    import httpx

    researcher = Researcher(httpx.Client(base_url=server, timeout=60))
    study = researcher.create_study("quick-pilot")
    out = tmp_path / "summary.json"
    args = ["--url", server, "--study", str(study["id"]), "--participants", "6"]
    args += ["--concurrency", "3", "--noise", "plackett-luce", "--seed", "7", "--into-study"]
    args += ["--json", str(out)]
    done = _pilot(*args)
    assert done.returncode == 0, done.stdout + done.stderr
    text = done.stdout
    assert "6 simulated participants, 3 at a time, noise plackett-luce (rationality 10)" in text
    assert "completed 6 of 6" in text and "; 0 errors" in text
    assert "| cmaes-ig |" in text and "| cmaes |" in text
    assert "| POST /api/v1/session/rankings |" in text
    assert "6 participants exported as simulated" in text

    summary = json.loads(out.read_text())
    assert summary["completed"] == 6 and summary["errors"] == []
    assert summary["data_check"]["ok"]
    n_rankings = summary["data_check"]["acknowledged"]
    by_alg = {a["algorithm"]: a for a in summary["algorithms"]}
    assert set(by_alg) == {"cmaes-ig", "cmaes"}
    for a in by_alg.values():
        assert a["trials"] == 6
        assert -1.0 <= a["final_alignment"]["mean"] <= 1.0
        assert 0.0 <= a["predicted_best_percentile"]["mean"] <= 1.0
        assert [q["iteration"] for q in a["quality_by_iteration"]][:2] == [0, 1]

    # Where the server spent a ranking's time, from its Server-Timing header.
    rankings_row = next(
        r for r in summary["latency"] if r["endpoint"] == "POST /api/v1/session/rankings"
    )
    # The server's phases of a ranking, the optimizer step in its parts, and the whole.
    phases = {"read", "decode", "tell", "estimate", "ask", "encode", "write", "app"}
    assert phases <= set(rankings_row["server_phase_p50_ms"])
    assert 0.0 < rankings_row["server_p50_ms"] <= rankings_row["max_ms"]

    # The export holds them like real participants, flagged as simulated.
    people = researcher.export_rows(study["id"], "participants")
    assert [p["label"] for p in people] == [f"pilot-s7-{i:04d}" for i in range(1, 7)]
    assert {p["simulated"] for p in people} == {"true"}
    assert {p["step"] for p in people} == {"done"}
    assert len(researcher.export_rows(study["id"], "rankings")) == 3 * n_rankings
    assert len(researcher.export_rows(study["id"], "questionnaire")) == 6 * 2 * 2
    assert len(researcher.export_rows(study["id"], "block_rankings")) == 6 * 2
    # Each play and its start and end records arrive, sent in batches as the app does.
    plays = researcher.export_rows(study["id"], "plays")
    assert plays and len(researcher.export_rows(study["id"], "views")) == 2 * len(plays)
    assert "| POST /api/v1/session/events |" in text
    assert "| POST /api/v1/session/views |" not in text
    assert "| POST /api/v1/session/plays |" not in text

    # Real participants are not flagged.
    researcher.add_participants(study["id"], labels=["P001"])
    rows = {p["label"]: p for p in researcher.export_rows(study["id"], "participants")}
    assert rows["P001"]["simulated"] == "false"

    # The same command again finds the same (finished) participants: nothing new.
    again = _pilot(*args[:-2])
    assert again.returncode == 0, again.stderr
    assert "completed 6 of 6" in again.stdout
    assert len(researcher.export_rows(study["id"], "participants")) == 7
    assert len(researcher.export_rows(study["id"], "rankings")) == 3 * n_rankings


def test_by_default_the_pilot_runs_in_a_copy_and_leaves_the_study_untouched(
    server: str, tmp_path: Path
) -> None:
    import httpx

    researcher = Researcher(httpx.Client(base_url=server, timeout=60))
    study = researcher.create_study("quick-pilot", name="The real study")
    out = tmp_path / "summary.json"
    done = _pilot("--url", server, "--study", str(study["id"]), "--participants", "2",
                  "--json", str(out))  # fmt: skip
    assert done.returncode == 0, done.stdout + done.stderr
    summary = json.loads(out.read_text())
    assert summary["copied_from"] == study["id"] and summary["study_id"] != study["id"]
    assert f"a copy of study {study['id']} (which is untouched)" in done.stdout
    assert researcher.export_rows(study["id"], "participants") == []
    copy = researcher.get(f"/api/v1/studies/{summary['study_id']}").json()
    assert copy["name"] == "The real study (pilot copy)"
    assert len(researcher.export_rows(copy["id"], "participants")) == 2


@pytest.mark.parametrize(
    ("args", "token", "message"),
    [
        (["--participants", "0"], ADMIN_TOKEN, "--participants must be at least 1"),
        (["--concurrency", "0"], ADMIN_TOKEN, "--concurrency must be at least 1"),
        ([], None, "PREFLAB_ADMIN_TOKEN"),
        ([], "wrong-token-value", "researcher token was rejected"),
        (["--study", "4242"], ADMIN_TOKEN, "404"),
    ],
)
def test_pilot_refuses_bad_arguments_clearly(
    server: str, args: list[str], token: str | None, message: str
) -> None:
    base = {"--url": server, "--study": "1", "--participants": "2"}
    for i in range(0, len(args), 2):
        base[args[i]] = args[i + 1]
    flat = [x for kv in base.items() for x in kv]
    done = _pilot(*flat, token=token)
    assert done.returncode == 2, done.stdout + done.stderr
    assert message in done.stderr


def test_pilot_against_no_server_says_so() -> None:
    done = _pilot("--url", "http://127.0.0.1:9", "--study", "1", "--participants", "1")
    assert done.returncode == 2
    assert "cannot reach the server at http://127.0.0.1:9" in done.stderr


def test_the_simulated_person_is_seeded_and_follows_its_hidden_reward() -> None:
    from preflab.pilot.persona import Persona, percentiles

    features = np.random.default_rng(0).uniform(-1, 1, size=(500, 4))
    a, b = Persona(seed=1, number=3), Persona(seed=1, number=3)
    other = Persona(seed=1, number=4)
    w = a.omega("d", "happy", 4)
    assert np.array_equal(w, b.omega("d", "happy", 4))
    assert not np.allclose(w, a.omega("d", "sad", 4))
    assert not np.allclose(w, other.omega("d", "happy", 4))
    assert np.linalg.norm(w) == pytest.approx(1.0)

    trial = {"id": "t1", "domain": "d", "variant": "happy"}
    mem = a.memory(trial, features)
    shown = features[[10, 20, 30]]
    order = a.rank(mem, shown)
    assert order == list(np.argsort(-(shown @ w)))  # deterministic: by true reward
    a.observe(mem, shown, features)
    expected = percentiles(features @ w, shown @ w)
    assert mem.first_quality == pytest.approx(float(np.mean(expected)))
    assert mem.best_seen == pytest.approx(float(np.max(expected)))

    noisy = Persona(seed=1, number=3, noise="plackett-luce", rationality=0.01)
    nmem = noisy.memory(trial, features)
    orders = {tuple(noisy.rank(nmem, shown)) for _ in range(200)}
    assert len(orders) > 3  # nearly random at low rationality
    sharp = Persona(seed=1, number=3, noise="plackett-luce", rationality=1000.0)
    smem = sharp.memory(trial, features)
    assert {tuple(sharp.rank(smem, shown)) for _ in range(50)} == {tuple(order)}

    items = [{"id": "ba", "construct": "BA"}, {"id": "eou", "construct": "EOU"}]
    for persona in (a, noisy):
        for _ in range(50):
            answers = persona.likert(mem, items, {"min": 1, "max": 7})
            assert set(answers) == {"ba", "eou"}
            assert all(1 <= v <= 7 for v in answers.values())
    with pytest.raises(ValueError, match="noise"):
        Persona(seed=0, number=0, noise="loud")  # type: ignore[arg-type]


def test_server_timing_header_is_read_per_phase() -> None:
    assert parse_server_timing("wait;dur=0.02, read;dur=1.5,optimizer;dur=3") == {
        "wait": 0.02,
        "read": 1.5,
        "optimizer": 3.0,
    }
    # A metric without a (numeric) duration is skipped, not an error.
    assert parse_server_timing("cache, write;dur=x, db;dur=2.25") == {"db": 2.25}


ONLINE_PILOT = """name: online-pilot
title: Online pilot
consent: {title: Consent, text: Please agree.}
instructions: {title: Instructions, text: Rank things.}
optimizer: {k: 3, n_particles: 2000}
trials: {min_iterations: 1, max_iterations: 2}
blocks:
  - {name: b1, title: B1, domain: synthetic-d4, algorithms: [cmaes-ig, cmaes], variants: [v1, v2]}
questionnaire:
  scale: {min: 1, max: 7}
  items:
    - {id: ba1, construct: BA, text: It adapted.}
    - {id: att1, attention_check: 6, text: Select 6 for this row.}
entry: {parameters: [PROLIFIC_PID, STUDY_ID, SESSION_ID], external_id: PROLIFIC_PID}
assignment: {activity_timeout_minutes: 30}
device_check: {min_width: 1024, min_height: 600}
comprehension:
  max_attempts: 2
  questions:
    - {id: q1, text: "Which box is best?", options: [leftmost, rightmost], correct: rightmost}
survey:
  items:
    - {id: age, kind: number, text: Your age, min: 18, max: 99}
    - {id: gender, kind: single, text: Gender, options: [woman, man, other]}
outcomes: {completed: {code: OK-1}, screened_out: {code: OUT-1}}
"""


def test_pilot_through_the_public_link_with_dropouts_and_failed_checks(
    server: str, tmp_path: Path
) -> None:
    import httpx

    researcher = Researcher(httpx.Client(base_url=server, timeout=60))
    study = researcher.create_study(ONLINE_PILOT)
    out = tmp_path / "summary.json"
    args = ["--url", server, "--study", str(study["id"]), "--participants", "16"]
    args += ["--concurrency", "4", "--public-link", "--abandon", "0.25", "--fail-checks", "0.25"]
    args += ["--seed", "3", "--into-study", "--json", str(out)]
    done = _pilot(*args)
    assert done.returncode == 0, done.stdout + done.stderr
    summary = json.loads(out.read_text())
    assert summary["entry"] == "public link" and summary["data_check"]["ok"]
    outcomes = summary["outcomes"]
    assert sum(outcomes.values()) == 16 == summary["participants"]
    # Careless people fail the comprehension check twice and are screened out; people who
    # abandon stay active until their timeout.
    assert outcomes.get("screened_out", 0) >= 1 and outcomes.get("completed", 0) >= 1
    assert summary["abandoned"] == outcomes.get("active", 0) >= 1
    assert "| condition order | completed | active | dropped |" in done.stdout
    rows = researcher.export_rows(study["id"], "participants")
    assert {r["external_id"] for r in rows} == {f"pilot-s3-{n:04d}" for n in range(1, 17)}
    assert all(r["source"] == "enrol" and r["simulated"] == "true" for r in rows)
    assert researcher.export_rows(study["id"], "views")
    attention = [
        r for r in researcher.export_rows(study["id"], "questionnaire") if r["item_id"] == "att1"
    ]
    assert {r["attention_passed"] for r in attention} <= {"true", "false"} and attention
    flags = {f["flag"] for f in researcher.export_rows(study["id"], "quality_flags")}
    assert "comprehension_failed" in flags
