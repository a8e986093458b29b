"""What an export table is: its records and, declared once, its columns.

A column is a name, its meaning (the data dictionary's text) and how its
value comes from the table's record.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass
from datetime import datetime
from functools import cached_property
from operator import attrgetter
from typing import Any

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from preflab.db.models import Participant, PlayEvent, Query, Study, Trial
from preflab.db.types import utcnow
from preflab.enums import PlayKind
from preflab.protocols import Protocol
from preflab.services.activity import effective_outcome
from preflab.services.context import ServerContext
from preflab.services.lookups import participants_of, trials_of
from preflab.services.quality import Flag, flags_by_participant, study_flags


@dataclass(frozen=True)
class Column:
    """One export column: its name, its meaning (for the data dictionary) and its value."""

    name: str
    meaning: str
    value: Callable[[Any, StudyData], Any]  # (the table's record, the study's data) -> cell


def attr(name: str, meaning: str) -> Column:
    """A column holding the record's attribute of the same name."""
    get = attrgetter(name)
    return Column(name, meaning, lambda record, data: get(record))


@dataclass(frozen=True)
class Table:
    """An export table: where its records come from and, once, its columns."""

    name: str
    description: str
    records: Callable[[StudyData], Iterable[Any]]
    columns: tuple[Column, ...]

    @property
    def column_names(self) -> list[str]:
        return [c.name for c in self.columns]


class StudyData:
    """What one export reads of a study, each part read once and shared by every table."""

    def __init__(
        self,
        ctx: ServerContext,
        s: Session,
        study: Study,
        protocol: Protocol,
        *,
        include_preview: bool = False,
    ) -> None:
        self.ctx, self.s, self.study, self.protocol = ctx, s, study, protocol
        self.include_preview = include_preview  # a researcher's previews are left out unless
        self.exported_at = utcnow()

    @cached_property
    def quality_flags(self) -> list[Flag]:
        from preflab.services.participants import domains_with_clips

        return study_flags(
            self.s,
            self.study,
            self.protocol,
            participants=self.participants,
            trials=self.trials.values(),
            domains_with_clips=domains_with_clips(self.ctx, self.study),
        )

    @cached_property
    def flags_by_participant(self) -> dict[int, list[str]]:
        return flags_by_participant(self.quality_flags)

    def outcome(self, p: Participant) -> str | None:
        return effective_outcome(p, self.protocol, self.exported_at)

    def of_participants(self, model: Any) -> list[Any]:
        """The rows of ``model`` (which has a ``participant_id``) of the study's participants,
        by participant then insertion order."""
        order = {p.id: i for i, p in enumerate(self.participants)}
        rows = list(self.s.scalars(select(model).where(model.participant_id.in_(list(order)))))
        rows.sort(key=lambda r: (order[r.participant_id], r.id))
        return rows

    @cached_property
    def participants(self) -> list[Participant]:
        people = participants_of(self.s, self.study.id)
        return people if self.include_preview else [p for p in people if not p.preview]

    @cached_property
    def participant_ids(self) -> set[int]:
        return {p.id for p in self.participants}

    @cached_property
    def labels(self) -> dict[int, str]:
        return {p.id: p.label for p in self.participants}

    @cached_property
    def trials(self) -> dict[str, Trial]:
        """The study's trials by id, by participant then each participant's order."""
        return {
            t.id: t
            for t in trials_of(self.s, self.study.id)
            if t.participant_id in self.participant_ids
        }

    @cached_property
    def query_created(self) -> dict[str, datetime]:
        """Query id -> when the server made (and first sent) it."""
        rows = self.s.execute(
            select(Query.id, Query.created_at).where(Query.trial_id.in_(list(self.trials)))
        )
        return {qid: at for qid, at in rows}

    @cached_property
    def first_play(self) -> dict[str, datetime]:
        """Query id -> when the server logged the first play of one of its candidates."""
        rows = self.s.execute(
            select(PlayEvent.query_id, func.min(PlayEvent.created_at))
            .where(PlayEvent.trial_id.in_(list(self.trials)), PlayEvent.kind == PlayKind.candidate)
            .group_by(PlayEvent.query_id)
        )
        return {qid: at for qid, at in rows if qid is not None}

    @cached_property
    def trial_order(self) -> dict[str, int]:
        return {tid: i for i, tid in enumerate(self.trials)}

    def of_trials_in_order(self, model: Any) -> list[Any]:
        """As ``of_trials``, by trial then insertion order (not the wall clock)."""
        rows = self.of_trials(model)
        rows.sort(key=lambda e: (self.trial_order[e.trial_id], e.id))
        return rows

    def of_trials(self, model: Any) -> list[Any]:
        """The rows of ``model`` (which has a ``trial_id``) that belong to the study's trials."""
        return list(self.s.scalars(select(model).where(model.trial_id.in_(list(self.trials)))))
