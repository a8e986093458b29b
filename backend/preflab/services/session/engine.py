"""The plan / claim / retry machinery every state-changing action goes through.

How a change is made:

1. read the participant's state in one consistent snapshot and decide what
   the action does (validation errors are raised here, before any work);
2. do the expensive part, if any (stepping the optimizer, generating the next
   query), outside any database transaction;
3. in one short write transaction, *claim* the participant with
   ``UPDATE participants SET version = v + 1 WHERE id = ? AND version = v``
   (``v`` from step 1) and store everything: the response, the next query,
   the optimizer state and the new step. If the claim fails, another request
   (possibly in another server process) changed this participant in the
   meantime: everything is discarded and the action is decided afresh from
   the new state (so a duplicate submit then finds its own earlier response).

Within a process, requests of one participant also queue on a lock, so the
retry in 3 only happens across processes. Actions that only append an event
row (plays, client events, predicted-best views) do not change the state a
plan is decided from and take a shorter path (``actions.record_event``).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import datetime
from typing import Any

import numpy as np
from sqlalchemy import bindparam, insert, update
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from preflab.db.models import Candidate, Participant, Query, Ranking, Trial, table_of
from preflab.db.types import utcnow
from preflab.domains import Domain
from preflab.enums import FinishReason, Outcome, QueryStatus, Step, TrialStatus
from preflab.errors import ConcurrentUpdate, PrefLabError, StudyArchived, WrongStep
from preflab.protocols import Protocol
from preflab.schemas.participant import SessionDocument
from preflab.services.context import ServerContext
from preflab.services.optimizer import CachedOptimizer, TrialOptimizer, split_parts
from preflab.services.session.document import build_document
from preflab.services.session.flow import Action, Transition, refusal
from preflab.services.session.snapshot import Snapshot, read_snapshot
from preflab.services.session.store import add_query, write_parts
from preflab.services.session.warm import warm_first_query

# Marks the end of a phase of an action's work, for the Server-Timing header.
Lap = Callable[[str], None]


@dataclass
class TrialStart:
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
        self.ctx.prefetch(self.domain, self.variant, self.items)


@dataclass
class RankingStep:
    """Telling a trial's optimizer a ranking, then asking for the next query (unless last)."""

    ctx: ServerContext
    protocol: Protocol
    trial: Trial  # the snapshot's row (attached to the write transaction when applied)
    domain: Domain
    query: Query
    candidates: list[Candidate]
    ranking: list[str]
    plays: dict[str, int]
    elapsed_ms: int | None
    client_timing: dict[str, Any] | None
    client_event_id: str
    cached: CachedOptimizer | None
    stored: dict[str, bytes] | None  # the stored state parts, when not cached
    shown: list[list[int]]  # the item sets of the trial's queries so far, this one included
    optimizer: TrialOptimizer | None = None
    mean: list[float] = field(default_factory=list)
    best: int = 0
    next_points: list[list[float]] | None = None
    next_items: list[int] | None = None
    parts: dict[str, bytes] = field(default_factory=dict)
    old_parts: dict[str, bytes] = field(default_factory=dict)
    state_version: int = 0
    row: dict[str, Any] | None = None

    @property
    def is_last(self) -> bool:
        return self.trial.iterations + 1 >= self.protocol.trials.max_iterations

    def compute(self, lap: Lap) -> None:
        if self.cached is not None:
            opt, self.old_parts = self.cached.optimizer, self.cached.parts
        else:
            assert self.stored is not None
            opt = TrialOptimizer.from_parts(
                algorithm=self.trial.algorithm,
                dim=self.domain.dim,
                k=self.protocol.optimizer.k,
                parts=self.stored,
            )
            self.old_parts = self.stored
        lap("decode")
        shown = np.array([c.features for c in self.candidates], dtype=np.float64)
        order = [c.id for c in self.candidates]
        opt.tell(shown, [order.index(cid) for cid in self.ranking])
        lap("tell")
        self.mean, self.best = opt.estimate(self.domain.features)
        lap("estimate")
        if not self.is_last:
            self.next_points, self.next_items = opt.ask(self.domain.features, shown=self.shown)
            # Queued now, not after the write: the clips start rendering while the ranking
            # is stored (were the store to fail, a few renders would be spent for nothing).
            self.ctx.prefetch(self.domain, self.trial.variant, self.next_items)
        lap("ask")
        self.parts = split_parts(opt.state_dicts())
        self.optimizer = opt
        lap("encode")

    def apply(self, s: Session, snap: Snapshot, now: datetime) -> None:
        trial = snap.trial
        assert trial is not None and snap.query is not None and snap.query.id == self.query.id
        snap.query.status = QueryStatus.answered
        # Inserted in finalize(), once the answer it stores is known.
        self.row = {
            "participant_id": snap.participant.id,
            "trial_id": trial.id,
            "query_id": self.query.id,
            "iteration": trial.iterations,
            "client_event_id": self.client_event_id,
            "ranking": self.ranking,
            "plays": {c.id: int(self.plays.get(c.id, 0)) for c in self.candidates},
            "elapsed_ms": self.elapsed_ms,
            "client_timing": self.client_timing,
            "received_at": now,
            "belief_mean": self.mean,
            "predicted_best": self.best,
        }
        trial.iterations += 1
        trial.belief_mean = self.mean
        trial.predicted_best = self.best
        if self.next_items is not None:
            assert self.next_points is not None
            snap.query, snap.candidates = add_query(
                s,
                trial_id=trial.id,
                iteration=trial.iterations,
                points=self.next_points,
                items=self.next_items,
                features=self.domain.features,
                now=now,
            )
        else:
            snap.query, snap.candidates = None, []
            trial.status = TrialStatus.finished
            trial.finished_at = now
            trial.finish_reason = FinishReason.max_iterations
        write_parts(s, trial.id, self.parts, old=self.old_parts, now=now)
        trial.state_version = self.state_version = trial.state_version + 1

    def finalize(self, s: Session, doc: SessionDocument) -> None:
        """Store the ranking with the answer it gets (a resend is answered the same)."""
        assert self.row is not None
        answer = doc.model_dump(mode="json", by_alias=True)
        s.connection().execute(_RANKING, {**self.row, "answer": answer})

    def after_commit(self) -> None:
        assert self.optimizer is not None
        if self.next_items is None:
            self.ctx.optimizers.discard(self.trial.id)
            return
        self.ctx.optimizers.put(
            self.trial.id,
            CachedOptimizer(
                self.state_version,
                self.optimizer,
                self.parts,
                [*self.shown, list(self.next_items)],
            ),
        )


