"""What a participant can do: the session's public actions.

Actions that change where the participant is (consent, rankings, finishing
a trial, questionnaires, block rankings, the favorite) are decided from a
snapshot and stored under the participant's version claim
(``engine.run_action``). Actions that only append an event row (plays,
client events, predicted-best views) go through :func:`record_event`.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from datetime import datetime
from typing import Any, TypeVar

from sqlalchemy import select
from sqlalchemy.orm import Session

from preflab.api.schemas.participant import (
    ClientEventOut,
    PlayOut,
    PredictedBestOut,
    SessionDocument,
)
from preflab.db.models import (
    BlockRankingAnswer,
    Candidate,
    ClientEvent,
    FavoriteEvent,
    PlayEvent,
    PredictedBestView,
    Query,
    QuestionnaireAnswer,
    Ranking,
)
from preflab.db.types import utcnow
from preflab.enums import ClientEventKind, FinishReason, PlayKind, QueryStatus, TrialStatus, values
from preflab.errors import (
    Conflict,
    InvalidAnswers,
    InvalidInput,
    InvalidRanking,
    StaleQuery,
    TooEarlyToFinish,
)
from preflab.services.context import ServerContext
from preflab.services.session import flow
from preflab.services.session.document import build_document, questionnaire_items
from preflab.services.session.engine import (
    Plan,
    RankingStep,
    conflict,
    plan_transition,
    require_allowed,
    run_action,
)
from preflab.services.session.flow import Action
from preflab.services.session.snapshot import Snapshot, read_snapshot
from preflab.services.session.store import load_state_parts

T = TypeVar("T")


def get_session(*, ctx: ServerContext, token: str) -> SessionDocument:
    with ctx.db.read() as s:
        return build_document(ctx, read_snapshot(s, ctx, token=token))


def give_consent(*, ctx: ServerContext, token: str, agree: bool) -> SessionDocument:
    def prepare(s: Session, snap: Snapshot) -> Plan:
        require_allowed(ctx, snap, Action.consent)

        def mutate(s: Session, snap: Snapshot, now: datetime) -> None:
            if agree:
                snap.participant.consented_at = now
            else:
                snap.participant.consent_declined_at = now

        return plan_transition(ctx, snap, flow.after_consent(agree=agree), mutate)

    return run_action(ctx, token, prepare)


def finish_instructions(*, ctx: ServerContext, token: str) -> SessionDocument:
    def prepare(s: Session, snap: Snapshot) -> Plan:
        require_allowed(ctx, snap, Action.finish_instructions)

        def mutate(s: Session, snap: Snapshot, now: datetime) -> None:
            snap.participant.instructions_done_at = now

        return plan_transition(ctx, snap, flow.after_instructions(), mutate)

    return run_action(ctx, token, prepare)


def submit_ranking(
    *,
    ctx: ServerContext,
    token: str,
    query_id: str,
    ranking: Sequence[str],
    client_event_id: str,
    plays: Mapping[str, int] | None = None,
    elapsed_ms: int | None = None,
    timings: dict[str, float] | None = None,
) -> SessionDocument:
    ranking = list(ranking)
    plays = dict(plays or {})

    def prepare(s: Session, snap: Snapshot) -> Plan | SessionDocument:
        earlier = s.scalar(
            select(Ranking).where(
                Ranking.participant_id == snap.participant.id,
                Ranking.client_event_id == client_event_id,
            )
        )
        if earlier is not None:
            if earlier.query_id == query_id and earlier.ranking == ranking:
                # The same request again: the same answer, applied once.
                return SessionDocument.model_validate(earlier.answer)
            raise conflict(
                ctx,
                snap,
                Conflict,
                f"client_event_id {client_event_id!r} was already used for a different ranking "
                f"(query {earlier.query_id}); send a new id for a new ranking",
            )
        require_allowed(ctx, snap, Action.submit_ranking)
        assert snap.query is not None
        trial = snap.current_trial()
        if query_id != snap.query.id:
            raise conflict(
                ctx,
                snap,
                StaleQuery,
                f"query {query_id!r} is not the pending query (that is {snap.query.id!r}); "
                "the session document in this answer shows the current one",
            )
        ids = [c.id for c in snap.candidates]
        check_ranking(ranking, ids, what="candidate")
        unknown = sorted(set(plays) - set(ids))
        if unknown:
            raise InvalidInput(f"plays: {unknown} are not candidates of query {query_id}")
        bad = {
            cid: n
            for cid, n in plays.items()
            if isinstance(n, bool) or not isinstance(n, int) or n < 0
        }
        if bad:
            raise InvalidInput(f"plays: counts must be non-negative integers, got {bad}")
        cached = ctx.optimizers.take(trial.id, trial.state_version)
        step = RankingStep(
            ctx=ctx,
            protocol=snap.protocol,
            trial=trial,
            domain=ctx.domain_of(snap.study, trial.domain),
            query=snap.query,
            candidates=snap.candidates,
            ranking=ranking,
            plays=plays,
            elapsed_ms=elapsed_ms,
            client_event_id=client_event_id,
            cached=cached,
            stored=None if cached is not None else load_state_parts(s, trial.id),
        )
        if step.is_last:
            return plan_transition(ctx, snap, flow.after_finish(snap, trial.position), ranking=step)
        return Plan(ranking=step)

    return run_action(ctx, token, prepare, timings)


def check_ranking(ranking: Sequence[Any], expected: Sequence[str], *, what: str) -> None:
    """``ranking`` must be a permutation of ``expected``; say exactly what is wrong if not."""
    problems = []
    if any(not isinstance(x, str) for x in ranking):
        problems.append(f"every entry must be a {what} id (a string)")
    else:
        dupes = sorted({x for x in ranking if ranking.count(x) > 1})
        unknown = [x for x in ranking if x not in expected]
        missing = [x for x in expected if x not in ranking]
        if dupes:
            problems.append(f"{what}s listed more than once: {dupes}")
        if unknown:
            problems.append(f"unknown {what} ids: {unknown}")
        if missing:
            problems.append(f"missing {what}s: {missing}")
    if len(ranking) != len(expected) and not problems:
        problems.append(f"expected {len(expected)} entries, got {len(ranking)}")
    if problems:
        raise InvalidRanking(
            f"ranking must order all {len(expected)} {what}s {list(expected)} exactly once, "
            f"most preferred first: " + "; ".join(problems)
        )


def finish_trial(*, ctx: ServerContext, token: str) -> SessionDocument:
    def prepare(s: Session, snap: Snapshot) -> Plan:
        require_allowed(ctx, snap, Action.finish_trial)
        trial = snap.current_trial()
        minimum = snap.protocol.trials.min_iterations
        if trial.iterations < minimum:
            raise conflict(
                ctx,
                snap,
                TooEarlyToFinish,
                f"this trial can be finished after {minimum} rankings; {trial.iterations} so far",
            )

        def mutate(s: Session, snap: Snapshot, now: datetime) -> None:
            current = snap.current_trial()
            assert snap.query is not None
            snap.query.status = QueryStatus.closed  # shown, never ranked
            current.status = TrialStatus.finished
            current.finished_at = now
            current.finish_reason = FinishReason.participant
            ctx.optimizers.discard(current.id)

        return plan_transition(ctx, snap, flow.after_finish(snap, trial.position), mutate)

    return run_action(ctx, token, prepare)


def set_favorite(*, ctx: ServerContext, token: str, candidate_id: str | None) -> SessionDocument:
    def prepare(s: Session, snap: Snapshot) -> Plan | SessionDocument:
        require_allowed(ctx, snap, Action.set_favorite)
        trial = snap.current_trial()
        if candidate_id is None:
            trajectory_id = None
        else:
            match = [c for c in snap.candidates if c.id == candidate_id]
            if not match:
                raise InvalidInput(
                    f"candidate {candidate_id!r} is not one of the current query's candidates "
                    f"{[c.id for c in snap.candidates]}"
                )
            trajectory_id = match[0].trajectory_id
        if trajectory_id == trial.favorite_trajectory_id:
            return build_document(ctx, snap)  # unchanged: nothing to log

        def mutate(s: Session, snap: Snapshot, now: datetime) -> None:
            current = snap.current_trial()
            assert snap.query is not None
            current.favorite_candidate_id = candidate_id
            current.favorite_trajectory_id = trajectory_id
            s.add(
                FavoriteEvent(
                    participant_id=snap.participant.id,
                    trial_id=current.id,
                    query_id=snap.query.id,
                    iteration=current.iterations,
                    candidate_id=candidate_id,
                    trajectory_id=trajectory_id,
                    created_at=now,
                )
            )

        return Plan(mutate=mutate)

    return run_action(ctx, token, prepare)


def answer_questionnaire(
    *, ctx: ServerContext, token: str, answers: Mapping[str, Any]
) -> SessionDocument:
    def prepare(s: Session, snap: Snapshot) -> Plan:
        require_allowed(ctx, snap, Action.answer_questionnaire)
        trial = snap.current_trial()
        q = snap.protocol.questionnaire
        assert q is not None
        items = questionnaire_items(snap.protocol, trial)
        ids = [item.id for item in items]
        problems = []
        missing = [i for i in ids if i not in answers]
        unknown = sorted(set(answers) - set(ids))
        if missing:
            problems.append(f"missing answers for items {missing}")
        if unknown:
            problems.append(f"unknown items {unknown}")
        for item_id in ids:
            value = answers.get(item_id)
            if item_id not in answers:
                continue
            if isinstance(value, bool) or not isinstance(value, int):
                problems.append(f"{item_id}: answer must be an integer, got {value!r}")
            elif not q.scale.min <= value <= q.scale.max:
                problems.append(
                    f"{item_id}: {value} is outside the scale {q.scale.min}..{q.scale.max}"
                )
        if problems:
            raise InvalidAnswers("questionnaire: " + "; ".join(problems))

        def mutate(s: Session, snap: Snapshot, now: datetime) -> None:
            current = snap.current_trial()
            for position, item in enumerate(items):
                s.add(
                    QuestionnaireAnswer(
                        participant_id=snap.participant.id,
                        trial_id=current.id,
                        item_id=item.id,
                        construct=item.construct_name,
                        display_position=position,
                        value=int(answers[item.id]),
                        submitted_at=now,
                    )
                )
            current.questionnaire_done_at = now

        return plan_transition(ctx, snap, flow.after_trial(snap, trial.position), mutate)

    return run_action(ctx, token, prepare)


def rank_block(*, ctx: ServerContext, token: str, ranking: Sequence[str]) -> SessionDocument:
    ranking = list(ranking)

    def prepare(s: Session, snap: Snapshot) -> Plan:
        require_allowed(ctx, snap, Action.rank_block)
        trial = snap.current_trial()
        block_trials = snap.block_trials(trial.block_position)
        check_ranking(ranking, [t.id for t in block_trials], what="trial")

        def mutate(s: Session, snap: Snapshot, now: datetime) -> None:
            for position, trial_id in enumerate(ranking):
                s.add(
                    BlockRankingAnswer(
                        participant_id=snap.participant.id,
                        block_position=trial.block_position,
                        block_name=trial.block_name,
                        trial_id=trial_id,
                        position=position,
                        submitted_at=now,
                    )
                )

        return plan_transition(ctx, snap, flow.after_block(snap, trial.position), mutate)

    return run_action(ctx, token, prepare)


# ----------------------------------------------------------------- event-only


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
        return answer


def view_predicted_best(*, ctx: ServerContext, token: str) -> PredictedBestOut:
    """The item maximising features @ belief mean for the current trial; the view is logged."""

    def write(s: Session, snap: Snapshot, now: datetime) -> tuple[PredictedBestOut, bool]:
        trial = snap.current_trial()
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
            clip_url=ctx.clip_url(domain, trial.variant, trial.predicted_best),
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
) -> PlayOut:
    """Log that the participant played a clip (a candidate, the favorite or the predicted best)."""
    if kind not in values(PlayKind):
        raise InvalidInput(f"kind must be one of {list(values(PlayKind))}, got {kind!r}")
    if (candidate_id is None) == (trajectory_id is None):
        raise InvalidInput("send exactly one of candidate_id and trajectory_id")

    def write(s: Session, snap: Snapshot, now: datetime) -> tuple[PlayOut, bool]:
        trial = snap.current_trial()
        assert snap.query is not None
        played_candidate, played = _played_item(s, snap, kind, candidate_id, trajectory_id)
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

    Accepted at any step, with where the session was at the time; a resend
    with the same ``client_event_id`` is stored once and answered the same.
    """
    if kind not in values(ClientEventKind):
        raise InvalidInput(f"kind must be one of {list(values(ClientEventKind))}, got {kind!r}")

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


__all__ = [
    "answer_questionnaire",
    "check_ranking",
    "finish_instructions",
    "finish_trial",
    "get_session",
    "give_consent",
    "log_client_event",
    "log_play",
    "rank_block",
    "record_event",
    "set_favorite",
    "submit_ranking",
    "view_predicted_best",
]
