"""What the services share within one server process."""

from __future__ import annotations

import contextlib
import logging
import threading
import time
import weakref
from collections import OrderedDict
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np
from sqlalchemy.orm import Session

from preflab.algorithms.registry import protocol_options
from preflab.db.engine import Database
from preflab.db.models import Study
from preflab.domains import Domain, DomainRegistry
from preflab.enums import StimulusKind
from preflab.errors import DomainChanged
from preflab.protocols import Protocol
from preflab.schemas.participant import StimulusOut
from preflab.services.clips import ClipProvider, RenderPriority, signed_clip_url
from preflab.services.lookups import study_or_404
from preflab.services.optimizer import OptimizerCache
from preflab.settings import Settings

log = logging.getLogger(__name__)


class ParticipantLocks:
    """One lock per participant within this process.

    Two requests of the same participant (a double click, a retry) then wait
    for each other instead of both computing a step that only one can commit.
    Correctness across processes does not rest on this lock but on the
    participant's version column (see services.session).
    """

    def __init__(self) -> None:
        self._locks: weakref.WeakValueDictionary[str, threading.Lock] = (
            weakref.WeakValueDictionary()
        )
        self._guard = threading.Lock()

    @contextmanager
    def hold(self, key: str) -> Iterator[None]:
        """Hold the lock of the participant with this token."""
        with self._guard:
            lock = self._locks.get(key)
            if lock is None:
                lock = threading.Lock()
                self._locks[key] = lock
        with lock:
            yield


@dataclass
class _Forecast:
    items: list[int] | None  # None while the forecast runs
    priority: int  # the render priority its clips are (to be) queued at


