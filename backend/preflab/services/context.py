"""What the services share within one server process: its resources.

The settings, the database, the domains, the clip renderer, and what is kept
in memory between requests (optimizers, locks, studies and protocols, and what
is rendered ahead, ``services.prerender``). What a participant is shown for
an item is ``services.stimuli``.
"""

from __future__ import annotations

import threading
import weakref
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field

from sqlalchemy.orm import Session

from preflab.algorithms.registry import protocol_options
from preflab.db.engine import Database
from preflab.db.models import Study
from preflab.domains import Domain, DomainRegistry
from preflab.errors import DomainChanged
from preflab.protocols import Protocol
from preflab.services.clips import ClipProvider
from preflab.services.lookups import study_or_404
from preflab.services.optimizer import OptimizerCache
from preflab.services.prerender import Prerender
from preflab.settings import Settings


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
class ServerContext:
    settings: Settings
    db: Database
    domains: DomainRegistry
    clips: ClipProvider | None = None
    optimizers: OptimizerCache = field(default_factory=lambda: OptimizerCache(64))
    locks: ParticipantLocks = field(default_factory=ParticipantLocks)
    _protocols: dict[int, Protocol] = field(default_factory=dict)
    _studies: dict[int, Study] = field(default_factory=dict)
    # Clips rendered ahead (prefetch, forecasts, pre-rendering) and the background thread.
    prerender: Prerender = field(init=False)

    def __post_init__(self) -> None:
        self.prerender = Prerender(self.clips, whole_studies=self.settings.clip_prerender)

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

    def background_done(self, timeout: float = 60.0) -> None:
        """Wait until the background work queued so far has run (for tests and benchmarks)."""
        self.prerender.background_done(timeout)

    def close(self) -> None:
        """Stop the background thread (queued work is dropped) and the clip service."""
        self.prerender.close()
        if self.clips is not None:
            self.clips.close()
