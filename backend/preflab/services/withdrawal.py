"""A participant's data under the researcher's control: preview, exclude, withdraw.

- A **preview** participant is the researcher trying the study: it never holds
  a place in the balance of real participants and is left out of exports,
  plots and analyses unless they are asked for.
- **Excluding** a participant keeps every row and records why; analyses leave
  them out.
- **Withdrawing** deletes every row of the participant from every table (the
  consent text promises it) and records the deletion: who withdrew whom, when,
  and how many rows went, never the data themselves.
"""

from __future__ import annotations

from typing import Any

from sqlalchemy import delete, select
from sqlalchemy.orm import Session

from preflab.db.models import (
    Arrival,
    BlockRankingAnswer,
    Candidate,
    ClientEvent,
    ComprehensionAttempt,
    DeviceCheckResult,
    FavoriteEvent,
    OptimizerStatePart,
    Participant,
    PlayEvent,
    PredictedBestView,
    Query,
    QuestionnaireAnswer,
    Ranking,
    SurveyAnswer,
    Trial,
    ViewEvent,
    Withdrawal,
)
from preflab.db.types import utcnow
from preflab.errors import InvalidInput, NotFound
from preflab.schemas.researcher import Exclusion, ParticipantPublic, WithdrawalOut
from preflab.services.context import ServerContext
from preflab.services.lookups import study_or_404
from preflab.services.participants import (
    choose_condition,
    claim_study,
    new_participant,
    next_number,
    participant_public,
    places_of,
)

MAX_REASON = 500


def participant_in(s: Session, study_id: int, participant_id: int) -> Participant:
    p = s.get(Participant, participant_id)
    if p is None or p.study_id != study_id:
        raise NotFound(f"study {study_id} has no participant with id {participant_id}")
    return p


def _reason(reason: str | None) -> str | None:
    if reason is None:
        return None
    reason = reason.strip()
    if len(reason) > MAX_REASON:
        raise InvalidInput(f"the reason has {len(reason)} characters; at most {MAX_REASON}")
    return reason or None


def create_preview(*, ctx: ServerContext, study_id: int, base_url: str) -> ParticipantPublic:
    """A participant link for the researcher to try the study with (a preview)."""
    with ctx.db.write() as s:
        study = claim_study(s, study_id)
        protocol = ctx.protocol_of(study)
        number = next_number(s, study.id)
        places = places_of(s, study, protocol, simulated=False, preview=True)
        order = choose_condition(protocol, places, seed=study.seed, participant_number=number)
        taken = set(s.scalars(select(Participant.label).where(Participant.study_id == study.id)))
        n = 1
        while f"preview-{n}" in taken:
            n += 1
        p = new_participant(
            s,
            study,
            protocol,
            label=f"preview-{n}",
            number=number,
            order=order,
            simulated=False,
            preview=True,
        )
        s.flush()
        return participant_public(p, base_url=base_url)


def exclude_participant(
    *, ctx: ServerContext, study_id: int, participant_id: int, reason: str | None, excluded: bool
) -> Exclusion:
    """Exclude a participant from analysis with a reason (``excluded=False`` takes it back)."""
    reason = _reason(reason)
    if excluded and not reason:
        raise InvalidInput("say why the participant is excluded (a reason is required)")
    with ctx.db.write() as s:
        p = participant_in(s, study_id, participant_id)
        p.excluded_at = utcnow() if excluded else None
        p.exclusion_reason = reason if excluded else None
        return Exclusion(
            id=p.id,
            label=p.label,
            excluded_at=p.excluded_at,
            exclusion_reason=p.exclusion_reason,
        )


# Every table with rows of one participant, children before the rows they refer to.
_BY_PARTICIPANT = (
    Arrival,
    ViewEvent,
    PlayEvent,
    FavoriteEvent,
    PredictedBestView,
    ClientEvent,
    QuestionnaireAnswer,
    BlockRankingAnswer,
    Ranking,
    DeviceCheckResult,
    ComprehensionAttempt,
    SurveyAnswer,
)


def withdraw_participant(
    *,
    ctx: ServerContext,
    study_id: int,
    participant_id: int,
    withdrawn_by: str,
    confirm_label: str,
    reason: str | None = None,
) -> WithdrawalOut:
    """Delete every row of the participant, in one transaction, and record the deletion.

    ``confirm_label`` must be the participant's label: a deletion cannot be undone.
    """
    reason = _reason(reason)
    with ctx.db.write() as s:
        # Balance counts change: serialise with enrolment (archived studies too: a withdrawal
        # is owed to the participant whatever the study's state).
        study = claim_study(s, study_id, adding=False)
        p = participant_in(s, study.id, participant_id)
        if confirm_label != p.label:
            raise InvalidInput(
                f"confirm_label must repeat the participant's label ({p.label!r}) to withdraw "
                "them: their data are deleted from every table and cannot be restored"
            )
        trial_ids = list(s.scalars(select(Trial.id).where(Trial.participant_id == p.id)))
        query_ids = list(s.scalars(select(Query.id).where(Query.trial_id.in_(trial_ids))))
        deleted: dict[str, int] = {}

        def gone(table: str, result: Any) -> None:
            deleted[table] = deleted.get(table, 0) + int(result.rowcount)

        for model in _BY_PARTICIPANT:
            gone(model.__tablename__, s.execute(delete(model).where(model.participant_id == p.id)))
        gone("candidates", s.execute(delete(Candidate).where(Candidate.query_id.in_(query_ids))))
        gone("queries", s.execute(delete(Query).where(Query.id.in_(query_ids))))
        gone(
            "optimizer_state_parts",
            s.execute(delete(OptimizerStatePart).where(OptimizerStatePart.trial_id.in_(trial_ids))),
        )
        gone("trials", s.execute(delete(Trial).where(Trial.id.in_(trial_ids))))
        record = Withdrawal(
            study_id=study.id,
            participant_id=p.id,
            participant_label=p.label,
            condition_key=p.condition_key,
            withdrawn_at=utcnow(),
            withdrawn_by=withdrawn_by[:100],
            reason=reason,
            rows_deleted={},
        )
        gone("participants", s.execute(delete(Participant).where(Participant.id == p.id)))
        record.rows_deleted = {k: v for k, v in deleted.items() if v}
        s.add(record)
        s.flush()
        for trial_id in trial_ids:
            ctx.optimizers.discard(trial_id)
        return withdrawal_public(record)


def withdrawal_public(w: Withdrawal) -> WithdrawalOut:
    return WithdrawalOut(
        participant_id=w.participant_id,
        participant_label=w.participant_label,
        condition_key=w.condition_key,
        withdrawn_at=w.withdrawn_at,
        withdrawn_by=w.withdrawn_by,
        reason=w.reason,
        rows_deleted=w.rows_deleted,
    )


def list_withdrawals(*, ctx: ServerContext, study_id: int) -> list[WithdrawalOut]:
    with ctx.db.read() as s:
        study_or_404(s, study_id)
        rows = s.scalars(
            select(Withdrawal).where(Withdrawal.study_id == study_id).order_by(Withdrawal.id)
        )
        return [withdrawal_public(w) for w in rows]
