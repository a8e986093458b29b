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
    """Where a participant is in the study, in the order a session passes through them.

    ``device_check``, ``comprehension`` and ``survey`` appear only when the protocol asks
    for them; a survey comes right after consent (``when: before_trials``) or here, after
    the last trial.
    """

    device_check = "device_check"
    consent = "consent"
    instructions = "instructions"
    comprehension = "comprehension"
    ranking = "ranking"
    questionnaire = "questionnaire"
    block_ranking = "block_ranking"
    survey = "survey"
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


class StimulusKind(StrEnum):
    """What a participant is shown for one item of a domain.

    ``video``, ``image`` and ``audio`` are media files served through a signed
    ``/clips/...`` link (rendered on request, or copied in when the domain was
    imported); ``live`` items are drawn in the browser by a front-end renderer
    module from the item's parameters, so nothing is rendered on the server.
    """

    video = "video"
    image = "image"
    audio = "audio"
    live = "live"


class ClientEventKind(StrEnum):
    clip_error = "clip_error"  # a clip failed to load in the participant's browser


class Outcome(StrEnum):
    """How a participant's session ended."""

    completed = "completed"
    declined = "declined"  # consent declined
    screened_out = "screened_out"  # failed the device check or the comprehension check
    timed_out = "timed_out"  # inactive past the protocol's activity timeout


class EnrolmentStatus(StrEnum):
    """Whether the public study link takes new participants."""

    open = "open"
    paused = "paused"  # for now: the page asks people to come back later
    closed = "closed"


class ParticipantSource(StrEnum):
    """How a participant came to exist."""

    researcher = "researcher"  # a link made by the researcher (dashboard, API, CLI)
    public_link = "join"  # the public study link /join/<study_key>
    enrol = "enrol"  # the researcher API's enrol endpoint (e.g. a panel integration)


class ArrivalOutcome(StrEnum):
    """What one visit to the public study link came to (see ``db.models.Arrival``)."""

    enrolled = "enrolled"  # a new participant was made
    resumed = "resumed"  # the same browser, or the panel attempt already on record
    # The panel id of an existing participant from another browser and another panel
    # attempt: refused, and nothing of that participant's was shown.
    conflict = "conflict"


class ViewEventKind(StrEnum):
    """What the clip player reports."""

    play = "play"
    pause = "pause"
    seek = "seek"
    ended = "ended"


class Correction(StrEnum):
    """How `preflab analyze` corrects a family of pairwise tests for multiple comparisons."""

    holm = "holm"
    bonferroni = "bonferroni"
    fdr_bh = "fdr_bh"  # Benjamini-Hochberg
    none = "none"


class ZeroMethod(StrEnum):
    """Zero differences in the Wilcoxon signed-rank test: dropped, or ranked then dropped."""

    wilcox = "wilcox"
    pratt = "pratt"


class ApiDocs(StrEnum):
    """Who may read the API schema and its docs page (setting ``PREFLAB_API_DOCS``)."""

    off = "off"  # neither is served
    researcher = "researcher"  # the schema needs the researcher token
    open = "open"  # anyone (the default in development mode)


class ClipsState(StrEnum):
    """Whether the server serves rendered clips (the health check's ``clips``)."""

    ok = "ok"
    # The clip cache cannot be written: clips already in it are served, others answer 503.
    degraded = "degraded"
    off = "off"  # no clip renderer (clips disabled, or the robots package missing)


def values(enum: type[StrEnum]) -> tuple[str, ...]:
    """The string values of ``enum``, in declaration order."""
    return tuple(member.value for member in enum)
