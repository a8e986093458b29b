"""Derived views for the researcher dashboard: a study's summary and a participant's timeline."""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Iterable
from typing import Any

import numpy as np
from sqlalchemy import select

from preflab.db.models import (
    BlockRankingAnswer,
    Candidate,
    FavoriteEvent,
    Participant,
    PlayEvent,
    PredictedBestView,
    Query,
    QuestionnaireAnswer,
    Ranking,
    Trial,
)
from preflab.errors import InvalidInput, NotFound
from preflab.schemas.researcher import (
    AlgorithmSummary,
    ConstructScore,
    IterationReward,
    MeanSE,
    StudySummary,
    SummaryScale,
    Timeline,
    TimelineEvent,
)
from preflab.services.context import ServerContext
from preflab.services.lookups import study_or_404

REWARD_DEFINITION = (
    "For each trial with at least one ranking, w = its latest belief mean scaled to unit "
    "length; the estimated reward of a ranked query is the mean of x . w over its "
    "candidates' feature vectors x. Values are averaged over each participant's trials of "
    "the algorithm, then mean and standard error are taken over participants (n)."
)


def _mean_se(values: Iterable[float]) -> MeanSE:
    xs = [float(v) for v in values]
    n = len(xs)
    if n == 0:
        return MeanSE(mean=None, se=None, n=0)
    mean = sum(xs) / n
    se = None
    if n > 1:
        var = sum((x - mean) ** 2 for x in xs) / (n - 1)
        se = math.sqrt(var / n)
    return MeanSE(mean=mean, se=se, n=n)


def _per_participant(values: dict[tuple[int, str], list[float]]) -> dict[str, list[float]]:
    """(participant, key) -> values  ==>  key -> one average per participant."""
    out: dict[str, list[float]] = defaultdict(list)
    for (_, key), xs in sorted(values.items()):
        out[key].append(sum(xs) / len(xs))
    return out


