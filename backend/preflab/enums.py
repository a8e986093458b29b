"""The named values PrefLab stores and sends, declared once.

The database holds them as strings (with check constraints built from these
enums, see ``db/models.py``), the API schemas type their fields with them (so
they reach the OpenAPI document and the generated TypeScript types), and the
services compare against them. Each is a ``StrEnum``: a member equals its
string value, so rows read back as plain strings compare equal.
"""

from __future__ import annotations

from enum import StrEnum


class Step(StrEnum):
    """Where a participant is in the study, in the order a session passes through them."""

    consent = "consent"
    instructions = "instructions"
    ranking = "ranking"
    questionnaire = "questionnaire"
    block_ranking = "block_ranking"
    done = "done"


class TrialStatus(StrEnum):
    pending = "pending"
    active = "active"
    finished = "finished"


class FinishReason(StrEnum):
    """Why a trial ended: the participant pressed finish, or its last ranking arrived."""

    participant = "participant"
    max_iterations = "max_iterations"


class QueryStatus(StrEnum):
    pending = "pending"  # shown, awaiting its ranking
    answered = "answered"
    closed = "closed"  # shown, never ranked (the trial was finished)


class PlayKind(StrEnum):
    """Which clip a play was of."""

    candidate = "candidate"
    favorite = "favorite"
    predicted_best = "predicted_best"


class ClientEventKind(StrEnum):
    clip_error = "clip_error"  # a clip failed to load in the participant's browser


class CompletionStatus(StrEnum):
    completed = "completed"
    declined = "declined"


class ApiDocs(StrEnum):
    """Who may read the API schema and its docs page (setting ``PREFLAB_API_DOCS``)."""

    off = "off"  # neither is served
    researcher = "researcher"  # the schema needs the researcher token
    open = "open"  # anyone (the default in development mode)


def values(enum: type[StrEnum]) -> tuple[str, ...]:
    """The string values of ``enum``, in declaration order."""
    return tuple(member.value for member in enum)
