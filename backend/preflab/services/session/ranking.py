"""A ranking's step: telling the trial's optimizer the ranking, asking the next query.

Where a ranking goes:

- ``flow``: a ranking belongs to the ``ranking`` step (``RULES``); after a
  trial's last one, the participant goes where ``flow.after_finish`` says;
- ``actions.submit_ranking``: answers a resend with its stored answer, checks
  the ranking against the snapshot, and plans a :class:`RankingStep` (read by
  :func:`ranking_step`), followed after the trial's last ranking by the move
  the flow names;
- ``engine.run_action``: runs the plan under the participant's version claim;
- :class:`RankingStep`: ``compute`` steps the optimizer outside the
  transaction (decode, tell, estimate, ask, encode: the Server-Timing
  phases); ``apply`` marks the query answered and moves the trial on;
  ``answered`` stores the ranking with its answer;
- ``store``: the next query (``add_query``), the optimizer state
  (``write_parts``) and the ranking row (``add_ranking``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from datetime import datetime
from typing import Any

import numpy as np
from sqlalchemy.orm import Session

from preflab.db.models import Candidate, Query, Trial
from preflab.domains import Domain
from preflab.enums import FinishReason, QueryStatus, TrialStatus
from preflab.protocols import Protocol
from preflab.schemas.participant import SessionDocument
from preflab.services.context import ServerContext
from preflab.services.optimizer import CachedOptimizer, TrialOptimizer, split_parts
from preflab.services.session.engine import Lap, PlanStep
from preflab.services.session.snapshot import Snapshot
from preflab.services.session.store import (
    add_query,
    add_ranking,
    load_state_parts,
    shown_item_sets,
    write_parts,
)


@dataclass
class RankingStep(PlanStep):
    """Telling a trial's optimizer a ranking, then asking for the next query (unless last)."""

    ctx: ServerContext
    protocol: Protocol
    trial: Trial  # the snapshot's row (attached to the write transaction when applied)
    domain: Domain
    query: Query
    candidates: list[Candidate]
    ranking: list[str]
    plays: dict[str, int]
    elapsed_ms: int | None
    client_timing: dict[str, Any] | None
    client_event_id: str
    cached: CachedOptimizer | None
    stored: dict[str, bytes] | None  # the stored state parts, when not cached
    shown: list[list[int]]  # the item sets of the trial's queries so far, this one included
    optimizer: TrialOptimizer | None = None
    mean: list[float] = field(default_factory=list)
    best: int = 0
    next_points: list[list[float]] | None = None
    next_items: list[int] | None = None
    parts: dict[str, bytes] = field(default_factory=dict)
    old_parts: dict[str, bytes] = field(default_factory=dict)
    state_version: int = 0
    row: dict[str, Any] | None = None  # the ranking's columns, stored once it is answered

    @property
    def is_last(self) -> bool:
        return self.trial.iterations + 1 >= self.protocol.trials.max_iterations

    def compute(self, lap: Lap) -> None:
        opt = self._decode()
        lap("decode")
        shown = np.array([c.features for c in self.candidates], dtype=np.float64)
        order = [c.id for c in self.candidates]
        opt.tell(shown, [order.index(cid) for cid in self.ranking])
        lap("tell")
        self.mean, self.best = opt.estimate(self.domain.features)
        lap("estimate")
        if not self.is_last:
            self.next_points, self.next_items = opt.ask(self.domain.features, shown=self.shown)
            # Queued now, not after the write: the clips start rendering while the ranking
            # is stored (were the store to fail, a few renders would be spent for nothing).
            self.ctx.prerender.prefetch(self.domain, self.trial.variant, self.next_items)
        lap("ask")
        self.parts = split_parts(opt.state_dicts())
        self.optimizer = opt
        lap("encode")

    def _decode(self) -> TrialOptimizer:
        """The trial's optimizer: the process's cached one, else built from the stored state."""
        if self.cached is not None:
            self.old_parts = self.cached.parts
            return self.cached.optimizer
        assert self.stored is not None
        opt = TrialOptimizer.from_parts(
            algorithm=self.trial.algorithm,
            dim=self.domain.dim,
            k=self.protocol.optimizer.k,
            parts=self.stored,
        )
        self.old_parts = self.stored
        return opt

    def apply(self, s: Session, snap: Snapshot, now: datetime) -> None:
        trial = snap.trial
        assert trial is not None and snap.query is not None and snap.query.id == self.query.id
        snap.query.status = QueryStatus.answered
        self.row = self._columns(snap, trial, now)
        trial.iterations += 1
        trial.belief_mean = self.mean
        trial.predicted_best = self.best
        if self.next_items is not None:
            assert self.next_points is not None
            snap.query, snap.candidates = add_query(
                s,
                trial_id=trial.id,
                iteration=trial.iterations,
                points=self.next_points,
                items=self.next_items,
                features=self.domain.features,
                now=now,
            )
        else:
            snap.query, snap.candidates = None, []
            trial.status = TrialStatus.finished
            trial.finished_at = now
            trial.finish_reason = FinishReason.max_iterations
        write_parts(s, trial.id, self.parts, old=self.old_parts, now=now)
        trial.state_version = self.state_version = trial.state_version + 1

    def _columns(self, snap: Snapshot, trial: Trial, now: datetime) -> dict[str, Any]:
        """The ranking row's columns but its answer (known once the document is built)."""
        return {
            "participant_id": snap.participant.id,
            "trial_id": trial.id,
            "query_id": self.query.id,
            "iteration": trial.iterations,
            "client_event_id": self.client_event_id,
            "ranking": self.ranking,
            "plays": {c.id: int(self.plays.get(c.id, 0)) for c in self.candidates},
            "elapsed_ms": self.elapsed_ms,
            "client_timing": self.client_timing,
            "received_at": now,
            "belief_mean": self.mean,
            "predicted_best": self.best,
        }

    def answered(self, s: Session, doc: SessionDocument) -> None:
        """Store the ranking with the answer it gets (a resend is answered the same)."""
        assert self.row is not None
        add_ranking(s, self.row, answer=doc.model_dump(mode="json", by_alias=True))

    def abandon(self) -> None:
        # The optimizer was stepped for a change that was not stored: drop it.
        self.ctx.optimizers.discard(self.trial.id)

    def after_commit(self) -> None:
        assert self.optimizer is not None
        if self.next_items is None:
            self.ctx.optimizers.discard(self.trial.id)
            return
        self.ctx.optimizers.put(
            self.trial.id,
            CachedOptimizer(
                self.state_version,
                self.optimizer,
                self.parts,
                [*self.shown, list(self.next_items)],
            ),
        )


def ranking_step(
    ctx: ServerContext,
    s: Session,
    snap: Snapshot,
    *,
    ranking: list[str],
    plays: dict[str, int],
    elapsed_ms: int | None,
    client_timing: Mapping[str, float | None] | None,
    client_event_id: str,
) -> RankingStep:
    """The step of a checked ranking of the snapshot's pending query, with the trial's
    optimizer: the one this process cached, else the stored state (read in ``s``, the
    snapshot's transaction)."""
    trial = snap.current_trial()
    assert snap.query is not None
    cached = ctx.optimizers.take(trial.id, trial.state_version)
    return RankingStep(
        ctx=ctx,
        protocol=snap.protocol,
        trial=trial,
        domain=ctx.domain_of(snap.study, trial.domain),
        query=snap.query,
        candidates=snap.candidates,
        ranking=ranking,
        plays=plays,
        elapsed_ms=elapsed_ms,
        client_timing=dict(client_timing) if client_timing is not None else None,
        client_event_id=client_event_id,
        cached=cached,
        stored=None if cached is not None else load_state_parts(s, trial.id),
        shown=cached.shown if cached is not None else shown_item_sets(s, trial.id),
    )
