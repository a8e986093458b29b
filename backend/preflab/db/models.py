"""The study database.

What participants do is stored as append-only event rows (responses, plays,
favorite changes, predicted-best views, questionnaire and block-ranking
answers); rows that describe *where* a participant is (``Participant.step``,
``Trial.status``, the latest optimizer state) are updated in place and can be
re-derived from the events. Participant-facing ids (trials, queries,
candidates) are random strings; researcher-facing ids (studies,
participants) are integers.
"""

from __future__ import annotations

from datetime import datetime
from enum import StrEnum
from typing import Any, ClassVar, cast

from sqlalchemy import (
    JSON,
    BigInteger,
    CheckConstraint,
    ForeignKey,
    Index,
    LargeBinary,
    MetaData,
    String,
    Table,
    Text,
    UniqueConstraint,
    false,
)
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column

from preflab.db.types import UTCDateTime, utcnow
from preflab.enums import (
    ArrivalOutcome,
    ClientEventKind,
    EnrolmentStatus,
    FinishReason,
    Outcome,
    ParticipantSource,
    PlayKind,
    QueryStatus,
    Step,
    TrialStatus,
    ViewEventKind,
    values,
)

# Named constraints, so that Alembic's batch mode (SQLite) can alter them.
NAMING_CONVENTION = {
    "ix": "ix_%(column_0_label)s",
    "uq": "uq_%(table_name)s_%(column_0_N_name)s",
    "ck": "ck_%(table_name)s_%(constraint_name)s",
    "fk": "fk_%(table_name)s_%(column_0_name)s_%(referred_table_name)s",
    "pk": "pk_%(table_name)s",
}


class Base(DeclarativeBase):
    metadata = MetaData(naming_convention=NAMING_CONVENTION)
    type_annotation_map: ClassVar[dict[Any, Any]] = {
        datetime: UTCDateTime(),
        dict[str, Any]: JSON,
        list[Any]: JSON,
    }


def table_of(model: type[Base]) -> Table:
    """The table a model is stored in, for plain (Core) statements on it.

    The session's hot paths insert and update with such statements, built
    once: an event or ranking row is never changed again in its transaction,
    and the unit of work cost more than the statement.
    """
    return cast(Table, model.__table__)


def one_of(
    column: str, enum: type[StrEnum], *, name: str, nullable: bool = False
) -> CheckConstraint:
    """A check constraint: ``column`` holds one of ``enum``'s values (or NULL if ``nullable``)."""
    listed = ", ".join(f"'{v}'" for v in values(enum))
    condition = f"{column} IN ({listed})"
    if nullable:
        condition = f"{column} IS NULL OR {condition}"
    return CheckConstraint(condition, name=name)


def _id(prefix: str) -> str:
    import secrets

    return f"{prefix}_{secrets.token_hex(8)}"


def new_trial_id() -> str:
    return _id("t")


def new_query_id() -> str:
    return _id("q")


def new_candidate_id() -> str:
    return _id("c")


def new_study_key() -> str:
    """The unguessable part of a study's public link (/join/<study_key>), 128 random bits."""
    import secrets

    return secrets.token_urlsafe(16)


class AdminToken(Base):
    """A researcher token; only its SHA-256 is stored."""

    __tablename__ = "admin_tokens"

    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(100))
    token_hash: Mapped[str] = mapped_column(String(64), unique=True)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    last_used_at: Mapped[datetime | None]
    revoked_at: Mapped[datetime | None]


