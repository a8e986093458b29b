"""Participants: creating them with a balanced condition order, and listing them.

A new participant gets the condition order with the fewest participants that
hold a place (completed or still active, see ``services.activity``), so
completed participants stay balanced however many drop out.
"""

from __future__ import annotations

import secrets
from collections.abc import Mapping, Sequence
from datetime import datetime, timedelta

from sqlalchemy import and_, func, select, update
from sqlalchemy.orm import Session

from preflab.db.models import Participant, Study, Trial
from preflab.db.types import utcnow
from preflab.enums import Outcome, ParticipantSource, Step, TrialStatus
from preflab.errors import Conflict, InvalidInput, NotFound, StudyArchived, StudyFull
from preflab.protocols import ConditionOrder, Protocol, assign_condition, condition_orders
from preflab.schemas.researcher import ParticipantProgress, ParticipantPublic
from preflab.services.activity import Places, count_places, effective_outcome
from preflab.services.auth import hash_token
from preflab.services.context import ServerContext
from preflab.services.lookups import participants_of, study_or_404, trials_of
from preflab.services.optimizer import trial_seed
from preflab.services.quality import flags_by_participant, study_flags
from preflab.services.session.flow import TRIAL_STEPS, first_step
from preflab.text import hidden_characters

MAX_PARTICIPANTS_PER_REQUEST = 1000


def mark_timed_out(s: Session, study: Study, protocol: Protocol, now: datetime) -> int:
    """Write the timed-out outcome of the study's participants idle past the timeout.

    The version bump makes a request of such a participant that is under way
    decide afresh (it then finds the session timed out, or resumes it).
    """
    a = protocol.assignment
    cutoff = now - timedelta(minutes=a.activity_timeout_minutes)
    unstarted_cutoff = now - timedelta(minutes=a.unstarted_timeout_minutes)
    marked = 0
    for idle, reason in (
        (
            and_(Participant.last_seen_at.is_not(None), Participant.last_seen_at < cutoff),
            f"no action for {a.activity_timeout_minutes:g} minutes",
        ),
        (
            and_(Participant.last_seen_at.is_(None), Participant.created_at < unstarted_cutoff),
            f"did not start within {a.unstarted_timeout_minutes:g} minutes",
        ),
    ):
        result = s.execute(
            update(Participant)
            .where(
                Participant.study_id == study.id,
                Participant.outcome.is_(None),
                Participant.step != Step.done,
                Participant.source != ParticipantSource.researcher,
                idle,
            )
            .values(
                outcome=Outcome.timed_out,
                outcome_at=now,
                outcome_reason=reason,
                version=Participant.version + 1,
            )
            .execution_options(synchronize_session=False)
        )
        marked += int(result.rowcount)  # type: ignore[attr-defined]
    return marked


# ------------------------------------------------------------------ creation


def claim_study(s: Session, study_id: int, *, adding: bool = True) -> Study:
    """Lock the study for a change of its participants (serialises condition assignment).

    ``adding``: new participants are to be created, which an archived study refuses.
    """
    claimed = s.execute(
        update(Study)
        .where(Study.id == study_id)
        .values(version=Study.version + 1)
        .execution_options(synchronize_session=False)
    )
    if claimed.rowcount != 1:  # type: ignore[attr-defined]
        raise NotFound(f"no study with id {study_id}")
    study = study_or_404(s, study_id)
    if adding and study.archived_at is not None:
        raise StudyArchived(f"study {study_id} is archived: it takes no new participants")
    return study


def choose_condition(
    protocol: Protocol, places: Places, *, seed: int, participant_number: int
) -> ConditionOrder:
    """The condition order with the fewest completed or active participants (caps honoured).

    Among orders that hold as many, the one with fewer completed goes first: more of its
    participants are still under way, and some of them may drop out. Balancing places
    alone leaves the completions of a study whose people arrive two at a time uneven
    (spread above 1) in 3 % of simulated runs (50 arrivals, 30 % abandoning, the paper's
    block of three); with this tie-break in none of 5,000 (benchmarks/results/balance.md).
    """
    cap = protocol.assignment.per_condition_cap
    total = protocol.assignment.total_cap
    if total is not None and places.total_held >= total:
        raise StudyFull(f"the study has its {total} participants (completed or active)")
    if protocol.counterbalancing.method == "random":
        return assign_condition(
            protocol, counts={}, seed=seed, participant_number=participant_number
        )
    orders = condition_orders(protocol)
    open_orders = [o for o in orders if cap is None or places.held(o.key) < cap]
    if not open_orders:
        raise StudyFull(f"every condition order has its {cap} participants (completed or active)")
    return min(open_orders, key=lambda o: (places.held(o.key), places.completed[o.key], o.index))


