"""The participant's state as read in one go, at the start of every action."""

from __future__ import annotations

from dataclasses import dataclass, field
from datetime import datetime
from typing import Any

from sqlalchemy import bindparam, select
from sqlalchemy.orm import Session

from preflab.db.models import (
    Candidate,
    ComprehensionAttempt,
    DeviceCheckResult,
    Participant,
    Query,
    Study,
    Trial,
)
from preflab.db.types import utcnow
from preflab.enums import Outcome, QueryStatus, Step
from preflab.protocols import Protocol
from preflab.services.activity import effective_outcome
from preflab.services.auth import find_participant_and_archive
from preflab.services.context import ServerContext
from preflab.services.session.flow import TRIAL_STEPS


@dataclass
class Snapshot:
    """One consistent view of a participant, read in a single transaction."""

    participant: Participant
    study: Study
    protocol: Protocol
    trials: list[Trial]
    query: Query | None  # the pending query of the current trial (step "ranking")
    candidates: list[Candidate]  # of that query, in display order
    read_at: datetime = field(default_factory=utcnow)
    # The comprehension attempts so far (read at step "comprehension" only).
    comprehension_attempts: list[ComprehensionAttempt] = field(default_factory=list)
    # The latest run of the device screen (read at step "device_check" only).
    last_device_check: DeviceCheckResult | None = None
    archived: bool = False  # the study is archived: nothing may change

    @property
    def outcome(self) -> str | None:
        """How the session ended, as of the read (None while it goes on)."""
        return effective_outcome(self.participant, self.protocol, self.read_at)

    @property
    def expired(self) -> bool:
        """Timed out, and the protocol does not let a timed-out participant resume."""
        return (
            self.outcome == Outcome.timed_out and not self.protocol.assignment.resume_after_timeout
        )

    @property
    def step(self) -> str:
        """The step to show: the stored one, or ``done`` for an expired session."""
        return Step.done if self.expired else self.participant.step

    @property
    def trial(self) -> Trial | None:
        """The current trial, at the steps that belong to one."""
        if self.step in TRIAL_STEPS:
            return self.trials[self.participant.trial_position]
        return None

    def current_trial(self) -> Trial:
        """The current trial, for code that runs only at a trial's steps."""
        trial = self.trial
        assert trial is not None, f"no current trial at step {self.step!r}"
        return trial

    def rows(self) -> list[Any]:
        """The ORM rows of this state (the study is shared, read-only, and not among them)."""
        rows: list[Any] = [self.participant, *self.trials, *self.candidates]
        return rows if self.query is None else [*rows, self.query]

    def block_trials(self, block_position: int) -> list[Trial]:
        return [t for t in self.trials if t.block_position == block_position]


# The statements every action's read runs, built once and executed with parameters.
_TRIALS = (
    select(Trial)
    .where(Trial.participant_id == bindparam("participant_id"))
    .order_by(Trial.position)
)
# The pending query and its candidates in one statement (one round trip fewer on every
# request at the ranking step).
_PENDING_QUERY = (
    select(Query, Candidate)
    .join(Candidate, Candidate.query_id == Query.id)
    .where(Query.trial_id == bindparam("trial_id"), Query.status == QueryStatus.pending)
    .order_by(Candidate.position)
)


def read_snapshot(s: Session, ctx: ServerContext, *, token: str) -> Snapshot:
    """The participant with this link token and everything its current step shows."""
    # The archive mark is read fresh, not from the study cached in the process.
    participant, archived_at = find_participant_and_archive(s, token)
    study = ctx.study(s, participant.study_id)
    trials = list(s.scalars(_TRIALS, {"participant_id": participant.id}))
    query = None
    candidates: list[Candidate] = []
    if participant.step == Step.ranking:
        trial = trials[participant.trial_position]
        rows = s.execute(_PENDING_QUERY, {"trial_id": trial.id}).all()
        assert rows, f"trial {trial.id} is active without a pending query"
        query = rows[0][0]
        candidates = [candidate for _, candidate in rows]
    attempts: list[ComprehensionAttempt] = []
    if participant.step == Step.comprehension:
        attempts = list(
            s.scalars(
                select(ComprehensionAttempt)
                .where(ComprehensionAttempt.participant_id == participant.id)
                .order_by(ComprehensionAttempt.attempt)
            )
        )
    last_check = None
    if participant.step == Step.device_check:
        last_check = s.scalar(
            select(DeviceCheckResult)
            .where(DeviceCheckResult.participant_id == participant.id)
            .order_by(DeviceCheckResult.id.desc())
            .limit(1)
        )
    return Snapshot(
        participant,
        study,
        ctx.protocol_of(study),
        trials,
        query,
        candidates,
        comprehension_attempts=attempts,
        last_device_check=last_check,
        archived=archived_at is not None,
    )
