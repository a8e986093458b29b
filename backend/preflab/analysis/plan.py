"""``preflab plan``: the power of a protocol's planned comparisons, by simulation.

For each sample size, many simulated studies are run: N simulated
participants are assigned condition orders by the protocol's
counterbalancing, answer every trial's questionnaire and every block's forced
ranking by the response model (an :class:`~preflab.analysis.effects.EffectModel`;
:mod:`preflab.analysis.effects` and docs/analysis.md describe it), and the
simulated export is analysed by exactly the code of ``preflab analyze`` (same
scales, units, tests, zero handling and correction). A comparison's power is
the share of simulated studies in which its corrected p lies below alpha.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from preflab.analysis.analyze import (
    RANK,
    Design,
    Options,
    Settings,
    collect_scores,
    compare,
    measures,
)
from preflab.analysis.data import Participant, StudyExport, TrialRecord
from preflab.analysis.effects import EffectModel
from preflab.protocols import ConditionOrder, Protocol, assign_condition

# ------------------------------------------------------------------ simulated studies


def assign_orders(protocol: Protocol, n: int, seed: int) -> list[ConditionOrder]:
    """The condition orders of n participants created one after the other, as the server
    assigns them (least-filled order first, or random draws from the study seed)."""
    counts: dict[str, int] = {}
    orders = []
    for i in range(n):
        order = assign_condition(protocol, counts=counts, seed=seed, participant_number=i)
        counts[order.key] = counts.get(order.key, 0) + 1
        orders.append(order)
    return orders


def simulate_study(
    protocol: Protocol,
    design: Design,
    model: EffectModel,
    n: int,
    rng: np.random.Generator,
    orders: list[ConditionOrder] | None = None,
) -> StudyExport:
    """One simulated study of n completed participants, as its export would read.

    ``orders`` (one per participant) saves recomputing a deterministic
    counterbalancing for every simulated study; by default they are assigned
    here from a study seed drawn from ``rng``.
    """
    q = protocol.questionnaire
    participants, trials, answers, block_ranks = [], {}, {}, {}
    if orders is None:
        orders = assign_orders(protocol, n, int(rng.integers(2**31)))
    u = {
        s.name: rng.normal(0.0, math.sqrt(model.scales[s.name].rho) * model.scales[s.name].sd, n)
        for s in design.scales
    }
    rank_w = {a: rng.standard_normal(n) for a in design.algorithms} if design.block_ranking else {}
    for i, order in enumerate(orders):
        participants.append(Participant(i + 1, f"sim-{i + 1}", True, "done", "agreed", True))
        for bpos, block in enumerate(order.blocks):
            utilities = []
            for trial in block.trials:
                tid = f"{i + 1}-{block.name}-{trial.algorithm}"
                trials[tid] = TrialRecord(
                    tid,
                    i + 1,
                    block.name,
                    bpos,
                    trial.algorithm,
                    trial.variant,
                    "",
                    "finished",
                    0,
                    None,
                )
                if q is not None:
                    answers[tid] = _answers(
                        design, model, q.scale.min, q.scale.max, u, i, trial.algorithm, rng
                    )
                if design.block_ranking:
                    r = model.block_rank
                    assert r is not None
                    utilities.append(
                        r.utilities[trial.algorithm]
                        + math.sqrt(r.rho) * rank_w[trial.algorithm][i]
                        + math.sqrt(1 - r.rho) * rng.standard_normal()
                    )
            if design.block_ranking and len(block.trials) >= 2:
                order_low_first = np.argsort(utilities, kind="stable")
                block_ranks[(i + 1, block.name)] = {
                    block.trials[int(j)].algorithm: float(rank)
                    for rank, j in enumerate(order_low_first)
                }
    return StudyExport(
        study={"id": None, "name": "simulated"},
        protocol=protocol,
        participants=participants,
        trials=trials,
        answers=answers,
        block_ranks=block_ranks,
    )


def _answers(
    design: Design,
    model: EffectModel,
    lo: int,
    hi: int,
    u: dict[str, np.ndarray],
    i: int,
    algorithm: str,
    rng: np.random.Generator,
) -> dict[str, float]:
    out = {}
    for scale in design.scales:
        e = model.scales[scale.name]
        k = len(scale.items)
        latent = (
            e.means[algorithm]
            + u[scale.name][i]
            + rng.normal(0.0, math.sqrt(max(e.alpha - e.rho, 0.0)) * e.sd)
        )
        noise = rng.normal(0.0, math.sqrt(k * (1 - e.alpha)) * e.sd, k)
        values = np.clip(np.rint(latent + noise), lo, hi)
        for item, value in zip(scale.items, values, strict=True):
            out[item] = float(lo + hi - value) if item in scale.reverse else float(value)
    return out


# ------------------------------------------------------------------ power


@dataclass(frozen=True)
class PlanResult:
    protocol: str
    model: EffectModel
    sizes: list[int]
    sims: int
    seed: int
    settings: Settings
    rows: list[dict[str, Any]]  # one per comparison: key fields + power per size
    seconds: float


def run_plan(
    protocol: Protocol,
    model: EffectModel,
    *,
    sizes: Sequence[int],
    sims: int,
    seed: int = 0,
    options: Options | None = None,
    jobs: int = 1,
) -> PlanResult:
    """Simulated power of every planned comparison (and Friedman test) at each size.

    The simulated studies of each size are seeded from ``seed`` through
    ``numpy.random.SeedSequence.spawn``, so the result does not depend on
    ``jobs`` (worker processes).
    """
    if sims < 1:
        raise ValueError(f"--sims must be at least 1, got {sims}")
    if not sizes or min(sizes) < 2:
        raise ValueError("--participants needs sample sizes of at least 2")
    if jobs < 1:
        raise ValueError(f"--jobs must be at least 1, got {jobs}")
    options = options or Options()
    design = Design.of(protocol)
    model.check_against(design)
    settings = Settings.resolve(protocol, options)
    started = time.perf_counter()
    root = np.random.SeedSequence(seed)
    tasks = []
    for n, size_seq in zip(sizes, root.spawn(len(sizes)), strict=True):
        children = size_seq.spawn(sims)
        step = math.ceil(sims / jobs)
        tasks += [(n, children[k : k + step]) for k in range(0, sims, step)]
    args = [(protocol, model, options, n, seqs) for n, seqs in tasks]
    if jobs == 1:
        parts = [_simulate_chunk(*a) for a in args]
    else:
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(max_workers=jobs) as pool:
            parts = list(pool.map(_simulate_chunk, *zip(*args, strict=True)))
    hits: dict[tuple[str, str, str, str], dict[int, int]] = {}
    meta: dict[tuple[str, str, str, str], dict[str, Any]] = {}
    for (n, _), (part_meta, part_hits) in zip(tasks, parts, strict=True):
        meta.update(part_meta)
        for key, count in part_hits.items():
            hits.setdefault(key, {}).setdefault(n, 0)
            hits[key][n] += count
    rows = [
        {**m, "power": {n: hits.get(k, {}).get(n, 0) / sims for n in sizes}}
        for k, m in meta.items()
    ]
    return PlanResult(
        protocol=protocol.name,
        model=model,
        sizes=list(sizes),
        sims=sims,
        seed=seed,
        settings=settings,
        rows=rows,
        seconds=time.perf_counter() - started,
    )


Key = tuple[str, str, str, str]


def _simulate_chunk(
    protocol: Protocol,
    model: EffectModel,
    options: Options,
    n: int,
    seeds: Sequence[np.random.SeedSequence],
) -> tuple[dict[Key, dict[str, Any]], dict[Key, int]]:
    """Run simulated studies of size n; count per test how often it came out significant."""
    design = Design.of(protocol)
    settings = Settings.resolve(protocol, options)
    # Balanced Latin squares give every study the same orders; random draws differ per study.
    orders = assign_orders(protocol, n, 0) if protocol.counterbalancing.method != "random" else None
    meta: dict[Key, dict[str, Any]] = {}
    hits: dict[Key, int] = {}
    for seq in seeds:
        data = simulate_study(protocol, design, model, n, np.random.default_rng(seq), orders)
        scores = collect_scores(data, design, {p.id for p in data.participants})
        for measure in measures(design):
            for unit in design.units:
                omnibus, rows = compare(scores, design, settings, measure, unit)
                tests = (
                    [(omnibus, "friedman", omnibus["p"])] if len(omnibus["algorithms"]) >= 3 else []
                )
                tests += [(r, "wilcoxon", r["p_adjusted"]) for r in rows]
                for t, kind, p in tests:
                    key = (t["measure"], t["block"], t.get("a", ""), t.get("b", ""))
                    if key not in meta:
                        meta[key] = {
                            "measure": t["measure"],
                            "block": t["block"],
                            "test": kind,
                            "a": t.get("a"),
                            "b": t.get("b"),
                        }
                    hits[key] = hits.get(key, 0) + int(p is not None and p < settings.alpha)
    return meta, hits


def mc_se(power: float, sims: int) -> float:
    """Monte Carlo standard error of a simulated power."""
    return math.sqrt(power * (1 - power) / sims)


# ------------------------------------------------------------------ outputs


def _name(row: dict[str, Any]) -> str:
    from preflab.analysis.figures import label

    if row["test"] == "friedman":
        return "all (Friedman)"
    return f"{label(row['a'])} vs {label(row['b'])}"


def power_table(result: PlanResult, *, target: float = 0.8) -> tuple[list[str], list[list[str]]]:
    """Header and rows: one row per planned test, power at each size, the first size at target."""
    header = ["measure", "block", "comparison", *[f"n = {n}" for n in result.sizes]]
    header.append(f"n for {target:.0%}")
    rows = []
    for r in result.rows:
        reached = next((n for n in result.sizes if r["power"][n] >= target), None)
        measure = "block rank" if r["measure"] == RANK else r["measure"]
        powers = [f"{r['power'][n]:.2f}" for n in result.sizes]
        needed = str(reached) if reached is not None else f"> {result.sizes[-1]}"
        rows.append([measure, r["block"], _name(r), *powers, needed])
    return header, rows


def power_figure(result: PlanResult) -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from preflab.analysis.figures import COLORS

    pooled = [r for r in result.rows if r["block"] == "pooled"]
    names = list(dict.fromkeys(r["measure"] for r in pooled))
    fig, axes = plt.subplots(1, len(names), figsize=(3.8 * len(names), 3.3), squeeze=False)
    for ax, measure in zip(axes[0], names, strict=True):
        mine = [r for r in pooled if r["measure"] == measure]
        for i, r in enumerate(mine):
            ys = [r["power"][n] for n in result.sizes]
            style = {"color": "black", "linestyle": ":"} if r["test"] == "friedman" else {}
            ax.plot(result.sizes, ys, marker="o", markersize=3,
                    **({"color": COLORS[i % len(COLORS)]} | style), label=_name(r))  # fmt: skip
        ax.axhline(0.8, color="0.6", linewidth=0.8, linestyle="--")
        ax.set_ylim(0, 1.02)
        ax.set_title("block rank" if measure == RANK else measure, fontsize=10)
        ax.set_xlabel("participants")
        ax.grid(color="0.92")
        ax.legend(fontsize=7, loc="lower right")
    axes[0][0].set_ylabel(f"power (α = {result.settings.alpha}, {result.settings.correction})")
    fig.suptitle(
        f"Simulated power, pooled over blocks ({result.sims} studies per size)", fontsize=11
    )
    fig.tight_layout()
    return fig


def write_plan(result: PlanResult, out: Path) -> list[Path]:
    """power.md, power.csv, power.json, power_curve.png/.svg and effect.yaml into ``out``."""
    import csv
    import json

    import matplotlib

    out.mkdir(parents=True, exist_ok=True)
    header, rows = power_table(result)
    worst_se = max(mc_se(r["power"][n], result.sims) for r in result.rows for n in result.sizes)
    md = [
        f"# Simulated power: protocol `{result.protocol}`",
        "",
        f"Effect model: {result.model.source}. {result.sims} simulated studies per sample size, "
        f"seed {result.seed}; significance at α = {result.settings.alpha} after the "
        f"{result.settings.correction} correction, Wilcoxon zero method "
        f"{result.settings.zero_method}. Monte Carlo standard error of each power at most "
        f"{worst_se:.3f}. Run time {result.seconds:.1f} s.",
        "",
        "| " + " | ".join(header) + " |",
        "|" + "---|" * len(header),
        *["| " + " | ".join(row) + " |" for row in rows],
        "",
    ]
    paths = [out / "power.md", out / "power.csv", out / "power.json", out / "effect.yaml"]
    paths[0].write_text("\n".join(md), encoding="utf-8")
    with paths[1].open("w", newline="", encoding="utf-8") as f:
        writer = csv.writer(f)
        writer.writerow(["measure", "block", "test", "a", "b", *[str(n) for n in result.sizes]])
        for r in result.rows:
            writer.writerow([r["measure"], r["block"], r["test"], r["a"] or "", r["b"] or "",
                             *[r["power"][n] for n in result.sizes]])  # fmt: skip
    paths[2].write_text(
        json.dumps(
            {
                "protocol": result.protocol,
                "effect_model": result.model.to_dict(),
                "effect_source": result.model.source,
                "sizes": result.sizes,
                "sims": result.sims,
                "seed": result.seed,
                "settings": result.settings.to_json(),
                "seconds": result.seconds,
                "tests": [
                    {**r, "power": {str(n): p for n, p in r["power"].items()}} for r in result.rows
                ],
            },
            indent=2,
        )
        + "\n",
        encoding="utf-8",
    )
    paths[3].write_text(
        "# The response model `preflab plan` used (docs/analysis.md); edit and pass back\n"
        "# with --effect FILE.\n" + yaml.safe_dump(result.model.to_dict(), sort_keys=False),
        encoding="utf-8",
    )
    fig = power_figure(result)
    fig.savefig(out / "power_curve.png", dpi=150)
    with matplotlib.rc_context({"svg.hashsalt": "preflab"}):
        fig.savefig(out / "power_curve.svg", metadata={"Date": None})
    import matplotlib.pyplot as plt

    plt.close(fig)
    return [*paths, out / "power_curve.png", out / "power_curve.svg"]
