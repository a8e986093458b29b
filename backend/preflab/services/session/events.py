"""What a participant does that only appends an event row: plays, predicted-best views and
client reports. They share :func:`record_event`."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from datetime import datetime
from functools import cache
from typing import Any, TypeVar, cast

from sqlalchemy import Select, Table, bindparam, func, select
from sqlalchemy.orm import Session

from preflab.db.models import (
    Candidate,
    ClientEvent,
    Participant,
    PlayEvent,
    PredictedBestView,
    Query,
    Study,
    ViewEvent,
    table_of,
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
from preflab.schemas.participant import (
    ClientEventOut,
    EventBatchOut,
    PlayOut,
    PredictedBestOut,
    ViewEventOut,
)
from preflab.services import stimuli
from preflab.services.context import ServerContext
from preflab.services.session.document import predicted_best_available
from preflab.services.session.engine import (
    concurrent_update,
    conflict,
    require_allowed,
    resumed,
)
from preflab.services.session.flow import Action
from preflab.services.session.snapshot import Snapshot, read_snapshot
from preflab.services.session.store import append_event, append_events, mark_seen
from preflab.text import WRITING_MARKS, neutralised

T = TypeVar("T")
# The length of a browser report's message (the column, db.models.ClientEvent.message).
MAX_MESSAGE = 500


def record_event(
    ctx: ServerContext,
    token: str,
    action: Action,
    write: Callable[[Session, Snapshot, datetime], tuple[T, bool]],
) -> T:
    """Append an event row for the participant in one short write transaction.

    Events that only append a row (a play, a viewing record, a predicted-best
    view, a client report) skip the version claim of ``engine.run_action``:
    they change nothing a plan is decided from (step, trial, query, optimizer
    state), so they cannot make a concurrent ranking's snapshot stale, and
    claiming would only make that ranking retry for nothing.

    The snapshot is read before the write transaction, which then proves it
    current with one statement (:func:`_still_current`): every change a plan
    is decided from bumps the participant's version, and archiving marks the
    study. On SQLite only one transaction of the process writes at a time, and
    with the reads inside it, event transactions held that lock for a quarter
    of every second at 500 participants. If the snapshot went stale in between,
    it is read again. ``write`` returns the action's answer and whether it
    stored a new row (a resent event does not count as a new action of the
    participant).
    """
    for _ in range(ctx.settings.submit_retries):
        with ctx.db.read() as s:
            snap = read_snapshot(s, ctx, token=token)
            require_allowed(ctx, snap, action)
        with ctx.db.write() as s:
            if not _still_current(s, snap):
                continue
            now = utcnow()
            answer, stored = write(s, snap, now)
            if stored:
                # Seen now, and active again if it had timed out.
                mark_seen(s, snap.participant, {"last_seen_at": now, **resumed(snap.participant)})
            return answer
    raise concurrent_update()


def _still_current(s: Session, snap: Snapshot) -> bool:
    """Whether the participant is as the snapshot read it: same version, same archive mark."""
    version, archived_at = (
        s.connection().execute(_CURRENT, {"participant": snap.participant.id}).one()
    )
    return version == snap.participant.version and (archived_at is not None) == snap.archived


# The statements of an event's write transaction are built once and executed with
# parameters: on SQLite that transaction holds the process's one write lock, and
# building a statement there cost about as much as running it.
_participants, _studies = table_of(Participant), table_of(Study)
_CURRENT = (
    select(_participants.c.version, _studies.c.archived_at)
    .join(_studies, _studies.c.id == _participants.c.study_id)
    .where(_participants.c.id == bindparam("participant"))
)


@cache
def _count(table: Table) -> Select[int]:
    """The number of this participant's events in ``table`` (``participant`` a parameter)."""
    return select(func.count(table.c.id)).where(table.c.participant_id == bindparam("participant"))


