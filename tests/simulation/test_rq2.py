"""--domain and --rq2: the RQ1 protocol on a domain's items and the paper's RQ2 tables."""

from __future__ import annotations

import csv

import numpy as np

from preflab.cli import main
from preflab.domains.files import write_domain_file
from preflab.domains.synthetic import synthetic_domain
from preflab.simulation import ExperimentConfig, run_user
from preflab.simulation.experiment import ItemSet

SMALL = ["--users", "3", "--iterations", "4", "--particles", "200",
         "--algorithms", "cmaes-ig", "cmaes", "infogain", "--infogain-search", "reference",
         "--jobs", "1"]  # fmt: skip


def _domain_files(tmp_path):
    paths = []
    for name, dim in (("alpha", 3), ("beta", 2)):
        domain = synthetic_domain(dim, n_items=60, seed=dim, name=name)
        paths.append(write_domain_file(domain, tmp_path / "domains" / f"{name}.npz"))
    return paths


def test_queries_are_projected_onto_the_domain_and_regret_is_over_its_items():
    domain = synthetic_domain(3, n_items=40, seed=1)
    items = ItemSet(domain.name, domain.features, domain.fingerprint)
    config = ExperimentConfig(dims=(3,), algorithms=("cmaes-ig",), users=1, iterations=6,
                              particles=200, domain=items)  # fmt: skip
    run = run_user(config, "cmaes-ig", 3, 0)
    assert run.shown is not None and run.shown.shape == (6, 4)
    assert run.shown.min() >= 0 and run.shown.max() < 40
    # Quality is measured on the shown items; regret never below 0 over the items.
    assert np.all(run.curves["regret"] >= 0)
    assert len({frozenset(s) for s in run.shown.tolist()}) == 6  # no set shown twice


def test_domain_dimension_must_match(tmp_path, capsys):
    alpha, _ = _domain_files(tmp_path)
    assert main(["simulate", "--domain", str(alpha), "--dims", "4", *SMALL,
                 "--out", str(tmp_path / "x")]) == 2  # fmt: skip
    assert "3-dimensional" in capsys.readouterr().err
    assert main(["simulate", "--domain", "nowhere", "--domains-dir", str(tmp_path),
                 *SMALL, "--out", str(tmp_path / "x")]) == 2  # fmt: skip
    assert "unknown domain 'nowhere'" in capsys.readouterr().err


def test_rq2_writes_the_papers_tables_for_every_domain(tmp_path):
    _domain_files(tmp_path)
    out = tmp_path / "rq2"
    code = main(["simulate", "--rq2", "--rq2-domains", "alpha", "beta", "--domains-dir",
                 str(tmp_path / "domains"), *SMALL, "--out", str(out)])  # fmt: skip
    assert code == 0
    text = (out / "rq2.md").read_text()
    for part in ("## alpha", "## beta", "H3, non-inferiority at margin 0.03", "H4, quality"):
        assert part in text
    with (out / "tests.csv").open() as fh:
        tests = list(csv.DictReader(fh))
    # Per domain: 2 metrics x 2 baselines non-inferiority tests, 3 quality t-tests.
    assert len(tests) == 2 * 7
    assert {t["metric"] for t in tests} == {"alignment", "regret", "quality"}
    assert all(0.0 <= float(t["p"]) <= 1.0 for t in tests)
    with (out / "summary.csv").open() as fh:
        assert len(list(csv.DictReader(fh))) == 2 * 3 * 3
    assert (out / "quality.png").stat().st_size > 0
    with (out / "curves.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert {r["domain"] for r in rows} == {"alpha", "beta"}
    assert len(rows) == 2 * 3 * 3 * 5  # domains x algorithms x users x (iterations + 1)
