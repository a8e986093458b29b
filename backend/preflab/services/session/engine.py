"""The engine every state-changing action goes through: a plan of steps, stored under a claim.

An action (``actions``, ``checks``) decides a :class:`Plan` from the
participant's snapshot: a list of steps (:class:`PlanStep`), each one part of
the change, as an oTree ``Page`` is one screen: the action's own change
(:class:`Change`), a ranking (``ranking.RankingStep``), and where the
participant goes next, as ``flow`` names it (:class:`Move`, or the start of a
trial, ``trial_start.TrialStart``). The engine knows no use case (where a
ranking goes, step by step: ``ranking``'s module docstring); it runs the
steps' hooks in the plan's order:

1. read the participant's state in one consistent snapshot and decide the
   plan (validation errors are raised here, before any work);
2. ``compute``: the expensive part, if any (stepping the optimizer,
   generating the next query), outside any database transaction;
3. in one short write transaction, *claim* the participant
   (``store.claim_participant``: ``UPDATE participants SET version = v + 1
   WHERE id = ? AND version = v``, ``v`` from step 1), then ``apply`` each
   step (the snapshot's rows change as objects, flushed once; new rows are
   written by ``store``), build the answer (the session document) and let
   each step store what keeps it (``answered``: a ranking is stored with its
   answer, so a resend is answered the same). If the claim fails, another
   request (possibly in another server process) changed this participant in
   the meantime: every step is ``abandon``-ed and the action is decided afresh
   from the new state (so a duplicate submit then finds its own earlier
   response);
4. ``after_commit``: the process's caches learn the stored state.

Within a process, requests of one participant also queue on a lock, so the
retry in 3 only happens across processes. Actions that only append an event
row (plays, client events, predicted-best views) do not change the state a
plan is decided from and take a shorter path (``events.record_event``).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from datetime import datetime
from typing import Any

from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from preflab.db.models import Participant
from preflab.db.types import utcnow
from preflab.enums import Outcome, Step
from preflab.errors import ConcurrentUpdate, PrefLabError, StudyArchived, WrongStep
from preflab.schemas.participant import SessionDocument
from preflab.services.context import ServerContext
from preflab.services.session.document import build_document
from preflab.services.session.flow import Action, Transition, refusal
from preflab.services.session.snapshot import Snapshot, read_snapshot
from preflab.services.session.store import claim_participant
from preflab.services.session.warm import warm_first_query

# Marks the end of a phase of an action's work, for the Server-Timing header.
Lap = Callable[[str], None]


class PlanStep:
    """One part of a planned change; the engine calls each hook of every step, in order.

    A step defines ``apply`` and the other hooks it needs (by default they do nothing).
    """

    def compute(self, lap: Lap) -> None:
        """The expensive part, outside any transaction; ``lap(phase)`` ends each phase."""

    def apply(self, s: Session, snap: Snapshot, now: datetime) -> None:
        """The change, under the participant's claim: the snapshot's rows as objects (the
        engine flushes them), new rows through ``store``."""
        raise NotImplementedError

    def answered(self, s: Session, doc: SessionDocument) -> None:
        """Still under the claim, once the answer (``doc``) is built: what stores it."""

    def abandon(self) -> None:
        """The change was not stored (a lost claim, an error): drop what ``compute`` left."""

    def after_commit(self) -> None:
        """The change is stored: tell the process's caches."""


@dataclass
class Change(PlanStep):
    """An action's own change (the rows it adds, the columns it sets), as a function."""

    change: Callable[[Session, Snapshot, datetime], None]

    def apply(self, s: Session, snap: Snapshot, now: datetime) -> None:
        self.change(s, snap, now)


@dataclass
class Move(PlanStep):
    """Moving the participant to a transition's step (and outcome, when it ends the session).

    A transition that starts a trial is a ``trial_start.TrialStart`` instead.
    """

    transition: Transition

    def apply(self, s: Session, snap: Snapshot, now: datetime) -> None:
        participant, transition = snap.participant, self.transition
        participant.step = transition.step
        if transition.outcome is not None:
            participant.outcome = transition.outcome
            participant.outcome_at = now
            participant.outcome_reason = transition.reason
            if transition.outcome == Outcome.completed:
                participant.completed_at = now


@dataclass
class Plan:
    """A change decided from one snapshot; applied only if that snapshot is still current."""

    steps: list[PlanStep]

    def compute(self, lap: Lap) -> None:
        for step in self.steps:
            step.compute(lap)

    def apply(self, s: Session, snap: Snapshot, now: datetime) -> None:
        for step in self.steps:
            step.apply(s, snap, now)
        resume(snap.participant)

    def answered(self, s: Session, doc: SessionDocument) -> None:
        for step in self.steps:
            step.answered(s, doc)

    def abandon(self) -> None:
        for step in self.steps:
            step.abandon()

    def after_commit(self) -> None:
        for step in self.steps:
            step.after_commit()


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
            doc = _attempt(ctx, token, prepare, clock)
            if doc is not None:
                return doc
    raise concurrent_update()


def _attempt(
    ctx: ServerContext,
    token: str,
    prepare: Callable[[Session, Snapshot], Plan | SessionDocument],
    clock: _Clock,
) -> SessionDocument | None:
    """One try of :func:`run_action`: the answer, or None when the snapshot went stale."""
    with ctx.db.read() as s:
        snap = read_snapshot(s, ctx, token=token)
        plan = prepare(s, snap)
        participant_id, version = snap.participant.id, snap.participant.version
    clock.lap("read")
    if isinstance(plan, SessionDocument):
        return plan  # nothing to change (an already-applied request)
    plan.compute(clock.lap)
    try:
        doc = _store(ctx, plan, snap, participant_id, version)
    except IntegrityError:
        # A unique constraint caught a race the claim did not (it cannot
        # happen with the claim in place, but never store half a change).
        plan.abandon()
        return None
    except BaseException:
        plan.abandon()
        raise
    finally:
        clock.lap("write")
    if doc is None:
        return None
    plan.after_commit()
    # Consent given, a trial's questionnaire reached: the next trial's first clips.
    warm_first_query(ctx, snap)
    return doc


def _store(
    ctx: ServerContext, plan: Plan, snap: Snapshot, participant_id: int, version: int
) -> SessionDocument | None:
    """The write transaction: claim, apply, answer (None, abandoned, if the claim failed)."""
    with ctx.db.write() as s:
        now = utcnow()
        if not claim_participant(s, participant_id, version, now):
            plan.abandon()
            return None
        # The claim proves that nothing of this participant changed since the
        # snapshot, so its objects are attached here as they were read (no second
        # load) and the document is built from them once changed.
        s.add_all(snap.rows())
        plan.apply(s, snap, now)
        s.flush()
        doc = build_document(ctx, snap)
        plan.answered(s, doc)
    return doc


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
