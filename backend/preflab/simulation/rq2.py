"""The paper's RQ2: the RQ1 protocol on robot domains, its tables beside the paper's.

On each domain the queries are projected onto the domain's items and regret
is measured over them. H3: CMA-ES-IG's AUC alignment and AUC regret are no
worse than each baseline's by more than 0.03 (paired one-sided
non-inferiority tests); H4: CMA-ES-IG's AUC quality is higher than each
baseline's (paired two-sided t-tests). See stats.py for the tests.
"""

from __future__ import annotations

import csv
import json
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .experiment import METRICS, ExperimentConfig, UserRun, run_experiment, select
from .report import LABELS, describe, plot_panels, summarise, user_aucs, write_curves
from .stats import Comparison, non_inferiority_test, paired_t_test

RQ2_DOMAINS = ("lunar-lander", "driving", "robot-face", "robot-voice")
MARGIN = 0.03
ALPHA = 0.05
TITLES = {
    "lunar-lander": "Lunar Lander",
    "driving": "Driving",
    "robot-face": "Robot Face Design",
    "robot-voice": "Robot Voice Design",
    "jaco-handover": "JACO handover",
    "blossom-gesture": "Blossom gesture",
}
# Dennler et al., Table 4 (accuracy across simulated robot tasks): AUC mean and SE.
PAPER_RQ2_AUC: dict[str, dict[tuple[str, str], tuple[float, float]]] = {
    "lunar-lander": {
        ("cmaes-ig", "alignment"): (0.921, 0.004),
        ("cmaes", "alignment"): (0.903, 0.006),
        ("infogain", "alignment"): (0.933, 0.003),
        ("cmaes-ig", "regret"): (0.023, 0.003),
        ("cmaes", "regret"): (0.037, 0.005),
        ("infogain", "regret"): (0.019, 0.002),
    },
    "driving": {
        ("cmaes-ig", "alignment"): (0.933, 0.003),
        ("cmaes", "alignment"): (0.928, 0.003),
        ("infogain", "alignment"): (0.948, 0.001),
        ("cmaes-ig", "regret"): (0.028, 0.004),
        ("cmaes", "regret"): (0.032, 0.004),
        ("infogain", "regret"): (0.016, 0.002),
    },
    "robot-face": {
        ("cmaes-ig", "alignment"): (0.946, 0.004),
        ("cmaes", "alignment"): (0.943, 0.002),
        ("infogain", "alignment"): (0.960, 0.000),
        ("cmaes-ig", "regret"): (0.015, 0.005),
        ("cmaes", "regret"): (0.016, 0.004),
        ("infogain", "regret"): (0.005, 0.001),
    },
    "robot-voice": {
        ("cmaes-ig", "alignment"): (0.801, 0.015),
        ("cmaes", "alignment"): (0.815, 0.015),
        ("infogain", "alignment"): (0.852, 0.014),
        ("cmaes-ig", "regret"): (0.082, 0.026),
        ("cmaes", "regret"): (0.033, 0.006),
        ("infogain", "regret"): (0.017, 0.004),
    },
}
# The appendix's quality means (no errors given).
PAPER_RQ2_QUALITY: dict[str, dict[str, float]] = {
    "lunar-lander": {"cmaes-ig": 0.63, "cmaes": 0.55, "infogain": 0.01},
    "driving": {"cmaes-ig": 0.66, "cmaes": 0.58, "infogain": 0.01},
    "robot-face": {"cmaes-ig": 0.47, "cmaes": 0.38, "infogain": 0.00},
    "robot-voice": {"cmaes-ig": 0.63, "cmaes": 0.54, "infogain": 0.01},
}
# The appendix's tests: (first, second, metric) -> (diff or t, p as printed, Cohen's d).
# For alignment and regret the first number is the difference of means, for quality t.
PAPER_RQ2_TESTS: dict[str, dict[tuple[str, str, str], tuple[float, str, float]]] = {
    "lunar-lander": {
        ("cmaes-ig", "cmaes", "alignment"): (0.018, "<.001", 0.37),
        ("cmaes-ig", "infogain", "alignment"): (-0.012, "<.001", -0.35),
        ("cmaes-ig", "cmaes", "regret"): (-0.014, ".002", -0.35),
        ("cmaes-ig", "infogain", "regret"): (0.004, "<.001", 0.16),
        ("cmaes-ig", "cmaes", "quality"): (4.42, "<.001", 0.62),
        ("cmaes-ig", "infogain", "quality"): (50.54, "<.001", 7.15),
        ("cmaes", "infogain", "quality"): (39.86, "<.001", 5.64),
    },
    "driving": {
        ("cmaes-ig", "cmaes", "alignment"): (0.005, "<.001", 0.18),
        ("cmaes-ig", "infogain", "alignment"): (-0.016, "<.001", -0.74),
        ("cmaes-ig", "cmaes", "regret"): (-0.004, "<.001", -0.10),
        ("cmaes-ig", "infogain", "regret"): (0.012, "<.001", 0.37),
        ("cmaes-ig", "cmaes", "quality"): (4.15, "<.001", 0.59),
        ("cmaes-ig", "infogain", "quality"): (46.16, "<.001", 6.53),
        ("cmaes", "infogain", "quality"): (42.56, "<.001", 6.02),
    },
    "robot-face": {
        ("cmaes-ig", "cmaes", "alignment"): (-0.003, "<.001", 0.198),
        ("cmaes-ig", "infogain", "alignment"): (-0.0135, "<.001", -1.36),
        ("cmaes-ig", "cmaes", "regret"): (-0.002, "<.001", -0.04),
        ("cmaes-ig", "infogain", "regret"): (0.010, "<.001", 0.28),
        ("cmaes-ig", "cmaes", "quality"): (2.37, ".019", 0.33),
        ("cmaes-ig", "infogain", "quality"): (20.47, "<.001", 2.90),
        ("cmaes", "infogain", "quality"): (12.80, "<.001", 1.81),
    },
    "robot-voice": {
        ("cmaes-ig", "cmaes", "alignment"): (0.012, "<.001", 0.31),
        ("cmaes-ig", "infogain", "alignment"): (-0.015, "<.001", -0.63),
        ("cmaes-ig", "cmaes", "regret"): (-0.002, "<.001", -0.08),
        ("cmaes-ig", "infogain", "regret"): (0.014, "<.001", 0.55),
        ("cmaes-ig", "cmaes", "quality"): (4.49, "<.001", 0.64),
        ("cmaes-ig", "infogain", "quality"): (42.51, "<.001", 6.01),
        ("cmaes", "infogain", "quality"): (39.14, "<.001", 5.54),
    },
}

