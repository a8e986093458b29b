"""Tables and plots of an experiment, with the paper's numbers beside ours."""

from __future__ import annotations

import csv
import json
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .experiment import METRICS, ExperimentConfig, UserRun, select
from .metrics import auc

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
                values = user_aucs(chosen, config, metric)
                se = values.std(ddof=1) / np.sqrt(len(values)) if len(values) > 1 else float("nan")
                rows.append(
                    SummaryRow(algorithm, dim, metric, float(values.mean()), float(se), len(values))
                )
    return rows


def user_aucs(runs: Sequence[UserRun], config: ExperimentConfig, metric: str) -> np.ndarray:
    """Each run's AUC of ``metric`` as ``config`` defines it, in the order of ``runs``."""
    return np.array([auc(config.curve(r, metric), config.iterations) for r in runs])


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


CURVE_COLUMNS = (
    "alignment_mean_cosine",
    "alignment_expected_cosine",
    "regret",
    "quality_cosine",
    "quality_reward",
    "step_size",
)


def curve_rows(run: UserRun) -> Iterator[list[object]]:
    """[iteration, every curve's value, shown items] per iteration; quality has no t = 0."""
    n = len(run.curves["regret"]) - 1
    for t in range(n + 1):
        row: list[object] = [t]
        for name in CURVE_COLUMNS:
            if name.startswith("quality"):
                row.append("" if t == 0 else f"{run.curves[name][t - 1]:.6f}")
            else:
                row.append(f"{run.curves[name][t]:.6f}")
        row.append("" if run.shown is None or t == 0 else " ".join(map(str, run.shown[t - 1])))
        yield row


def write_curves(runs: Sequence[UserRun], path: Path, domain: str | None = None) -> None:
    """Every recorded curve of every run, one row per (run, iteration)."""
    with path.open("a" if domain is not None and path.exists() else "w", newline="") as fh:
        w = csv.writer(fh)
        lead = ["domain"] if domain is not None else []
        if fh.tell() == 0:
            w.writerow([*lead, "algorithm", "dim", "user", "iteration", *CURVE_COLUMNS,
                        "shown_items"])  # fmt: skip
        for r in runs:
            for row in curve_rows(r):
                w.writerow([*([domain] if domain is not None else []), r.algorithm, r.dim,
                            r.user, *row])  # fmt: skip


@dataclass(frozen=True)
class RuntimeRow:
    algorithm: str
    dim: int
    ask_median_ms: float
    ask_p90_ms: float
    round_median_ms: float  # ask (with projection) + tell (generator and belief)


def runtime_rows(runs: Sequence[UserRun], config: ExperimentConfig) -> list[RuntimeRow]:
    rows = []
    for dim in config.dims:
        for algorithm in config.algorithms:
            chosen = select(runs, algorithm, dim)
            if chosen:
                ask = np.concatenate([r.ask_seconds for r in chosen]) * 1000.0
                total = np.concatenate([r.ask_seconds + r.tell_seconds for r in chosen]) * 1000.0
                rows.append(
                    RuntimeRow(
                        algorithm,
                        dim,
                        float(np.median(ask)),
                        float(np.percentile(ask, 90)),
                        float(np.median(total)),
                    )
                )
    return rows


def write_runtime(rows: Sequence[RuntimeRow], path: Path) -> None:
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["algorithm", "dim", "median_ms", "p90_ms", "round_median_ms"])
        for r in rows:
            w.writerow(
                [
                    r.algorithm,
                    r.dim,
                    f"{r.ask_median_ms:.3f}",
                    f"{r.ask_p90_ms:.3f}",
                    f"{r.round_median_ms:.3f}",
                ]
            )


def _cell(value: float, se: float, digits: int = 3) -> str:
    return f"{value:.{digits}f} ± {se:.{digits}f}"


def follows_reference_metrics(config: ExperimentConfig) -> bool:
    """Whether the tables use the reference code's metric definitions (comparable to the paper)."""
    return (
        config.alignment == "mean-cosine"
        and config.quality == "cosine"
        and not config.regret_from_prior
    )


