"""Robot clips: the small interface the server needs from a clip renderer.

The real provider is ``preflab_robots.clips.ClipService``, which renders clips
in a pool of worker processes (MuJoCo runs there, never in the server
process). The server only calls the three methods of :class:`ClipProvider`,
so tests can substitute a provider that serves prepared files.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from concurrent.futures import Future
from pathlib import Path
from typing import Any, Protocol

log = logging.getLogger(__name__)


class ClipProvider(Protocol):
    def clip_path(self, domain: str, variant: str, trajectory_id: int) -> Path:
        """The rendered clip (rendering it first if needed, blocking); KeyError for unknown ids."""
        ...

    def render_clip(
        self, domain: str, variant: str, trajectory_id: int
    ) -> tuple[Path, Future[Any] | None]:
        """The clip's path and, while it is not rendered yet, its render (started if needed).

        Never waits for the render, so the server can wait for it without
        holding a worker thread. KeyError for unknown ids.
        """
        ...

    def prefetch(self, domain: str, variant: str, trajectory_ids: Sequence[int]) -> None:
        """Queue rendering in the background and return at once."""
        ...

    def close(self) -> None: ...


def clip_url(domain: str, variant: str, trajectory_id: int) -> str:
    return f"/clips/{domain}/{variant}/{trajectory_id}.mp4"


def load_clip_service(*, cache_dir: Path, domains_dir: Path, jobs: int) -> ClipProvider | None:
    """The robots package's clip service, or None (with a log line) when it is not installed."""
    try:
        from preflab_robots.clips import ClipService
    except ImportError as exc:
        log.warning("robot clips disabled: preflab_robots.clips is not available (%s)", exc)
        return None
    service: ClipProvider = ClipService(cache_dir=cache_dir, domains_dir=domains_dir, jobs=jobs)
    return service
