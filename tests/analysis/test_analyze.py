"""``preflab analyze`` on the export of a simulated study, checked against the CSVs.

A real server runs a two-block, three-algorithm protocol with a reverse-keyed
item; ``preflab pilot``'s people complete it, one real participant declines
and one never starts. The command's numbers are then recomputed directly from
the exported CSV files with pandas, scipy and pingouin (a Holm correction
written out here), without any of PrefLab's analysis code.
"""

from __future__ import annotations

import csv
import io
import json
import os
import subprocess
import sys
import zipfile
from itertools import combinations
from pathlib import Path
from typing import Any

import httpx
import jsonschema
import numpy as np
import pandas as pd
import pingouin as pg
import pytest
from factories import (
    ADMIN_TOKEN,
    REPO,
    Participant,
    Researcher,
    make_settings,
    serve_in_thread,
    sqlite_url,
)
from scipy import stats as sps

from preflab.cli import main

pytestmark = pytest.mark.slow

ALGORITHMS = ["cmaes-ig", "cmaes", "infogain"]
PROTOCOL = """\
name: analysis-test
title: Analysis test
consent: {title: Consent, text: Please agree.}
instructions: {title: Instructions, text: Rank things.}
optimizer: {k: 3, n_particles: 1000, rationality: 10.0, ess_threshold: 0.0}
trials: {min_iterations: 2, max_iterations: 3}
blocks:
  - {name: first, title: First, domain: synthetic-d4, algorithms: [cmaes-ig, cmaes, infogain],
     variants: [a, b, c]}
  - {name: second, title: Second, domain: synthetic-d6, algorithms: [cmaes-ig, cmaes, infogain],
     variants: [d, e, f]}
questionnaire:
  scale: {min: 0, max: 8}
  items:
    - {id: ba1, construct: BA, text: It adapted.}
    - {id: ba2, construct: BA, text: It changed.}
    - {id: ba3, construct: BA, text: It stayed the same., reverse: true}
    - {id: eou1, construct: EOU, text: It was easy.}
    - {id: eou2, construct: EOU, text: It was clear.}
completion: {message: Done.}
"""
N_PILOT = 9
SCHEMA = json.loads((REPO / "docs" / "analysis.schema.json").read_text())


@pytest.fixture(scope="module")
def study(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    from preflab.pilot import PilotConfig, run_pilot

    work = tmp_path_factory.mktemp("analysis")
    db = sqlite_url(work / "study.db")
    with serve_in_thread(make_settings(db, work)) as base:
        client = httpx.Client(base_url=base, timeout=120)
        researcher = Researcher(client)
        created = researcher.create_study(PROTOCOL)
        result = run_pilot(
            PilotConfig(
                url=base,
                study_id=created["id"],
                researcher_token=ADMIN_TOKEN,
                participants=N_PILOT,
                concurrency=2,
                noise="plackett-luce",
                seed=4,
                into_study=True,
            )
        )
        assert not result.errors
        people = researcher.add_participants(created["id"], labels=["P-declines", "P-absent"])
        Participant(client=client, token=people[0]["token"]).consent(agree=False)
        zipped = client.get(
            f"/api/v1/studies/{created['id']}/export.zip", headers=researcher.headers
        )
        assert zipped.status_code == 200
    path = work / "export.zip"
    path.write_bytes(zipped.content)
    return {"db": db, "zip": path, "work": work, "id": created["id"]}


def _tables(path: Path) -> dict[str, pd.DataFrame]:
    with zipfile.ZipFile(path) as zf:
        return {Path(n).stem: pd.read_csv(zf.open(n)) for n in zf.namelist() if n.endswith(".csv")}


def _holm(p: list[float]) -> list[float]:
    order = np.argsort(p)
    m = len(p)
    adjusted = np.empty(m)
    running = 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (m - rank) * p[i]))
        adjusted[i] = running
    return list(adjusted)