Progress = Callable[[Iterator[UserRun], int], Iterator[UserRun]]


def domain_tests(runs: Sequence[UserRun], config: ExperimentConfig) -> list[Comparison]:
    """H3's non-inferiority tests and H4's t-tests on one domain's runs."""
    dim = config.dims[0]
    present = [a for a in config.algorithms if select(runs, a, dim)]

    def aucs(algorithm: str, metric: str) -> np.ndarray:
        chosen = sorted(select(runs, algorithm, dim), key=lambda r: r.user)
        return user_aucs(chosen, config, metric)

    tests: list[Comparison] = []
    if "cmaes-ig" not in present:
        return tests
    baselines = [a for a in present if a != "cmaes-ig"]
    for metric in ("alignment", "regret"):
        for base in baselines:
            tests.append(
                non_inferiority_test(
                    aucs("cmaes-ig", metric),
                    aucs(base, metric),
                    margin=MARGIN,
                    higher_is_better=metric == "alignment",
                    first="cmaes-ig",
                    second=base,
                    metric=metric,
                )
            )
    pairs = [("cmaes-ig", b) for b in baselines]
    pairs += [(a, b) for i, a in enumerate(baselines) for b in baselines[i + 1 :]]
    for first, second in pairs:
        tests.append(
            paired_t_test(
                aucs(first, "quality"),
                aucs(second, "quality"),
                first=first,
                second=second,
                metric="quality",
            )
        )
    return tests


def hypotheses(tests: Sequence[Comparison]) -> dict[str, bool | None]:
    """H3: every non-inferiority test rejects at ALPHA; H4: CMA-ES-IG beats each baseline."""
    h3 = [c for c in tests if c.metric in ("alignment", "regret")]
    h4 = [c for c in tests if c.metric == "quality" and c.first == "cmaes-ig"]
    return {
        "H3": all(c.p < ALPHA for c in h3) if h3 else None,
        "H4": all(c.p < ALPHA and c.diff > 0 for c in h4) if h4 else None,
    }


def _p(p: float) -> str:
    return "<.001" if p < 0.001 else f"{p:.3f}".lstrip("0")


def _label(algorithm: str) -> str:
    return LABELS.get(algorithm, algorithm)


