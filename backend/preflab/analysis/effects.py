"""The response model of ``preflab plan``: how simulated participants answer.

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
The simulated studies that follow the model are :mod:`preflab.analysis.plan`'s.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from scipy import optimize
from scipy import stats as sps

from preflab.analysis import paper
from preflab.analysis.analyze import RANK, Design
from preflab.analysis.stats import hedges_correction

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
