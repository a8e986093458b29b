"""What a participant does that only appends an event row: plays, predicted-best views and
client reports. They share :func:`record_event`."""

from __future__ import annotations

from collections.abc import Callable
from datetime import datetime
from typing import Any, TypeVar, cast

from sqlalchemy import Table, func, insert, select, update
from sqlalchemy.orm import Session
from sqlalchemy.orm.attributes import set_committed_value

from preflab.api.schemas.participant import (
    ClientEventOut,
    PlayOut,
    PredictedBestOut,
    ViewEventOut,
)
from preflab.db.models import (
    Candidate,
    ClientEvent,
    Participant,
    PlayEvent,
    PredictedBestView,
    Query,
    ViewEvent,
)
from preflab.db.types import utcnow
from preflab.enums import ClientEventKind, PlayKind, Step, ViewEventKind, values
from preflab.errors import (
    Conflict,
    EventLimit,
    InvalidInput,
    NoPredictionYet,
    StaleQuery,
    WrongStep,
)
from preflab.services.context import ServerContext
from preflab.services.session.document import predicted_best_available
from preflab.services.session.engine import conflict, require_allowed, resumed
from preflab.services.session.flow import Action
from preflab.services.session.snapshot import Snapshot, read_snapshot

T = TypeVar("T")


def record_event(
    ctx: ServerContext,
    token: str,
    action: Action,
    write: Callable[[Session, Snapshot, datetime], tuple[T, bool]],
) -> T:
    """Append an event row for the participant in one write transaction.

    Events that only append a row (a play, a predicted-best view, a client
    report) skip the version claim of ``engine.run_action``: they change
    nothing a plan is decided from (step, trial, query, optimizer state), so
    they cannot make a concurrent ranking's snapshot stale, and claiming would
    only make that ranking retry for nothing. They are read and written in one
    write transaction, which orders them with every other change of the
    participant. ``write`` returns the action's answer and whether it stored a
    new row (a resent event does not count as a new action of the participant).
    """
    with ctx.db.write() as s:
        snap = read_snapshot(s, ctx, token=token)
        require_allowed(ctx, snap, action)
        now = utcnow()
        answer, stored = write(s, snap, now)
        if stored:
            _touch(s, snap.participant, now)
        return answer


def _touch(s: Session, participant: Participant, now: datetime) -> None:
    """Mark the participant seen now (and active again if it had timed out).

    One plain UPDATE, with the loaded row told the stored values: the unit of
    work's flush of this one changed row was the largest single cost of an
    event after the reads.
    """
    changes: dict[str, Any] = {"last_seen_at": now, **resumed(participant)}
    table = cast(Table, Participant.__table__)
    s.connection().execute(update(table).where(table.c.id == participant.id), changes)
    for name, value in changes.items():
        set_committed_value(participant, name, value)


def _append(s: Session, row: type[Any], values: dict[str, Any]) -> int:
    """Insert one event row and return its id.

    A plain statement on the table, neither the unit of work nor the ORM's
    bulk insert: an event row is never changed again, and a flush of a new
    object was a fifth of an event's server time.
    """
    table = row.__table__
    statement = insert(table).values(**values).returning(table.c.id)
    return int(s.connection().execute(statement).scalar_one())


_EVENT_NAMES = {PlayEvent: "clip plays", ClientEvent: "browser reports", ViewEvent: "view events"}


def _within_limit(
    ctx: ServerContext,
    s: Session,
    snap: Snapshot,
    row: type[PlayEvent | ClientEvent | ViewEvent],
    limit: int,
) -> None:
    """Refuse (409) an event beyond the number stored per participant.

    A real participant stays far below the limits (a study of 6 trials of 10
    queries with every clip played 5 times is 900 plays, and about four view
    events per play); without them one client could fill the database with rows.
    """
    table = row.__table__
    stored = s.connection().scalar(
        select(func.count(table.c.id)).where(table.c.participant_id == snap.participant.id)
    )
    if (stored or 0) >= limit:
        what = _EVENT_NAMES[row]
        raise conflict(
            ctx, snap, EventLimit, f"the study stores at most {limit} {what} per participant"
        )


E = TypeVar("E", ClientEvent, ViewEvent)


def _resent(s: Session, row: type[E], snap: Snapshot, client_event_id: str) -> E | None:
    """The stored event this ``client_event_id`` already names, if any.

    Looked up by id with a plain statement first: a resend is rare, and an ORM
    query of the whole row on every event cost more than the check itself.
    """
    table = row.__table__
    found = s.connection().scalar(
        select(table.c.id).where(
            table.c.participant_id == snap.participant.id,
            table.c.client_event_id == client_event_id,
        )
    )
    return None if found is None else s.get(row, found)


def _fields(schema: type[Any], values: dict[str, Any]) -> dict[str, Any]:
    """The stored values an answer schema shows."""
    return {k: v for k, v in values.items() if k in schema.model_fields}


