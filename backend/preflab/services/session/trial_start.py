"""The start of a trial, and the one place a transition becomes steps of a plan.

``flow`` says where the participant goes next (a ``Transition``);
:func:`plan_transition` makes that the plan's last step: an
``engine.Move`` to a step, or, when the transition starts a trial, a
:class:`TrialStart`, which computes the trial's fresh optimizer and first
query outside the transaction and stores them (``store.add_query``,
``store.write_parts``) under the claim. ``warm.warm_first_query`` forecasts
the same first query ahead, so its clips are warm when the trial starts.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import datetime

from sqlalchemy.orm import Session

from preflab.domains import Domain
from preflab.enums import Step, TrialStatus
from preflab.protocols import Protocol
from preflab.services.context import ServerContext
from preflab.services.optimizer import CachedOptimizer, TrialOptimizer, split_parts
from preflab.services.session.engine import Change, Lap, Move, Plan, PlanStep
from preflab.services.session.flow import Transition
from preflab.services.session.snapshot import Snapshot
from preflab.services.session.store import add_query, write_parts


@dataclass
class TrialStart(PlanStep):
    """Beginning a trial: a fresh optimizer from the trial seed and its first query."""

    ctx: ServerContext
    protocol: Protocol
    trial_id: str
    algorithm: str
    seed: int
    variant: str
    domain: Domain
    optimizer: TrialOptimizer | None = None
    points: list[list[float]] = field(default_factory=list)
    items: list[int] = field(default_factory=list)
    mean: list[float] = field(default_factory=list)
    best: int = 0
    parts: dict[str, bytes] = field(default_factory=dict)
    state_version: int = 1

    @classmethod
    def of(cls, ctx: ServerContext, snap: Snapshot, position: int) -> TrialStart:
        """The start of the snapshot's trial at ``position``."""
        trial = snap.trials[position]
        return cls(
            ctx=ctx,
            protocol=snap.protocol,
            trial_id=trial.id,
            algorithm=trial.algorithm,
            seed=trial.seed,
            variant=trial.variant,
            domain=ctx.domain_of(snap.study, trial.domain),
        )

    def compute(self, lap: Lap) -> None:
        opt = TrialOptimizer.fresh(
            algorithm=self.algorithm,
            dim=self.domain.dim,
            settings=self.protocol.optimizer,
            seed=self.seed,
        )
        self.mean, self.best = opt.estimate(self.domain.features)
        self.points, self.items = opt.ask(self.domain.features)
        self.parts = split_parts(opt.state_dicts())
        self.optimizer = opt
        lap("optimizer")

    def apply(self, s: Session, snap: Snapshot, now: datetime) -> None:
        trial = snap.trials[[t.id for t in snap.trials].index(self.trial_id)]
        trial.status = TrialStatus.active
        trial.started_at = now
        trial.belief_mean = self.mean
        trial.predicted_best = self.best
        snap.query, snap.candidates = add_query(
            s,
            trial_id=trial.id,
            iteration=0,
            points=self.points,
            items=self.items,
            features=self.domain.features,
            now=now,
        )
        write_parts(s, trial.id, self.parts, old={}, now=now)
        trial.state_version = self.state_version = trial.state_version + 1
        snap.participant.step = Step.ranking
        snap.participant.trial_position = trial.position

    def after_commit(self) -> None:
        assert self.optimizer is not None
        self.ctx.optimizers.put(
            self.trial_id,
            CachedOptimizer(self.state_version, self.optimizer, self.parts, [list(self.items)]),
        )
        self.ctx.prerender.prefetch(self.domain, self.variant, self.items)


def plan_transition(
    ctx: ServerContext,
    snap: Snapshot,
    transition: Transition,
    mutate: Callable[[Session, Snapshot, datetime], None] | None = None,
    ranking: PlanStep | None = None,
) -> Plan:
    """The plan of an action that moves the participant on: its own change (``mutate``),
    its ranking (``ranking.RankingStep``), then the transition."""
    steps: list[PlanStep] = []
    if mutate is not None:
        steps.append(Change(mutate))
    if ranking is not None:
        steps.append(ranking)
    if transition.start is None:
        steps.append(Move(transition))
    else:
        steps.append(TrialStart.of(ctx, snap, transition.start))
    return Plan(steps)
