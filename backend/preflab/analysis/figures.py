"""The analysis figures, drawn from ``analysis.json`` and the per-participant values.

Each figure is written as PNG (for documents) and SVG (for the HTML report,
which inlines it). Colours follow the algorithm's position in the protocol.
"""

from __future__ import annotations

import itertools
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

from preflab.analysis.analyze import POOLED, RANK, Scores
from preflab.simulation.report import LABELS

COLORS = ("#1b6ca8", "#d1495b", "#66a182", "#edae49", "#6c4f77")


def label(algorithm: str) -> str:
    return LABELS.get(algorithm, algorithm)


def _unit_title(unit: str) -> str:
    return "pooled over blocks" if unit == POOLED else f"block {unit}"


def _paired_panel(
    ax: Any,
    scores: Scores,
    measure: str,
    unit: str,
    algorithms: list[str],
    *,
    box: bool,
    rng: np.random.Generator,
) -> None:
    """Each algorithm's values (box or mean bar), every participant's points joined by lines."""
    present = [a for a in algorithms if (measure, unit, a) in scores]
    columns = [scores[(measure, unit, a)] for a in present]
    pids = sorted(set().union(*columns)) if columns else []
    jitter = {pid: rng.uniform(-0.12, 0.12) for pid in pids}
    for pid in pids:
        xs = [i + jitter[pid] for i, c in enumerate(columns) if pid in c]
        ys = [c[pid] for c in columns if pid in c]
        ax.plot(xs, ys, color="0.75", linewidth=0.7, zorder=1)
    for i, (a, c) in enumerate(zip(present, columns, strict=True)):
        values = np.array(list(c.values()), dtype=np.float64)
        color = COLORS[algorithms.index(a) % len(COLORS)]
        if box and values.size:
            ax.boxplot(
                values,
                positions=[i],
                widths=0.5,
                showfliers=False,
                patch_artist=True,
                boxprops={"facecolor": color, "alpha": 0.25, "edgecolor": color},
                medianprops={"color": color, "linewidth": 2},
                whiskerprops={"color": color},
                capprops={"color": color},
                zorder=2,
            )
        elif values.size:
            se = values.std(ddof=1) / np.sqrt(values.size) if values.size > 1 else 0.0
            ax.bar(i, values.mean(), width=0.55, color=color, alpha=0.3, zorder=0)
            ax.errorbar(i, values.mean(), yerr=se, color=color, capsize=4, linewidth=1.5)
        ax.scatter(
            [i + jitter[p] for p in c],
            list(c.values()),
            s=14,
            color=color,
            zorder=3,
            edgecolors="white",
            linewidths=0.4,
        )
    ax.set_xticks(range(len(present)), [label(a) for a in present])
    ax.set_xlim(-0.6, len(present) - 0.4)
    ax.grid(axis="y", color="0.92")
    ax.set_axisbelow(True)


def scales_figure(analysis: dict[str, Any], scores: Scores) -> Figure | None:
    scales = list(analysis["scales"])
    if not scales or not analysis["n"]["analysed"]:
        return None
    units = analysis["design"]["units"]
    scale = analysis["design"]["scale"]
    fig, axes = plt.subplots(
        len(scales), len(units), figsize=(3.6 * len(units), 3.2 * len(scales)), squeeze=False
    )
    rng = np.random.default_rng(0)
    for r, name in enumerate(scales):
        for c, unit in enumerate(units):
            ax = axes[r][c]
            algorithms = _unit_algorithms(analysis, unit)
            _paired_panel(ax, scores, name, unit, algorithms, box=True, rng=rng)
            ax.set_ylim(scale["min"] - 0.3, scale["max"] + 0.3)
            ax.set_title(f"{name}, {_unit_title(unit)}", fontsize=10)
            if c == 0:
                ax.set_ylabel(f"{name} (mean of items)")
    fig.suptitle("Scale scores by algorithm (lines join one participant's scores)", fontsize=11)
    fig.tight_layout()
    return fig


def rank_figure(analysis: dict[str, Any], scores: Scores) -> Figure | None:
    if analysis["block_rank"] is None or not analysis["n"]["analysed"]:
        return None
    units = analysis["design"]["units"]
    fig, axes = plt.subplots(1, len(units), figsize=(3.6 * len(units), 3.2), squeeze=False)
    rng = np.random.default_rng(1)
    top = max(len(b["algorithms"]) for b in analysis["design"]["blocks"]) - 1
    for c, unit in enumerate(units):
        ax = axes[0][c]
        _paired_panel(ax, scores, RANK, unit, _unit_algorithms(analysis, unit), box=False, rng=rng)
        ax.set_ylim(-0.2, top + 0.2)
        ax.set_yticks(range(top + 1))
        ax.set_title(f"Block rank, {_unit_title(unit)}", fontsize=10)
        if c == 0:
            ax.set_ylabel("rank (0 = lowest), mean ± SE")
    fig.tight_layout()
    return fig