def require_pending(ctx: ServerContext, snap: Snapshot, query_id: str | None) -> None:
    """An event that names its query must name the pending one (a late event from another
    tab, or from before a submit, would otherwise be stored against the next query)."""
    if query_id is not None and (snap.query is None or snap.query.id != query_id):
        pending = snap.query.id if snap.query is not None else None
        raise conflict(
            ctx,
            snap,
            StaleQuery,
            f"query {query_id!r} is not the pending query (that is {pending!r}); the event "
            "was not stored",
        )


def view_predicted_best(*, ctx: ServerContext, token: str) -> PredictedBestOut:
    """The item maximising features @ belief mean for the current trial; the view is logged."""

    def write(s: Session, snap: Snapshot, now: datetime) -> tuple[PredictedBestOut, bool]:
        trial = snap.current_trial()
        if not predicted_best_available(trial):
            raise conflict(
                ctx,
                snap,
                NoPredictionYet,
                "the predicted best is available after the trial's first ranking (until then "
                "nothing has been learned about what you prefer)",
            )
        assert trial.predicted_best is not None
        domain = ctx.domain_of(snap.study, trial.domain)
        _append(
            s,
            PredictedBestView,
            {
                "participant_id": snap.participant.id,
                "trial_id": trial.id,
                "iteration": trial.iterations,
                "trajectory_id": trial.predicted_best,
                "created_at": now,
            },
        )
        answer = PredictedBestOut(
            trajectory_id=trial.predicted_best,
            clip_url=ctx.clip_url(
                domain, trial.variant, trial.predicted_best, token=snap.participant.token
            ),
            stimulus=ctx.stimulus(
                domain, trial.variant, trial.predicted_best, token=snap.participant.token
            ),
        )
        return answer, True

    return record_event(ctx, token, Action.view_predicted_best, write)


def log_play(
    *,
    ctx: ServerContext,
    token: str,
    kind: str,
    candidate_id: str | None = None,
    trajectory_id: int | None = None,
    query_id: str | None = None,
) -> PlayOut:
    """Log that the participant played a clip (a candidate, the favorite or the predicted best)."""
    if kind not in values(PlayKind):
        raise InvalidInput(f"kind must be one of {list(values(PlayKind))}, got {kind!r}")
    if (candidate_id is None) == (trajectory_id is None):
        raise InvalidInput("send exactly one of candidate_id and trajectory_id")

    def write(s: Session, snap: Snapshot, now: datetime) -> tuple[PlayOut, bool]:
        trial = snap.current_trial()
        require_pending(ctx, snap, query_id)
        assert snap.query is not None
        played_candidate, played = _played_item(s, snap, kind, candidate_id, trajectory_id)
        _within_limit(ctx, s, snap, PlayEvent, ctx.settings.max_plays_per_participant)
        event_id = _append(
            s,
            PlayEvent,
            {
                "participant_id": snap.participant.id,
                "trial_id": trial.id,
                "query_id": snap.query.id,
                "iteration": trial.iterations,
                "kind": kind,
                "candidate_id": played_candidate,
                "trajectory_id": played,
                "created_at": now,
            },
        )
        answer = PlayOut(
            id=event_id,
            kind=PlayKind(kind),
            candidate_id=played_candidate,
            trajectory_id=played,
            iteration=trial.iterations,
            created_at=now,
        )
        return answer, True

    return record_event(ctx, token, Action.log_play, write)


def _played_item(
    s: Session,
    snap: Snapshot,
    kind: str,
    candidate_id: str | None,
    trajectory_id: int | None,
) -> tuple[str | None, int]:
    """The (candidate id, trajectory id) a play names, checked against what was shown."""
    trial = snap.current_trial()
    shown_now = {c.id: c.trajectory_id for c in snap.candidates}
    if candidate_id in shown_now:
        trajectory_id = shown_now[candidate_id]  # the usual case: a candidate on screen
    elif candidate_id is not None:
        row = s.scalar(
            select(Candidate)
            .join(Query, Candidate.query_id == Query.id)
            .where(Candidate.id == candidate_id, Query.trial_id == trial.id)
        )
        if row is None:
            raise InvalidInput(f"candidate {candidate_id!r} was not shown in this trial")
        trajectory_id = row.trajectory_id
    assert trajectory_id is not None
    if kind == PlayKind.candidate and candidate_id is None:
        ids = {c.trajectory_id: c.id for c in snap.candidates}
        if trajectory_id not in ids:
            raise InvalidInput(
                f"trajectory_id {trajectory_id} is not a candidate of the current query"
            )
        candidate_id = ids[trajectory_id]
    elif kind == PlayKind.favorite and trajectory_id != trial.favorite_trajectory_id:
        raise InvalidInput(
            f"trajectory_id {trajectory_id} is not the current favorite "
            f"({trial.favorite_trajectory_id})"
        )
    elif kind == PlayKind.predicted_best:
        seen = s.scalar(
            select(PredictedBestView.id)
            .where(
                PredictedBestView.trial_id == trial.id,
                PredictedBestView.trajectory_id == trajectory_id,
            )
            .limit(1)
        )
        if seen is None:
            raise InvalidInput(
                f"trajectory_id {trajectory_id} has not been shown as the predicted best in "
                "this trial (request GET /api/v1/session/predicted-best first)"
            )
    return candidate_id, trajectory_id