def within_two_se(ours: SummaryRow, paper: tuple[float, float]) -> bool:
    """|ours - paper| <= 2 sqrt(se_ours^2 + se_paper^2), the paper's SE as printed (2 digits)."""
    return abs(ours.auc_mean - paper[0]) <= 2.0 * float(np.hypot(ours.auc_se, paper[1]))


def describe(config: ExperimentConfig, where: str | None = None) -> str:
    """One paragraph naming every setting the tables depend on (``where``: the queries' space)."""
    noise: str = config.user_noise
    if config.user_noise != "deterministic":
        noise += f" (rationality {config.user_rationality:g})"
    evidence = "top choice" if config.belief_update == "top-choice" else "full ranking"
    belief = (
        f"{config.particles} particles, rationality {config.rationality:g}, "
        + (
            f"resample-move below ESS {config.ess_threshold:g} n ({config.mh_steps} MH steps)"
            if config.ess_threshold > 0
            else "plain importance sampling"
        )
        + f", learning from the {evidence}"
    )
    where = where or (
        "queries in [-1, 1]^d, regret over 5,000 N(0, I) points per user"
        if config.domain is None
        else f"queries projected onto the {config.domain.features.shape[0]} items of "
        f"{config.domain.name}, regret over those items"
    )
    options = {a: o for a, o in config.generator_options.items() if o}
    return (
        f"Preset **{config.preset}**. {config.users} simulated users, {config.iterations} queries "
        f"of k = {config.k}, {where}; belief of {belief}; sigma {config.sigma:g}; user noise "
        f"{noise}; seed {config.seed}. Alignment = "
        + (
            "E_ω[cos(ω, ω*)] over the belief"
            if config.alignment == "expected-cosine"
            else "cos(E[ω], ω*)"
        )
        + "; quality = mean "
        + ("true reward ω*·x" if config.quality == "reward" else "cos(x, ω*)")
        + " of the shown items; regret curve "
        + ("from t = 0 (the prior)" if config.regret_from_prior else "from the first query")
        + (f"; generator options {options}" if options else "")
        + ". AUC mean ± standard error over users."
    )


