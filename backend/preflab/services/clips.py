"""Clips and media: the interface the server needs from a clip renderer, and signed links.

The real provider is ``preflab_robots.clips.ClipService``, which renders clips
in a pool of worker processes (MuJoCo runs there, never in the server
process). The server only calls the methods of :class:`ClipProvider`, so
tests can substitute a provider that serves prepared files.

A clip is served only through a link the server signed for one participant
when it showed them the clip (a candidate, their favorite, the predicted
best), or to a researcher. Rendering costs a second of CPU per clip, so
without this anyone could queue renders of any of the thousands of clips,
and tell from the answer time which ones had already been shown to someone.
The link carries the participant's key (the SHA-256 of their token, which
the database indexes), an expiry time and an HMAC of clip and expiry keyed
with the participant's token::

    /clips/<domain>/<variant>/<id>.<ext>?p=<key>&exp=<unix time>&sig=<hmac>

``<ext>`` is the extension of the domain's media type: ``mp4`` for rendered
clips, the imported files' own (``png``, ``wav``, ...) for media files. The
same links serve both, with the same authorisation.

Expiry times are rounded up to the next ``ttl / 2``, so the same clip keeps
the same link (and the browser's copy) for up to half the lifetime.
"""

from __future__ import annotations

import base64
import binascii
import hashlib
import hmac
import logging
import math
import os
import tempfile
from collections.abc import Sequence
from concurrent.futures import Future
from enum import IntEnum
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol
from urllib.parse import urlencode

from preflab.errors import ClipCacheUnwritable

if TYPE_CHECKING:
    from preflab.services.context import ServerContext

log = logging.getLogger(__name__)


class RenderPriority(IntEnum):
    """Which render goes first (lower first); the clip service keeps one queue."""

    waiting = 0  # a participant's browser is waiting for this clip now
    live = 1  # a clip of a query just shown (prefetch)
    background = 2  # a researcher's request
    idle = 3  # pre-rendering a study's clips while nothing else waits (ClipProvider.prerender)


class ClipProvider(Protocol):
    def clip_path(self, domain: str, variant: str, trajectory_id: int) -> Path:
        """The rendered clip (rendering it first if needed, blocking); KeyError for unknown ids."""
        ...

    def render_clip(
        self, domain: str, variant: str, trajectory_id: int, *, priority: int
    ) -> tuple[Path, Future[Any] | None]:
        """The clip's path and, while it is not rendered yet, its render (queued if needed).

        Never waits for the render, so the server can wait for it without
        holding a worker thread. KeyError for unknown ids.
        """
        ...

    def prefetch(
        self, domain: str, variant: str, trajectory_ids: Sequence[int], *, priority: int
    ) -> None:
        """Queue rendering and return at once."""
        ...

    def prerender(self, domain: str, variant: str, trajectory_ids: Sequence[int]) -> int:
        """Render these clips, in this order, at idle priority: only while no other render
        waits, never on every worker at once. Returns how many were not cached yet."""
        ...

    def cached_clip(self, domain: str, variant: str, trajectory_id: int) -> Path | None:
        """The clip's file if it is rendered already, else None; never renders. KeyError for
        unknown ids. (Needed only on a server whose clip cache cannot be written.)"""
        ...

    def close(self) -> None: ...


def cache_write_problem(cache_dir: Path) -> OSError | None:
    """Why clips cannot be written into ``cache_dir`` (made if missing), or None if they can.

    A real probe, a small file created and removed: permission bits do not say it (root
    ignores them; a read-only mount or an immutable folder refuses root too).
    """
    try:
        cache_dir.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".write-probe-", dir=cache_dir)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        return exc
    return None


class CachedClipsOnly:
    """The clip provider of a server that cannot write its clip cache: it serves the clips
    already there and renders nothing.

    Every render would fail (and a study's pre-render would fail thousands of times), and
    a participant would get a 500 for each clip; instead a clip not in the cache answers
    503 ``clip_cache_unwritable`` at once, naming the cause, while studies of images,
    sounds or pre-rendered clips go on. The cache is probed once, at start: fixing it
    takes a restart.
    """

    def __init__(self, provider: ClipProvider) -> None:
        self.provider = provider

    def _cached(self, domain: str, variant: str, trajectory_id: int) -> Path:
        path = self.provider.cached_clip(domain, variant, trajectory_id)
        if path is None:
            raise ClipCacheUnwritable(
                f"clip {domain}/{variant}/{trajectory_id} is not rendered yet, and cannot be: "
                "the server cannot write to its clip cache (its log says why; a restart "
                "after fixing it renders clips again)"
            )
        return path

    def clip_path(self, domain: str, variant: str, trajectory_id: int) -> Path:
        return self._cached(domain, variant, trajectory_id)

    def render_clip(
        self, domain: str, variant: str, trajectory_id: int, *, priority: int
    ) -> tuple[Path, Future[Any] | None]:
        return self._cached(domain, variant, trajectory_id), None

    def prefetch(
        self, domain: str, variant: str, trajectory_ids: Sequence[int], *, priority: int
    ) -> None:
        return None

    def prerender(self, domain: str, variant: str, trajectory_ids: Sequence[int]) -> int:
        return 0

    def cached_clip(self, domain: str, variant: str, trajectory_id: int) -> Path | None:
        return self.provider.cached_clip(domain, variant, trajectory_id)

    def close(self) -> None:
        self.provider.close()


