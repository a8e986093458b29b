"""Participant API v1. Auth: the token of the participant's link in ``X-Participant-Token``.

Every route is a plain ``def``: FastAPI runs it in its thread pool, so the
optimizer work inside a ranking submit never blocks the event loop.
"""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Response

from preflab.api.deps import ContextDep, ParticipantToken
from preflab.api.responses import answer
from preflab.schemas.participant import (
    BlockRankingIn,
    ClientEventIn,
    ClientEventOut,
    ComprehensionIn,
    ConflictBody,
    ConsentIn,
    DeviceCheckIn,
    ErrorBody,
    EventBatchIn,
    EventBatchOut,
    FavoriteIn,
    PlayIn,
    PlayOut,
    PredictedBestOut,
    QuestionnaireIn,
    RankingIn,
    SessionDocument,
    SurveyIn,
    ViewEventIn,
    ViewEventOut,
)
from preflab.services import session

_ERRORS: dict[int | str, dict[str, Any]] = {
    401: {"model": ErrorBody, "description": "missing or unknown participant token"},
    409: {
        "model": ConflictBody,
        "description": "not possible at this step; the body carries the current session document",
    },
    422: {"model": ErrorBody, "description": "the request names the problem"},
}

router = APIRouter(prefix="/api/v1/session", tags=["participant"], responses=_ERRORS)


@router.get("", response_model=SessionDocument)
def get_session(ctx: ContextDep, token: ParticipantToken) -> Response:
    """The participant's current step and everything needed to show it."""
    return answer(session.get_session(ctx=ctx, token=token))


@router.post("/consent", response_model=SessionDocument)
def consent(body: ConsentIn, ctx: ContextDep, token: ParticipantToken) -> Response:
    """Agree (continue to the instructions) or decline (the session ends)."""
    return answer(session.give_consent(ctx=ctx, token=token, agree=body.agree))


@router.post("/device-check", response_model=SessionDocument)
def device_check(body: DeviceCheckIn, ctx: ContextDep, token: ParticipantToken) -> Response:
    """Report what the browser found; a device that meets the protocol goes on to consent."""
    report = body.model_dump(exclude={"leave"})
    return answer(session.check_device(ctx=ctx, token=token, report=report, leave=body.leave))


@router.post("/comprehension", response_model=SessionDocument)
def comprehension(body: ComprehensionIn, ctx: ContextDep, token: ParticipantToken) -> Response:
    """Answer the comprehension questions (another attempt follows a wrong answer, up to the
    protocol's limit)."""
    return answer(session.answer_comprehension(ctx=ctx, token=token, answers=body.answers))


@router.post("/survey", response_model=SessionDocument)
def survey(body: SurveyIn, ctx: ContextDep, token: ParticipantToken) -> Response:
    """Answer the survey (demographics and other questions)."""
    return answer(
        session.answer_survey(
            ctx=ctx, token=token, answers=body.answers, prefer_not_to_say=body.prefer_not_to_say
        )
    )


@router.post("/instructions/done", response_model=SessionDocument)
def instructions_done(ctx: ContextDep, token: ParticipantToken) -> Response:
    """Confirm the instructions; the first trial begins."""
    return answer(session.finish_instructions(ctx=ctx, token=token))


@router.post("/rankings", response_model=SessionDocument)
def submit_ranking(body: RankingIn, ctx: ContextDep, token: ParticipantToken) -> Response:
    """Rank the pending query (most preferred first); returns the next session document.

    Resending the same ``client_event_id`` returns the same answer and changes
    nothing. A ``query_id`` that is not the pending query gives 409 with the
    current session document. The ``Server-Timing`` header says where the time
    went: the lock wait, the read, the optimizer step in its parts (decode, tell,
    estimate, ask, encode), the write, and the whole answer (app).
    """
    timings: dict[str, float] = {}
    doc = session.submit_ranking(
        ctx=ctx,
        token=token,
        query_id=body.query_id,
        ranking=body.ranking,
        client_event_id=body.client_event_id,
        plays=body.plays,
        elapsed_ms=body.elapsed_ms,
        client_timing=body.timing.model_dump() if body.timing is not None else None,
        timings=timings,
    )
    timing = ", ".join(f"{phase};dur={seconds * 1000:.2f}" for phase, seconds in timings.items())
    return answer(doc, headers={"Server-Timing": timing})


@router.post("/plays", response_model=PlayOut, status_code=201)
def log_play(body: PlayIn, ctx: ContextDep, token: ParticipantToken) -> Response:
    """Log that a clip was played: a candidate, the favorite or the predicted best."""
    return answer(session.log_play(ctx=ctx, token=token, **body.model_dump()), status_code=201)


@router.post("/client-events", response_model=ClientEventOut, status_code=201)
def log_client_event(body: ClientEventIn, ctx: ContextDep, token: ParticipantToken) -> Response:
    """Report what the browser saw and the server cannot (a clip that failed to load)."""
    return answer(
        session.log_client_event(
            ctx=ctx,
            token=token,
            client_event_id=body.client_event_id,
            kind=body.kind,
            message=body.message,
            clip_url=body.clip_url,
        ),
        status_code=201,
    )


@router.post("/views", response_model=ViewEventOut, status_code=201)
def log_view(body: ViewEventIn, ctx: ContextDep, token: ParticipantToken) -> Response:
    """Record a clip player event (play, pause, seek, ended) with the share watched so far."""
    return answer(session.log_view(ctx=ctx, token=token, **body.model_dump()), status_code=201)


@router.post("/events", response_model=EventBatchOut, status_code=201)
def log_events(body: EventBatchIn, ctx: ContextDep, token: ParticipantToken) -> Response:
    """Store plays and viewing records together, in one transaction (the participant app
    holds them for a few seconds and sends them as one request). One bad event refuses the
    batch, named by its list and index; resent events are stored once."""
    return answer(
        session.log_events(
            ctx=ctx,
            token=token,
            plays=[play.model_dump() for play in body.plays],
            views=[view.model_dump() for view in body.views],
        ),
        status_code=201,
    )


@router.post("/favorite", response_model=SessionDocument)
def set_favorite(body: FavoriteIn, ctx: ContextDep, token: ParticipantToken) -> Response:
    """Mark a candidate of the current query as the favorite (replacing any earlier one)."""
    return answer(session.set_favorite(ctx=ctx, token=token, candidate_id=body.candidate_id))


@router.get("/predicted-best", response_model=PredictedBestOut)
def predicted_best(ctx: ContextDep, token: ParticipantToken) -> Response:
    """The item with the highest estimated reward under the current belief (the view is logged)."""
    return answer(session.view_predicted_best(ctx=ctx, token=token))


@router.post("/finish-trial", response_model=SessionDocument)
def finish_trial(ctx: ContextDep, token: ParticipantToken) -> Response:
    """End the current trial (allowed once it has min_iterations rankings; else 409)."""
    return answer(session.finish_trial(ctx=ctx, token=token))


@router.post("/questionnaire", response_model=SessionDocument)
def questionnaire(body: QuestionnaireIn, ctx: ContextDep, token: ParticipantToken) -> Response:
    """Answer every item of the trial's questionnaire."""
    return answer(session.answer_questionnaire(ctx=ctx, token=token, answers=body.answers))


@router.post("/block-ranking", response_model=SessionDocument)
def block_ranking(body: BlockRankingIn, ctx: ContextDep, token: ParticipantToken) -> Response:
    """Rank the block's trials (their ids, most preferred first)."""
    return answer(session.rank_block(ctx=ctx, token=token, ranking=body.ranking))
