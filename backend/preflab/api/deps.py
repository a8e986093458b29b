"""Dependencies shared by the routes.

Those that only look at the request are ``async``: FastAPI runs a plain
``def`` dependency in the thread pool, one hop per dependency, and a
participant request would otherwise make three hops (context, token, the
route) where the route's own is the only one needed. Those that read the
database stay plain functions, in the pool.
"""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Header, Request

from preflab.errors import Unauthorized, UntrustedHost
from preflab.services.auth import researcher_name, verify_researcher
from preflab.services.context import ServerContext


async def get_context(request: Request) -> ServerContext:
    context: ServerContext = request.app.state.context
    return context


ContextDep = Annotated[ServerContext, Depends(get_context)]


async def participant_token(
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


def researcher(
    ctx: ContextDep,
    authorization: Annotated[str | None, Header(description="Bearer <researcher token>")] = None,
) -> str:
    """The name of the researcher token making this (already verified) request."""
    _, _, value = (authorization or "").partition(" ")
    return researcher_name(db=ctx.db, settings=ctx.settings, token=value.strip())


ResearcherName = Annotated[str, Depends(researcher)]


async def base_url(request: Request, ctx: ContextDep) -> str:
    """Where participant links point: the configured public URL, or this request's own origin
    when its host is trusted (or in development mode).

    The Host header is the client's to choose: links built from any Host would let a
    request make the dashboard hand out participant links to another site.
    """
    settings = ctx.settings
    if settings.public_url:
        return settings.public_url
    host = (request.url.hostname or "").lower()
    if not settings.dev and host not in settings.allowed_host_names:
        raise UntrustedHost(
            f"participant links would start with the host {host!r} of this request, which is "
            "not a trusted host: set PREFLAB_PUBLIC_URL to the address participants use (or add "
            "the host to PREFLAB_ALLOWED_HOSTS)"
        )
    return str(request.base_url).rstrip("/")


BaseUrl = Annotated[str, Depends(base_url)]