@dataclass
class Plan:
    """A change decided from one snapshot; applied only if that snapshot is still current."""

    mutate: Callable[[Session, Snapshot, datetime], None] | None = None
    ranking: RankingStep | None = None
    transition: Transition | None = None
    start: TrialStart | None = None

    def compute(self, lap: Lap) -> None:
        if self.ranking is not None:
            self.ranking.compute(lap)
        if self.start is not None:
            self.start.compute(lap)

    def apply(self, s: Session, snap: Snapshot, now: datetime) -> None:
        if self.mutate is not None:
            self.mutate(s, snap, now)
        if self.ranking is not None:
            self.ranking.apply(s, snap, now)
        if self.start is not None:
            self.start.apply(s, snap, now)
        elif self.transition is not None:
            snap.participant.step = self.transition.step
            outcome = self.transition.outcome
            if outcome is not None:
                snap.participant.outcome = outcome
                snap.participant.outcome_at = now
                snap.participant.outcome_reason = self.transition.reason
                if outcome == Outcome.completed:
                    snap.participant.completed_at = now
        resume(snap.participant)

    def abandon(self) -> None:
        # The optimizer was stepped for a change that was not stored: drop it.
        if self.ranking is not None:
            self.ranking.ctx.optimizers.discard(self.ranking.trial.id)

    def after_commit(self) -> None:
        if self.ranking is not None:
            self.ranking.after_commit()
        if self.start is not None:
            self.start.after_commit()


def plan_transition(
    ctx: ServerContext,
    snap: Snapshot,
    transition: Transition,
    mutate: Callable[[Session, Snapshot, datetime], None] | None = None,
    ranking: RankingStep | None = None,
) -> Plan:
    start = None
    if transition.start is not None:
        trial = snap.trials[transition.start]
        start = TrialStart(
            ctx=ctx,
            protocol=snap.protocol,
            trial_id=trial.id,
            algorithm=trial.algorithm,
            seed=trial.seed,
            variant=trial.variant,
            domain=ctx.domain_of(snap.study, trial.domain),
        )
    return Plan(mutate=mutate, ranking=ranking, transition=transition, start=start)