def canonical_id(external_id: str) -> str:
    """A panel id in the form that identifies the person: "5F3A…" and "5f3a…" are one.

    Panel ids are letters, digits and a few symbols (services.enrolment checks
    them); no panel issues two ids that differ only in case.
    """
    return external_id.strip().lower()


def new_participant(
    s: Session,
    study: Study,
    protocol: Protocol,
    *,
    label: str,
    number: int,
    order: ConditionOrder,
    simulated: bool,
    preview: bool = False,
    source: ParticipantSource = ParticipantSource.researcher,
    external_id: str | None = None,
    entry_params: Mapping[str, str] | None = None,
) -> Participant:
    """Insert a participant with its planned trials (in its condition order)."""
    token = secrets.token_urlsafe(24)  # 192 random bits
    p = Participant(
        study_id=study.id,
        number=number,
        label=label,
        token=token,
        token_hash=hash_token(token),
        simulated=simulated,
        preview=preview,
        condition_index=order.index,
        condition_key=order.key,
        condition_order=order.to_json(),
        step=first_step(protocol),
        trial_position=0,
        created_at=utcnow(),
        version=0,
        source=source,
        external_id=external_id,
        external_key=canonical_id(external_id) if external_id is not None else None,
        entry_params=dict(entry_params) if entry_params is not None else None,
    )
    s.add(p)
    s.flush()
    position = 0
    for block_position, block in enumerate(order.blocks):
        domain = protocol.block(block.name).domain
        for trial_index, planned in enumerate(block.trials):
            s.add(
                Trial(
                    participant_id=p.id,
                    position=position,
                    block_position=block_position,
                    block_name=block.name,
                    trial_index=trial_index,
                    algorithm=planned.algorithm,
                    variant=planned.variant,
                    domain=domain,
                    seed=trial_seed(
                        study_seed=study.seed, participant_number=number, position=position
                    ),
                    status=TrialStatus.pending,
                )
            )
            position += 1
    return p


def next_number(s: Session, study_id: int) -> int:
    highest = s.scalar(select(func.max(Participant.number)).where(Participant.study_id == study_id))
    return 0 if highest is None else int(highest) + 1


def places_of(
    s: Session, study: Study, protocol: Protocol, *, simulated: bool, preview: bool = False
) -> Places:
    """The places of the study's participants of one kind (real, simulated or preview): each
    kind is balanced on its own, so pilots and previews never shift the balance of real
    participants."""
    people = s.scalars(
        select(Participant).where(
            Participant.study_id == study.id,
            Participant.simulated == simulated,
            Participant.preview == preview,
        )
    )
    return count_places(people, protocol, utcnow())


def participant_url(base_url: str, token: str) -> str:
    return f"{base_url.rstrip('/')}/p/{token}"


def participant_public(p: Participant, *, base_url: str) -> ParticipantPublic:
    return ParticipantPublic(
        id=p.id,
        label=p.label,
        simulated=p.simulated,
        token=p.token,
        url=participant_url(base_url, p.token),
        condition_index=p.condition_index,
        condition_key=p.condition_key,
        condition_order=p.condition_order,
        created_at=p.created_at,
    )


def list_participants_in(
    ctx: ServerContext, s: Session, study: Study, *, base_url: str
) -> list[ParticipantProgress]:
    protocol = ctx.protocol_of(study)
    participants = participants_of(s, study.id)
    trials = trials_of(s, study.id)
    by_participant: dict[int, list[Trial]] = {}
    for t in trials:
        by_participant.setdefault(t.participant_id, []).append(t)
    now = utcnow()
    flags = flags_by_participant(
        study_flags(
            s,
            study,
            protocol,
            participants=participants,
            trials=trials,
            domains_with_clips=domains_with_clips(ctx, study),
        )
    )
    out = []
    for p in participants:
        mine = by_participant.get(p.id, [])
        current = mine[p.trial_position] if p.step in TRIAL_STEPS and mine else None
        outcome = effective_outcome(p, protocol, now)
        entry = ParticipantProgress(
            **dict(participant_public(p, base_url=base_url)),
            step=p.step,
            block_index=current.block_position if current else None,
            block_name=current.block_name if current else None,
            trial_id=current.id if current else None,
            trial_index=current.trial_index if current else None,
            algorithm=current.algorithm if current else None,
            variant=current.variant if current else None,
            iteration=current.iterations if current and p.step == Step.ranking else None,
            trials_completed=sum(
                1
                for t in mine
                if t.status == TrialStatus.finished
                and (t.questionnaire_done_at or not protocol.questionnaire)
            ),
            n_trials=len(mine),
            consented_at=p.consented_at,
            completed_at=p.completed_at,
            last_seen_at=p.last_seen_at,
            source=ParticipantSource(p.source),
            external_id=p.external_id,
            outcome=Outcome(outcome) if outcome is not None else None,
            quality_flags=flags.get(p.id, []),
            preview=p.preview,
            excluded_at=p.excluded_at,
            exclusion_reason=p.exclusion_reason,
        )
        out.append(entry)
    return out


