"""Robot clips: ``GET /clips/{domain}/{variant}/{trajectory_id}.mp4``.

Served with HTTP range requests (browsers seek in videos with them) and a long
cache lifetime: a clip is a pure function of domain, variant and trajectory.
"""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Path
from fastapi.responses import FileResponse

from preflab.api.deps import ContextDep
from preflab.errors import NotFound

router = APIRouter(tags=["clips"])

CACHE_CONTROL = "public, max-age=31536000, immutable"


@router.get(
    "/clips/{domain}/{variant}/{trajectory_id}.mp4",
    response_class=FileResponse,
    responses={
        200: {"content": {"video/mp4": {}}},
        206: {"description": "partial content"},
        404: {"description": "no such clip"},
    },
)
def get_clip(
    domain: Annotated[str, Path(max_length=64)],
    variant: Annotated[str, Path(max_length=64)],
    trajectory_id: Annotated[int, Path(ge=0, le=2**31 - 1)],
    ctx: ContextDep,
) -> FileResponse:
    """The rendered clip of one trajectory (rendered on first request)."""
    if ctx.clips is None:
        raise NotFound("this server has no clip service (robot clips are disabled)")
    d = ctx.domains.get(domain)
    if not d.has_clips:
        raise NotFound(f"domain {domain!r} has no clips")
    if variant not in d.variants:
        raise NotFound(f"domain {domain!r} has no variant {variant!r}")
    if not 0 <= trajectory_id < d.n_items:
        raise NotFound(f"domain {domain!r} has no trajectory {trajectory_id}")
    try:
        path = ctx.clips.clip_path(domain, variant, trajectory_id)
    except KeyError as exc:
        raise NotFound(f"no clip for {domain}/{variant}/{trajectory_id}: {exc}") from None
    # FileResponse answers Range requests itself (206 + Content-Range, 416 if unsatisfiable).
    return FileResponse(path, media_type="video/mp4", headers={"Cache-Control": CACHE_CONTROL})
