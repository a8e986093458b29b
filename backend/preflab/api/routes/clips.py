"""Clips and media: ``GET /clips/{domain}/{variant}/{trajectory_id}.{ext}?p=...&exp=...&sig=...``.

Only through a link the session document (or the predicted-best answer) gave
the participant, or with a researcher token (see ``services.clips``). A
domain's items are either clips rendered on first request (``.mp4``) or media
files copied in with the domain (video, image or audio, with their own
extension); both are served with their media type, HTTP range requests
(browsers seek in video and audio with them) and a private cache lifetime as
long as the link's; nothing in the answer says when a clip was rendered.
"""

from __future__ import annotations

import asyncio
import logging
import os
import time
from typing import Annotated

from fastapi import APIRouter, Header, Path, Query
from fastapi.responses import FileResponse
from starlette.concurrency import run_in_threadpool

from preflab.api.deps import ContextDep, bearer_token
from preflab.domains import MEDIA_TYPES
from preflab.errors import ClipFailed, ClipNotReady, NotFound
from preflab.services.clips import RenderPriority, authorize_clip, clip_path

log = logging.getLogger(__name__)

# Seconds a client is asked to wait before asking again for a clip still rendering.
RETRY_AFTER_S = 2

router = APIRouter(tags=["clips"])

# Private: a shared cache must not hand one participant's link to someone else.
CACHE_CONTROL = "private, max-age=3600, immutable"

_MEDIA_TYPES = sorted({t for types in MEDIA_TYPES.values() for t in types.values()})
_EXTENSIONS = "|".join(sorted({e for types in MEDIA_TYPES.values() for e in types}))


@router.get(
    "/clips/{domain}/{variant}/{trajectory_id}.{extension}",
    response_class=FileResponse,
    responses={
        200: {"content": {media_type: {} for media_type in _MEDIA_TYPES}},
        206: {"description": "partial content"},
        403: {"description": "no valid link signature (or researcher token), or it expired"},
        404: {"description": "no such clip"},
        500: {"description": "rendering the clip failed"},
        503: {
            "description": "the clip is still rendering: ask again after Retry-After seconds "
            "(clip_not_ready); or it is not rendered and the server cannot write its clip "
            "cache (clip_cache_unwritable, no Retry-After)"
        },
    },
)
async def get_clip(
    domain: Annotated[str, Path(max_length=64)],
    variant: Annotated[str, Path(max_length=64)],
    trajectory_id: Annotated[int, Path(ge=0, le=2**31 - 1)],
    extension: Annotated[
        str, Path(pattern=f"^({_EXTENSIONS})$", description="the media type's extension")
    ],
    ctx: ContextDep,
    p: Annotated[str | None, Query(max_length=64, description="the participant's key")] = None,
    exp: Annotated[int | None, Query(ge=0, le=2**40, description="expiry, Unix time")] = None,
    sig: Annotated[str | None, Query(max_length=64, description="the link's signature")] = None,
    ahead: Annotated[
        bool,
        Query(
            description="fetched ahead of the screen that shows it (the session document's "
            "prefetch_urls): rendered behind the clips someone waits for"
        ),
    ] = False,
    authorization: Annotated[
        str | None, Header(description="Bearer <researcher token>, instead of a signed link")
    ] = None,
) -> FileResponse:
    """One item's clip (rendered on first request) or media file.

    Renders a clip a participant waits for ahead of prefetches, and those
    ahead of researchers' requests. A clip not rendered yet is waited for up
    to ``clip_wait_s`` seconds without holding one of the server's worker
    threads (a study's clips may queue behind many others, and every blocked
    thread would be one fewer for rankings); after that the answer is 503
    with Retry-After.
    """
    priority = await run_in_threadpool(
        authorize_clip,
        ctx=ctx,
        path=clip_path(domain, variant, trajectory_id, extension),
        key=p,
        expires=exp,
        signature=sig,
        researcher_token=bearer_token(authorization),
        now=time.time(),
    )
    if ahead:
        priority = max(priority, RenderPriority.live)
    if domain not in ctx.domains.names():
        raise NotFound(f"no domain {domain!r}")
    d = ctx.domains.get(domain)
    media_type = d.mime_type
    if media_type is None or extension != d.media_extension:
        raise NotFound(f"domain {domain!r} has no .{extension} media")
    if not d.accepts_variant(variant):
        raise NotFound(f"domain {domain!r} has no variant {variant!r}")
    if not 0 <= trajectory_id < d.n_items:
        raise NotFound(f"domain {domain!r} has no trajectory {trajectory_id}")
    if d.has_media_files:
        path = d.media_file(trajectory_id)
        try:
            stat = await run_in_threadpool(os.stat, path)
        except FileNotFoundError:
            raise NotFound(f"the media file of {domain}/{trajectory_id} is missing") from None
        return _file_response(path, stat, media_type, etag=f"{d.fingerprint}-{trajectory_id}")
    if ctx.clips is None:
        raise NotFound("this server has no clip service (robot clips are disabled)")
    name = f"{domain}/{variant}/{trajectory_id}"
    try:
        path, pending = await run_in_threadpool(
            ctx.clips.render_clip, domain, variant, trajectory_id, priority=priority
        )
    except KeyError as exc:
        raise NotFound(f"no clip for {name}: {exc}") from None
    if pending is not None:
        render = asyncio.wrap_future(pending)
        # Retrieved here so that a render failing after this request gave up is
        # not reported again as an exception nobody retrieved.
        render.add_done_callback(lambda f: f.cancelled() or f.exception())
        try:
            # shield: a timeout or a client that goes away must not cancel the render.
            await asyncio.wait_for(asyncio.shield(render), ctx.settings.clip_wait_s)
        except TimeoutError:
            raise ClipNotReady(
                f"clip {name} is still rendering; ask again in {RETRY_AFTER_S} s",
                retry_after=RETRY_AFTER_S,
            ) from None
        except Exception as exc:
            log.error("rendering clip %s failed: %s: %s", name, type(exc).__name__, exc)
            raise ClipFailed(
                f"rendering clip {name} failed ({type(exc).__name__}); ask again to retry"
            ) from None
    stat = await run_in_threadpool(os.stat, path)
    # The rendered clip's file name is its content hash, a validator that says nothing else.
    return _file_response(path, stat, media_type, etag=path.stem[:32])


def _file_response(
    path: os.PathLike[str], stat: os.stat_result, media_type: str, *, etag: str
) -> FileResponse:
    # FileResponse answers Range requests itself (206 + Content-Range, 416 if unsatisfiable).
    response = FileResponse(
        path, media_type=media_type, headers={"Cache-Control": CACHE_CONTROL}, stat_result=stat
    )
    # Its Last-Modified (and the ETag built from it) would say when the clip was
    # first rendered, i.e. when someone was first shown it.
    del response.headers["last-modified"]
    response.headers["etag"] = f'"{etag}"'
    return response