@dataclass
class ServerContext:
    settings: Settings
    db: Database
    domains: DomainRegistry
    clips: ClipProvider | None = None
    optimizers: OptimizerCache = field(default_factory=lambda: OptimizerCache(64))
    locks: ParticipantLocks = field(default_factory=ParticipantLocks)
    _protocols: dict[int, Protocol] = field(default_factory=dict)
    _studies: dict[int, Study] = field(default_factory=dict)
    # Trial id -> its first query as forecast by this process (services.session.warm).
    _forecast: OrderedDict[str, _Forecast] = field(default_factory=OrderedDict)
    _forecast_lock: threading.Lock = field(default_factory=threading.Lock)
    _background: ThreadPoolExecutor | None = None

    def study(self, s: Session, study_id: int) -> Study:
        """A study row, read once per process: what sessions use of it never changes."""
        study = self._studies.get(study_id)
        if study is None:
            study = study_or_404(s, study_id)
            s.expunge(study)  # detached, with its loaded attributes, shared read-only
            self._studies[study_id] = study
        return study

    def protocol_of(self, study: Study) -> Protocol:
        """The study's protocol (parsed once per process; a study's protocol never changes)."""
        protocol = self._protocols.get(study.id)
        if protocol is None:
            # A study stored before a generator option existed replays with the value
            # that reproduces what the generator did then (Option.replay_value).
            stored = dict(study.protocol)
            optimizer = dict(stored.get("optimizer") or {})
            for name, option in protocol_options().items():
                optimizer.setdefault(name, option.replay_value)
            stored["optimizer"] = optimizer
            protocol = Protocol.from_study(stored)
            self._protocols[study.id] = protocol
        return protocol

    def domain_of(self, study: Study, name: str) -> Domain:
        """A domain of the study, checked to hold the data the study was created with."""
        domain = self.domains.get(name)
        expected = study.domains.get(name)
        if expected is not None and expected != domain.fingerprint:
            raise DomainChanged(
                f"domain {name!r} has changed since study {study.id} was created "
                f"(fingerprint {domain.fingerprint}, expected {expected}); restore the "
                "original domain file to continue this study"
            )
        return domain

    def media_url(
        self, domain: Domain, variant: str, trajectory_id: int, *, token: str
    ) -> str | None:
        """The item's media link for the participant with ``token`` (signed: see services.clips).

        None when the domain has no media, or its clips are rendered and this
        server has no clip renderer.
        """
        extension = domain.media_extension
        if extension is None or not (domain.has_media_files or self.clips is not None):
            return None
        return signed_clip_url(
            domain.name,
            variant,
            trajectory_id,
            token=token,
            now=time.time(),
            ttl_s=self.settings.clip_link_ttl_s,
            extension=extension,
        )

    def clip_url(
        self, domain: Domain, variant: str, trajectory_id: int, *, token: str
    ) -> str | None:
        """The item's video clip link (the ``clip_url`` of the session document), else None."""
        if domain.stimulus_kind != StimulusKind.video:
            return None
        return self.media_url(domain, variant, trajectory_id, token=token)

    def stimulus(
        self, domain: Domain, variant: str, trajectory_id: int, *, token: str
    ) -> StimulusOut | None:
        """What the participant with ``token`` is shown for one item; None without stimuli."""
        kind = domain.stimulus_kind
        if kind is None:
            return None
        if kind == StimulusKind.live:
            return StimulusOut(
                kind=kind,
                url=None,
                mime_type=None,
                renderer=domain.live_renderer,
                parameters=domain.live_parameters(trajectory_id),
                parameter_names=domain.live_parameter_names,
                renderer_options=domain.live_options,
            )
        url = self.media_url(domain, variant, trajectory_id, token=token)
        if url is None:
            return None  # rendered clips, and no renderer on this server
        return StimulusOut(
            kind=kind,
            url=url,
            mime_type=domain.mime_type,
            renderer=None,
            parameters=None,
            parameter_names=None,
            renderer_options=None,
        )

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
        with self._forecast_lock:
            known = self._forecast.get(trial_id)
            if known is None:
                self._forecast[trial_id] = _Forecast(None, priority)
                while len(self._forecast) > 10_000:
                    self._forecast.popitem(last=False)
                return True, None
            if priority >= known.priority:
                return False, None
            known.priority = priority  # a forecast still running queues at this one
            return False, known.items

    def store_forecast(self, trial_id: str, items: list[int]) -> int:
        """Keep a trial's forecast items; the priority to queue them at."""
        with self._forecast_lock:
            known = self._forecast.setdefault(trial_id, _Forecast(None, RenderPriority.live))
            known.items = list(items)
            return known.priority

    def forecast(self, trial_id: str) -> list[int] | None:
        """The forecast items of a trial's first query, once computed here."""
        with self._forecast_lock:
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

        with self._forecast_lock:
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

    def prerender_study(self, study: Study) -> int:
        """Queue every clip of the study's domains and variants at idle priority.

        Items nearest the centre of the representation space come first: every
        query algorithm starts its search there (CMA-ES from mean 0, the others
        from the prior's mean), so they are the likeliest early candidates.
        Returns how many clips were not cached yet.
        """
        if self.clips is None or not self.settings.clip_prerender:
            return 0
        queued = 0
        for block in self.protocol_of(study).blocks:
            try:
                domain = self.domain_of(study, block.domain)
            except Exception:  # a missing or changed domain is reported when it is used
                continue
            if not domain.has_clips or domain.has_media_files:
                continue  # nothing to render
            order = np.argsort(np.linalg.norm(domain.features, axis=1), kind="stable")
            ids = [int(i) for i in order]
            for variant in block.variants:
                try:
                    queued += self.clips.prerender(domain.name, variant.name, ids)
                except Exception:  # pre-rendering is only ahead of time: a clip renders on request
                    log.exception("pre-rendering %s/%s failed", domain.name, variant.name)
        return queued

    def prerender_open_studies(self) -> None:
        """Pre-render the clips of every study that is not archived (at server start)."""
        from sqlalchemy import select

        if self.clips is None or not self.settings.clip_prerender:
            return
        with self.db.read() as s:
            ids = list(s.scalars(select(Study.id).where(Study.archived_at.is_(None))))
            studies = [self.study(s, i) for i in ids]
        queued = sum(self.prerender_study(study) for study in studies)
        if queued:
            log.info("pre-rendering %d clips of %d studies at idle priority", queued, len(ids))

    def close(self) -> None:
        """Stop the background thread (queued work is dropped) and the clip service."""
        with self._forecast_lock:
            executor, self._background = self._background, None
        if executor is not None:
            executor.shutdown(wait=True, cancel_futures=True)
        if self.clips is not None:
            self.clips.close()
