"""``preflab plan``: the power of a protocol's planned comparisons, by simulation.

For each sample size, many simulated studies are run: N simulated
participants are assigned condition orders by the protocol's
counterbalancing, answer every trial's questionnaire and every block's forced
ranking by the response model below, and the simulated export is analysed by
exactly the code of ``preflab analyze`` (same scales, units, tests, zero
handling and correction). A comparison's power is the share of simulated
studies in which its corrected p lies below alpha.

Response model (an :class:`EffectModel`; docs/analysis.md has the same text):

* **Scales.** Participant i's latent score on scale s in a trial with
  algorithm a is ``T = mu[s][a] + u_i + e``, with a participant effect
  ``u_i ~ N(0, rho sd^2)`` shared by all their trials and a trial effect
  ``e ~ N(0, (alpha - rho) sd^2)``. Each item answers ``T + eps``,
  ``eps ~ N(0, k (1 - alpha) sd^2)`` (k items), rounded to the scale and
  clipped at its ends; a reverse-keyed item answers ``min + max - that``.
  Before rounding, a trial's scale score then has mean ``mu[s][a]``, standard
  deviation ``sd``, correlation ``rho`` between two trials of one person, and
  Cronbach's alpha ``alpha`` (parallel items).
* **Block ranking.** In each block the person ranks its trials by
  ``V = nu[a] + sqrt(rho_rank) w_ia + sqrt(1 - rho_rank) z``, ``w, z ~ N(0, 1)``
  (Thurstone's case V with a person-level preference ``w_ia`` that persists
  across blocks). ``nu`` is solved from the mean ranks given (0 = lowest).
* No order, learning, fatigue or variant effects: the trial's position and
  task variant do not change the answers.

``--effect paper`` derives every parameter from the paper's reported values
(:mod:`preflab.analysis.paper`); :func:`paper_effects` documents each step.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from scipy import optimize
from scipy import stats as sps

from preflab.analysis import paper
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
from preflab.analysis.stats import hedges_correction
from preflab.protocols import ConditionOrder, Protocol, assign_condition

# Wilcoxon's asymptotic relative efficiency to the t-test under normality.
WILCOXON_ARE = 3.0 / math.pi


# ------------------------------------------------------------------ the model


@dataclass(frozen=True)
class ScaleEffect:
    means: dict[str, float]  # algorithm -> mean scale score
    sd: float  # SD of one trial's scale score
    rho: float  # correlation of two trials' scores of one participant
    alpha: float  # Cronbach's alpha of the scale's items

    def check(self, name: str) -> None:
        if not self.sd > 0:
            raise ValueError(f"scales.{name}.sd must be positive, got {self.sd}")
        if not 0 < self.alpha < 1:
            raise ValueError(f"scales.{name}.alpha must lie in (0, 1), got {self.alpha}")
        if not 0 <= self.rho <= self.alpha:
            raise ValueError(
                f"scales.{name}.rho ({self.rho}) must lie in [0, alpha = {self.alpha}]: the "
                "correlation of two trials cannot exceed the reliability of either"
            )


@dataclass(frozen=True)
class RankEffect:
    mean_ranks: dict[str, float]  # algorithm -> mean paper rank (0 = lowest)
    rho: float  # share of the ranking utility's variance that persists across blocks
    utilities: dict[str, float] = field(default_factory=dict)  # solved from mean_ranks

    def check(self) -> None:
        if not 0 <= self.rho < 1:
            raise ValueError(f"block_rank.rho must lie in [0, 1), got {self.rho}")


@dataclass(frozen=True)
class EffectModel:
    scales: dict[str, ScaleEffect]
    block_rank: RankEffect | None
    source: str  # "paper" or the file it came from
    derivation: dict[str, Any] = field(default_factory=dict)

    # ------------------------------------------------------------ files

    @classmethod
    def load(cls, path: Path) -> EffectModel:
        try:
            doc = yaml.safe_load(path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise ValueError(f"effect file {path} does not exist") from None
        except yaml.YAMLError as exc:
            raise ValueError(f"effect file {path} is not valid YAML: {exc}") from None
        return cls.from_dict(doc, source=str(path))

    @classmethod
    def from_dict(cls, doc: Any, *, source: str) -> EffectModel:
        if not isinstance(doc, dict) or not set(doc) <= {"scales", "block_rank", "derivation"}:
            raise ValueError(f"{source}: expected a mapping with 'scales' and/or 'block_rank'")
        scales = {}
        for name, s in (doc.get("scales") or {}).items():
            try:
                scales[str(name)] = ScaleEffect(
                    means={str(k): float(v) for k, v in s["means"].items()},
                    sd=float(s["sd"]),
                    rho=float(s["rho"]),
                    alpha=float(s["alpha"]),
                )
            except (KeyError, TypeError, AttributeError, ValueError):
                raise ValueError(
                    f"{source}: scales.{name} needs means (algorithm: mean), sd, rho and alpha"
                ) from None
            scales[str(name)].check(str(name))
        rank = None
        if doc.get("block_rank") is not None:
            r = doc["block_rank"]
            try:
                rank = RankEffect(
                    mean_ranks={str(k): float(v) for k, v in r["mean_ranks"].items()},
                    rho=float(r["rho"]),
                )
            except (KeyError, TypeError, AttributeError, ValueError):
                raise ValueError(
                    f"{source}: block_rank needs mean_ranks (algorithm: mean rank) and rho"
                ) from None
            rank.check()
            rank = RankEffect(rank.mean_ranks, rank.rho, solve_utilities(rank.mean_ranks))
        return cls(scales, rank, source, dict(doc.get("derivation") or {}))

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "scales": {
                name: {
                    "means": s.means,
                    "sd": round(s.sd, 4),
                    "rho": round(s.rho, 4),
                    "alpha": s.alpha,
                }
                for name, s in self.scales.items()
            }
        }
        if self.block_rank is not None:
            out["block_rank"] = {
                "mean_ranks": self.block_rank.mean_ranks,
                "rho": round(self.block_rank.rho, 4),
            }
        if self.derivation:
            out["derivation"] = self.derivation
        return out

    def check_against(self, design: Design) -> None:
        """Every scale and algorithm of the protocol needs its parameters."""
        for scale in design.scales:
            if scale.name not in self.scales:
                raise ValueError(
                    f"the effect model ({self.source}) has no entry for the protocol's scale "
                    f"{scale.name!r} (it has: {', '.join(self.scales) or 'none'})"
                )
            missing = [a for a in design.algorithms if a not in self.scales[scale.name].means]
            if missing:
                raise ValueError(f"scales.{scale.name}.means lacks algorithms {missing}")
        if design.block_ranking:
            if self.block_rank is None:
                raise ValueError(
                    f"the protocol has a block ranking but the effect model ({self.source}) "
                    "has no block_rank entry"
                )
            missing = [a for a in design.algorithms if a not in self.block_rank.mean_ranks]
            if missing:
                raise ValueError(f"block_rank.mean_ranks lacks algorithms {missing}")


def expected_ranks(nu: np.ndarray) -> np.ndarray:
    """Mean rank (0 = lowest) of each of m alternatives with utilities nu + N(0, 1) noise."""
    diff = nu[:, None] - nu[None, :]
    p = sps.norm.cdf(diff / math.sqrt(2.0))
    return np.asarray(p.sum(axis=1) - 0.5)  # the diagonal adds Phi(0) = 1/2


def solve_utilities(mean_ranks: dict[str, float]) -> dict[str, float]:
    """Utilities nu (the first fixed at 0) whose expected ranks are ``mean_ranks``."""
    names = list(mean_ranks)
    target = np.array([mean_ranks[a] for a in names], dtype=np.float64)
    m = len(names)
    if m < 2:
        raise ValueError("block_rank.mean_ranks needs at least two algorithms")
    total = m * (m - 1) / 2
    if abs(target.sum() - total) > 0.05 or np.any(target < 0) or np.any(target > m - 1):
        raise ValueError(
            f"block_rank.mean_ranks must lie in 0..{m - 1} and sum to {total:g} (the ranks "
            f"0..{m - 1} of one block), got {target.sum():g}"
        )
    target = target * total / target.sum()

    def residual(free: np.ndarray) -> np.ndarray:
        return np.asarray(expected_ranks(np.concatenate([[0.0], free])) - target)

    fit = optimize.least_squares(residual, np.zeros(m - 1))
    nu = np.concatenate([[0.0], fit.x])
    return {a: float(v) for a, v in zip(names, nu, strict=True)}


# ------------------------------------------------------------------ the paper's values


def paper_effects(
    *, rank_rho_grid: Sequence[float] = tuple(np.linspace(0, 0.95, 20))
) -> EffectModel:
    """The response model's parameters derived from the paper's reported RQ3 values.

    Per scale (BA, EOU), with n = 14 participants and B = 2 blocks:

    1. d = g / J with J = 1 - 3 / (8 n - 9) (undo Hedges' correction);
    2. SD_p, the SD of a participant's pooled score, by least squares over the
       three pairs of ``mean_a - mean_b = SD_p * d``;
    3. d_z per pair from its p: ``z = Phi^-1(1 - p / 2)``,
       ``d_z = z / sqrt(n * 3 / pi)`` (Wilcoxon's efficiency under normality),
       and the SD of the paired differences s_D by least squares over
       ``mean_a - mean_b = s_D * d_z``;
    4. the pooled scores' correlation ``rho_p = 1 - s_D^2 / (2 SD_p^2)``;
    5. one trial's ``sd = SD_p sqrt(2 - rho_p)`` and ``rho = rho_p / (2 - rho_p)``
       (a pooled score is the mean of B = 2 trials sharing the participant effect);
    6. alpha as reported.

    The block rank: ``mean_ranks`` as reported; ``rho`` (persistence across
    blocks) is the grid value whose simulated pooled Hedges' g, at a large
    sample, comes closest (least squares) to the paper's three g.
    """
    n, b = paper.N_PARTICIPANTS, paper.N_BLOCKS
    j = hedges_correction(n)
    scales = {}
    derivation: dict[str, Any] = {
        "from": "Dennler et al., RQ3: means, Hedges' g and p of each pair (appendix table), "
        "Cronbach's alpha; n = 14, 2 blocks",
    }
    for name in ("BA", "EOU"):
        means = paper.MEANS[name]
        rows = paper.COMPARISONS[name]
        diff = np.array([means[a] - means[c] for a, c, *_ in rows])
        d = np.array([g / j for *_, g in rows])
        sign = np.sign(diff)
        dz = (
            sign
            * sps.norm.isf(np.array([p for *_, p, _ in rows]) / 2)
            / math.sqrt(n * WILCOXON_ARE)
        )
        sd_pooled = float(diff @ d / (d @ d))
        s_diff = float(diff @ dz / (dz @ dz))
        rho_pooled = 1.0 - s_diff**2 / (2.0 * sd_pooled**2)
        sd = sd_pooled * math.sqrt(b - (b - 1) * rho_pooled)
        rho = rho_pooled / (b - (b - 1) * rho_pooled)
        scales[name] = ScaleEffect(dict(means), sd, rho, paper.ALPHA[name])
        derivation[name] = {
            # The paper's means and g need not agree with one SD: the fitted g beside them.
            "g_paper": [float(g) for *_, g in rows],
            "g_fitted": [round(float(x * j / sd_pooled), 3) for x in diff],
            "pooled_sd": round(sd_pooled, 4),
            "sd_of_differences": round(s_diff, 4),
            "pooled_rho": round(rho_pooled, 4),
        }
    mean_ranks = dict(paper.MEANS[RANK])
    utilities = solve_utilities(mean_ranks)
    target = np.array([g for *_, g in paper.COMPARISONS[RANK]])
    pairs = [(a, c) for a, c, *_ in paper.COMPARISONS[RANK]]
    best = min(
        rank_rho_grid,
        key=lambda r: float(np.sum((_rank_g(utilities, float(r), pairs) - target) ** 2)),
    )
    rank = RankEffect(mean_ranks, float(best), utilities)
    derivation[RANK] = {
        "rho_fit_to_g": [float(g) for g in target],
        "g_at_rho": [round(float(g), 3) for g in _rank_g(utilities, float(best), pairs)],
    }
    return EffectModel(scales, rank, "paper", derivation)


def _rank_g(
    utilities: dict[str, float], rho: float, pairs: list[tuple[str, str]], n: int = 20_000
) -> np.ndarray:
    """Hedges' g of pooled ranks (2 blocks of all algorithms) for a large simulated sample."""
    rng = np.random.default_rng(12345)
    names = list(utilities)
    nu = np.array([utilities[a] for a in names])
    w = rng.standard_normal((n, len(names)))
    ranks = []
    for _ in range(paper.N_BLOCKS):
        v = nu + math.sqrt(rho) * w + math.sqrt(1 - rho) * rng.standard_normal(w.shape)
        ranks.append(np.argsort(np.argsort(v, axis=1), axis=1))
    pooled = np.mean(ranks, axis=0)
    out = []
    for a, c in pairs:
        x, y = pooled[:, names.index(a)], pooled[:, names.index(c)]
        out.append((x.mean() - y.mean()) / math.sqrt((x.var(ddof=1) + y.var(ddof=1)) / 2))
    return np.array(out, dtype=np.float64) * hedges_correction(n)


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