# Built once, executed with parameters: inside the write transaction (on SQLite, under
# the process's one write lock) building a statement cost as much as running it.
_participants = table_of(Participant)
_CLAIM = (
    update(_participants)
    .where(
        _participants.c.id == bindparam("claimed_id"),
        _participants.c.version == bindparam("claimed_version"),
    )
    .values(version=bindparam("new_version"), last_seen_at=bindparam("now"))
)
_RANKING = insert(table_of(Ranking))


def _claim(s: Session, participant_id: int, version: int, now: datetime) -> bool:
    result = s.connection().execute(
        _CLAIM,
        {
            "claimed_id": participant_id,
            "claimed_version": version,
            "new_version": version + 1,
            "now": now,
        },
    )
    return result.rowcount == 1


def run_action(
    ctx: ServerContext,
    token: str,
    prepare: Callable[[Session, Snapshot], Plan | SessionDocument],
    timings: dict[str, float] | None = None,
) -> SessionDocument:
    """Decide, compute, then store under the participant's version claim (see module doc).

    ``timings``, when given, receives the seconds spent waiting for the
    participant's lock, reading, computing (a ranking's: decoding the stored
    state, tell, estimate, ask, encoding) and writing, summed over retries.
    """
    clock = _Clock(timings)
    with ctx.locks.hold(token):
        clock.lap("wait")
        for _ in range(ctx.settings.submit_retries):
            with ctx.db.read() as s:
                snap = read_snapshot(s, ctx, token=token)
                plan = prepare(s, snap)
                participant_id, version = snap.participant.id, snap.participant.version
            clock.lap("read")
            if isinstance(plan, SessionDocument):
                return plan  # nothing to change (an already-applied request)
            plan.compute(clock.lap)
            try:
                with ctx.db.write() as s:
                    now = utcnow()
                    if not _claim(s, participant_id, version, now):
                        plan.abandon()
                        continue
                    # The claim proves that nothing of this participant changed since
                    # the snapshot, so its objects are attached here as they were read
                    # (no second load) and the document is built from them once changed.
                    s.add_all(snap.rows())
                    plan.apply(s, snap, now)
                    s.flush()
                    doc = build_document(ctx, snap)
                    if plan.ranking is not None:
                        plan.ranking.finalize(s, doc)
            except IntegrityError:
                # A unique constraint caught a race the claim did not (it cannot
                # happen with the claim in place, but never store half a change).
                plan.abandon()
                continue
            except BaseException:
                plan.abandon()
                raise
            finally:
                clock.lap("write")
            plan.after_commit()
            # Consent given, a trial's questionnaire reached: the next trial's first clips.
            warm_first_query(ctx, snap)
            return doc
    raise concurrent_update()


def concurrent_update() -> ConcurrentUpdate:
    """The error when a participant's state kept changing under every retry."""
    return ConcurrentUpdate(
        "this session is being changed by another request at the same time; try again"
    )


class _Clock:
    """Accumulates elapsed time per phase into ``into`` (does nothing without it)."""

    def __init__(self, into: dict[str, float] | None) -> None:
        self.into = into
        self.last = time.perf_counter()

    def lap(self, phase: str) -> None:
        if self.into is None:
            return
        now = time.perf_counter()
        self.into[phase] = self.into.get(phase, 0.0) + now - self.last
        self.last = now


def conflict(
    ctx: ServerContext, snap: Snapshot, cls: type[PrefLabError], message: str
) -> PrefLabError:
    """A conflict error carrying the current session document, for the client to re-render."""
    return cls(message, extra=build_document(ctx, snap).model_dump(mode="json", by_alias=True))


def resumed(participant: Participant) -> dict[str, Any]:
    """What acting again changes: a participant marked timed out who acts again is active
    again (the protocol allows it, or the action would have been refused as the session
    being over)."""
    if participant.outcome == Outcome.timed_out and participant.step != Step.done:
        return {"outcome": None, "outcome_at": None, "outcome_reason": None}
    return {}


def resume(participant: Participant) -> None:
    """Apply :func:`resumed` to the loaded row."""
    for name, value in resumed(participant).items():
        setattr(participant, name, value)


def require_allowed(ctx: ServerContext, snap: Snapshot, action: Action) -> None:
    """Refuse (409, with the current document) an action the current step does not allow."""
    if snap.archived and action != Action.log_client_event:
        raise conflict(
            ctx, snap, StudyArchived, "this study has been archived: nothing more can be stored"
        )
    reason = refusal(action, snap.step)
    if reason is not None:
        raise conflict(ctx, snap, WrongStep, reason)