class Study(Base):
    __tablename__ = "studies"
    __table_args__ = (one_of("enrolment", EnrolmentStatus, name="enrolment"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(200))
    protocol_name: Mapped[str] = mapped_column(String(64))
    protocol_source: Mapped[str] = mapped_column(String(255))
    protocol_yaml: Mapped[str] = mapped_column(Text)
    # The validated protocol as JSON: what the server runs from (the YAML file
    # may be edited later; a study keeps the version it was created with).
    protocol: Mapped[dict[str, Any]]
    seed: Mapped[int] = mapped_column(BigInteger)
    # domain name -> fingerprint of its feature matrix at creation
    domains: Mapped[dict[str, Any]]
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    # Bumped by every participant creation: serialises condition assignment.
    version: Mapped[int] = mapped_column(default=0)
    study_key: Mapped[str] = mapped_column(String(32), unique=True, default=new_study_key)
    enrolment: Mapped[str] = mapped_column(String(16), default=EnrolmentStatus.open)
    # Archived: listed apart, read-only (no new participants, sessions cannot go on).
    archived_at: Mapped[datetime | None]


class Participant(Base):
    __tablename__ = "participants"
    __table_args__ = (
        UniqueConstraint("study_id", "label"),
        UniqueConstraint("study_id", "number"),
        # One participant per person of a panel and study, compared in canonical form.
        UniqueConstraint("study_id", "external_key"),
        one_of("step", Step, name="step"),
        one_of("source", ParticipantSource, name="source"),
        one_of("outcome", Outcome, name="outcome", nullable=True),
    )

    id: Mapped[int] = mapped_column(primary_key=True)
    study_id: Mapped[int] = mapped_column(ForeignKey("studies.id"), index=True)
    number: Mapped[int]  # 0-based creation order within the study
    label: Mapped[str] = mapped_column(String(100))
    # Kept in clear (unlike researcher tokens): it is re-issued in the
    # participant's link whenever the researcher lists participants, and it
    # only grants access to that participant's own session. Requests find the
    # participant by the token's SHA-256 (an index lookup whose timing says
    # nothing about how close a guess was) and then compare in constant time.
    token: Mapped[str] = mapped_column(String(64), unique=True)
    token_hash: Mapped[str] = mapped_column(String(64), unique=True)
    # Created by a pilot or load test rather than a real person (kept apart in
    # counterbalancing, flagged in every view and export).
    simulated: Mapped[bool] = mapped_column(default=False, server_default=false())
    condition_index: Mapped[int | None]
    condition_key: Mapped[str] = mapped_column(Text)
    condition_order: Mapped[dict[str, Any]]
    step: Mapped[str] = mapped_column(String(20), default=Step.consent)
    trial_position: Mapped[int] = mapped_column(default=0)  # current trial (0-based overall)
    consented_at: Mapped[datetime | None]
    consent_declined_at: Mapped[datetime | None]
    instructions_done_at: Mapped[datetime | None]
    completed_at: Mapped[datetime | None]
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    last_seen_at: Mapped[datetime | None]
    # Optimistic concurrency: every change of this participant's state bumps it
    # with `UPDATE ... WHERE version = <read>`, so two requests (or two server
    # processes) can never both apply a change computed from the same state.
    version: Mapped[int] = mapped_column(default=0)
    source: Mapped[str] = mapped_column(
        String(16), default=ParticipantSource.researcher, server_default="researcher"
    )
    # The panel's id of the person (e.g. PROLIFIC_PID) as it first arrived, and the
    # parameters captured on that first visit (later visits: ``Arrival``).
    external_id: Mapped[str | None] = mapped_column(String(128))
    # The id in canonical form (services.enrolment.canonical_id), which identifies the
    # person: "ABC" and "abc" are one participant.
    external_key: Mapped[str | None] = mapped_column(String(128))
    entry_params: Mapped[dict[str, Any] | None]
    # How the session ended (None while it goes on); see preflab.enums.Outcome.
    outcome: Mapped[str | None] = mapped_column(String(16))
    outcome_at: Mapped[datetime | None]
    outcome_reason: Mapped[str | None] = mapped_column(String(500))
    # A researcher trying the study as a participant: never counted for balance, left out
    # of exports, plots and analyses unless asked for.
    preview: Mapped[bool] = mapped_column(default=False, server_default=false())
    # Excluded from analysis by the researcher (nothing is deleted), with the reason.
    excluded_at: Mapped[datetime | None]
    exclusion_reason: Mapped[str | None] = mapped_column(String(500))


class Trial(Base):
    __tablename__ = "trials"
    __table_args__ = (
        UniqueConstraint("participant_id", "position"),
        one_of("status", TrialStatus, name="status"),
        one_of("finish_reason", FinishReason, name="finish_reason", nullable=True),
    )

    id: Mapped[str] = mapped_column(String(24), primary_key=True, default=new_trial_id)
    participant_id: Mapped[int] = mapped_column(ForeignKey("participants.id"), index=True)
    position: Mapped[int]  # 0-based over the participant's whole session
    block_position: Mapped[int]  # 0-based position of the block in this participant's order
    block_name: Mapped[str] = mapped_column(String(64))
    trial_index: Mapped[int]  # 0-based within the block ("Trial 1" is index 0)
    algorithm: Mapped[str] = mapped_column(String(32))
    variant: Mapped[str] = mapped_column(String(64))
    domain: Mapped[str] = mapped_column(String(64))
    seed: Mapped[int] = mapped_column(BigInteger)
    status: Mapped[str] = mapped_column(String(16), default=TrialStatus.pending)
    iterations: Mapped[int] = mapped_column(default=0)  # rankings received
    started_at: Mapped[datetime | None]
    finished_at: Mapped[datetime | None]
    finish_reason: Mapped[str | None] = mapped_column(String(32))
    favorite_candidate_id: Mapped[str | None] = mapped_column(String(24))
    favorite_trajectory_id: Mapped[int | None]
    belief_mean: Mapped[list[Any] | None]  # posterior mean after the latest ranking
    predicted_best: Mapped[int | None]  # argmax of features @ belief_mean
    questionnaire_done_at: Mapped[datetime | None]
    # Bumped with every write of the optimizer state (see OptimizerStatePart).
    state_version: Mapped[int] = mapped_column(default=0)

    @property
    def label(self) -> str:
        """How the trial is named to participants: by its place in the block, never its
        algorithm."""
        return f"Trial {self.trial_index + 1}"


class Query(Base):
    __tablename__ = "queries"
    __table_args__ = (
        UniqueConstraint("trial_id", "iteration"),
        one_of("status", QueryStatus, name="status"),
    )

    id: Mapped[str] = mapped_column(String(24), primary_key=True, default=new_query_id)
    trial_id: Mapped[str] = mapped_column(ForeignKey("trials.id"), index=True)
    iteration: Mapped[int]  # rankings the trial had received when this query was made
    # The generator's query in feature space (k x d) before projection.
    points: Mapped[list[Any]]
    status: Mapped[str] = mapped_column(String(16), default=QueryStatus.pending)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)


