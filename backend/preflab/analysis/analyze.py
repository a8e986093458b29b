"""The paper's RQ3 analysis of one study, following the protocol stored with it.

* **Scales** are the questionnaire's constructs, each with its items in
  protocol order; a reverse-keyed item (``reverse: true``) is scored as
  ``scale min + scale max - answer``. A trial's scale score is the mean of its
  items (the paper: "we average across the questions").
* **Algorithms** are the trial conditions, in the order the protocol first
  names them; pairs are compared in that order (a vs b, a before b).
* **Units**: each block of the protocol, and ``pooled``: a participant's mean
  over the blocks in which they met the algorithm (the paper aggregated its
  physical and social blocks). Per-block entries appear when the protocol has
  more than one block.
* **Tests** per measure and unit: Friedman's test over all the unit's
  algorithms (three or more), the Wilcoxon signed-rank test per pair of
  algorithms with Hedges' g_av and Cohen's d_z (definitions in
  :mod:`preflab.analysis.stats`), and a correction over the unit's pairs (one
  family per measure and unit). The end-of-block forced ranking is analysed
  the same way on the paper's coding (0 = lowest ranked).
* **Reliability**: Cronbach's alpha per scale over every analysed trial's
  answers (one row per trial questionnaire), pooled and per block.

Who is analysed: every participant not excluded; the rules (simulated,
incomplete, data-quality flags, a researcher's list) come from the protocol's
``analysis.exclude`` section unless :class:`Options` overrides them, and the
result lists every participant left out with the reasons.
"""

from __future__ import annotations

import math
import re
from collections import defaultdict
from collections.abc import Iterable
from dataclasses import dataclass, field
from datetime import UTC, datetime
from itertools import combinations
from typing import Any

import numpy as np

from preflab import __version__
from preflab.analysis import stats
from preflab.analysis.data import StudyExport
from preflab.enums import Correction, ZeroMethod
from preflab.protocols import Protocol

SCHEMA_VERSION = "1.0"
POOLED = "pooled"
RANK = "block_rank"
_PILOT_LABEL = re.compile(r"^pilot-s(\d+)-(\d+)$")


@dataclass(frozen=True)
class Options:
    """Choices for one analysis; None means: as the protocol's ``analysis`` section says."""

    include_simulated: bool | None = None
    include_incomplete: bool | None = None
    exclude_flags: tuple[str, ...] | None = None
    exclude_participants: dict[int, str] = field(default_factory=dict)  # id -> reason
    correction: Correction | None = None
    alpha: float | None = None
    zero_method: ZeroMethod | None = None
    confidence: float = 0.95


@dataclass(frozen=True)
class Settings:
    """The options in force (protocol defaults filled in)."""

    include_simulated: bool
    include_incomplete: bool
    exclude_flags: tuple[str, ...]
    correction: Correction
    alpha: float
    zero_method: ZeroMethod
    confidence: float

    @classmethod
    def resolve(cls, protocol: Protocol, options: Options) -> Settings:
        a = protocol.analysis

        def pick(value: Any, default: Any) -> Any:
            return default if value is None else value

        settings = cls(
            include_simulated=pick(options.include_simulated, not a.exclude.simulated),
            include_incomplete=pick(options.include_incomplete, not a.exclude.incomplete),
            exclude_flags=tuple(pick(options.exclude_flags, tuple(a.exclude.flags))),
            correction=pick(options.correction, a.correction),
            alpha=pick(options.alpha, a.alpha),
            zero_method=pick(options.zero_method, a.zero_method),
            confidence=options.confidence,
        )
        if not 0 < settings.alpha < 1:
            raise ValueError(f"alpha must lie between 0 and 1, got {settings.alpha}")
        if not 0 < settings.confidence < 1:
            raise ValueError(f"confidence must lie between 0 and 1, got {settings.confidence}")
        return settings

    def to_json(self) -> dict[str, Any]:
        return {
            "include_simulated": self.include_simulated,
            "include_incomplete": self.include_incomplete,
            "exclude_flags": list(self.exclude_flags),
            "correction": self.correction,
            "alpha": self.alpha,
            "zero_method": self.zero_method,
            "confidence": self.confidence,
            "wilcoxon_exact_max_n": stats.EXACT_MAX_N,
        }


# ------------------------------------------------------------------ the design


@dataclass(frozen=True)
class Scale:
    name: str
    items: tuple[str, ...]
    reverse: frozenset[str]