def table1_markdown(
    rows: Sequence[SummaryRow],
    runtimes: Sequence[RuntimeRow],
    config: ExperimentConfig,
) -> str:
    dims = config.dims
    comparable = follows_reference_metrics(config)
    out = [
        "# Parameter-estimation task (the paper's RQ1)",
        "",
        describe(config),
        "",
        "'paper' is Dennler et al. (Table 2 and the appendix quality table). "
        + (
            "These tables use the reference code's metric definitions, so the paper's numbers "
            "compare: ✓ marks a cell within 2 standard errors of the paper's (the SE of the "
            "difference, sqrt(se_ours² + se_paper²), the paper's SE as printed; for quality, "
            "which the paper gives without SE, ours alone), ✗ one outside."
            if comparable
            else "These tables use PrefLab's metric definitions, which differ from the ones "
            "behind the paper's numbers; the paper's column is for orientation only."
        ),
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
                    r: SummaryRow | None = _lookup(rows, algorithm, d, metric)
                except StopIteration:
                    r = None
                paper = PAPER_AUC.get((algorithm, metric), {}).get(d)
                if metric == "quality":  # the paper gives no standard error for quality
                    paper_q = PAPER_QUALITY.get(algorithm, {}).get(d)
                    paper = None if paper_q is None else (paper_q, 0.0)
                mark = ""
                if comparable and r is not None and paper is not None:
                    mark = " ✓" if within_two_se(r, paper) else " ✗"
                cells.append("–" if r is None else _cell(r.auc_mean, r.auc_se) + mark)
                if metric == "quality":
                    cells.append("–" if paper is None else f"{paper[0]:.2f}")
                else:
                    cells.append("–" if paper is None else _cell(*paper))
            out.append(f"| {LABELS.get(algorithm, algorithm)} | " + " | ".join(cells) + " |")
        out.append("")
    out += [
        "## Query generation time (ms)",
        "",
        "Ours: proposing a query (median / 90th percentile) and a whole round (median: "
        "proposing, plus learning from the ranking, generator and belief). The paper's: "
        "mean per query (its Table 3).",
        "",
    ]
    out.append(
        "| algorithm | "
        + " | ".join(f"d = {d} query / p90 / round (ours) | d = {d} (paper)" for d in dims)
        + " |"
    )
    out.append("|---" * (1 + 2 * len(dims)) + "|")
    for algorithm in config.algorithms:
        cells = []
        for d in dims:
            match = [r for r in runtimes if r.algorithm == algorithm and r.dim == d]
            cells.append(
                f"{match[0].ask_median_ms:.2f} / {match[0].ask_p90_ms:.2f} / "
                f"{match[0].round_median_ms:.2f}"
                if match
                else "–"
            )
            paper_ms = PAPER_RUNTIME_MS.get(algorithm, {}).get(d)
            cells.append("–" if paper_ms is None else f"{paper_ms:g}")
        out.append(f"| {LABELS.get(algorithm, algorithm)} | " + " | ".join(cells) + " |")
    out.append("")
    return "\n".join(out)


COLOURS = {
    "cmaes-ig": "tab:orange",
    "cmaes": "tab:blue",
    "infogain": "tab:gray",
    "random": "tab:green",
}


def plot_panels(
    panels: Sequence[tuple[str, ExperimentConfig, Sequence[UserRun]]],
    metric: str,
    path: Path,
) -> None:
    """One panel per (title, config, runs): the mean curve of ``metric`` ± SE per algorithm."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(panels), figsize=(4 * len(panels), 3.4), squeeze=False)
    for ax, (title, config, runs) in zip(axes[0], panels, strict=True):
        for algorithm in config.algorithms:
            chosen = [r for r in runs if r.algorithm == algorithm]
            if not chosen:
                continue
            curves = np.stack([config.curve(r, metric) for r in chosen])
            start = config.iterations + 1 - curves.shape[1]  # curves without t = 0 start at 1
            x = np.arange(curves.shape[1]) + start
            mean = curves.mean(axis=0)
            se = curves.std(axis=0, ddof=1) / np.sqrt(len(chosen)) if len(chosen) > 1 else 0 * mean
            colour = COLOURS.get(algorithm)
            ax.plot(x, mean, label=LABELS.get(algorithm, algorithm), color=colour)
            ax.fill_between(x, mean - se, mean + se, alpha=0.25, color=colour)
        ax.set_title(title)
        ax.set_xlabel("iteration")
        ax.grid(alpha=0.3)
    first = panels[0][1]
    label = {
        "alignment": f"alignment ({first.alignment})",
        "quality": f"quality ({first.quality})",
        "regret": "regret",
    }[metric]
    axes[0][0].set_ylabel(label)
    axes[0][-1].legend(loc="best", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_curves(runs: Sequence[UserRun], config: ExperimentConfig, metric: str, path: Path) -> None:
    panels = [(f"d = {d}", config, [r for r in runs if r.dim == d]) for d in config.dims]
    plot_panels(panels, metric, path)


def write_config(config: ExperimentConfig, path: Path) -> None:
    path.write_text(json.dumps(config.to_dict(), indent=2) + "\n")


def write_report(runs: Sequence[UserRun], config: ExperimentConfig, out: Path) -> list[SummaryRow]:
    out.mkdir(parents=True, exist_ok=True)
    rows = summarise(runs, config)
    runtimes = runtime_rows(runs, config)
    write_summary(rows, out / "summary.csv")
    write_curves(runs, out / "curves.csv")
    write_runtime(runtimes, out / "runtime.csv")
    (out / "table1.md").write_text(table1_markdown(rows, runtimes, config))
    write_config(config, out / "config.json")
    plot_curves(runs, config, "quality", out / "quality.png")
    plot_curves(runs, config, "alignment", out / "alignment.png")
    return rows