def domain_markdown(name: str, runs: Sequence[UserRun], config: ExperimentConfig) -> list[str]:
    rows = summarise(runs, config)
    tests = domain_tests(runs, config)
    verdict = hypotheses(tests)
    paper_auc = PAPER_RQ2_AUC.get(name, {})
    paper_tests = PAPER_RQ2_TESTS.get(name, {})
    title = TITLES.get(name, name)
    assert config.domain is not None
    out = [
        f"## {title} (`{name}`, {config.domain.features.shape[0]} items, d = {config.dims[0]})",
        "",
        "| algorithm | alignment (ours) | alignment (paper) | regret (ours) | regret (paper) "
        "| quality (ours) | quality (paper) |",
        "|---|---|---|---|---|---|---|",
    ]
    for algorithm in config.algorithms:
        cells = []
        for metric in METRICS:
            match = [r for r in rows if (r.algorithm, r.metric) == (algorithm, metric)]
            cells.append(f"{match[0].auc_mean:.3f} ± {match[0].auc_se:.3f}" if match else "–")
            if metric == "quality":
                q = PAPER_RQ2_QUALITY.get(name, {}).get(algorithm)
                cells.append("–" if q is None else f"{q:.2f}")
            else:
                ref = paper_auc.get((algorithm, metric))
                cells.append("–" if ref is None else f"{ref[0]:.3f} ± {ref[1]:.3f}")
        out.append(f"| {_label(algorithm)} | " + " | ".join(cells) + " |")
    out += [
        "",
        f"H3, non-inferiority at margin {MARGIN:g} (one-sided, paired; small p: no worse):",
        "",
        "| metric | Alg. 1 | Alg. 2 | diff | t | p | d | d_z | paper diff / p / d |",
        "|---|---|---|---:|---:|---:|---:|---:|---|",
    ]
    for c in tests:
        if c.metric == "quality":
            continue
        printed = paper_tests.get((c.first, c.second, c.metric))
        paper = "–" if printed is None else f"{printed[0]:.3f} / {printed[1]} / {printed[2]:.2f}"
        out.append(
            f"| {c.metric} | {_label(c.first)} | {_label(c.second)} | {c.diff:+.4f} | "
            f"{c.t:.2f} | {_p(c.p)} | {c.cohen_d:.2f} | {c.d_z:.2f} | {paper} |"
        )
    out += [
        "",
        "H4, quality (two-sided paired t-tests):",
        "",
        "| Alg. 1 | Alg. 2 | diff | t | p | d | d_z | paper t / p / d |",
        "|---|---|---:|---:|---:|---:|---:|---|",
    ]
    for c in tests:
        if c.metric != "quality":
            continue
        printed = paper_tests.get((c.first, c.second, c.metric))
        paper = "–" if printed is None else f"{printed[0]:.2f} / {printed[1]} / {printed[2]:.2f}"
        out.append(
            f"| {_label(c.first)} | {_label(c.second)} | {c.diff:+.4f} | {c.t:.2f} | "
            f"{_p(c.p)} | {c.cohen_d:.2f} | {c.d_z:.2f} | {paper} |"
        )

    def word(v: bool | None) -> str:
        return "not tested" if v is None else ("supported" if v else "not supported")

    out += ["", f"**H3 {word(verdict['H3'])}, H4 {word(verdict['H4'])}** (α = {ALPHA}).", ""]
    return out


def run_rq2(
    configs: Sequence[ExperimentConfig],
    out: Path,
    *,
    jobs: int = 1,
    cluster: str | None = None,
    progress: Progress | None = None,
) -> dict[str, list[UserRun]]:
    """Run every domain's experiment and write rq2.md, summary.csv, tests.csv, curves.csv,
    config.json and quality.png to ``out``."""
    results: dict[str, list[UserRun]] = {}
    for config in configs:
        if config.domain is None:
            raise ValueError("every RQ2 configuration needs a domain")
        results[config.domain.name] = run_experiment(
            config, jobs=jobs, cluster=cluster, progress=progress
        )
    write_rq2(results, configs, out)
    return results


def write_rq2(
    results: dict[str, list[UserRun]], configs: Sequence[ExperimentConfig], out: Path
) -> None:
    out.mkdir(parents=True, exist_ok=True)
    by_name = {c.domain.name: c for c in configs if c.domain is not None}
    first = configs[0]
    md = [
        "# Simulated robot domains (the paper's RQ2)",
        "",
        describe(first, "queries projected onto each domain's items, regret over those items"),
        "",
        "'paper' is Dennler et al. (Table 4 and the appendix's RQ2 tables). d is Cohen's d "
        "with the pooled SD, d_z the mean paired difference over its SD; the paper does not "
        "say which it reports.",
        "",
    ]
    summary_rows: list[list[Any]] = []
    test_rows: list[list[Any]] = []
    for name, runs in results.items():
        config = by_name[name]
        md += domain_markdown(name, runs, config)
        for r in summarise(runs, config):
            summary_rows.append(
                [name, r.algorithm, r.dim, r.metric, f"{r.auc_mean:.6f}", f"{r.auc_se:.6f}",
                 r.n_users]
            )  # fmt: skip
        for c in domain_tests(runs, config):
            test_rows.append(
                [name, c.metric, c.first, c.second, c.test, f"{c.diff:.6f}", f"{c.t:.4f}",
                 f"{c.p:.6g}", f"{c.cohen_d:.4f}", f"{c.d_z:.4f}", c.n]
            )  # fmt: skip
    (out / "rq2.md").write_text("\n".join(md))
    with (out / "summary.csv").open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["domain", "algorithm", "dim", "metric", "auc_mean", "auc_se", "n_users"])
        w.writerows(summary_rows)
    with (out / "tests.csv").open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["domain", "metric", "first", "second", "test", "diff", "t", "p", "cohen_d",
                    "d_z", "n"])  # fmt: skip
        w.writerows(test_rows)
    curves = out / "curves.csv"
    curves.unlink(missing_ok=True)
    for name, runs in results.items():
        write_curves(runs, curves, domain=name)
    (out / "config.json").write_text(json.dumps([c.to_dict() for c in configs], indent=2) + "\n")
    panels = [(TITLES.get(n, n), by_name[n], runs) for n, runs in results.items()]
    plot_panels(panels, "quality", out / "quality.png")