@cache
def _stored(table: Table) -> Select[str, int]:
    """The (client_event_id, id) of this participant's stored events among ``ids``."""
    return select(table.c.client_event_id, table.c.id).where(
        table.c.participant_id == bindparam("participant"),
        table.c.client_event_id.in_(bindparam("ids", expanding=True)),
    )


_EVENT_NAMES = {PlayEvent: "clip plays", ClientEvent: "browser reports", ViewEvent: "view events"}


def _within_limit(
    ctx: ServerContext,
    s: Session,
    snap: Snapshot,
    row: type[PlayEvent | ClientEvent | ViewEvent],
    limit: int,
    *,
    adding: int = 1,
) -> None:
    """Refuse (409) events (``adding`` of them) beyond the number stored per participant.

    A real participant stays far below the limits (a study of 6 trials of 10
    queries with every clip played 5 times is 900 plays, and about four view
    events per play); without them one client could fill the database with rows.
    """
    stored = s.connection().scalar(_count(table_of(row)), {"participant": snap.participant.id})
    if (stored or 0) + adding > limit:
        what = _EVENT_NAMES[row]
        raise conflict(
            ctx, snap, EventLimit, f"the study stores at most {limit} {what} per participant"
        )


def _resent(s: Session, snap: Snapshot, client_event_id: str) -> ClientEvent | None:
    """The stored browser report this ``client_event_id`` already names, if any.

    Looked up by id with a plain statement first: a resend is rare, and an ORM
    query of the whole row on every event cost more than the check itself.
    """
    found = s.connection().execute(
        _stored(table_of(ClientEvent)),
        {"participant": snap.participant.id, "ids": [client_event_id]},
    )
    row = found.first()
    return None if row is None else s.get(ClientEvent, row.id)


def _fields(schema: type[Any], values: dict[str, Any]) -> dict[str, Any]:
    """The stored values an answer schema shows."""
    return {k: v for k, v in values.items() if k in schema.model_fields}