def curves_figure(analysis: dict[str, Any]) -> Figure | None:
    curves = analysis.get("curves")
    if not curves or not curves["by_algorithm"]:
        return None
    panels = [
        ("quality", "query quality vs final estimate", "mean cos(x, w_T)"),
        ("convergence", "estimate vs final estimate", "cos(w_t, w_T)"),
    ]
    if curves["n_with_hidden_reward"]:
        panels += [
            ("quality_true", "query quality vs hidden reward", "mean cos(x, ω*)"),
            ("alignment", "alignment with hidden reward", "cos(w_t, ω*)"),
        ]
    fig, axes = plt.subplots(1, len(panels), figsize=(3.8 * len(panels), 3.2), squeeze=False)
    algorithms = analysis["design"]["algorithms"]
    for ax, (key, title, ylabel) in zip(axes[0], panels, strict=True):
        for alg, series in curves["by_algorithm"].items():
            points = series.get(key, [])
            if not points:
                continue
            t = np.array([p["iteration"] for p in points])
            m = np.array([p["mean"] for p in points])
            se = np.array([p["se"] if p["se"] is not None else 0.0 for p in points])
            color = COLORS[algorithms.index(alg) % len(COLORS)]
            ax.plot(t, m, color=color, label=label(alg), linewidth=1.6)
            ax.fill_between(t, m - se, m + se, color=color, alpha=0.15, linewidth=0)
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("iteration (rankings)")
        ax.set_ylabel(ylabel)
        ax.grid(color="0.92")
    axes[0][0].legend(fontsize=8)
    fig.tight_layout()
    return fig


def flow_figure(analysis: dict[str, Any]) -> Figure:
    n = analysis["n"]
    reasons: dict[str, int] = {}
    for e in n["excluded"]:
        key = e["reasons"][0].split(":")[0].split(" (")[0]
        reasons[key] = reasons.get(key, 0) + 1
    fig, ax = plt.subplots(figsize=(8.0, 1.9))
    ax.set_axis_off()
    excluded = "\n".join(f"{k}: {v}" for k, v in sorted(reasons.items()))
    texts = [
        f"Enrolled\n{n['enrolled']}",
        f"Consented {n['consented']}\ndeclined {n['declined']}",
        f"Completed {n['completed']}\nin progress {n['in_progress']}",
        f"Excluded {len(n['excluded'])}" + (f"\n{excluded}" if excluded else ""),
        f"Analysed\n{n['analysed']}",
    ]
    boxes = []
    for i, text in enumerate(texts):
        boxes.append(
            ax.text(
                0.1 + 0.2 * i,
                0.5,
                text,
                ha="center",
                va="center",
                fontsize=9,
                transform=ax.transAxes,
                bbox={"boxstyle": "round,pad=0.5", "facecolor": "#f2f5f9", "edgecolor": "#1b6ca8"},
            )
        )
    for prev, nxt in itertools.pairwise(boxes):
        ax.annotate(
            "",
            xy=(0, 0.5),
            xycoords=nxt,
            xytext=(1, 0.5),
            textcoords=prev,
            arrowprops={"arrowstyle": "->", "color": "0.4", "shrinkA": 6, "shrinkB": 6},
        )
    ax.set_title("Participants", fontsize=11)
    return fig


def _unit_algorithms(analysis: dict[str, Any], unit: str) -> list[str]:
    if unit == POOLED:
        return list(analysis["design"]["algorithms"])
    return list(next(b["algorithms"] for b in analysis["design"]["blocks"] if b["name"] == unit))


def write_figures(analysis: dict[str, Any], scores: Scores, out: Path) -> dict[str, Path]:
    """Draw every figure the data allow; returns name -> PNG path (an SVG lies beside it)."""
    out.mkdir(parents=True, exist_ok=True)
    figures = {
        "scales": scales_figure(analysis, scores),
        "block_rank": rank_figure(analysis, scores),
        "curves": curves_figure(analysis),
        "flow": flow_figure(analysis),
    }
    written = {}
    for name, fig in figures.items():
        if fig is None:
            continue
        png = out / f"{name}.png"
        fig.savefig(png, dpi=150, bbox_inches="tight")
        # A fixed id salt and no date keep the SVG the same for the same data.
        with matplotlib.rc_context({"svg.hashsalt": "preflab"}):
            fig.savefig(out / f"{name}.svg", metadata={"Date": None}, bbox_inches="tight")
        plt.close(fig)
        written[name] = png
    return written
