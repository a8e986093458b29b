"""What a participant can do: the session's public actions.

Each changes where the participant is (consent, rankings, finishing a
trial, questionnaires, block rankings, the favorite): it is checked and
planned from a snapshot (a ``engine.Plan`` of steps: the action's own
change, a ranking's ``ranking.RankingStep``, then the move the ``flow``
names, see ``trial_start.plan_transition``) and stored under the
participant's version claim (``engine.run_action``). Actions that only
append an event row are in ``events``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from datetime import datetime
from typing import Any, TypeVar

from sqlalchemy.orm import Session

from preflab.db.models import BlockRankingAnswer, QuestionnaireAnswer
from preflab.enums import FinishReason, QueryStatus, TrialStatus
from preflab.errors import (
    Conflict,
    InvalidAnswers,
    InvalidInput,
    InvalidRanking,
    StaleQuery,
    TooEarlyToFinish,
)
from preflab.schemas.participant import (
    SessionDocument,
)
from preflab.services.context import ServerContext
from preflab.services.session import flow
from preflab.services.session.document import build_document, questionnaire_items
from preflab.services.session.engine import Change, Plan, conflict, require_allowed, run_action
from preflab.services.session.flow import Action
from preflab.services.session.ranking import ranking_step
from preflab.services.session.snapshot import Snapshot, read_snapshot
from preflab.services.session.store import add_favorite_event, find_ranking
from preflab.services.session.trial_start import plan_transition
from preflab.services.session.warm import warm_first_query

T = TypeVar("T")


def get_session(*, ctx: ServerContext, token: str) -> SessionDocument:
    with ctx.db.read() as s:
        snap = read_snapshot(s, ctx, token=token)
        doc = build_document(ctx, snap)
    warm_first_query(ctx, snap)
    return doc


def give_consent(*, ctx: ServerContext, token: str, agree: bool) -> SessionDocument:
    def prepare(s: Session, snap: Snapshot) -> Plan:
        require_allowed(ctx, snap, Action.consent)

        def mutate(s: Session, snap: Snapshot, now: datetime) -> None:
            if agree:
                snap.participant.consented_at = now
            else:
                snap.participant.consent_declined_at = now

        return plan_transition(ctx, snap, flow.after_consent(snap.protocol, agree=agree), mutate)

    return run_action(ctx, token, prepare)


def finish_instructions(*, ctx: ServerContext, token: str) -> SessionDocument:
    def prepare(s: Session, snap: Snapshot) -> Plan:
        require_allowed(ctx, snap, Action.finish_instructions)

        def mutate(s: Session, snap: Snapshot, now: datetime) -> None:
            snap.participant.instructions_done_at = now

        return plan_transition(ctx, snap, flow.after_instructions(snap.protocol), mutate)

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
    client_timing: Mapping[str, float | None] | None = None,
    timings: dict[str, float] | None = None,
) -> SessionDocument:
    ranking = list(ranking)
    plays = dict(plays or {})

    def prepare(s: Session, snap: Snapshot) -> Plan | SessionDocument:
        resent = _answer_of_resend(ctx, s, snap, client_event_id, query_id, ranking)
        if resent is not None:
            return resent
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
        _check_plays(plays, ids, query_id)
        step = ranking_step(
            ctx,
            s,
            snap,
            ranking=ranking,
            plays=plays,
            elapsed_ms=elapsed_ms,
            client_timing=client_timing,
            client_event_id=client_event_id,
        )
        if step.is_last:
            return plan_transition(ctx, snap, flow.after_finish(snap, trial.position), ranking=step)
        return Plan([step])

    return run_action(ctx, token, prepare, timings)


def _answer_of_resend(
    ctx: ServerContext,
    s: Session,
    snap: Snapshot,
    client_event_id: str,
    query_id: str,
    ranking: list[str],
) -> SessionDocument | None:
    """The stored answer when this ranking was stored before (None if it was not); a
    different ranking sent with the same ``client_event_id`` is a conflict."""
    earlier = find_ranking(s, snap.participant.id, client_event_id)
    if earlier is None:
        return None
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


def _check_plays(plays: Mapping[str, Any], ids: Sequence[str], query_id: str) -> None:
    """A ranking's play counts: of the query's candidates, non-negative integers."""
    unknown = sorted(set(plays) - set(ids))
    if unknown:
        raise InvalidInput(f"plays: {unknown} are not candidates of query {query_id}")
    bad = {
        cid: n for cid, n in plays.items() if isinstance(n, bool) or not isinstance(n, int) or n < 0
    }
    if bad:
        raise InvalidInput(f"plays: counts must be non-negative integers, got {bad}")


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
            add_favorite_event(
                s,
                {
                    "participant_id": snap.participant.id,
                    "trial_id": current.id,
                    "query_id": snap.query.id,
                    "iteration": current.iterations,
                    "candidate_id": candidate_id,
                    "trajectory_id": trajectory_id,
                    "created_at": now,
                },
            )

        return Plan([Change(mutate)])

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


__all__ = [
    "answer_questionnaire",
    "check_ranking",
    "finish_instructions",
    "finish_trial",
    "get_session",
    "give_consent",
    "rank_block",
    "set_favorite",
    "submit_ranking",
]
