"""Who holds a place in the balance of conditions: completed and active sessions.

Declined, screened-out and timed-out sessions stop counting, so their
condition order goes to the next person. "Active" depends on how the
participant came:

- a link the researcher made (dashboard, API, CLI) holds its place until its
  session ends: labs hand such links out in advance;
- a participant who arrived through the public link (or the enrol endpoint)
  is active while they keep acting: once nothing has happened for the
  protocol's ``assignment.activity_timeout_minutes`` they are timed out.

Timing out is decided from what is stored (the latest action) and written
lazily: at the next assignment in the study (``participants.mark_timed_out``),
and when the participant comes back.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass
from datetime import datetime, timedelta

from preflab.db.models import Participant
from preflab.enums import Outcome, ParticipantSource, Step
from preflab.protocols import Protocol

# Outcomes that give a participant's place back.
DROPPED = frozenset({Outcome.declined, Outcome.screened_out, Outcome.timed_out})


def last_activity(p: Participant) -> datetime:
    return p.last_seen_at or p.created_at


def times_out(p: Participant) -> bool:
    """Whether this participant can time out (arrived through the public link or enrol)."""
    return p.source != ParticipantSource.researcher


def timeout_of(p: Participant, protocol: Protocol) -> timedelta:
    """How long this participant may stay idle: shorter for one who never acted at all."""
    a = protocol.assignment
    minutes = a.activity_timeout_minutes if p.last_seen_at else a.unstarted_timeout_minutes
    return timedelta(minutes=minutes)


def idle_past_timeout(p: Participant, protocol: Protocol, now: datetime) -> bool:
    return times_out(p) and p.step != Step.done and last_activity(p) < now - timeout_of(p, protocol)


def effective_outcome(p: Participant, protocol: Protocol, now: datetime) -> str | None:
    """How the session ended, as of ``now`` (None while it goes on).

    The stored outcome, except that a participant idle past the timeout is
    timed out even before that is written, and one marked timed out who has
    acted since is active again.
    """
    if p.outcome == Outcome.timed_out or (p.outcome is None and p.step != Step.done):
        return Outcome.timed_out if idle_past_timeout(p, protocol, now) else None
    return p.outcome


def holds_place(p: Participant, protocol: Protocol, now: datetime) -> bool:
    return effective_outcome(p, protocol, now) not in DROPPED


@dataclass(frozen=True)
class Places:
    """Per condition key: completed, active and dropped participants (of one kind)."""

    completed: Counter[str]
    active: Counter[str]
    dropped: Counter[str]

    def held(self, key: str) -> int:
        return self.completed[key] + self.active[key]

    @property
    def total_held(self) -> int:
        return sum(self.completed.values()) + sum(self.active.values())


def count_places(participants: Iterable[Participant], protocol: Protocol, now: datetime) -> Places:
    completed: Counter[str] = Counter()
    active: Counter[str] = Counter()
    dropped: Counter[str] = Counter()
    for p in participants:
        outcome = effective_outcome(p, protocol, now)
        if outcome == Outcome.completed:
            completed[p.condition_key] += 1
        elif outcome in DROPPED:
            dropped[p.condition_key] += 1
        else:
            active[p.condition_key] += 1
    return Places(completed, active, dropped)