@dataclass(frozen=True)
class Design:
    """What the protocol says the analysis is about."""

    algorithms: tuple[str, ...]
    blocks: tuple[str, ...]
    block_algorithms: dict[str, tuple[str, ...]]
    scales: tuple[Scale, ...]
    scale_min: float | None
    scale_max: float | None
    block_ranking: bool

    @classmethod
    def of(cls, protocol: Protocol) -> Design:
        algorithms: list[str] = []
        for block in protocol.blocks:
            algorithms += [a for a in block.algorithms if a not in algorithms]
        q = protocol.questionnaire
        scales: dict[str, list[str]] = {}
        reverse: set[str] = set()
        for item in q.items if q else []:
            if item.attention_check is not None:
                continue  # an instructed-response check, part of no scale
            scales.setdefault(item.construct_name, []).append(item.id)
            if item.reverse:
                reverse.add(item.id)
        return cls(
            algorithms=tuple(algorithms),
            blocks=tuple(b.name for b in protocol.blocks),
            block_algorithms={b.name: tuple(b.algorithms) for b in protocol.blocks},
            scales=tuple(
                Scale(name, tuple(ids), frozenset(i for i in ids if i in reverse))
                for name, ids in scales.items()
            ),
            scale_min=float(q.scale.min) if q else None,
            scale_max=float(q.scale.max) if q else None,
            block_ranking=protocol.block_ranking.enabled
            and any(b.n_trials >= 2 for b in protocol.blocks),
        )

    @property
    def units(self) -> tuple[str, ...]:
        return (POOLED, *self.blocks) if len(self.blocks) > 1 else (POOLED,)

    def unit_algorithms(self, unit: str) -> tuple[str, ...]:
        return self.algorithms if unit == POOLED else self.block_algorithms[unit]

    def score(self, scale: Scale, answers: dict[str, float]) -> float | None:
        """A trial's scale score: the mean of its (recoded) items; None if one is missing."""
        values = self.item_values(scale, answers)
        return None if values is None else sum(values) / len(values)

    def item_values(self, scale: Scale, answers: dict[str, float]) -> list[float] | None:
        if any(i not in answers for i in scale.items):
            return None
        assert self.scale_min is not None and self.scale_max is not None
        lo, hi = self.scale_min, self.scale_max
        return [lo + hi - answers[i] if i in scale.reverse else answers[i] for i in scale.items]


# ------------------------------------------------------------------ who is analysed


def exclusions(
    data: StudyExport, settings: Settings, manual: dict[int, str]
) -> dict[int, list[str]]:
    """Reasons per participant left out (empty list: analysed)."""
    known = {p.id for p in data.participants}
    unknown = sorted(set(manual) - known)
    if unknown:
        raise ValueError(f"--exclude names participants not in the study: {unknown}")
    has_data = {t.participant_id for t in data.trials.values() if t.id in data.answers}
    has_data |= {pid for pid, _ in data.block_ranks}
    out: dict[int, list[str]] = {}
    for p in data.participants:
        reasons = []
        if p.simulated and not settings.include_simulated:
            reasons.append("simulated participant")
        if p.preview:
            reasons.append("preview (the researcher trying the study)")
        if p.exclusion is not None:
            reasons.append(f"excluded on the dashboard: {p.exclusion}")
        if p.consent == "declined":
            reasons.append("declined consent")
        elif not p.completed:
            if not settings.include_incomplete:
                reasons.append(f"incomplete (at step {p.step})")
            elif p.id not in has_data:
                reasons.append(f"no answers yet (at step {p.step})")
        for flag in sorted(p.flags & set(settings.exclude_flags)):
            reasons.append(f"data-quality flag {flag}")
        if p.id in manual:
            reasons.append(f"excluded by the researcher: {manual[p.id]}")
        out[p.id] = reasons
    return out


# ------------------------------------------------------------------ measures


Scores = dict[tuple[str, str, str], dict[int, float]]  # (measure, unit, algorithm) -> pid -> value