def log_client_event(
    *,
    ctx: ServerContext,
    token: str,
    client_event_id: str,
    kind: str,
    message: str,
    clip_url: str | None = None,
) -> ClientEventOut:
    """Store what the participant's browser reports (e.g. a clip that would not load).

    Accepted at any step until the end, with where the session was at the time;
    a resend with the same ``client_event_id`` is stored once and answered the same.
    """
    if kind not in values(ClientEventKind):
        raise InvalidInput(f"kind must be one of {list(values(ClientEventKind))}, got {kind!r}")
    if clip_url is not None:
        clip_url = clip_url.partition("?")[0]  # the clip, not its link's signature

    def write(s: Session, snap: Snapshot, now: datetime) -> tuple[ClientEventOut, bool]:
        event = _resent(s, ClientEvent, snap, client_event_id)
        stored = event is None
        if event is not None:
            if (event.kind, event.message, event.clip_url) != (kind, message, clip_url):
                raise conflict(
                    ctx,
                    snap,
                    Conflict,
                    f"client_event_id {client_event_id!r} was already used for a different "
                    "event; send a new id for a new event",
                )
        else:
            if snap.step == Step.done:
                raise conflict(
                    ctx,
                    snap,
                    WrongStep,
                    "the study is over for this participant: browser reports are not stored "
                    "after the end",
                )
            _within_limit(ctx, s, snap, ClientEvent, ctx.settings.max_client_events_per_participant)
            trial = snap.trial
            values: dict[str, Any] = {
                "participant_id": snap.participant.id,
                "client_event_id": client_event_id,
                "step": snap.step,
                "trial_id": trial.id if trial is not None else None,
                "query_id": snap.query.id if snap.query is not None else None,
                "iteration": trial.iterations if trial is not None else None,
                "kind": kind,
                "clip_url": clip_url,
                "message": message,
                "created_at": now,
            }
            event_id = _append(s, ClientEvent, values)
            return ClientEventOut(id=event_id, **_fields(ClientEventOut, values)), True
        return ClientEventOut.model_validate(event, from_attributes=True), stored

    return record_event(ctx, token, Action.log_client_event, write)


def log_view(
    *,
    ctx: ServerContext,
    token: str,
    client_event_id: str,
    clip_kind: str,
    kind: str,
    position_s: float,
    watched_fraction: float,
    candidate_id: str | None = None,
    trajectory_id: int | None = None,
    duration_s: float | None = None,
    client_time_ms: float | None = None,
    query_id: str | None = None,
) -> ViewEventOut:
    """Record what the clip player saw (play, pause, seek, ended) and how much was watched.

    The clip is named as in a play (a candidate, the favorite, the predicted
    best) and checked against what was shown; a resend with the same
    ``client_event_id`` is stored once.
    """
    if clip_kind not in values(PlayKind):
        raise InvalidInput(f"clip_kind must be one of {list(values(PlayKind))}, got {clip_kind!r}")
    if kind not in values(ViewEventKind):
        raise InvalidInput(f"kind must be one of {list(values(ViewEventKind))}, got {kind!r}")
    if (candidate_id is None) == (trajectory_id is None):
        raise InvalidInput("send exactly one of candidate_id and trajectory_id")

    def write(s: Session, snap: Snapshot, now: datetime) -> tuple[ViewEventOut, bool]:
        event = _resent(s, ViewEvent, snap, client_event_id)
        stored = event is None
        if event is None:
            trial = snap.current_trial()
            require_pending(ctx, snap, query_id)
            assert snap.query is not None
            played_candidate, played = _played_item(s, snap, clip_kind, candidate_id, trajectory_id)
            _within_limit(ctx, s, snap, ViewEvent, ctx.settings.max_view_events_per_participant)
            values: dict[str, Any] = {
                "participant_id": snap.participant.id,
                "client_event_id": client_event_id,
                "trial_id": trial.id,
                "query_id": snap.query.id,
                "iteration": trial.iterations,
                "clip_kind": clip_kind,
                "candidate_id": played_candidate,
                "trajectory_id": played,
                "kind": kind,
                "position_s": position_s,
                "duration_s": duration_s,
                "watched_fraction": watched_fraction,
                "client_time_ms": client_time_ms,
                "created_at": now,
            }
            event_id = _append(s, ViewEvent, values)
            return ViewEventOut(id=event_id, **_fields(ViewEventOut, values)), True
        return ViewEventOut.model_validate(event, from_attributes=True), stored

    return record_event(ctx, token, Action.log_view, write)
