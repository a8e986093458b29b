"""Checking a study's stored optimizer states against a replay from the trial seeds.

The stored rankings fully determine each trial: rebuilding its generator and
belief from the trial seed and telling them the stored rankings in order must
reproduce every stored query and, bit for bit, the stored latest state.
"""

from __future__ import annotations

import json
from typing import TypedDict

import numpy as np
from sqlalchemy import select

from preflab.db.models import Candidate, Participant, Query, Ranking, Study, Trial
from preflab.enums import TrialStatus
from preflab.errors import NotFound
from preflab.services.context import ServerContext
from preflab.services.lookups import study_or_404, trials_of
from preflab.services.optimizer import TrialOptimizer, join_parts, replay
from preflab.services.session.store import load_state_parts


class TrialReplay(TypedDict):
    """What replaying one trial found (``preflab verify`` prints it)."""

    trial_id: str
    algorithm: str
    n_queries: int
    n_rankings: int
    match: bool
    problems: list[str]


def verify_trial(*, ctx: ServerContext, trial_id: str) -> TrialReplay:
    """Replay one trial; report whether its queries and stored state match."""
    with ctx.db.read() as s:
        trial = s.get(Trial, trial_id)
        if trial is None:
            raise NotFound(f"no trial {trial_id!r}")
        participant = s.get(Participant, trial.participant_id)
        assert participant is not None
        study = s.get(Study, participant.study_id)
        assert study is not None
        protocol = ctx.protocol_of(study)
        queries = list(
            s.scalars(select(Query).where(Query.trial_id == trial.id).order_by(Query.iteration))
        )
        shown = {
            q.id: [
                c.trajectory_id
                for c in s.scalars(
                    select(Candidate).where(Candidate.query_id == q.id).order_by(Candidate.position)
                )
            ]
            for q in queries
        }
        positions = {
            q.id: {
                c.id: c.position
                for c in s.scalars(select(Candidate).where(Candidate.query_id == q.id))
            }
            for q in queries
        }
        rankings = list(
            s.scalars(
                select(Ranking).where(Ranking.trial_id == trial.id).order_by(Ranking.iteration)
            )
        )
        stored = load_state_parts(s, trial.id)

    def report(problems: list[str]) -> TrialReplay:
        return TrialReplay(
            trial_id=trial_id,
            algorithm=trial.algorithm,
            n_queries=len(queries),
            n_rankings=len(rankings),
            match=not problems,
            problems=problems,
        )

    if not queries:
        return report([])
    domain = ctx.domain_of(study, trial.domain)
    replayed = replay(
        algorithm=trial.algorithm,
        dim=domain.dim,
        settings=protocol.optimizer,
        seed=trial.seed,
        features=domain.features,
        rankings=[[positions[r.query_id][cid] for cid in r.ranking] for r in rankings],
        n_queries=len(queries),
    )
    problems: list[str] = []
    for q, items in zip(queries, replayed.queries, strict=True):
        if shown[q.id] != items:
            problems.append(f"query {q.iteration}: stored items {shown[q.id]}, replay {items}")
        if not np.array_equal(np.asarray(q.points), np.asarray(replayed.points[q.iteration])):
            problems.append(f"query {q.iteration}: stored generator points differ from the replay")
    stored_state = join_parts(stored)
    replay_state = json.loads(json.dumps(replayed.optimizer.state_dicts()))
    for owner in ("generator", "belief"):
        if stored_state.get(owner) != replay_state[owner]:
            keys = sorted(
                k
                for k in set(stored_state.get(owner, {})) | set(replay_state[owner])
                if stored_state.get(owner, {}).get(k) != replay_state[owner].get(k)
            )
            problems.append(f"stored {owner} state differs from the replay in {keys}")
    if not problems:
        # The stored state holds the belief as of its last checkpoint plus the rankings
        # since; decoding repeats those updates, which must land on the replay's belief.
        decoded = TrialOptimizer.from_parts(
            algorithm=trial.algorithm, dim=domain.dim, k=protocol.optimizer.k, parts=stored
        ).belief
        live = replayed.optimizer.belief
        for name in ("particles", "log_weights", "log_likelihood"):
            if not np.array_equal(getattr(decoded, name), getattr(live, name)):
                problems.append(f"the stored belief decodes to different {name} than the replay")
    return report(problems)


def verify_study(*, ctx: ServerContext, study_id: int) -> list[TrialReplay]:
    with ctx.db.read() as s:
        study_or_404(s, study_id)
        trial_ids = [t.id for t in trials_of(s, study_id) if t.status != TrialStatus.pending]
    return [verify_trial(ctx=ctx, trial_id=t) for t in trial_ids]
