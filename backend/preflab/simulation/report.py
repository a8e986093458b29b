"""Tables and plots of an experiment, with the paper's numbers beside ours."""

from __future__ import annotations

import csv
import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .experiment import ExperimentConfig, UserRun, select
from .metrics import auc

METRICS = ("alignment", "regret", "quality")
LABELS = {"cmaes-ig": "CMA-ES-IG", "cmaes": "CMA-ES", "infogain": "Infogain", "random": "Random"}

# Dennler et al., Table 2 ("Marginal means for accuracy metrics in the parameter
# estimation task"): AUC mean and standard error over 100 users, by d.
PAPER_AUC: dict[tuple[str, str], dict[int, tuple[float, float]]] = {
    ("cmaes-ig", "alignment"): {
        4: (0.882, 0.01),
        8: (0.810, 0.01),
        16: (0.718, 0.01),
        32: (0.517, 0.01),
    },
    ("cmaes", "alignment"): {
        4: (0.908, 0.01),
        8: (0.847, 0.01),
        16: (0.692, 0.01),
        32: (0.457, 0.01),
    },
    ("infogain", "alignment"): {
        4: (0.928, 0.00),
        8: (0.849, 0.01),
        16: (0.606, 0.01),
        32: (0.374, 0.02),
    },
    ("cmaes-ig", "regret"): {
        4: (0.265, 0.05),
        8: (0.492, 0.04),
        16: (0.759, 0.08),
        32: (1.453, 0.11),
    },
    ("cmaes", "regret"): {4: (0.157, 0.03), 8: (0.413, 0.04), 16: (0.995, 0.07), 32: (1.876, 0.08)},
    ("infogain", "regret"): {
        4: (0.116, 0.01),
        8: (0.332, 0.04),
        16: (1.243, 0.10),
        32: (2.115, 0.11),
    },
}
# Appendix table "Quality results across dimensions": AUC means (no errors given).
PAPER_QUALITY: dict[str, dict[int, float]] = {
    "cmaes-ig": {4: 0.82, 8: 0.73, 16: 0.67, 32: 0.53},
    "cmaes": {4: 0.74, 8: 0.69, 16: 0.60, 32: 0.45},
    "infogain": {4: 0.00, 8: 0.00, 16: 0.00, 32: 0.00},
}
# Table 3 ("Mean runtime ... for query generation methods"), milliseconds per query.
PAPER_RUNTIME_MS: dict[str, dict[int, float]] = {
    "cmaes-ig": {4: 4.1, 8: 3.9, 16: 4.4, 32: 5.3},
    "cmaes": {4: 0.1, 8: 0.1, 16: 0.1, 32: 0.2},
    "infogain": {4: 418.0, 8: 805.0, 16: 2287.0, 32: 6256.0},
}


@dataclass(frozen=True)
class SummaryRow:
    algorithm: str
    dim: int
    metric: str
    auc_mean: float
    auc_se: float
    n_users: int


def summarise(runs: Sequence[UserRun], config: ExperimentConfig) -> list[SummaryRow]:
    rows = []
    for dim in config.dims:
        for algorithm in config.algorithms:
            chosen = select(runs, algorithm, dim)
            if not chosen:
                continue
            for metric in METRICS:
                values = np.array([auc(getattr(r, metric), config.iterations) for r in chosen])
                se = values.std(ddof=1) / np.sqrt(len(values)) if len(values) > 1 else float("nan")
                rows.append(
                    SummaryRow(algorithm, dim, metric, float(values.mean()), float(se), len(values))
                )
    return rows


def _lookup(rows: Sequence[SummaryRow], algorithm: str, dim: int, metric: str) -> SummaryRow:
    return next(r for r in rows if (r.algorithm, r.dim, r.metric) == (algorithm, dim, metric))


def write_summary(rows: Sequence[SummaryRow], path: Path) -> None:
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["algorithm", "dim", "metric", "auc_mean", "auc_se", "n_users"])
        for r in rows:
            w.writerow(
                [r.algorithm, r.dim, r.metric, f"{r.auc_mean:.6f}", f"{r.auc_se:.6f}", r.n_users]
            )


def write_curves(runs: Sequence[UserRun], path: Path) -> None:
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["algorithm", "dim", "user", "iteration", "alignment", "regret", "quality"])
        for r in runs:
            for t in range(len(r.alignment)):
                q = "" if t == 0 else f"{r.quality[t - 1]:.6f}"
                w.writerow(
                    [
                        r.algorithm,
                        r.dim,
                        r.user,
                        t,
                        f"{r.alignment[t]:.6f}",
                        f"{r.regret[t]:.6f}",
                        q,
                    ]
                )


def runtime_rows(
    runs: Sequence[UserRun], config: ExperimentConfig
) -> list[tuple[str, int, float, float]]:
    rows = []
    for dim in config.dims:
        for algorithm in config.algorithms:
            chosen = select(runs, algorithm, dim)
            if chosen:
                ms = np.concatenate([r.ask_seconds for r in chosen]) * 1000.0
                rows.append((algorithm, dim, float(np.median(ms)), float(np.percentile(ms, 90))))
    return rows


