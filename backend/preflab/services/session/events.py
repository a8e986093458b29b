"""What a participant does that only appends an event row: plays, predicted-best views and
client reports. They share :func:`record_event`."""

from __future__ import annotations

from collections.abc import Callable
from datetime import datetime
from typing import TypeVar

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from preflab.api.schemas.participant import (
    ClientEventOut,
    PlayOut,
    PredictedBestOut,
    ViewEventOut,
)
from preflab.db.models import (
    Candidate,
    ClientEvent,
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
from preflab.services.session.engine import conflict, require_allowed, resume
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
            snap.participant.last_seen_at = now
            resume(snap.participant)
        return answer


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
    stored = s.scalar(select(func.count(row.id)).where(row.participant_id == snap.participant.id))
    if (stored or 0) >= limit:
        what = _EVENT_NAMES[row]
        raise conflict(
            ctx, snap, EventLimit, f"the study stores at most {limit} {what} per participant"
        )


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
        s.add(
            PredictedBestView(
                participant_id=snap.participant.id,
                trial_id=trial.id,
                iteration=trial.iterations,
                trajectory_id=trial.predicted_best,
                created_at=now,
            )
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
        event = PlayEvent(
            participant_id=snap.participant.id,
            trial_id=trial.id,
            query_id=snap.query.id,
            iteration=trial.iterations,
            kind=kind,
            candidate_id=played_candidate,
            trajectory_id=played,
            created_at=now,
        )
        s.add(event)
        s.flush()
        answer = PlayOut(
            id=event.id,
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
    if candidate_id is not None:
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
        event = s.scalar(
            select(ClientEvent).where(
                ClientEvent.participant_id == snap.participant.id,
                ClientEvent.client_event_id == client_event_id,
            )
        )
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
            event = ClientEvent(
                participant_id=snap.participant.id,
                client_event_id=client_event_id,
                step=snap.step,
                trial_id=trial.id if trial is not None else None,
                query_id=snap.query.id if snap.query is not None else None,
                iteration=trial.iterations if trial is not None else None,
                kind=kind,
                clip_url=clip_url,
                message=message,
                created_at=now,
            )
            s.add(event)
            s.flush()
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
        event = s.scalar(
            select(ViewEvent).where(
                ViewEvent.participant_id == snap.participant.id,
                ViewEvent.client_event_id == client_event_id,
            )
        )
        stored = event is None
        if event is None:
            trial = snap.current_trial()
            require_pending(ctx, snap, query_id)
            assert snap.query is not None
            played_candidate, played = _played_item(s, snap, clip_kind, candidate_id, trajectory_id)
            _within_limit(ctx, s, snap, ViewEvent, ctx.settings.max_view_events_per_participant)
            event = ViewEvent(
                participant_id=snap.participant.id,
                client_event_id=client_event_id,
                trial_id=trial.id,
                query_id=snap.query.id,
                iteration=trial.iterations,
                clip_kind=clip_kind,
                candidate_id=played_candidate,
                trajectory_id=played,
                kind=kind,
                position_s=position_s,
                duration_s=duration_s,
                watched_fraction=watched_fraction,
                client_time_ms=client_time_ms,
                created_at=now,
            )
            s.add(event)
            s.flush()
        return ViewEventOut.model_validate(event, from_attributes=True), stored

    return record_event(ctx, token, Action.log_view, write)