def study_summary(
    *,
    ctx: ServerContext,
    study_id: int,
    participants: str = "all",
    include_excluded: bool = False,
) -> StudySummary:
    """``participants``: "all", "real" or "simulated" (whose data to summarise). Participants
    excluded from analysis are left out, as the analysis leaves them out, unless
    ``include_excluded``."""
    if participants not in ("all", "real", "simulated"):
        raise InvalidInput(f"participants must be all, real or simulated, not {participants!r}")
    with ctx.db.read() as s:
        study = study_or_404(s, study_id)
        protocol = ctx.protocol_of(study)
        query = select(Participant).where(Participant.study_id == study_id)
        # A researcher's previews are never results.
        query = query.where(Participant.preview.is_(False))
        if participants != "all":
            query = query.where(Participant.simulated == (participants == "simulated"))
        chosen = list(s.scalars(query))
        n_excluded = sum(1 for p in chosen if p.excluded_at is not None)
        people = [p for p in chosen if include_excluded or p.excluded_at is None]
        trials = {
            t.id: t
            for t in s.scalars(
                select(Trial).where(Trial.participant_id.in_([p.id for p in people]))
            )
        }
        algorithms: list[str] = []
        for block in protocol.blocks:
            algorithms += [a for a in block.algorithms if a not in algorithms]

        # Estimated reward of each ranked query under its trial's latest belief mean.
        rewards: dict[tuple[int, str], dict[int, list[float]]] = defaultdict(
            lambda: defaultdict(list)
        )
        rows = s.execute(
            select(Query.trial_id, Query.iteration, Candidate.features)
            .join(Candidate, Candidate.query_id == Query.id)
            .where(Query.trial_id.in_(list(trials)), Query.status == "answered")
        ).all()
        shown: dict[tuple[str, int], list[list[float]]] = defaultdict(list)
        for trial_id, iteration, features in rows:
            shown[(trial_id, iteration)].append(features)
        for (trial_id, iteration), feats in sorted(shown.items()):
            t = trials[trial_id]
            mean = np.asarray(t.belief_mean or [], dtype=np.float64)
            norm = float(np.linalg.norm(mean)) if mean.size else 0.0
            if norm == 0.0:
                continue
            value = float(np.mean(np.asarray(feats) @ (mean / norm)))
            rewards[(t.participant_id, t.algorithm)][iteration].append(value)

        likert: dict[tuple[int, str], list[float]] = defaultdict(list)
        per_trial: dict[tuple[str, str], list[int]] = defaultdict(list)
        for answer in s.scalars(
            select(QuestionnaireAnswer).where(QuestionnaireAnswer.trial_id.in_(list(trials)))
        ):
            per_trial[(answer.trial_id, answer.construct)].append(answer.value)
        for (trial_id, construct), values in per_trial.items():
            t = trials[trial_id]
            likert[(t.participant_id, f"{t.algorithm}\x00{construct}")].append(
                sum(values) / len(values)
            )

        ranks: dict[tuple[int, str], list[float]] = defaultdict(list)
        block_answers = list(
            s.scalars(
                select(BlockRankingAnswer).where(BlockRankingAnswer.trial_id.in_(list(trials)))
            )
        )
        block_sizes: dict[tuple[int, int], int] = defaultdict(int)
        for b in block_answers:
            block_sizes[(b.participant_id, b.block_position)] += 1
        for b in block_answers:
            paper_rank = block_sizes[(b.participant_id, b.block_position)] - 1 - b.position
            ranks[(b.participant_id, trials[b.trial_id].algorithm)].append(paper_rank)

        likert_by = _per_participant(likert)
        ranks_by = _per_participant(ranks)
        constructs: list[str] = []
        if protocol.questionnaire:
            for item in protocol.questionnaire.items:
                if item.construct_name not in constructs:
                    constructs.append(item.construct_name)
        out_algorithms = []
        for algorithm in algorithms:
            by_iteration: dict[int, list[float]] = defaultdict(list)
            for (_, alg), its in sorted(rewards.items()):
                if alg != algorithm:
                    continue
                for iteration, rewards_at in its.items():
                    by_iteration[iteration].append(sum(rewards_at) / len(rewards_at))
            mine = [t for t in trials.values() if t.algorithm == algorithm]
            out_algorithms.append(
                AlgorithmSummary(
                    algorithm=algorithm,
                    n_trials_started=sum(1 for t in mine if t.status != "pending"),
                    n_trials_finished=sum(1 for t in mine if t.status == "finished"),
                    reward_by_iteration=[
                        IterationReward(iteration=i, **dict(_mean_se(by_iteration[i])))
                        for i in sorted(by_iteration)
                    ],
                    likert=[
                        ConstructScore(
                            construct=c,
                            **dict(_mean_se(likert_by.get(f"{algorithm}\x00{c}", []))),
                        )
                        for c in constructs
                    ],
                    block_rank=_mean_se(ranks_by.get(algorithm, [])),
                )
            )
        return StudySummary(
            study_id=study.id,
            participants=participants,
            n_participants=len(people),
            n_simulated=sum(1 for p in people if p.simulated),
            n_completed=sum(1 for p in people if p.completed_at is not None),
            n_excluded=n_excluded,
            include_excluded=include_excluded,
            scale=(
                SummaryScale(
                    min=protocol.questionnaire.scale.min, max=protocol.questionnaire.scale.max
                )
                if protocol.questionnaire
                else None
            ),
            reward_definition=REWARD_DEFINITION,
            block_rank_coding="paper coding: 0 = lowest ranked ... n-1 = highest ranked",
            algorithms=out_algorithms,
        )


