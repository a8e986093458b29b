"""Dependencies shared by the routes."""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Header, Request

from preflab.errors import Unauthorized
from preflab.services.auth import verify_researcher
from preflab.services.context import ServerContext


def get_context(request: Request) -> ServerContext:
    context: ServerContext = request.app.state.context
    return context


ContextDep = Annotated[ServerContext, Depends(get_context)]


def participant_token(
    x_participant_token: Annotated[
        str | None,
        Header(description="the token from the participant's link (/p/<token>)"),
    ] = None,
) -> str:
    if not x_participant_token:
        raise Unauthorized("send the participant token from your link in X-Participant-Token")
    return x_participant_token


ParticipantToken = Annotated[str, Depends(participant_token)]


def bearer_token(authorization: str | None) -> str | None:
    """The token of an ``Authorization: Bearer <token>`` header, or None."""
    if authorization:
        scheme, _, value = authorization.partition(" ")
        if scheme.lower() == "bearer":
            return value.strip() or None
    return None


def require_researcher(
    ctx: ContextDep,
    authorization: Annotated[str | None, Header(description="Bearer <researcher token>")] = None,
) -> None:
    verify_researcher(db=ctx.db, settings=ctx.settings, token=bearer_token(authorization))


def base_url(request: Request, ctx: ContextDep) -> str:
    """Where participant links point: the configured public URL or this request's own origin."""
    return ctx.settings.public_url or str(request.base_url).rstrip("/")


BaseUrl = Annotated[str, Depends(base_url)]
