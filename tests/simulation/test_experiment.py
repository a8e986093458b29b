"""The RQ1 experiment: seeded, paired, and it reproduces the paper's quality ordering."""

from __future__ import annotations

import csv
import json
from dataclasses import replace

import numpy as np

from preflab.cli import main
from preflab.simulation import ExperimentConfig, run_experiment, run_user
from preflab.simulation.metrics import auc

SMALL = ExperimentConfig(
    dims=(3,), algorithms=("cmaes-ig", "cmaes"), users=2, iterations=4, particles=300,
    regret_points=200,
)  # fmt: skip


def test_same_seed_same_numbers_for_any_number_of_jobs():
    a = run_experiment(SMALL, jobs=1)
    b = run_experiment(SMALL, jobs=2)
    for ra, rb in zip(a, b, strict=True):
        assert (ra.algorithm, ra.dim, ra.user) == (rb.algorithm, rb.dim, rb.user)
        for name in ra.curves:
            np.testing.assert_array_equal(ra.curves[name], rb.curves[name])
    other = run_experiment(replace(SMALL, seed=1), jobs=1)
    assert not np.array_equal(a[0].curves["regret"], other[0].curves["regret"])


def test_every_algorithm_meets_the_same_user():
    # Paired design: omega* and the regret dataset depend on (seed, dim, user) only,
    # so the regret before any query (under the identical prior) is the same.
    r_ig = run_user(SMALL, "cmaes-ig", 3, 0)
    r_cma = run_user(SMALL, "cmaes", 3, 0)
    assert r_ig.curves["regret"][0] == r_cma.curves["regret"][0]
    assert (
        r_ig.curves["alignment_expected_cosine"][0] == r_cma.curves["alignment_expected_cosine"][0]
    )
    assert r_ig.curves["alignment_mean_cosine"][0] == 0.0
    assert len(SMALL.curve(r_ig, "alignment")) == SMALL.iterations + 1
    assert len(SMALL.curve(r_ig, "quality")) == SMALL.iterations


def test_quality_ordering_of_the_paper_holds_at_d16():
    # The paper's H2: CMA-ES-IG proposes better queries than CMA-ES, and Infogain's
    # queries have near-zero quality (orthogonal to the estimate). Reference protocol
    # (plain importance sampling), 8 users: the gaps are many standard errors wide.
    config = ExperimentConfig(
        dims=(16,), users=8, ess_threshold=0.0, generator_options={"infogain": {"search": "adam"}}
    )
    runs = run_experiment(config, jobs=2)

    def mean_auc(algorithm):
        return np.mean(
            [auc(r.curves["quality_cosine"], 30) for r in runs if r.algorithm == algorithm]
        )

    ig, cma, info = mean_auc("cmaes-ig"), mean_auc("cmaes"), mean_auc("infogain")
    assert ig > cma > info
    assert abs(info) < 0.05


def test_cli_writes_every_output(tmp_path):
    out = tmp_path / "sim"
    code = main(
        ["simulate", "--dims", "2", "3", "--users", "2", "--iterations", "3", "--particles", "200",
         "--regret-points", "100", "--algorithms", "cmaes-ig", "random", "--out", str(out)]
    )  # fmt: skip
    assert code == 0
    for name in ("summary.csv", "curves.csv", "runtime.csv", "table1.md", "quality.png",
                 "alignment.png"):  # fmt: skip
        assert (out / name).stat().st_size > 0
    with (out / "summary.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert set(rows[0]) == {"algorithm", "dim", "metric", "auc_mean", "auc_se", "n_users"}
    config = json.loads((out / "config.json").read_text())
    assert config["preset"] == "preflab" and config["belief_update"] == "full"
    assert len(rows) == 2 * 2 * 3  # algorithms x dims x metrics
    with (out / "curves.csv").open() as fh:
        curves = list(csv.DictReader(fh))
    assert len(curves) == 2 * 2 * 2 * 4  # algorithms x dims x users x (iterations + 1)
    assert "CMA-ES-IG" in (out / "table1.md").read_text()


def test_cli_rejects_unknown_algorithms(capsys):
    assert main(["simulate", "--algorithms", "bogus", "--out", "unused"]) == 2
    assert "unknown algorithm" in capsys.readouterr().err