class Candidate(Base):
    __tablename__ = "candidates"
    __table_args__ = (UniqueConstraint("query_id", "position"),)

    id: Mapped[str] = mapped_column(String(24), primary_key=True, default=new_candidate_id)
    query_id: Mapped[str] = mapped_column(ForeignKey("queries.id"), index=True)
    position: Mapped[int]  # order of display
    trajectory_id: Mapped[int]  # row of the domain's feature matrix
    features: Mapped[list[Any]]  # that row, as shown and as told to the optimizer


class Ranking(Base):
    """One ranking response, exactly as received. Never updated."""

    __tablename__ = "rankings"
    __table_args__ = (UniqueConstraint("participant_id", "client_event_id"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    participant_id: Mapped[int] = mapped_column(ForeignKey("participants.id"), index=True)
    trial_id: Mapped[str] = mapped_column(ForeignKey("trials.id"), index=True)
    query_id: Mapped[str] = mapped_column(ForeignKey("queries.id"), unique=True)
    iteration: Mapped[int]
    client_event_id: Mapped[str] = mapped_column(String(100))
    ranking: Mapped[list[Any]]  # candidate ids, most preferred first
    plays: Mapped[dict[str, Any]]  # candidate id -> times played (as the client counted)
    elapsed_ms: Mapped[int | None] = mapped_column(BigInteger)
    # The browser's clock (performance.now(), ms) at the moments of this query it saw:
    # shown, every clip ready, first play, submit (see RankingTiming in the API schemas).
    client_timing: Mapped[dict[str, Any] | None]
    received_at: Mapped[datetime] = mapped_column(default=utcnow)
    belief_mean: Mapped[list[Any]]  # posterior mean after this ranking
    predicted_best: Mapped[int]
    # The session document returned for this ranking: a resubmission with the
    # same client_event_id gets exactly this answer back.
    answer: Mapped[dict[str, Any]]


class OptimizerStatePart(Base):
    """The latest optimizer state of a trial, one row per top-level part of its state dict.

    Only parts whose content changed are rewritten (the belief's particles,
    for instance, are written once); see docs/server.md.
    """

    __tablename__ = "optimizer_state_parts"

    trial_id: Mapped[str] = mapped_column(ForeignKey("trials.id"), primary_key=True)
    name: Mapped[str] = mapped_column(String(64), primary_key=True)  # e.g. belief.particles
    digest: Mapped[str] = mapped_column(String(32))
    data: Mapped[bytes] = mapped_column(LargeBinary)  # the part's JSON (see services.optimizer)
    updated_at: Mapped[datetime] = mapped_column(default=utcnow)


class Withdrawal(Base):
    """A participant whose data were withdrawn (deleted from every table): who, when, by whom.

    Only what identifies the deletion is kept, never the data themselves.
    """

    __tablename__ = "withdrawals"

    id: Mapped[int] = mapped_column(primary_key=True)
    study_id: Mapped[int] = mapped_column(ForeignKey("studies.id"), index=True)
    participant_id: Mapped[int]  # the id the participant had (no longer in participants)
    participant_label: Mapped[str] = mapped_column(String(100))
    condition_key: Mapped[str] = mapped_column(Text)
    withdrawn_at: Mapped[datetime] = mapped_column(default=utcnow)
    withdrawn_by: Mapped[str] = mapped_column(String(100))  # the researcher token's name
    reason: Mapped[str | None] = mapped_column(String(500))
    rows_deleted: Mapped[dict[str, Any]]  # table -> rows deleted


class Arrival(Base):
    """One visit to the public study link that enrolled, resumed or was refused a participant.

    Kept for every enrolment, for every resume that brings a panel attempt id
    (Prolific's SESSION_ID) not yet on record, and for every conflict: a visit
    with the panel id of an existing participant from another browser and
    another attempt, which was shown a page saying so and nothing else. The
    export's ``arrivals.csv`` lists them; a conflict is also a quality flag.
    """

    __tablename__ = "arrivals"
    __table_args__ = (one_of("outcome", ArrivalOutcome, name="outcome"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    participant_id: Mapped[int] = mapped_column(ForeignKey("participants.id"), index=True)
    outcome: Mapped[str] = mapped_column(String(16))
    attempt_id: Mapped[str | None] = mapped_column(String(200))
    entry_params: Mapped[dict[str, Any]]
    created_at: Mapped[datetime] = mapped_column(default=utcnow)


class RateEvent(Base):
    """One counted event of a client network for the limits all server processes share: a
    failed authentication (an unknown or forged credential) or a new enrolment through the
    public link. ``network`` is a hash of the address (IPv6: of its /64), so no address is
    stored; rows older than the window are deleted as new ones come."""

    __tablename__ = "rate_events"
    __table_args__ = (Index("ix_rate_events_kind_network_at", "kind", "network", "at"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    kind: Mapped[str] = mapped_column(String(16))
    network: Mapped[str] = mapped_column(String(64))
    # Seconds since the epoch: the one clock every server process reads alike.
    at: Mapped[float]


class PlayEvent(Base):
    __tablename__ = "play_events"
    __table_args__ = (
        UniqueConstraint("participant_id", "client_event_id"),
        one_of("kind", PlayKind, name="kind"),
    )

    id: Mapped[int] = mapped_column(primary_key=True)
    participant_id: Mapped[int] = mapped_column(ForeignKey("participants.id"), index=True)
    # The client's id, so a resent batch stores a play once (None: a play sent alone by a
    # client that names none; each such request is a new play).
    client_event_id: Mapped[str | None] = mapped_column(String(100))
    trial_id: Mapped[str] = mapped_column(ForeignKey("trials.id"), index=True)
    query_id: Mapped[str | None] = mapped_column(String(24))
    iteration: Mapped[int]
    kind: Mapped[str] = mapped_column(String(16))
    candidate_id: Mapped[str | None] = mapped_column(String(24))
    trajectory_id: Mapped[int]
    created_at: Mapped[datetime] = mapped_column(default=utcnow)


class ClientEvent(Base):
    """Something the participant's browser reports that the server cannot see (a clip
    that failed to load), kept with the study data so an analysis can account for it."""

    __tablename__ = "client_events"
    __table_args__ = (
        UniqueConstraint("participant_id", "client_event_id"),
        one_of("step", Step, name="step"),
        one_of("kind", ClientEventKind, name="kind"),
    )

    id: Mapped[int] = mapped_column(primary_key=True)
    participant_id: Mapped[int] = mapped_column(ForeignKey("participants.id"), index=True)
    client_event_id: Mapped[str] = mapped_column(String(100))
    step: Mapped[str] = mapped_column(String(16))  # the session step at the time
    trial_id: Mapped[str | None] = mapped_column(ForeignKey("trials.id"))
    query_id: Mapped[str | None] = mapped_column(String(24))
    iteration: Mapped[int | None]
    kind: Mapped[str] = mapped_column(String(32))
    clip_url: Mapped[str | None] = mapped_column(String(512))
    message: Mapped[str] = mapped_column(String(500))
    created_at: Mapped[datetime] = mapped_column(default=utcnow)


class ViewEvent(Base):
    """What the clip player saw: a play, pause, seek or the end of a clip, with how much of
    the clip had been watched so far (the union of the played intervals)."""

    __tablename__ = "view_events"
    __table_args__ = (
        UniqueConstraint("participant_id", "client_event_id"),
        one_of("kind", ViewEventKind, name="kind"),
        one_of("clip_kind", PlayKind, name="clip_kind"),
    )

    id: Mapped[int] = mapped_column(primary_key=True)
    participant_id: Mapped[int] = mapped_column(ForeignKey("participants.id"), index=True)
    client_event_id: Mapped[str] = mapped_column(String(100))
    trial_id: Mapped[str] = mapped_column(ForeignKey("trials.id"), index=True)
    query_id: Mapped[str | None] = mapped_column(String(24))
    iteration: Mapped[int]
    clip_kind: Mapped[str] = mapped_column(String(16))  # candidate | favorite | predicted_best
    candidate_id: Mapped[str | None] = mapped_column(String(24))
    trajectory_id: Mapped[int]
    kind: Mapped[str] = mapped_column(String(16))
    position_s: Mapped[float]  # the clip's playback position at the event
    duration_s: Mapped[float | None]
    watched_fraction: Mapped[float]  # share of the clip played so far, 0..1
    client_time_ms: Mapped[float | None]  # the page's monotonic clock (performance.now())
    created_at: Mapped[datetime] = mapped_column(default=utcnow)


class DeviceCheckResult(Base):
    """One run of the device screen: what the browser reported and the server's verdict."""

    __tablename__ = "device_checks"

    id: Mapped[int] = mapped_column(primary_key=True)
    participant_id: Mapped[int] = mapped_column(ForeignKey("participants.id"), index=True)
    passed: Mapped[bool]
    reasons: Mapped[list[Any]]  # why it failed (sentences), empty when passed
    report: Mapped[dict[str, Any]]  # viewport, pointer, can_play, clip_loaded, user agent
    created_at: Mapped[datetime] = mapped_column(default=utcnow)


class ComprehensionAttempt(Base):
    __tablename__ = "comprehension_attempts"
    __table_args__ = (UniqueConstraint("participant_id", "attempt"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    participant_id: Mapped[int] = mapped_column(ForeignKey("participants.id"), index=True)
    attempt: Mapped[int]  # 1-based
    answers: Mapped[dict[str, Any]]  # question id -> option chosen
    wrong: Mapped[list[Any]]  # ids of the questions answered wrongly
    passed: Mapped[bool]
    submitted_at: Mapped[datetime] = mapped_column(default=utcnow)


class SurveyAnswer(Base):
    __tablename__ = "survey_answers"
    __table_args__ = (UniqueConstraint("participant_id", "item_id"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    participant_id: Mapped[int] = mapped_column(ForeignKey("participants.id"), index=True)
    item_id: Mapped[str] = mapped_column(String(64))
    kind: Mapped[str] = mapped_column(String(16))  # single | multiple | number | text
    # The answer as JSON: an option (single), a list of options (multiple), a number, a
    # text; null when unanswered or when the participant preferred not to say.
    value: Mapped[Any] = mapped_column(JSON, nullable=True)
    prefer_not_to_say: Mapped[bool] = mapped_column(default=False)
    display_position: Mapped[int]
    submitted_at: Mapped[datetime] = mapped_column(default=utcnow)


class FavoriteEvent(Base):
    __tablename__ = "favorite_events"

    id: Mapped[int] = mapped_column(primary_key=True)
    participant_id: Mapped[int] = mapped_column(ForeignKey("participants.id"), index=True)
    trial_id: Mapped[str] = mapped_column(ForeignKey("trials.id"), index=True)
    query_id: Mapped[str | None] = mapped_column(String(24))
    iteration: Mapped[int]
    candidate_id: Mapped[str | None] = mapped_column(String(24))  # None: favorite cleared
    trajectory_id: Mapped[int | None]
    created_at: Mapped[datetime] = mapped_column(default=utcnow)


class PredictedBestView(Base):
    __tablename__ = "predicted_best_views"

    id: Mapped[int] = mapped_column(primary_key=True)
    participant_id: Mapped[int] = mapped_column(ForeignKey("participants.id"), index=True)
    trial_id: Mapped[str] = mapped_column(ForeignKey("trials.id"), index=True)
    iteration: Mapped[int]
    trajectory_id: Mapped[int]
    created_at: Mapped[datetime] = mapped_column(default=utcnow)


class QuestionnaireAnswer(Base):
    __tablename__ = "questionnaire_answers"
    __table_args__ = (UniqueConstraint("trial_id", "item_id"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    participant_id: Mapped[int] = mapped_column(ForeignKey("participants.id"), index=True)
    trial_id: Mapped[str] = mapped_column(ForeignKey("trials.id"), index=True)
    item_id: Mapped[str] = mapped_column(String(64))
    construct: Mapped[str] = mapped_column(String(64))
    display_position: Mapped[int]  # where the item was shown (items may be shuffled)
    value: Mapped[int]
    submitted_at: Mapped[datetime] = mapped_column(default=utcnow)


class BlockRankingAnswer(Base):
    __tablename__ = "block_ranking_answers"
    __table_args__ = (
        UniqueConstraint("participant_id", "block_position", "position"),
        Index("ix_block_ranking_answers_trial", "trial_id", unique=True),
    )

    id: Mapped[int] = mapped_column(primary_key=True)
    participant_id: Mapped[int] = mapped_column(ForeignKey("participants.id"), index=True)
    block_position: Mapped[int]
    block_name: Mapped[str] = mapped_column(String(64))
    trial_id: Mapped[str] = mapped_column(ForeignKey("trials.id"))
    position: Mapped[int]  # 0 = most preferred
    submitted_at: Mapped[datetime] = mapped_column(default=utcnow)


__all__ = [
    "AdminToken",
    "Base",
    "BlockRankingAnswer",
    "Candidate",
    "ComprehensionAttempt",
    "DeviceCheckResult",
    "FavoriteEvent",
    "OptimizerStatePart",
    "Participant",
    "PlayEvent",
    "PredictedBestView",
    "QuestionnaireAnswer",
    "Ranking",
    "Study",
    "SurveyAnswer",
    "Trial",
    "ViewEvent",
    "Withdrawal",
    "table_of",
]
