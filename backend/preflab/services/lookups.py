"""Reads that several services make, one named function each."""

from __future__ import annotations

from sqlalchemy import select
from sqlalchemy.orm import Session

from preflab.db.models import Participant, Study, Trial
from preflab.errors import NotFound


def study_or_404(s: Session, study_id: int) -> Study:
    """The study with this id, or :class:`NotFound` naming it."""
    study = s.get(Study, study_id)
    if study is None:
        raise NotFound(f"no study with id {study_id}")
    return study


def participants_of(s: Session, study_id: int) -> list[Participant]:
    """A study's participants in creation order."""
    return list(
        s.scalars(
            select(Participant).where(Participant.study_id == study_id).order_by(Participant.number)
        )
    )


def trials_of(s: Session, study_id: int) -> list[Trial]:
    """A study's trials: by participant (creation order), then each participant's order."""
    return list(
        s.scalars(
            select(Trial)
            .join(Participant, Trial.participant_id == Participant.id)
            .where(Participant.study_id == study_id)
            .order_by(Participant.number, Trial.position)
        )
    )