def participant_timeline(*, ctx: ServerContext, study_id: int, participant_id: int) -> Timeline:
    """Everything a participant did, in time order (algorithm names included: researcher view)."""
    with ctx.db.read() as s:
        p = s.get(Participant, participant_id)
        if p is None or p.study_id != study_id:
            raise NotFound(f"no participant {participant_id} in study {study_id}")
        trials = {
            t.id: t
            for t in s.scalars(
                select(Trial).where(Trial.participant_id == p.id).order_by(Trial.position)
            )
        }
        events: list[TimelineEvent] = []

        def add(
            at: Any,
            kind: str,
            trial: Trial | None = None,
            iteration: int | None = None,
            **data: Any,
        ) -> None:
            if at is None:
                return
            events.append(
                TimelineEvent(
                    at=at,
                    kind=kind,
                    trial_id=trial.id if trial else None,
                    trial_label=trial.label if trial else None,
                    block_name=trial.block_name if trial else None,
                    algorithm=trial.algorithm if trial else None,
                    variant=trial.variant if trial else None,
                    iteration=iteration,
                    data=data,
                )
            )

        add(p.created_at, "created", condition_key=p.condition_key)
        add(p.consented_at, "consent", agree=True)
        add(p.consent_declined_at, "consent", agree=False)
        add(p.instructions_done_at, "instructions_done")
        for t in trials.values():
            add(t.started_at, "trial_started", t, 0, domain=t.domain, seed=t.seed)
            add(t.finished_at, "trial_finished", t, t.iterations, reason=t.finish_reason)
        queries = {
            q.id: q for q in s.scalars(select(Query).where(Query.trial_id.in_(list(trials))))
        }
        candidates: dict[str, list[Candidate]] = defaultdict(list)
        for c in s.scalars(
            select(Candidate)
            .where(Candidate.query_id.in_(list(queries)))
            .order_by(Candidate.position)
        ):
            candidates[c.query_id].append(c)
        for q in queries.values():
            add(
                q.created_at,
                "query_shown",
                trials[q.trial_id],
                q.iteration,
                query_id=q.id,
                status=q.status,
                candidates=[
                    {"id": c.id, "trajectory_id": c.trajectory_id} for c in candidates[q.id]
                ],
            )
        by_id = {c.id: c for cs in candidates.values() for c in cs}
        for r in s.scalars(select(Ranking).where(Ranking.participant_id == p.id)):
            add(
                r.received_at,
                "ranking",
                trials[r.trial_id],
                r.iteration,
                query_id=r.query_id,
                ranking=r.ranking,
                trajectory_ids=[by_id[c].trajectory_id for c in r.ranking],
                plays=r.plays,
                elapsed_ms=r.elapsed_ms,
                client_event_id=r.client_event_id,
                predicted_best_after=r.predicted_best,
            )
        for e in s.scalars(select(PlayEvent).where(PlayEvent.participant_id == p.id)):
            add(
                e.created_at,
                "play",
                trials[e.trial_id],
                e.iteration,
                play_kind=e.kind,
                candidate_id=e.candidate_id,
                trajectory_id=e.trajectory_id,
            )
        for f in s.scalars(select(FavoriteEvent).where(FavoriteEvent.participant_id == p.id)):
            add(
                f.created_at,
                "favorite",
                trials[f.trial_id],
                f.iteration,
                candidate_id=f.candidate_id,
                trajectory_id=f.trajectory_id,
            )
        for v in s.scalars(
            select(PredictedBestView).where(PredictedBestView.participant_id == p.id)
        ):
            add(
                v.created_at,
                "predicted_best",
                trials[v.trial_id],
                v.iteration,
                trajectory_id=v.trajectory_id,
            )
        answers: dict[str, list[QuestionnaireAnswer]] = defaultdict(list)
        for a in s.scalars(
            select(QuestionnaireAnswer).where(QuestionnaireAnswer.participant_id == p.id)
        ):
            answers[a.trial_id].append(a)
        for trial_id, items in answers.items():
            items.sort(key=lambda a: a.display_position)
            add(
                items[0].submitted_at,
                "questionnaire",
                trials[trial_id],
                answers={a.item_id: a.value for a in items},
                constructs={a.item_id: a.construct for a in items},
            )
        blocks: dict[int, list[BlockRankingAnswer]] = defaultdict(list)
        for b in s.scalars(
            select(BlockRankingAnswer).where(BlockRankingAnswer.participant_id == p.id)
        ):
            blocks[b.block_position].append(b)
        for block_position, ranked in sorted(blocks.items()):
            ranked.sort(key=lambda b: b.position)
            add(
                ranked[0].submitted_at,
                "block_ranking",
                None,
                None,
                block_position=block_position,
                block_name=ranked[0].block_name,
                ranking=[b.trial_id for b in ranked],
                algorithms=[trials[b.trial_id].algorithm for b in ranked],
            )
        add(p.completed_at, "completed")
        order = {
            "created": 0,
            "trial_started": 1,
            "query_shown": 3,
            "ranking": 2,
            "trial_finished": 4,
        }
        events.sort(key=lambda e: (e.at, order.get(e.kind, 5)))
        return Timeline(
            participant_id=p.id,
            label=p.label,
            simulated=p.simulated,
            step=p.step,
            condition_key=p.condition_key,
            events=events,
        )