def write_runtime(rows: Sequence[tuple[str, int, float, float]], path: Path) -> None:
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["algorithm", "dim", "median_ms", "p90_ms"])
        for a, d, med, p90 in rows:
            w.writerow([a, d, f"{med:.3f}", f"{p90:.3f}"])


def _cell(value: float, se: float, digits: int = 3) -> str:
    return f"{value:.{digits}f} ± {se:.{digits}f}"


def table1_markdown(
    rows: Sequence[SummaryRow],
    runtimes: Sequence[tuple[str, int, float, float]],
    config: ExperimentConfig,
) -> str:
    dims = config.dims
    out = [
        "# Parameter-estimation task (the paper's RQ1)",
        "",
        f"{config.users} simulated users, {config.iterations} queries of k = {config.k}, "
        f"belief of {config.particles} particles (rationality {config.rationality:g}, "
        f"resample-move below ESS {config.ess_threshold:g} n), sigma {config.sigma:g}, "
        f"user noise: {config.user_noise}"
        + (
            f" (rationality {config.user_rationality:g})"
            if config.user_noise != "deterministic"
            else ""
        )
        + f", seed {config.seed}. AUC mean ± standard error over users; "
        "'paper' is Dennler et al. (Table 2 and the appendix quality table).",
        "",
    ]
    for metric, arrow in (("alignment", "↑"), ("regret", "↓"), ("quality", "↑")):
        out.append(f"## AUC {metric} ({arrow})")
        out.append("")
        header = (
            "| algorithm | " + " | ".join(f"d = {d} (ours) | d = {d} (paper)" for d in dims) + " |"
        )
        out += [header, "|---" * (1 + 2 * len(dims)) + "|"]
        for algorithm in config.algorithms:
            cells = []
            for d in dims:
                try:
                    r = _lookup(rows, algorithm, d, metric)
                    cells.append(_cell(r.auc_mean, r.auc_se))
                except StopIteration:
                    cells.append("–")
                if metric == "quality":
                    paper_q = PAPER_QUALITY.get(algorithm, {}).get(d)
                    cells.append("–" if paper_q is None else f"{paper_q:.2f}")
                else:
                    paper = PAPER_AUC.get((algorithm, metric), {}).get(d)
                    cells.append("–" if paper is None else _cell(*paper))
            out.append(f"| {LABELS.get(algorithm, algorithm)} | " + " | ".join(cells) + " |")
        out.append("")
    out += ["## Query generation time (ms per query)", ""]
    out.append(
        "| algorithm | "
        + " | ".join(f"d = {d} median / p90 (ours) | d = {d} (paper, mean)" for d in dims)
        + " |"
    )
    out.append("|---" * (1 + 2 * len(dims)) + "|")
    for algorithm in config.algorithms:
        cells = []
        for d in dims:
            match = [r for r in runtimes if r[0] == algorithm and r[1] == d]
            cells.append(f"{match[0][2]:.2f} / {match[0][3]:.2f}" if match else "–")
            paper_ms = PAPER_RUNTIME_MS.get(algorithm, {}).get(d)
            cells.append("–" if paper_ms is None else f"{paper_ms:g}")
        out.append(f"| {LABELS.get(algorithm, algorithm)} | " + " | ".join(cells) + " |")
    out.append("")
    return "\n".join(out)


def plot_curves(runs: Sequence[UserRun], config: ExperimentConfig, metric: str, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(
        1, len(config.dims), figsize=(4 * len(config.dims), 3.4), squeeze=False
    )
    colours = {
        "cmaes-ig": "tab:orange",
        "cmaes": "tab:blue",
        "infogain": "tab:gray",
        "random": "tab:green",
    }
    for ax, dim in zip(axes[0], config.dims, strict=True):
        for algorithm in config.algorithms:
            chosen = select(runs, algorithm, dim)
            if not chosen:
                continue
            curves = np.stack([getattr(r, metric) for r in chosen])
            x = np.arange(curves.shape[1]) + (1 if metric == "quality" else 0)
            mean = curves.mean(axis=0)
            se = curves.std(axis=0, ddof=1) / np.sqrt(len(chosen)) if len(chosen) > 1 else 0 * mean
            colour = colours.get(algorithm)
            ax.plot(x, mean, label=LABELS.get(algorithm, algorithm), color=colour)
            ax.fill_between(x, mean - se, mean + se, alpha=0.25, color=colour)
        ax.set_title(f"d = {dim}")
        ax.set_xlabel("iteration")
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel(metric)
    axes[0][-1].legend(loc="best", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def write_report(runs: Sequence[UserRun], config: ExperimentConfig, out: Path) -> list[SummaryRow]:
    out.mkdir(parents=True, exist_ok=True)
    rows = summarise(runs, config)
    runtimes = runtime_rows(runs, config)
    write_summary(rows, out / "summary.csv")
    write_curves(runs, out / "curves.csv")
    write_runtime(runtimes, out / "runtime.csv")
    (out / "table1.md").write_text(table1_markdown(rows, runtimes, config))
    (out / "config.json").write_text(json.dumps(config.to_dict(), indent=2) + "\n")
    plot_curves(runs, config, "quality", out / "quality.png")
    plot_curves(runs, config, "alignment", out / "alignment.png")
    return rows