def _expected(path: Path) -> dict[str, Any]:
    """The analysis recomputed from the CSVs alone."""
    t = _tables(path)
    people = t["participants"]
    analysed = set(
        people.loc[people["simulated"] & people["completed_at"].notna(), "participant_id"]
    )
    q = t["questionnaire"][t["questionnaire"]["participant_id"].isin(analysed)].copy()
    reverse = q["item_id"] == "ba3"
    q.loc[reverse, "value"] = (
        q.loc[reverse, "scale_min"] + q.loc[reverse, "scale_max"] - q.loc[reverse, "value"]
    )
    out: dict[str, Any] = {"alpha": {}, "scores": {}}
    for construct, group in q.groupby("construct"):
        wide = group.pivot(index="trial_id", columns="item_id", values="value")
        out["alpha"][construct] = pg.cronbach_alpha(wide)
        per_trial = group.groupby(["participant_id", "block_name", "algorithm"])["value"].mean()
        out["scores"][(construct, "pooled")] = (
            per_trial.groupby(["participant_id", "algorithm"]).mean().unstack()
        )
        for block in ("first", "second"):
            out["scores"][(construct, block)] = per_trial.xs(block, level="block_name").unstack()
    br = t["block_rankings"][t["block_rankings"]["participant_id"].isin(analysed)]
    ranks = br.set_index(["participant_id", "block_name", "algorithm"])["paper_rank"]
    out["scores"][("block_rank", "pooled")] = (
        ranks.groupby(["participant_id", "algorithm"]).mean().unstack()
    )
    for block in ("first", "second"):
        out["scores"][("block_rank", block)] = ranks.xs(block, level="block_name").unstack()
    out["comparisons"] = {}
    for key, wide in out["scores"].items():
        rows = []
        for a, b in combinations(ALGORITHMS, 2):
            x, y = wide[a].to_numpy(float), wide[b].to_numpy(float)
            exact = sps.PermutationMethod(n_resamples=np.inf)
            w = sps.wilcoxon(x, y, zero_method="wilcox", method=exact)
            rows.append(
                {
                    "a": a, "b": b, "n": len(x), "W": float(w.statistic), "p": float(w.pvalue),
                    "hedges_g": float(pg.compute_effsize(x, y, paired=True, eftype="hedges")),
                    "mean_a": float(x.mean()), "mean_b": float(y.mean()),
                }
            )  # fmt: skip
        for row, adj in zip(rows, _holm([r["p"] for r in rows]), strict=True):
            row["p_adjusted"] = adj
        out["comparisons"][key] = rows
        table = wide[ALGORITHMS].to_numpy(float)
        out["comparisons"][(*key, "friedman")] = sps.friedmanchisquare(*table.T)
    return out


def _analyze(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "preflab.cli", "analyze", *args],
        capture_output=True,
        text=True,
        timeout=600,
        env={**os.environ, **(env or {})},
    )


def test_analyze_matches_the_same_computation_on_the_csvs(
    study: dict[str, Any], tmp_path: Path
) -> None:
    out = tmp_path / "analysis"
    assert main(["analyze", str(study["zip"]), "--out", str(out), "--include-simulated"]) == 0
    analysis = json.loads((out / "analysis.json").read_text())
    jsonschema.validate(analysis, SCHEMA)
    expected = _expected(study["zip"])

    n = analysis["n"]
    assert (n["enrolled"], n["analysed"], n["declined"], n["completed"]) == (
        N_PILOT + 2,
        N_PILOT,
        1,
        N_PILOT,
    )
    reasons = {e["label"]: e["reasons"] for e in n["excluded"]}
    assert reasons == {
        "P-declines": ["declined consent"],
        "P-absent": ["incomplete (at step consent)"],
    }

    for construct in ("BA", "EOU"):
        alpha, ci = expected["alpha"][construct]
        scale = analysis["scales"][construct]
        assert scale["cronbach_alpha"] == pytest.approx(float(alpha), abs=1e-12)
        assert scale["alpha_ci"] == pytest.approx(list(ci), abs=5e-4)
    assert analysis["scales"]["BA"]["reverse_keyed"] == ["ba3"]

    got = {
        (c["measure"], c["block"], c["a"], c["b"]): c
        for c in analysis["comparisons"] + analysis["block_rank"]["comparisons"]
    }
    checked = 0
    for (measure, block), rows in (
        (k, v) for k, v in expected["comparisons"].items() if len(k) == 2
    ):
        for row in rows:
            c = got[(measure, block, row["a"], row["b"])]
            assert c["n"] == row["n"] == N_PILOT
            for field in ("W", "p", "p_adjusted", "hedges_g", "mean_a", "mean_b"):
                assert c[field] == pytest.approx(row[field], abs=1e-9), (measure, block, field)
            checked += 1
    assert checked == 3 * 3 * 3  # BA, EOU, block rank x pooled and two blocks x three pairs

    omnibus = {
        (o["measure"], o["block"]): o
        for o in analysis["omnibus"] + analysis["block_rank"]["omnibus"]
    }
    for key, res in ((k, v) for k, v in expected["comparisons"].items() if len(k) == 3):
        assert omnibus[key[:2]]["chi2"] == pytest.approx(float(res.statistic), abs=1e-9)
        assert omnibus[key[:2]]["p"] == pytest.approx(float(res.pvalue), abs=1e-12)
    pooled = expected["scores"][("block_rank", "pooled")]
    for alg in ALGORITHMS:
        assert analysis["block_rank"]["means"][alg] == pytest.approx(pooled[alg].mean(), abs=1e-12)

    # The report shows the same numbers, and the HTML needs nothing from the network.
    report = (out / "report.md").read_text()
    c = got[("BA", "pooled", "cmaes-ig", "infogain")]
    assert f"| {c['W']:.1f} |" in report
    assert "| P-absent | incomplete (at step consent) |" in report
    page = (out / "report.html").read_text()
    assert "<svg" in page and "<script" not in page and "src=" not in page
    assert 'href="http' not in page
    for name in ("scales", "block_rank", "curves", "flow"):
        assert (out / "figures" / f"{name}.png").stat().st_size > 0
        assert (out / "figures" / f"{name}.svg").stat().st_size > 0
    # The pilot's people have known hidden rewards, so the paper's alignment is drawn.
    assert analysis["curves"]["n_with_hidden_reward"] == N_PILOT


