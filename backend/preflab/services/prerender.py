"""Clips rendered before anyone asks for them, on the process's one background thread.

- **Prefetch**: the clips of a query just shown, queued ahead of anything but
  the clips someone awaits.
- **Forecasts**: a trial's first query as this process forecast it
  (``services.session.warm``), kept so that it is computed once per trial and
  its clips can be queued again at a more urgent priority.
- **Pre-rendering**: every clip of a study's domains and variants at idle
  priority, when the study is created and when the server starts (the
  ``clip_prerender`` setting).

The background thread serves these only: what a request starts but need not wait for.
"""

from __future__ import annotations

import contextlib
import logging
import threading
from collections import OrderedDict
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from sqlalchemy import select

from preflab.db.models import Study
from preflab.domains import Domain
from preflab.services.clips import ClipProvider, RenderPriority

if TYPE_CHECKING:
    from preflab.services.context import ServerContext

log = logging.getLogger(__name__)

# Forecasts kept per process (the oldest go first).
MAX_FORECASTS = 10_000


@dataclass
class _Forecast:
    items: list[int] | None  # None while the forecast runs
    priority: int  # the render priority its clips are (to be) queued at


class Prerender:
    """What one server process renders ahead of time: its clip renderer (None without one),
    whether whole studies are pre-rendered, the trials' forecasts and the background thread."""

    def __init__(self, clips: ClipProvider | None, *, whole_studies: bool) -> None:
        self.clips = clips
        # Whole studies at idle priority (a query's own clips are prefetched regardless).
        self.whole_studies = clips is not None and whole_studies
        # Trial id -> its first query as forecast by this process (services.session.warm).
        self._forecast: OrderedDict[str, _Forecast] = OrderedDict()
        self._lock = threading.Lock()
        self._background: ThreadPoolExecutor | None = None

    def prefetch(
        self,
        domain: Domain,
        variant: str,
        trajectory_ids: list[int],
        priority: RenderPriority = RenderPriority.live,
    ) -> None:
        """Queue the clips of a query just shown, ahead of anything but clips someone awaits."""
        if self.clips is None or not domain.has_clips or domain.has_media_files:
            return
        try:
            self.clips.prefetch(domain.name, variant, trajectory_ids, priority=priority)
        except Exception:  # a failed prefetch only means the clip renders on request
            log.exception("clip prefetch failed for %s/%s %s", domain.name, variant, trajectory_ids)

    def claim_forecast(self, trial_id: str, priority: int) -> tuple[bool, list[int] | None]:
        """Whether this trial's first query is still to forecast (once per trial and process),
        and its items when they were queued at a lower priority than ``priority`` before (to
        queue again at this one)."""
        with self._lock:
            known = self._forecast.get(trial_id)
            if known is None:
                self._forecast[trial_id] = _Forecast(None, priority)
                while len(self._forecast) > MAX_FORECASTS:
                    self._forecast.popitem(last=False)
                return True, None
            if priority >= known.priority:
                return False, None
            known.priority = priority  # a forecast still running queues at this one
            return False, known.items

    def store_forecast(self, trial_id: str, domain: Domain, variant: str, items: list[int]) -> None:
        """Keep a trial's forecast items and queue their clips, at the priority of the trial's
        latest claim (``claim_forecast``)."""
        with self._lock:
            known = self._forecast.setdefault(trial_id, _Forecast(None, RenderPriority.live))
            known.items = list(items)
            priority = RenderPriority(known.priority)
        self.prefetch(domain, variant, items, priority)

    def forecast(self, trial_id: str) -> list[int] | None:
        """The forecast items of a trial's first query, once computed here."""
        with self._lock:
            known = self._forecast.get(trial_id)
            return None if known is None else known.items

    def in_background(self, work: Callable[[], None], what: str) -> None:
        """Run ``work`` on the process's one background thread (errors are logged, not raised):
        for what a request starts but need not wait for."""

        def run() -> None:
            try:
                work()
            except Exception:
                log.exception("background work failed: %s", what)

        with self._lock:
            if self._background is None:
                self._background = ThreadPoolExecutor(1, thread_name_prefix="preflab-background")
            executor = self._background
        with contextlib.suppress(RuntimeError):  # shut down: the server is stopping
            executor.submit(run)

    def background_done(self, timeout: float = 60.0) -> None:
        """Wait until the background work queued so far has run (for tests and benchmarks)."""
        done = threading.Event()
        self.in_background(done.set, "a marker")
        done.wait(timeout)

    def close(self) -> None:
        """Stop the background thread (queued work is dropped)."""
        with self._lock:
            executor, self._background = self._background, None
        if executor is not None:
            executor.shutdown(wait=True, cancel_futures=True)


def prerender_study(ctx: ServerContext, study: Study) -> int:
    """Queue every clip of the study's domains and variants at idle priority.

    Items nearest the centre of the representation space come first: every
    query algorithm starts its search there (CMA-ES from mean 0, the others
    from the prior's mean), so they are the likeliest early candidates.
    Returns how many clips were not cached yet.
    """
    clips = ctx.prerender.clips
    if clips is None or not ctx.prerender.whole_studies:
        return 0
    queued = 0
    for block in ctx.protocol_of(study).blocks:
        try:
            domain = ctx.domain_of(study, block.domain)
        except Exception:  # a missing or changed domain is reported when it is used
            continue
        if not domain.has_clips or domain.has_media_files:
            continue  # nothing to render
        order = np.argsort(np.linalg.norm(domain.features, axis=1), kind="stable")
        ids = [int(i) for i in order]
        for variant in block.variants:
            try:
                queued += clips.prerender(domain.name, variant.name, ids)
            except Exception:  # pre-rendering is only ahead of time: a clip renders on request
                log.exception("pre-rendering %s/%s failed", domain.name, variant.name)
    return queued


def prerender_new_study(ctx: ServerContext, study_id: int) -> None:
    """Once a study exists its clips will be asked for: render them (on the background
    thread) while nothing else waits."""
    if not ctx.prerender.whole_studies:
        return

    def prerender() -> None:
        with ctx.db.read() as s:
            study = ctx.study(s, study_id)
        prerender_study(ctx, study)

    ctx.prerender.in_background(prerender, f"pre-rendering the clips of study {study_id}")


def prerender_open_studies(ctx: ServerContext) -> None:
    """Pre-render the clips of every study that is not archived (at server start; it reads
    the database, so call it on the background thread, see ``prerender_at_start``)."""
    if not ctx.prerender.whole_studies:
        return
    with ctx.db.read() as s:
        ids = list(s.scalars(select(Study.id).where(Study.archived_at.is_(None))))
        studies = [ctx.study(s, i) for i in ids]
    queued = sum(prerender_study(ctx, study) for study in studies)
    if queued:
        log.info("pre-rendering %d clips of %d studies at idle priority", queued, len(ids))


def prerender_at_start(ctx: ServerContext) -> None:
    """Queue ``prerender_open_studies`` on the background thread (the server's start)."""
    ctx.prerender.in_background(
        lambda: prerender_open_studies(ctx), "pre-rendering the studies' clips"
    )