def collect_scores(data: StudyExport, design: Design, analysed: set[int]) -> Scores:
    """Per measure, unit and algorithm: each analysed participant's value."""
    per_block: dict[tuple[str, str, str], dict[int, list[float]]] = defaultdict(
        lambda: defaultdict(list)
    )
    for trial in data.trials.values():
        if trial.participant_id not in analysed or trial.id not in data.answers:
            continue
        for scale in design.scales:
            value = design.score(scale, data.answers[trial.id])
            if value is not None:
                key = (scale.name, trial.block_name, trial.algorithm)
                per_block[key][trial.participant_id].append(value)
    if design.block_ranking:
        for (pid, block), ranks in data.block_ranks.items():
            if pid in analysed:
                for algorithm, rank in ranks.items():
                    per_block[(RANK, block, algorithm)][pid].append(rank)
    scores: Scores = {}
    pooled: dict[tuple[str, str], dict[int, list[float]]] = defaultdict(lambda: defaultdict(list))
    for (measure, block, algorithm), values in per_block.items():
        means = {pid: sum(v) / len(v) for pid, v in values.items()}
        scores[(measure, block, algorithm)] = means
        for pid, m in means.items():
            pooled[(measure, algorithm)][pid].append(m)
    for (measure, algorithm), values in pooled.items():
        scores[(measure, POOLED, algorithm)] = {pid: sum(v) / len(v) for pid, v in values.items()}
    return scores


def measures(design: Design) -> list[str]:
    return [s.name for s in design.scales] + ([RANK] if design.block_ranking else [])


def describe(values: Iterable[float]) -> dict[str, Any]:
    a = np.asarray(list(values), dtype=np.float64)
    if a.size == 0:
        return {
            "n": 0,
            "mean": None,
            "sd": None,
            "se": None,
            "median": None,
            "q1": None,
            "q3": None,
            "min": None,
            "max": None,
        }
    sd = float(a.std(ddof=1)) if a.size > 1 else None
    q1, median, q3 = (float(v) for v in np.percentile(a, [25, 50, 75]))
    return {
        "n": int(a.size),
        "mean": float(a.mean()),
        "sd": sd,
        "se": sd / math.sqrt(a.size) if sd is not None else None,
        "median": median,
        "q1": q1,
        "q3": q3,
        "min": float(a.min()),
        "max": float(a.max()),
    }


def compare(
    scores: Scores, design: Design, settings: Settings, measure: str, unit: str
) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """Friedman's test and the corrected pairwise Wilcoxon tests of one measure in one unit."""
    algorithms = [a for a in design.unit_algorithms(unit) if (measure, unit, a) in scores]
    complete = sorted(set.intersection(*(set(scores[(measure, unit, a)]) for a in algorithms)))
    table = np.array(
        [[scores[(measure, unit, a)][pid] for a in algorithms] for pid in complete]
    ).reshape(len(complete), len(algorithms))
    f = stats.friedman(table)
    omnibus = {
        "measure": measure,
        "block": unit,
        "algorithms": algorithms,
        "test": "friedman",
        "n": f.n,
        "chi2": f.chi2,
        "df": f.df,
        "p": f.p,
        "kendall_w": f.kendall_w,
    }
    rows: list[dict[str, Any]] = []
    for a, b in combinations(algorithms, 2):
        xa, xb = scores[(measure, unit, a)], scores[(measure, unit, b)]
        pids = sorted(set(xa) & set(xb))
        va = np.array([xa[p] for p in pids], dtype=np.float64)
        vb = np.array([xb[p] for p in pids], dtype=np.float64)
        w = stats.wilcoxon_signed_rank(va, vb, zero_method=settings.zero_method)
        rows.append(
            {
                "measure": measure,
                "block": unit,
                "a": a,
                "b": b,
                "n": w.n,
                "n_zero": w.n_zero,
                "W": w.W,
                "W_plus": w.W_plus,
                "p": w.p,
                "p_method": w.p_method,
                "p_adjusted": None,
                "significant": None,
                "hedges_g": stats.hedges_g_paired(va, vb),
                "cohens_dz": stats.cohens_dz(va, vb),
                "mean_a": float(va.mean()) if va.size else None,
                "mean_b": float(vb.mean()) if vb.size else None,
                "sd_a": float(va.std(ddof=1)) if va.size > 1 else None,
                "sd_b": float(vb.std(ddof=1)) if vb.size > 1 else None,
            }
        )
    for row, p_adj in zip(
        rows, stats.adjust([r["p"] for r in rows], settings.correction), strict=True
    ):
        row["p_adjusted"] = p_adj
        row["significant"] = None if p_adj is None else bool(p_adj < settings.alpha)
    return omnibus, rows


# ------------------------------------------------------------------ reliability


