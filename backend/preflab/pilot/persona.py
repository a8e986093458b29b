"""The simulated participant: what a pilot person wants, sees, ranks and answers.

The model (documented in docs/deployment.md, "Piloting a protocol"):

* **Hidden reward.** For every (domain, variant) a person meets, a reward
  vector omega* is drawn with a direction uniform on the unit sphere and norm 1
  (so ``rationality`` alone sets the noise of Plackett-Luce rankings); the
  reward of item x is omega* . x. It is drawn from the run seed, the
  participant's number and the variant, so a resumed or repeated pilot gives
  the same person the same wishes.
* **Rankings.** ``deterministic``: by true reward. ``plackett-luce``: sampled
  from the Plackett-Luce model with the given rationality (the belief's own
  likelihood), via :class:`preflab.simulation.users.SimulatedUser`.
* **Plays.** Before ranking, every candidate is played once in display order;
  with probability 0.3 the two best-looking candidates are compared again (the
  first is replayed). The favorite, when there is one, is replayed with
  probability 0.5.
* **Favorite.** When the best candidate of a query is better (true reward)
  than the current favorite, it becomes the favorite, before the ranking is
  submitted.
* **Predicted best.** From the third query of a trial on, the person asks for
  the predicted best with probability 0.25 per query and plays it.
* **Finish.** Once finishing is allowed, the person presses "finish" when the
  best candidate seen in the trial is in the top ``satisfaction`` share of the
  domain by their own reward (default: top 2 %), else goes on to the last
  iteration. ``finish="never"`` always runs to ``max_iterations``.
* **Questionnaire.** Every item answers a latent value in [0, 1] mapped onto
  the protocol's scale, plus Gaussian noise of one scale point per 8 points of
  scale width (none with ``deterministic`` noise), rounded and clipped. The
  latent value: for behavioural-adaptation items (construct ``BA``), 0.5 plus
  the change in mean reward percentile between the trial's first and last
  query; for every other construct (ease of use, ``EOU``), the last query's
  mean reward percentile.
* **Block ranking.** Trials are ranked by the mean reward percentile of their
  last query (best first), with Plackett-Luce noise on that percentile under
  ``plackett-luce``.
* **Online studies.** The device screen reports a 1440 × 900 desktop with a
  mouse that plays the clips. A *careless* person (probability ``fail_checks``)
  picks a wrong option on every comprehension question (so a protocol with a
  comprehension check screens them out) and answers attention checks with
  another value than instructed; everyone else answers both as the protocol
  wants. Survey items get an answer within their bounds (10 % "prefer not to
  say" where offered). Every candidate played is also reported as viewed to
  the end. A person who *abandons* (probability ``abandon``) stops after a
  uniformly drawn one of their session's state-changing steps and sends
  nothing more.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from preflab.simulation.users import SimulatedUser

Noise = Literal["deterministic", "plackett-luce"]
FinishPolicy = Literal["satisfied", "never"]

REPLAY_PROBABILITY = 0.3
FAVORITE_REPLAY_PROBABILITY = 0.5
PREDICTED_BEST_PROBABILITY = 0.25
PREDICTED_BEST_FROM_ITERATION = 2


def _stable(text: str) -> int:
    return zlib.crc32(text.encode("utf-8"))


@dataclass
class TrialMemory:
    """What the person remembers of one trial (its hidden reward and what they saw)."""

    trial_id: str
    domain: str
    variant: str
    omega: np.ndarray
    first_quality: float | None = None  # mean reward percentile of the first query
    last_quality: float | None = None  # of the latest query
    best_seen: float = 0.0  # highest reward percentile of any candidate seen
    favorite_reward: float | None = None


@dataclass
class Persona:
    """One simulated participant; every decision comes from its own seeded generator."""

    seed: int
    number: int
    noise: Noise = "deterministic"
    rationality: float = 10.0
    finish: FinishPolicy = "satisfied"
    satisfaction: float = 0.98
    careless: bool = False
    rng: np.random.Generator = field(init=False)
    trials: dict[str, TrialMemory] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.noise not in ("deterministic", "plackett-luce"):
            raise ValueError(
                f"noise must be 'deterministic' or 'plackett-luce', got {self.noise!r}"
            )
        if not self.rationality > 0:
            raise ValueError(f"rationality must be positive, got {self.rationality}")
        if not 0.0 < self.satisfaction <= 1.0:
            raise ValueError(f"satisfaction must be in (0, 1], got {self.satisfaction}")
        self.rng = np.random.default_rng([self.seed, self.number, 0])

    # ------------------------------------------------------------ hidden reward

    def omega(self, domain: str, variant: str, dim: int) -> np.ndarray:
        """The hidden reward vector for this domain and variant (unit norm, seeded)."""
        rng = np.random.default_rng([self.seed, self.number, _stable(f"{domain}/{variant}")])
        v = rng.standard_normal(dim)
        return np.asarray(v / np.linalg.norm(v), dtype=np.float64)

    def memory(self, trial: dict[str, Any], features: np.ndarray) -> TrialMemory:
        mem = self.trials.get(trial["id"])
        if mem is None:
            omega = self.omega(trial["domain"], trial["variant"], features.shape[1])
            mem = TrialMemory(trial["id"], trial["domain"], trial["variant"], omega)
            self.trials[trial["id"]] = mem
        return mem

    # ------------------------------------------------------------ one query

    def rank(self, mem: TrialMemory, shown: np.ndarray) -> list[int]:
        """Display positions, most preferred first."""
        user = SimulatedUser(
            mem.omega, rng=self.rng, noise=self.noise, rationality=self.rationality
        )
        return [int(i) for i in user.rank(shown)]

    def plays(self, mem: TrialMemory, shown: np.ndarray) -> list[int]:
        """Display positions in the order the person plays them before ranking."""
        order = list(range(len(shown)))
        if len(shown) >= 2 and self.rng.random() < REPLAY_PROBABILITY:
            rewards = shown @ mem.omega
            top_two = np.argsort(-rewards, kind="stable")[:2]
            order += [int(top_two[0])]
        return order

    def replays_favorite(self) -> bool:
        return bool(self.rng.random() < FAVORITE_REPLAY_PROBABILITY)

    def views_predicted_best(self, iteration: int) -> bool:
        return iteration >= PREDICTED_BEST_FROM_ITERATION and bool(
            self.rng.random() < PREDICTED_BEST_PROBABILITY
        )

    def observe(self, mem: TrialMemory, shown: np.ndarray, features: np.ndarray) -> None:
        """Remember how good this query looked (reward percentiles within the domain)."""
        pct = percentiles(features @ mem.omega, shown @ mem.omega)
        quality = float(np.mean(pct))
        if mem.first_quality is None:
            mem.first_quality = quality
        mem.last_quality = quality
        mem.best_seen = max(mem.best_seen, float(np.max(pct)))

    def new_favorite(self, mem: TrialMemory, shown: np.ndarray, ranking: list[int]) -> int | None:
        """Display position of a candidate to make the favorite, or None to keep the current."""
        top = ranking[0]
        reward = float(shown[top] @ mem.omega)
        if mem.favorite_reward is None or reward > mem.favorite_reward:
            mem.favorite_reward = reward
            return top
        return None

    def wants_to_finish(self, mem: TrialMemory) -> bool:
        return self.finish == "satisfied" and mem.best_seen >= self.satisfaction

    # ------------------------------------------------------------ after a trial

    def likert(
        self, mem: TrialMemory | None, items: list[dict[str, Any]], scale: dict[str, Any]
    ) -> dict[str, int]:
        """Answers {item id: value} on the protocol's scale (see the module docstring)."""
        lo, hi = int(scale["min"]), int(scale["max"])
        last = 0.5 if mem is None or mem.last_quality is None else mem.last_quality
        first = last if mem is None or mem.first_quality is None else mem.first_quality
        answers: dict[str, int] = {}
        for item in items:
            latent = 0.5 + (last - first) if item.get("construct") == "BA" else last
            value = lo + (hi - lo) * min(max(latent, 0.0), 1.0)
            if self.noise == "plackett-luce":
                value += self.rng.normal(0.0, (hi - lo) / 8.0)
            answers[str(item["id"])] = int(min(max(round(value), lo), hi))
        return answers

    def attention(
        self,
        answers: dict[str, int],
        items: list[dict[str, Any]],
        instructed: dict[str, int],
        scale: dict[str, Any],
    ) -> dict[str, int]:
        """Answer attention-check items: as instructed, or (careless) with another value."""
        lo, hi = int(scale["min"]), int(scale["max"])
        out = dict(answers)
        for item in items:
            wanted = instructed.get(str(item["id"]))
            if wanted is None:
                continue
            if self.careless:
                others = [v for v in range(lo, hi + 1) if v != wanted]
                out[str(item["id"])] = int(others[int(self.rng.integers(len(others)))])
            else:
                out[str(item["id"])] = wanted
        return out

    def comprehension(
        self, questions: list[dict[str, Any]], correct: dict[str, str]
    ) -> dict[str, str]:
        """The options chosen: the correct ones, or (careless) a wrong one for each question."""
        answers = {}
        for q in questions:
            right = correct[q["id"]]
            wrong = [o for o in q["options"] if o != right]
            answers[q["id"]] = wrong[int(self.rng.integers(len(wrong)))] if self.careless else right
        return answers

    def survey(self, items: list[dict[str, Any]]) -> tuple[dict[str, Any], list[str]]:
        """(answers, items preferred not to say) for a survey, each within its bounds."""
        answers: dict[str, Any] = {}
        declined = []
        for item in items:
            if item["prefer_not_to_say"] and self.rng.random() < 0.1:
                declined.append(item["id"])
                continue
            kind = item["kind"]
            if kind == "single":
                answers[item["id"]] = item["options"][int(self.rng.integers(len(item["options"])))]
            elif kind == "multiple":
                chosen = [o for o in item["options"] if self.rng.random() < 0.5]
                answers[item["id"]] = chosen or [item["options"][0]]
            elif kind == "number":
                lo = item["min"] if item["min"] is not None else 0.0
                hi = item["max"] if item["max"] is not None else lo + 100.0
                value = float(self.rng.uniform(lo, hi))
                answers[item["id"]] = round(value) if item["integer"] else value
            else:
                answers[item["id"]] = "No comment."[: item["max_length"]]
        return answers, declined

    def rank_trials(self, trial_ids: list[str]) -> list[str]:
        """The block's trial ids, most preferred first."""
        scores = np.array([self._experience(t) for t in trial_ids])
        if self.noise == "plackett-luce":
            scores = self.rationality * scores + self.rng.gumbel(size=len(scores))
        order = np.argsort(-scores, kind="stable")
        return [trial_ids[int(i)] for i in order]

    def _experience(self, trial_id: str) -> float:
        mem = self.trials.get(trial_id)
        return 0.5 if mem is None or mem.last_quality is None else mem.last_quality


def percentiles(population: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Share of ``population`` strictly below each value (0 = worst item, ~1 = best)."""
    ordered = np.sort(population)
    return np.searchsorted(ordered, values, side="left") / max(len(ordered) - 1, 1)