def domains_with_clips(ctx: ServerContext, study: Study) -> set[str]:
    """The study's domains whose items are shown as clips (there is something to watch)."""
    names = set()
    for name in study.domains:
        try:
            if ctx.domains.get(name).has_clips:
                names.add(name)
        except NotFound:
            continue  # a domain file removed since: its trials cannot go on anyway
    return names


def list_participants(
    *, ctx: ServerContext, study_id: int, base_url: str
) -> list[ParticipantProgress]:
    with ctx.db.read() as s:
        return list_participants_in(ctx, s, study_or_404(s, study_id), base_url=base_url)


def create_participants(
    *,
    ctx: ServerContext,
    study_id: int,
    count: int | None = None,
    labels: Sequence[str] | None = None,
    simulated: bool = False,
    base_url: str,
) -> list[ParticipantPublic]:
    """Create participants (or return existing ones with the same labels), in request order.

    Each new participant gets the condition order with the fewest completed or
    active participants of its own kind at that moment (see the module
    docstring). Creations for one study are serialised by a claim on the study
    row.
    """
    wanted = _wanted_labels(count, labels)
    with ctx.db.write() as s:
        study = claim_study(s, study_id)
        protocol = ctx.protocol_of(study)
        now = utcnow()
        mark_timed_out(s, study, protocol, now)
        existing = {
            p.label: p
            for p in s.scalars(select(Participant).where(Participant.study_id == study_id))
        }
        places = count_places(
            (p for p in existing.values() if p.simulated == simulated and not p.preview),
            protocol,
            now,
        )
        number = next_number(s, study_id)
        result = []
        for label in wanted:
            if label is None:
                label = _next_free_label(existing, number)
            elif label in existing:
                if existing[label].preview:
                    raise Conflict(f"label {label!r} belongs to a preview participant")
                if existing[label].simulated != simulated:
                    kind = "a simulated" if existing[label].simulated else "a real"
                    raise Conflict(
                        f"label {label!r} belongs to {kind} participant of study {study_id}; "
                        "real and simulated participants need labels of their own"
                    )
                result.append(existing[label])
                continue
            order = choose_condition(protocol, places, seed=study.seed, participant_number=number)
            p = new_participant(
                s, study, protocol, label=label, number=number, order=order, simulated=simulated
            )
            existing[label] = p
            places.active[p.condition_key] += 1
            number += 1
            result.append(p)
        s.flush()
        return [participant_public(p, base_url=base_url) for p in result]


def _wanted_labels(count: int | None, labels: Sequence[str] | None) -> list[str | None]:
    if labels is None:
        if count is None:
            raise InvalidInput("send 'count' (how many participants) and/or 'labels'")
        if not 1 <= count <= MAX_PARTICIPANTS_PER_REQUEST:
            raise InvalidInput(f"count must be in 1..{MAX_PARTICIPANTS_PER_REQUEST}, got {count}")
        return [None] * count
    cleaned = [label.strip() if isinstance(label, str) else label for label in labels]
    bad = [label for label in cleaned if not isinstance(label, str) or not 1 <= len(label) <= 100]
    if bad:
        raise InvalidInput(f"labels must be strings of 1 to 100 characters; bad: {bad}")
    for i, label in enumerate(cleaned):
        problem = hidden_characters(label)
        if problem:
            raise InvalidInput(f"labels.{i}: {problem}")
    if len(cleaned) > MAX_PARTICIPANTS_PER_REQUEST:
        raise InvalidInput(f"at most {MAX_PARTICIPANTS_PER_REQUEST} labels per request")
    dupes = sorted({label for label in cleaned if cleaned.count(label) > 1})
    if dupes:
        raise InvalidInput(f"labels repeat within the request: {dupes}")
    if count is not None and count != len(cleaned):
        raise InvalidInput(f"count ({count}) differs from the number of labels ({len(cleaned)})")
    return list(cleaned)


def _next_free_label(existing: Mapping[str, Participant], number: int) -> str:
    n = number + 1
    while f"P{n:03d}" in existing:
        n += 1
    return f"P{n:03d}"