def clip_path(domain: str, variant: str, trajectory_id: int, extension: str = "mp4") -> str:
    """The clip's (or media file's) path on the server, without a signature."""
    return f"/clips/{domain}/{variant}/{trajectory_id}.{extension}"


def participant_key(token: str) -> str:
    """How a clip link names its participant: the SHA-256 of the token, base64url."""
    digest = hashlib.sha256(token.encode("utf-8")).digest()
    return base64.urlsafe_b64encode(digest).rstrip(b"=").decode()


def token_hash_of_key(key: str) -> str | None:
    """The token hash (hex, as stored) a participant key stands for, or None if malformed."""
    if len(key) != 43:
        return None
    try:
        digest = base64.urlsafe_b64decode(key + "=")
    except (binascii.Error, ValueError):
        return None
    return digest.hex() if len(digest) == 32 else None


def _signature(token: str, path: str, expires: int) -> str:
    mac = hmac.new(token.encode("utf-8"), f"{path}\n{expires}".encode(), hashlib.sha256)
    return base64.urlsafe_b64encode(mac.digest()[:16]).rstrip(b"=").decode()


def signed_clip_url(
    domain: str,
    variant: str,
    trajectory_id: int,
    *,
    token: str,
    now: float,
    ttl_s: float,
    extension: str = "mp4",
) -> str:
    """The link that lets the participant with ``token`` fetch this clip for ``ttl_s`` or more."""
    path = clip_path(domain, variant, trajectory_id, extension)
    step = max(ttl_s / 2, 1.0)
    expires = int(math.ceil((now + ttl_s) / step) * step)
    query = urlencode(
        {"p": participant_key(token), "exp": expires, "sig": _signature(token, path, expires)}
    )
    return f"{path}?{query}"


def signature_matches(*, token: str, path: str, expires: int, signature: str) -> bool:
    return hmac.compare_digest(_signature(token, path, expires), signature)


def load_clip_service(*, cache_dir: Path, domains_dir: Path, jobs: int) -> ClipProvider | None:
    """The robots package's clip service, or None (with a log line) when it is not installed."""
    try:
        from preflab_robots.clips import ClipService
    except ImportError as exc:
        log.warning("robot clips disabled: preflab_robots.clips is not available (%s)", exc)
        return None
    service: ClipProvider = ClipService(cache_dir=cache_dir, domains_dir=domains_dir, jobs=jobs)
    return service


def checking_the_cache(provider: ClipProvider, cache_dir: Path) -> ClipProvider:
    """``provider``, or (with a warning in the log) :class:`CachedClipsOnly` around it when
    clips cannot be written into ``cache_dir``."""
    problem = cache_write_problem(cache_dir)
    if problem is None:
        return provider
    log.warning(
        "the clip cache %s cannot be written (%s: %s): clips already in it are served, any "
        "other answers 503 clip_cache_unwritable and nothing is rendered; make the folder "
        "(PREFLAB_CLIP_CACHE_DIR) writable for the server's user and restart the server",
        cache_dir,
        type(problem).__name__,
        problem,
    )
    return CachedClipsOnly(provider)


INVALID_LINK = (
    "clips are served only through the links of a session document (or with a researcher "
    "token); this link is missing its signature or it is not valid"
)


def authorize_clip(
    *,
    ctx: ServerContext,
    path: str,
    key: str | None,
    expires: int | None,
    signature: str | None,
    researcher_token: str | None,
    now: float,
) -> RenderPriority:
    """Who may have this clip, as the priority its render gets; else ClipLinkInvalid.

    Nothing about the clip (whether it exists, whether it is rendered) is
    looked at before this, so an unauthorised request learns nothing and
    starts nothing. Every invalid link gets the same answer.
    """
    from sqlalchemy import select

    from preflab.db.models import Participant
    from preflab.errors import ClipLinkExpired, ClipLinkInvalid
    from preflab.services.auth import verify_researcher

    if key is None and researcher_token is not None:
        verify_researcher(db=ctx.db, settings=ctx.settings, token=researcher_token)
        return RenderPriority.background
    if key is None or expires is None or signature is None:
        raise ClipLinkInvalid(INVALID_LINK)
    token_hash = token_hash_of_key(key)
    token = None
    if token_hash is not None:
        with ctx.db.read() as s:
            token = s.scalar(select(Participant.token).where(Participant.token_hash == token_hash))
    if token is None or not signature_matches(
        token=token, path=path, expires=expires, signature=signature
    ):
        raise ClipLinkInvalid(INVALID_LINK)
    if expires < now:
        raise ClipLinkExpired(
            "this clip link has expired; the session document (reload the page) has a new one"
        )
    return RenderPriority.waiting