def test_analyze_from_the_database_equals_analyze_from_the_export(
    study: dict[str, Any], tmp_path: Path
) -> None:
    env = {
        "PREFLAB_DATABASE_URL": study["db"],
        "PREFLAB_DOMAINS_DIR": str(study["work"] / "domains"),
    }
    live = _analyze(
        str(study["id"]), "--out", str(tmp_path / "live"), "--include-simulated", env=env
    )
    assert live.returncode == 0, live.stderr
    assert f"{N_PILOT} of {N_PILOT + 2} participants analysed" in live.stdout
    assert (
        main(["analyze", str(study["zip"]), "--out", str(tmp_path / "zip"), "--include-simulated"])
        == 0
    )

    def stable(path: Path) -> dict[str, Any]:
        doc = json.loads((path / "analysis.json").read_text())
        for key in ("generated_at",):
            doc.pop(key)
        doc["study"].pop("exported_at")
        return doc

    assert stable(tmp_path / "live") == stable(tmp_path / "zip")


def test_exclusion_rules_from_the_protocol_and_the_command_line(
    study: dict[str, Any], tmp_path: Path
) -> None:
    out = tmp_path / "default"
    assert main(["analyze", str(study["zip"]), "--out", str(out)]) == 0
    default = json.loads((out / "analysis.json").read_text())
    # The protocol's defaults: simulated people are left out, so nobody is analysed.
    assert default["n"]["analysed"] == 0
    assert sum("simulated participant" in e["reasons"] for e in default["n"]["excluded"]) == N_PILOT
    assert all(c["p"] is None for c in default["comparisons"])

    people = _tables(study["zip"])["participants"]
    first = int(people.loc[people["simulated"], "participant_id"].iloc[0])
    out = tmp_path / "manual"
    args = ["analyze", str(study["zip"]), "--out", str(out), "--include-simulated"]
    assert main([*args, "--exclude", f"{first}:fell asleep", "--correction", "none"]) == 0
    manual = json.loads((out / "analysis.json").read_text())
    assert manual["n"]["analysed"] == N_PILOT - 1
    entry = {
        "participant_id": first,
        "label": "pilot-s4-0001",
        "reasons": ["excluded by the researcher: fell asleep"],
    }
    assert entry in manual["n"]["excluded"]
    assert all(c["p_adjusted"] == c["p"] for c in manual["comparisons"])
    assert manual["settings"]["correction"] == "none"


def test_data_quality_flags_exclude_when_the_export_has_them(
    study: dict[str, Any], tmp_path: Path
) -> None:
    from preflab.analysis.analyze import Options, analyse
    from preflab.analysis.data import StudyExport

    with zipfile.ZipFile(study["zip"]) as zf:
        files = {Path(n).name: zf.read(n).decode() for n in zf.namelist()}
    people = _tables(study["zip"])["participants"]
    flagged = int(people.loc[people["simulated"], "participant_id"].iloc[1])
    # Only this flag: the export's own flags (its table and the participants' column) go.
    files["quality_flags.csv"] = f"participant_id,flag\n{flagged},straight_lined\n"
    rows = list(csv.DictReader(io.StringIO(files["participants.csv"])))
    for row in rows:
        row["quality_flags"] = ""
    out = io.StringIO()
    writer = csv.DictWriter(out, fieldnames=list(rows[0]))
    writer.writeheader()
    writer.writerows(rows)
    files["participants.csv"] = out.getvalue()
    data = StudyExport.from_files(files)
    kept = analyse(data, Options(include_simulated=True))
    assert kept["n"]["analysed"] == N_PILOT
    dropped = analyse(data, Options(include_simulated=True, exclude_flags=("straight_lined",)))
    assert dropped["n"]["analysed"] == N_PILOT - 1
    (entry,) = [e for e in dropped["n"]["excluded"] if e["participant_id"] == flagged]
    assert entry["reasons"] == ["data-quality flag straight_lined"]


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda d: d / "missing", "does not exist"),
        (lambda d: (d / "empty").mkdir() or d / "empty", "missing participants.csv"),
        (lambda d: (d / "x.txt").write_text("hi") and d / "x.txt", "neither an export folder"),
    ],
)
def test_bad_input_gets_a_clear_error_and_writes_nothing(
    tmp_path: Path, make: Any, message: str
) -> None:
    source = make(tmp_path)
    done = _analyze(str(source), "--out", str(tmp_path / "out"))
    assert done.returncode == 2
    assert message in done.stderr
    assert not (tmp_path / "out").exists()


def test_unknown_participant_in_exclude_is_refused(study: dict[str, Any], tmp_path: Path) -> None:
    done = _analyze(str(study["zip"]), "--out", str(tmp_path / "o"), "--exclude", "99999:typo")
    assert done.returncode == 2
    assert "not in the study: [99999]" in done.stderr
