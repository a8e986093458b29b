"""Data-quality flags per participant and trial, computed from what is stored.

A flag never changes or hides data: it is a reason a researcher may want to
look at, or exclude, a participant (``preflab analyze`` can exclude by flag).
The thresholds come from the protocol's ``quality`` section.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterable
from dataclasses import dataclass
from datetime import datetime
from itertools import pairwise

from sqlalchemy import select
from sqlalchemy.orm import Session

from preflab.db.models import (
    Arrival,
    BlockRankingAnswer,
    ComprehensionAttempt,
    FavoriteEvent,
    Participant,
    PlayEvent,
    Query,
    QuestionnaireAnswer,
    Ranking,
    Study,
    Trial,
    ViewEvent,
)
from preflab.enums import ArrivalOutcome, PlayKind, ViewEventKind
from preflab.protocols import Protocol

# Flag name -> what it means (also the data dictionary's text).
FLAGS: dict[str, str] = {
    "attention_failed": "an attention-check item was answered other than instructed",
    "comprehension_failed": "a comprehension attempt had a wrong answer (a later one may "
    "have passed)",
    "unwatched": "a ranking was submitted before every candidate's clip had been watched to "
    "the end, i.e. ended with at least viewing.min_watched_fraction of it played (without "
    "viewing records: before every clip had been played)",
    "fast_ranking": "a ranking arrived sooner after its query was shown than the protocol's "
    "quality.min_ranking_seconds",
    "straight_lined": "every item of a trial's questionnaire (3 items or more, attention "
    "checks aside) got the same answer",
    "idle_gap": "the participant paused longer than the protocol's quality.idle_gap_minutes "
    "between two recorded actions",
    "started_elsewhere": "a visit to the public link carried this participant's panel id from "
    "another browser and another panel attempt, and was refused (arrivals.csv, outcome "
    "conflict): compare the panel's own submission list with the export to see which "
    "attempt was the person's",
}
MIN_STRAIGHT_LINE_ITEMS = 3


@dataclass(frozen=True)
class Flag:
    participant_id: int
    trial_id: str | None
    flag: str
    detail: str


def study_flags(
    s: Session,
    study: Study,
    protocol: Protocol,
    *,
    participants: list[Participant],
    trials: Iterable[Trial],
    domains_with_clips: set[str],
) -> list[Flag]:
    """Every flag of the study's participants, by participant (in the order given), then
    by kind."""
    trial_list = list(trials)
    trial_ids = [t.id for t in trial_list]
    by_id = {t.id: t for t in trial_list}
    people = [p.id for p in participants]
    flags: list[Flag] = []
    flags += _attention(s, protocol, trial_ids)
    flags += _comprehension(s, people)
    flags += _rankings(s, protocol, trial_ids, by_id, domains_with_clips)
    flags += _straight_lines(s, protocol, trial_ids)
    flags += _idle_gaps(s, protocol, participants, trial_ids)
    flags += _conflicts(s, people)
    order = {pid: i for i, pid in enumerate(people)}
    kinds = list(FLAGS)
    flags.sort(key=lambda f: (order.get(f.participant_id, 0), kinds.index(f.flag)))
    return flags


def flags_by_participant(flags: Iterable[Flag]) -> dict[int, list[str]]:
    """Participant id -> the distinct flag names raised for them, in the order of FLAGS."""
    raised: dict[int, set[str]] = defaultdict(set)
    for f in flags:
        raised[f.participant_id].add(f.flag)
    return {pid: [k for k in FLAGS if k in names] for pid, names in raised.items()}


def _attention(s: Session, protocol: Protocol, trial_ids: list[str]) -> list[Flag]:
    q = protocol.questionnaire
    expected = {
        i.id: i.attention_check for i in (q.items if q else []) if i.attention_check is not None
    }
    if not expected:
        return []
    answers = s.scalars(
        select(QuestionnaireAnswer).where(
            QuestionnaireAnswer.trial_id.in_(trial_ids),
            QuestionnaireAnswer.item_id.in_(list(expected)),
        )
    )
    return [
        Flag(a.participant_id, a.trial_id, "attention_failed",
             f"item {a.item_id}: answered {a.value}, instructed {expected[a.item_id]}")
        for a in answers
        if a.value != expected[a.item_id]
    ]  # fmt: skip


def _comprehension(s: Session, people: list[int]) -> list[Flag]:
    attempts = s.scalars(
        select(ComprehensionAttempt)
        .where(
            ComprehensionAttempt.participant_id.in_(people), ComprehensionAttempt.passed.is_(False)
        )
        .order_by(ComprehensionAttempt.id)
    )
    return [
        Flag(a.participant_id, None, "comprehension_failed",
             f"attempt {a.attempt}: wrong on {', '.join(a.wrong)}")
        for a in attempts
    ]  # fmt: skip


def _conflicts(s: Session, people: list[int]) -> list[Flag]:
    arrivals = s.scalars(
        select(Arrival)
        .where(Arrival.participant_id.in_(people), Arrival.outcome == ArrivalOutcome.conflict)
        .order_by(Arrival.id)
    )
    return [
        Flag(a.participant_id, None, "started_elsewhere",
             f"conflict C{a.id}: attempt {a.attempt_id or '(none)'} refused")
        for a in arrivals
    ]  # fmt: skip


def _rankings(
    s: Session,
    protocol: Protocol,
    trial_ids: list[str],
    trials: dict[str, Trial],
    domains_with_clips: set[str],
) -> list[Flag]:
    rows = s.execute(
        select(Ranking, Query.created_at)
        .join(Query, Ranking.query_id == Query.id)
        .where(Ranking.trial_id.in_(trial_ids))
        .order_by(Ranking.id)
    ).all()
    ended: dict[str, set[str]] = defaultdict(set)  # query id -> candidates watched to the end
    viewed_people: set[int] = set()
    for event in s.scalars(select(ViewEvent).where(ViewEvent.trial_id.in_(trial_ids))):
        viewed_people.add(event.participant_id)
        if (
            event.kind == ViewEventKind.ended
            and event.clip_kind == PlayKind.candidate
            and event.query_id
            and event.candidate_id
            and event.watched_fraction >= protocol.viewing.min_watched_fraction
        ):
            ended[event.query_id].add(event.candidate_id)
    flags = []
    threshold = protocol.quality.min_ranking_seconds
    for ranking, shown_at in rows:
        seconds = (ranking.received_at - shown_at).total_seconds()
        if seconds < threshold:
            flags.append(
                Flag(ranking.participant_id, ranking.trial_id, "fast_ranking",
                     f"iteration {ranking.iteration}: {seconds:.1f} s after the query was shown")
            )  # fmt: skip
        if trials[ranking.trial_id].domain not in domains_with_clips:
            continue  # nothing to watch
        if ranking.participant_id in viewed_people:
            missing = [c for c in ranking.ranking if c not in ended[ranking.query_id]]
            how = "not watched to the end"
        else:
            missing = [c for c in ranking.ranking if not ranking.plays.get(c)]
            how = "never played"
        if missing:
            flags.append(
                Flag(ranking.participant_id, ranking.trial_id, "unwatched",
                     f"iteration {ranking.iteration}: {len(missing)} of {len(ranking.ranking)} "
                     f"candidates {how}")
            )  # fmt: skip
    return flags


def _straight_lines(s: Session, protocol: Protocol, trial_ids: list[str]) -> list[Flag]:
    q = protocol.questionnaire
    if q is None:
        return []
    scale_items = {i.id for i in q.items if i.attention_check is None}
    if len(scale_items) < MIN_STRAIGHT_LINE_ITEMS:
        return []
    values: dict[tuple[int, str], list[int]] = defaultdict(list)
    for a in s.scalars(
        select(QuestionnaireAnswer)
        .where(QuestionnaireAnswer.trial_id.in_(trial_ids))
        .order_by(QuestionnaireAnswer.id)
    ):
        if a.item_id in scale_items:
            values[(a.participant_id, a.trial_id)].append(a.value)
    return [
        Flag(pid, tid, "straight_lined", f"all {len(v)} items answered {v[0]}")
        for (pid, tid), v in values.items()
        if len(v) >= MIN_STRAIGHT_LINE_ITEMS and len(set(v)) == 1
    ]


def _idle_gaps(
    s: Session, protocol: Protocol, participants: list[Participant], trial_ids: list[str]
) -> list[Flag]:
    times: dict[int, list[datetime]] = defaultdict(list)
    for p in participants:
        times[p.id] += [
            t
            for t in (p.consented_at, p.instructions_done_at, p.completed_at, p.outcome_at)
            if t is not None
        ]
    sources = (
        (Ranking.participant_id, Ranking.received_at, Ranking.trial_id),
        (PlayEvent.participant_id, PlayEvent.created_at, PlayEvent.trial_id),
        (ViewEvent.participant_id, ViewEvent.created_at, ViewEvent.trial_id),
        (FavoriteEvent.participant_id, FavoriteEvent.created_at, FavoriteEvent.trial_id),
        (QuestionnaireAnswer.participant_id, QuestionnaireAnswer.submitted_at,
         QuestionnaireAnswer.trial_id),
        (BlockRankingAnswer.participant_id, BlockRankingAnswer.submitted_at,
         BlockRankingAnswer.trial_id),
    )  # fmt: skip
    for pid_col, time_col, trial_col in sources:
        for pid, at in s.execute(select(pid_col, time_col).where(trial_col.in_(trial_ids))):
            times[pid].append(at)
    limit = protocol.quality.idle_gap_minutes * 60
    flags = []
    for pid, stamps in times.items():
        stamps.sort()
        gaps = [(b - a).total_seconds() for a, b in pairwise(stamps)]
        longest = max(gaps, default=0.0)
        if longest > limit:
            flags.append(Flag(pid, None, "idle_gap", f"longest pause {longest / 60:.1f} minutes"))
    return flags
