"""What a pilot run is asked to do, and what it records of each simulated participant.

:class:`PilotConfig` holds a run's settings (checked when made); a
:class:`ParticipantRecord` holds everything the server acknowledged to one
participant, so a caller can check the study's export (and the server's state
after a crash) against what the server said it stored; :class:`PilotResult`
is a whole run's outcome.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from preflab.pilot.http import LatencyLog, PilotError
from preflab.pilot.persona import FinishPolicy, Noise


@dataclass(frozen=True)
class PilotConfig:
    url: str
    study_id: int
    researcher_token: str
    participants: int
    concurrency: int = 10
    noise: Noise = "deterministic"
    rationality: float = 10.0
    seed: int = 0
    finish: FinishPolicy = "satisfied"
    satisfaction: float = 0.98
    think_ms: float = 0.0
    # Seconds a person watches each clip, between the player's "play" and "ended"
    # records (0: at once); with think_ms this sets the pace of a ranking.
    watch_s: float = 0.0
    # People start spread evenly over this many seconds instead of all at once, as
    # they arrive in a running study (0: everyone at the start).
    arrival_s: float = 0.0
    retry_for: float = 0.0
    timeout: float = 120.0
    fetch_clips: bool = False  # download each clip before "watching" it, as a browser does
    # Send plays and the player's viewing records in batches, as the participant app does
    # (held up to EVENT_BATCH_DELAY_S, EVENT_BATCH_SIZE at most, and always before a step
    # moves on); False sends each event alone, as the app did before batches.
    batch_events: bool = True
    # Arrive as a panel's people do, through the public-link path (the enrol endpoint with
    # an external id per person), each when their walk starts, instead of pre-made links.
    public_link: bool = False
    abandon: float = 0.0  # share of people who stop at a random point of their session
    fail_checks: float = 0.0  # share of careless people (comprehension, attention checks)
    # Pilot the study itself (its simulated participants join the real ones'); by default
    # a copy of the study is made from its protocol and piloted, leaving it untouched.
    into_study: bool = False
    copied_from: int | None = None  # set by the run: the study the piloted copy came from

    def __post_init__(self) -> None:
        if self.participants < 1:
            raise PilotError(f"--participants must be at least 1, got {self.participants}")
        if self.concurrency < 1:
            raise PilotError(f"--concurrency must be at least 1, got {self.concurrency}")
        if self.think_ms < 0 or self.retry_for < 0 or self.timeout <= 0:
            raise PilotError("think time and retry time must be >= 0, the timeout > 0")
        if self.watch_s < 0 or self.arrival_s < 0:
            raise PilotError("watching and arrival times must be >= 0")
        if not self.rationality > 0:
            raise PilotError(f"--rationality must be positive, got {self.rationality}")
        if not 0 < self.satisfaction <= 1:
            raise PilotError(f"--satisfaction must be in (0, 1], got {self.satisfaction}")
        for name in ("abandon", "fail_checks"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise PilotError(f"--{name.replace('_', '-')} must be in [0, 1]")

    def label(self, number: int) -> str:
        return f"pilot-s{self.seed}-{number + 1:04d}"


@dataclass
class AckedRanking:
    """A ranking the server answered with 200: it must be stored exactly once."""

    client_event_id: str
    query_id: str
    trial_id: str
    iteration: int
    ranking: list[str]


@dataclass
class ParticipantRecord:
    id: int
    label: str
    token: str
    number: int
    condition_key: str
    acked: list[AckedRanking] = field(default_factory=list)
    last_doc: dict[str, Any] | None = None  # the latest session document the server sent
    # A state-changing request sent but not answered when the run stopped:
    # (path, body); the server may or may not have applied it.
    in_flight: tuple[str, dict[str, Any] | None] | None = None
    errors: list[str] = field(default_factory=list)
    resynced: int = 0  # 409 answers after a retried request (the first attempt had landed)
    finished_trials: int = 0
    favorites: int = 0
    predicted_best_views: int = 0
    plays: int = 0
    abandoned: bool = False  # stopped on purpose (the persona abandons)
    turned_away: bool = False  # the public link had no place for them

    @property
    def done(self) -> bool:
        return self.last_doc is not None and self.last_doc["step"] == "done"


@dataclass
class PilotResult:
    config: PilotConfig
    study: dict[str, Any]
    domains: dict[str, np.ndarray]
    participants: list[ParticipantRecord]
    latencies: LatencyLog
    wall_s: float
    stopped: bool

    @property
    def errors(self) -> list[str]:
        return [f"{p.label}: {e}" for p in self.participants for e in p.errors]

    @property
    def n_acked(self) -> int:
        return sum(len(p.acked) for p in self.participants)
