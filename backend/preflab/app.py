"""The study server: :func:`create_app` builds the FastAPI application from a Settings object."""

from __future__ import annotations

import logging
import secrets
import tempfile
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from pathlib import Path
from typing import Any

from fastapi import FastAPI
from pydantic import SecretStr

from preflab import __version__
from preflab.api.errors import install_error_handlers
from preflab.api.middleware import (
    BodySizeLimit,
    InternalErrors,
    RequestLimits,
    SecurityHeaders,
    ServerTiming,
)
from preflab.api.routes import clips, join, participant, researcher
from preflab.api.routes.docs import mount_api_docs
from preflab.api.routes.frontend import mount_frontend
from preflab.api.routes.vendor import mount_vendor
from preflab.db.engine import Database
from preflab.db.migrate import ensure_schema
from preflab.domains import DomainRegistry
from preflab.enums import ClipsState
from preflab.schemas.participant import ErrorBody
from preflab.schemas.researcher import Health
from preflab.services.auth import check_admin_token, count_active_tokens
from preflab.services.clips import (
    CachedClipsOnly,
    ClipProvider,
    checking_the_cache,
    load_clip_service,
)
from preflab.services.context import ServerContext
from preflab.services.limits import RateKind, SharedLimit
from preflab.services.optimizer import OptimizerCache
from preflab.services.prerender import prerender_at_start
from preflab.settings import Settings

log = logging.getLogger(__name__)

DESCRIPTION = """\
PrefLab runs human-in-the-loop preference-learning user studies: participants rank
short clips of robot behaviours and a query algorithm (CMA-ES-IG, CMA-ES, Infogain)
proposes new ones after every ranking.

* **Participant API** (`/api/v1/session...`): authenticated by the token of the
  participant's link in the `X-Participant-Token` header. Algorithm names never
  appear in it.
* **Researcher API** (everything else under `/api/v1`): `Authorization: Bearer <token>`
  with a token from `preflab admin create-token` (or `PREFLAB_ADMIN_TOKEN`).
* **Errors** are JSON `{"detail": "...", "code": "..."}`; 409 answers of the
  participant API also carry the current session document.
"""


def create_app(settings: Settings, *, clip_provider: ClipProvider | None = None) -> FastAPI:
    """Build the server: migrate (or check) the database, register domains, wire the routes.

    ``clip_provider`` replaces the robots package's clip service (used by tests).
    Raises :class:`~preflab.errors.ConfigurationError` when the server must not start.
    """
    db = Database(settings.database_url)
    try:
        ensure_schema(db.engine, settings.database_url, auto_migrate=settings.auto_migrate)
        check_admin_token(settings, stored_tokens=count_active_tokens(db=db))
        domains = DomainRegistry(settings.domains_dir)
    except BaseException:
        db.dispose()
        raise
    clips_service = clip_provider
    if clips_service is None and settings.clips_enabled:
        clips_service = load_clip_service(
            cache_dir=settings.clip_cache_dir,
            domains_dir=settings.domains_dir,
            jobs=settings.clip_jobs,
        )
    if clips_service is not None:
        # Degraded rather than refusing to start: a study of images, sounds or clips
        # already rendered still runs (docs/deployment.md, "Where the clip cache lives").
        clips_service = checking_the_cache(clips_service, settings.clip_cache_dir)
    context = ServerContext(
        settings=settings,
        db=db,
        domains=domains,
        clips=clips_service if settings.clips_enabled or clip_provider else None,
        optimizers=OptimizerCache(settings.optimizer_cache_size),
    )

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        # Listing the studies reads the database: on the background thread, not the loop.
        prerender_at_start(context)
        yield
        context.close()
        db.dispose()

    app = FastAPI(
        title="PrefLab study server",
        version=__version__,
        description=DESCRIPTION,
        lifespan=lifespan,
        # Served by mount_api_docs, when the settings allow (see api/routes/docs.py).
        docs_url=None,
        redoc_url=None,
        openapi_url=None,
        # Answers any operation can give (a body that is not JSON, too large, or
        # not matching the operation's schema), all in the one error shape.
        responses={
            400: {"model": ErrorBody, "description": "the body is not valid JSON"},
            413: {"model": ErrorBody, "description": "the body exceeds the size limit"},
            422: {"model": ErrorBody, "description": "the request names the problem"},
        },
    )
    app.state.context = context
    install_error_handlers(app)
    app.include_router(participant.router)
    app.include_router(researcher.router)
    app.include_router(clips.router)
    app.include_router(join.router)

    @app.get("/api/v1/health", response_model=Health, tags=["meta"])
    def health() -> Health:
        """Liveness: the server answers and knows its database; whether it serves clips."""
        state = ClipsState.off
        if context.clips is not None:
            degraded = isinstance(context.clips, CachedClipsOnly)
            state = ClipsState.degraded if degraded else ClipsState.ok
        return Health(status="ok", version=__version__, database=db.dialect, clips=state)

    # Shared by every server process of the database (services.limits).
    app.state.join_limit = SharedLimit(
        RateKind.enrolment, limit=settings.join_limit, window_s=settings.join_window_s
    )
    app.state.guess_limit = SharedLimit(
        RateKind.guess, limit=settings.auth_failure_limit, window_s=settings.auth_failure_window_s
    )
    mount_api_docs(app, mode=settings.api_docs_mode, dist=settings.frontend_dist)
    mount_vendor(app)
    mount_frontend(app, settings.frontend_dist, dev=settings.dev)
    app.add_middleware(InternalErrors)
    app.add_middleware(BodySizeLimit, max_bytes=settings.max_body_bytes)
    app.add_middleware(
        RequestLimits,
        max_headers=settings.max_header_count,
        max_header_bytes=settings.max_header_bytes,
        max_target_bytes=settings.max_target_bytes,
    )
    app.add_middleware(SecurityHeaders)
    app.add_middleware(ServerTiming)
    return app


def openapi_document() -> dict[str, Any]:
    """The server's OpenAPI document, as ``/openapi.json`` serves it, without serving.

    The app is built on a throwaway SQLite database in a temporary folder (no
    domains, no clips, no front end), because the document depends only on the
    routes and schemas. The front end's TypeScript types are generated from it.
    """
    with tempfile.TemporaryDirectory(prefix="preflab-openapi-") as tmp:
        work = Path(tmp)
        settings = Settings(
            database_url=f"sqlite:///{work / 'preflab.db'}",
            admin_token=SecretStr(secrets.token_urlsafe(24)),
            domains_dir=work / "domains",
            frontend_dist=work / "dist",
            clips_enabled=False,
            clip_cache_dir=work / "clips",
        )
        app = create_app(settings)
        try:
            return app.openapi()
        finally:
            app.state.context.db.dispose()


def create_app_from_env() -> FastAPI:
    """Factory for ``uvicorn --factory`` (and ``preflab serve``): settings from PREFLAB_* vars.

    It runs in every server process, including the worker processes uvicorn
    spawns for ``--workers N``, which start afresh and so need the process
    tuning (single-threaded BLAS, allocator) applied here and not only in the CLI.
    """
    from preflab._runtime import tune_process

    tune_process()
    return create_app(Settings())