def reliability(
    data: StudyExport, design: Design, analysed: set[int], confidence: float
) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for scale in design.scales:
        rows: dict[str, list[list[float]]] = defaultdict(list)
        for trial in data.trials.values():
            if trial.participant_id not in analysed or trial.id not in data.answers:
                continue
            values = design.item_values(scale, data.answers[trial.id])
            if values is not None:
                rows[POOLED].append(values)
                rows[trial.block_name].append(values)
        per_unit = {}
        for unit in design.units:
            matrix = np.array(rows.get(unit, []), dtype=np.float64).reshape(-1, len(scale.items))
            a = stats.cronbach_alpha(matrix, confidence=confidence)
            per_unit[unit] = {
                "cronbach_alpha": a.alpha,
                "alpha_ci": list(a.ci) if a.ci else None,
                "n_responses": a.n,
            }
        out[scale.name] = {
            "items": list(scale.items),
            "reverse_keyed": sorted(scale.reverse),
            **per_unit[POOLED],
            "per_block": {u: v for u, v in per_unit.items() if u != POOLED},
        }
    return out


# ------------------------------------------------------------------ learning curves


def _cos(u: np.ndarray, v: np.ndarray) -> float | None:
    nu, nv = np.linalg.norm(u), np.linalg.norm(v)
    return float(u @ v / (nu * nv)) if nu > 0 and nv > 0 else None


def curves(data: StudyExport, design: Design, analysed: set[int]) -> dict[str, Any] | None:
    """Per algorithm and iteration, what the stored beliefs and queries show.

    Without a person's true preference, each trial is measured against its own
    final estimate w_T (the belief mean after the last ranking):
    ``convergence_t = cos(w_t, w_T)`` after ranking t, and
    ``quality_t = mean over the query's items x of cos(x, w_T)`` for the query
    shown at iteration t (the paper's quality, with w_T for omega*). For
    simulated participants of ``preflab pilot`` (labels ``pilot-s<seed>-<n>``)
    the hidden reward omega* is known, and ``alignment_t = cos(w_t, omega*)``
    (the paper's alignment) and the quality under omega* are added.
    """
    if not data.beliefs:
        return None
    from preflab.pilot.persona import Persona

    labels = {p.id: p for p in data.participants}
    acc: dict[str, dict[str, dict[int, list[float]]]] = defaultdict(
        lambda: defaultdict(lambda: defaultdict(list))
    )
    true_n: set[int] = set()
    for trial in data.trials.values():
        if trial.participant_id not in analysed or trial.belief_mean is None:
            continue
        final = np.asarray(trial.belief_mean, dtype=np.float64)
        person = labels[trial.participant_id]
        match = _PILOT_LABEL.match(person.label) if person.simulated else None
        omega = None
        if match:
            persona = Persona(seed=int(match.group(1)), number=int(match.group(2)) - 1)
            omega = persona.omega(trial.domain, trial.variant, final.size)
            true_n.add(person.id)
        series = acc[trial.algorithm]
        for t in range(trial.n_rankings):
            belief = data.beliefs.get((trial.id, t))
            if belief is not None:
                w = np.asarray(belief, dtype=np.float64)
                _append(series["convergence"], t + 1, _cos(w, final))
                if omega is not None:
                    _append(series["alignment"], t + 1, _cos(w, omega))
            shown = data.queries.get((trial.id, t))
            if shown:
                x = np.asarray(shown, dtype=np.float64)
                _append(series["quality"], t, _mean_cos(x, final))
                if omega is not None:
                    _append(series["quality_true"], t, _mean_cos(x, omega))
    if not acc:
        return None
    out: dict[str, Any] = {
        "reference": "each trial's final belief mean w_T",
        "n_with_hidden_reward": len(true_n),
        "by_algorithm": {},
    }
    for algorithm in design.algorithms:
        if algorithm not in acc:
            continue
        out["by_algorithm"][algorithm] = {
            name: [{"iteration": t, **_mean_se(values)} for t, values in sorted(series.items())]
            for name, series in acc[algorithm].items()
        }
    return out


def _mean_cos(x: np.ndarray, w: np.ndarray) -> float | None:
    values = [c for c in (_cos(row, w) for row in x) if c is not None]
    return float(np.mean(values)) if values else None


def _append(series: dict[int, list[float]], t: int, value: float | None) -> None:
    if value is not None:
        series[t].append(value)


def _mean_se(values: list[float]) -> dict[str, Any]:
    a = np.asarray(values, dtype=np.float64)
    se = float(a.std(ddof=1) / math.sqrt(a.size)) if a.size > 1 else None
    return {"mean": float(a.mean()), "se": se, "n": int(a.size)}


# ------------------------------------------------------------------ the whole analysis