def require_pending(
    ctx: ServerContext, snap: Snapshot, query_id: str | None, *, where: str = ""
) -> None:
    """An event that names its query must name the pending one (a late event from another
    tab, or from before a submit, would otherwise be stored against the next query)."""
    if query_id is not None and (snap.query is None or snap.query.id != query_id):
        pending = snap.query.id if snap.query is not None else None
        raise conflict(
            ctx,
            snap,
            StaleQuery,
            f"{where}query {query_id!r} is not the pending query (that is {pending!r}); "
            "the event was not stored",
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
        append_event(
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
        media = stimuli.shown(
            ctx, domain, trial.variant, trial.predicted_best, token=snap.participant.token
        )
        answer = PredictedBestOut(
            trajectory_id=trial.predicted_best, clip_url=media.clip_url, stimulus=media.stimulus
        )
        return answer, True

    return record_event(ctx, token, Action.view_predicted_best, write)


def log_play(*, ctx: ServerContext, token: str, **event: Any) -> PlayOut:
    """Log that the participant played a clip (a candidate, the favorite or the predicted best).

    With a ``client_event_id`` a resend is stored once; without one (the API's
    first clients) every request is a new play.
    """
    _PLAYS.check(event, where="")

    def write(s: Session, snap: Snapshot, now: datetime) -> tuple[PlayOut, bool]:
        answers, stored = _PLAYS.store(ctx, s, snap, [event], now, numbered=False)
        return cast(PlayOut, answers[0]), stored > 0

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
    # Neutralised, not refused: the report is the participant app's evidence of what went
    # wrong (often the browser's own error text, in the browser's language), not something
    # the participant typed and can correct; a refusal would lose it. Kept with its hidden
    # characters as visible escapes, it cannot reorder or hide text in the exports.
    message = neutralised(message, allow=WRITING_MARKS)
    if len(message) > MAX_MESSAGE:  # six characters per escape
        message = message[: MAX_MESSAGE - 1] + "\u2026"

    def write(s: Session, snap: Snapshot, now: datetime) -> tuple[ClientEventOut, bool]:
        event = _resent(s, snap, client_event_id)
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
            event_id = append_event(s, ClientEvent, values)
            return ClientEventOut(id=event_id, **_fields(ClientEventOut, values)), True
        return ClientEventOut.model_validate(event, from_attributes=True), stored

    return record_event(ctx, token, Action.log_client_event, write)


def log_view(*, ctx: ServerContext, token: str, **event: Any) -> ViewEventOut:
    """Record what the clip player saw (play, pause, seek, ended) and how much was watched.

    The clip is named as in a play (a candidate, the favorite, the predicted
    best) and checked against what was shown; a resend with the same
    ``client_event_id`` is stored once.
    """
    _VIEWS.check(event, where="")

    def write(s: Session, snap: Snapshot, now: datetime) -> tuple[ViewEventOut, bool]:
        answers, stored = _VIEWS.store(ctx, s, snap, [event], now, numbered=False)
        return cast(ViewEventOut, answers[0]), stored > 0

    return record_event(ctx, token, Action.log_view, write)


def log_events(
    *,
    ctx: ServerContext,
    token: str,
    plays: Sequence[dict[str, Any]] = (),
    views: Sequence[dict[str, Any]] = (),
) -> EventBatchOut:
    """Store a batch of plays and viewing records in one transaction, answered in order.

    The participant app holds these events for a few seconds and sends them
    together (always before a step that moves the session on), so a ranking
    costs one request for them instead of three per clip watched. Each event
    is checked as a single one is; one bad event refuses the whole batch,
    named by its list and index, so the browser never stores half of what it
    sent. Events already stored (a resent batch) are answered as stored.
    """
    if not plays and not views:
        raise InvalidInput("send at least one play or viewing record")
    for i, play in enumerate(plays):
        _PLAYS.check(play, where=f"plays[{i}]: ")
        if play.get("client_event_id") is None:
            raise InvalidInput(f"plays[{i}]: a play in a batch needs its client_event_id")
    for i, view in enumerate(views):
        _VIEWS.check(view, where=f"views[{i}]: ")

    def write(s: Session, snap: Snapshot, now: datetime) -> tuple[EventBatchOut, bool]:
        played, n_plays = _PLAYS.store(ctx, s, snap, plays, now, numbered=True)
        viewed, n_views = _VIEWS.store(ctx, s, snap, views, now, numbered=True)
        answer = EventBatchOut(
            plays=[cast(PlayOut, a) for a in played],
            views=[cast(ViewEventOut, a) for a in viewed],
        )
        return answer, n_plays + n_views > 0

    return record_event(ctx, token, Action.log_events, write)


@dataclass(frozen=True)
class _ClipEvents:
    """How one kind of clip event (a play, a viewing record) is checked and stored."""

    row: type[PlayEvent | ViewEvent]
    answer: type[PlayOut | ViewEventOut]
    name: str  # as a batch names its list: "plays", "views"
    clip_kind: str  # the field naming what was played
    fields: tuple[str, ...]  # stored as sent
    kinds: tuple[str, ...] = ()  # the values of "kind", when it is not the clip kind

    def check(self, event: Mapping[str, Any], *, where: str) -> None:
        """What an event must be before anything is read: known kinds, one clip named."""
        clip_kind = event.get(self.clip_kind)
        if clip_kind not in values(PlayKind):
            raise InvalidInput(
                f"{where}{self.clip_kind} must be one of {list(values(PlayKind))}, "
                f"got {clip_kind!r}"
            )
        if self.kinds and event.get("kind") not in self.kinds:
            raise InvalidInput(
                f"{where}kind must be one of {list(self.kinds)}, got {event.get('kind')!r}"
            )
        if (event.get("candidate_id") is None) == (event.get("trajectory_id") is None):
            raise InvalidInput(f"{where}send exactly one of candidate_id and trajectory_id")

    def limit(self, ctx: ServerContext) -> int:
        if self.row is PlayEvent:
            return ctx.settings.max_plays_per_participant
        return ctx.settings.max_view_events_per_participant

    def store(
        self,
        ctx: ServerContext,
        s: Session,
        snap: Snapshot,
        events: Sequence[Mapping[str, Any]],
        now: datetime,
        *,
        numbered: bool,
    ) -> tuple[list[PlayOut | ViewEventOut], int]:
        """Store the events not stored before; their answers in order, and how many were new.

        One statement finds the events already stored (by ``client_event_id``),
        one counts the participant's events against the limit, and one inserts
        the new ones. ``numbered`` names a bad event by its place in the batch.
        """
        if not events:
            return [], 0
        ids = [e.get("client_event_id") for e in events]
        named = {str(i) for i in ids if i is not None}
        earlier: dict[str, int] = {}
        if named:
            found = s.connection().execute(
                _stored(table_of(self.row)),
                {"participant": snap.participant.id, "ids": sorted(named)},
            )
            earlier = {event_id: row_id for event_id, row_id in found}
        rows: list[dict[str, Any]] = []
        # Where each event's answer comes from: a new row (its index in ``rows``,
        # shared by repeats of one id in the batch) or a row stored before (its id).
        slots: list[tuple[bool, int]] = []
        # client_event_id -> the index of its row in ``rows``, and the event as sent
        first: dict[str, tuple[int, Mapping[str, Any]]] = {}
        for i, (event, event_id) in enumerate(zip(events, ids, strict=True)):
            where = f"{self.name}[{i}]: " if numbered else ""
            if event_id in earlier:
                slots.append((False, earlier[event_id]))
                continue
            if event_id in first:
                index, sent = first[event_id]
                if self._same(sent) != self._same(event):
                    raise InvalidInput(
                        f"{where}client_event_id {event_id!r} is used by another event of "
                        "this batch for a different event; send a new id for a new event"
                    )
                slots.append((True, index))
                continue
            trial = snap.current_trial()
            require_pending(ctx, snap, event.get("query_id"), where=where)
            assert snap.query is not None
            try:
                candidate, played = _played_item(
                    s,
                    snap,
                    event[self.clip_kind],
                    event.get("candidate_id"),
                    event.get("trajectory_id"),
                )
            except InvalidInput as exc:
                raise InvalidInput(f"{where}{exc}") from None
            if event_id is not None:
                first[event_id] = (len(rows), event)
            slots.append((True, len(rows)))
            rows.append(
                {
                    **{name: event.get(name) for name in self.fields},
                    "participant_id": snap.participant.id,
                    "trial_id": trial.id,
                    "query_id": snap.query.id,
                    "iteration": trial.iterations,
                    "candidate_id": candidate,
                    "trajectory_id": played,
                    "created_at": now,
                }
            )
        new: list[PlayOut | ViewEventOut] = []
        if rows:
            _within_limit(ctx, s, snap, self.row, self.limit(ctx), adding=len(rows))
            stored_ids = append_events(s, self.row, rows)
            new = [
                self.answer(id=i, **_fields(self.answer, row))
                for row, i in zip(rows, stored_ids, strict=True)
            ]
        answers = [
            new[index]
            if is_new
            else self.answer.model_validate(s.get(self.row, index), from_attributes=True)
            for is_new, index in slots
        ]
        return answers, len(rows)

    def _same(self, event: Mapping[str, Any]) -> tuple[Any, ...]:
        """What makes two events with one ``client_event_id`` the same event."""
        return tuple(event.get(name) for name in (*self.fields, "candidate_id", "trajectory_id"))


_PLAYS = _ClipEvents(
    row=PlayEvent,
    answer=PlayOut,
    name="plays",
    clip_kind="kind",
    fields=("client_event_id", "kind"),
)
_VIEWS = _ClipEvents(
    row=ViewEvent,
    answer=ViewEventOut,
    name="views",
    clip_kind="clip_kind",
    fields=(
        "client_event_id",
        "clip_kind",
        "kind",
        "position_s",
        "duration_s",
        "watched_fraction",
        "client_time_ms",
    ),
    kinds=tuple(values(ViewEventKind)),
)