def analyse(data: StudyExport, options: Options | None = None) -> dict[str, Any]:
    """Every number of the analysis, as the JSON document docs/analysis.schema.json describes."""
    options = options or Options()
    design = Design.of(data.protocol)
    settings = Settings.resolve(data.protocol, options)
    reasons = exclusions(data, settings, options.exclude_participants)
    analysed = {pid for pid, r in reasons.items() if not r}
    scores = collect_scores(data, design, analysed)

    descriptives = []
    omnibus = []
    comparisons = []
    rank_omnibus = []
    rank_comparisons = []
    for measure in measures(design):
        for unit in design.units:
            for algorithm in design.unit_algorithms(unit):
                values = scores.get((measure, unit, algorithm), {})
                descriptives.append(
                    {
                        "measure": measure,
                        "block": unit,
                        "algorithm": algorithm,
                        **describe(values.values()),
                    }
                )
            if not any((measure, unit, a) in scores for a in design.unit_algorithms(unit)):
                continue
            o, rows = compare(scores, design, settings, measure, unit)
            if measure == RANK:
                rank_omnibus.append(o)
                rank_comparisons += rows
            else:
                omnibus.append(o)
                comparisons += rows

    block_rank = None
    if design.block_ranking:
        means = {
            unit: {
                a: (
                    float(np.mean(list(v.values()))) if (v := scores.get((RANK, unit, a))) else None
                )
                for a in design.unit_algorithms(unit)
            }
            for unit in design.units
        }
        block_rank = {
            "coding": "paper rank: 0 = ranked lowest ... n - 1 = ranked highest in the block",
            "means": means[POOLED],
            "per_block_means": {u: m for u, m in means.items() if u != POOLED},
            "omnibus": rank_omnibus,
            "comparisons": rank_comparisons,
        }

    by_id = {p.id: p for p in data.participants}
    in_progress = [p for p in data.participants if not p.completed and p.consent != "declined"]
    notes = []
    if in_progress:
        notes.append(
            f"{len(in_progress)} participant(s) have not finished: this is an interim look. "
            "Testing repeatedly while a study runs inflates the chance of a false positive "
            "beyond alpha; decide the sample size in advance (preflab plan)."
        )
    if not design.scales:
        notes.append("The protocol has no questionnaire: no scales to analyse.")
    if len(analysed) < 6:
        notes.append(
            f"Only {len(analysed)} participant(s) analysed: with fewer than 6 pairs no "
            "two-sided signed-rank test can reach p < .05."
        )
    return {
        "schema_version": SCHEMA_VERSION,
        "generated_at": datetime.now(UTC).isoformat(timespec="seconds").replace("+00:00", "Z"),
        "preflab_version": __version__,
        "study": {
            "id": data.study.get("id"),
            "name": data.study.get("name"),
            "protocol_name": data.protocol.name,
            "seed": data.study.get("seed"),
            "exported_at": data.study.get("exported_at"),
        },
        "settings": settings.to_json(),
        "design": {
            "algorithms": list(design.algorithms),
            "blocks": [
                {"name": b, "algorithms": list(design.block_algorithms[b])} for b in design.blocks
            ],
            "units": list(design.units),
            "scale": None
            if design.scale_min is None
            else {"min": design.scale_min, "max": design.scale_max},
        },
        "n": {
            "enrolled": len(data.participants),
            "consented": sum(1 for p in data.participants if p.consent == "agreed"),
            "declined": sum(1 for p in data.participants if p.consent == "declined"),
            "completed": sum(1 for p in data.participants if p.completed),
            "in_progress": len(in_progress),
            "simulated": sum(1 for p in data.participants if p.simulated),
            "analysed": len(analysed),
            "excluded": [
                {"participant_id": pid, "label": by_id[pid].label, "reasons": r}
                for pid, r in sorted(reasons.items())
                if r
            ],
        },
        "scales": reliability(data, design, analysed, settings.confidence),
        "descriptives": descriptives,
        "omnibus": omnibus,
        "comparisons": comparisons,
        "block_rank": block_rank,
        "curves": curves(data, design, analysed),
        "notes": notes,
    }


def _mean_of(values: dict[int, float] | None) -> float | None:
    return float(np.mean(list(values.values()))) if values else None


def participant_scores(data: StudyExport, options: Options | None = None) -> tuple[Design, Scores]:
    """The per-participant values the tests ran on (for figures)."""
    options = options or Options()
    design = Design.of(data.protocol)
    settings = Settings.resolve(data.protocol, options)
    reasons = exclusions(data, settings, options.exclude_participants)
    return design, collect_scores(data, design, {pid for pid, r in reasons.items() if not r})
