"""The public study link: people arriving from a panel, enrolment, and places per condition.

A visit to ``/join/<study_key>?PROLIFIC_PID=...`` either resumes the
participant that person already is or enrols a new one, assigned the
condition order with the fewest participants holding a place
(``services.activity``). Enrolment can be paused or closed, and a protocol can
cap participants per condition order and in total; a visit that finds no place
gets the protocol's ``no_places`` page.

A panel id is no secret (it appears in messages, screenshots and shared
links), so it alone never hands out an existing participant's link: a visit
with the id of someone already enrolled resumes only from the same browser
(the cookie ``/join`` set) or with a panel attempt id (Prolific's
``SESSION_ID``) already on record for them. Any other such visit is a
conflict: it is recorded (``Arrival``), flagged for the researcher, and shown
a page that says the study was started elsewhere, with nothing of the
participant's. An id not yet enrolled is taken by whoever arrives with it
first (docs/prolific.md says what a researcher can check afterwards).
"""

from __future__ import annotations

import hmac
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass

from sqlalchemy import select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from preflab.db.models import Arrival, Participant, Study
from preflab.db.types import utcnow
from preflab.enums import ArrivalOutcome, EnrolmentStatus, ParticipantSource
from preflab.errors import EnrolmentClosed, InvalidInput, NotFound, StudyFull
from preflab.protocols import Protocol
from preflab.protocols.online import OutcomePage
from preflab.schemas.researcher import Enrolment
from preflab.services.auth import hash_token
from preflab.services.context import ServerContext
from preflab.services.lookups import study_or_404
from preflab.services.participants import (
    canonical_id,
    choose_condition,
    claim_study,
    mark_timed_out,
    new_participant,
    next_number,
    places_of,
)

MAX_PARAM_LENGTH = 200
# What a panel's ids and codes look like; anything else in a captured parameter is refused
# (it ends up in exports and spreadsheets).
_PARAM_VALUE = re.compile(r"^[A-Za-z0-9_.:@+-]*$")


@dataclass(frozen=True)
class Enrolled:
    """A participant's way in, and whether it is one that existed already."""

    participant_id: int
    token: str
    resumed: bool


@dataclass(frozen=True)
class StartedElsewhere:
    """A visit refused because its panel id belongs to a participant who started in another
    browser with another attempt. ``reference`` names the recorded conflict, for the visitor
    to quote to the researcher."""

    reference: str
    page: OutcomePage


# Called with the enrolment's transaction before a new participant is made or a conflict
# recorded (not for one who comes back); raises to refuse, e.g. one network enrolling too many.
Gate = Callable[[Session], None]


def study_by_key(s: Session, study_key: str) -> Study:
    study = s.scalar(select(Study).where(Study.study_key == study_key))
    if study is None:
        raise NotFound("there is no study at this link; check the link you were given")
    return study


def entry_parameters(protocol: Protocol, query: Mapping[str, str]) -> dict[str, str]:
    """The protocol's entry parameters found in a visit's query string, checked."""
    found = {}
    for name in protocol.entry.parameters:
        value = query.get(name)
        if value is None:
            continue
        if len(value) > MAX_PARAM_LENGTH or not _PARAM_VALUE.match(value):
            raise InvalidInput(
                f"the link's {name} parameter is not a valid id (at most {MAX_PARAM_LENGTH} "
                "letters, digits and _ . : @ + -)"
            )
        found[name] = value
    return found


def join(
    *,
    ctx: ServerContext,
    study_key: str,
    query: Mapping[str, str],
    returning_token: str | None = None,
    may_enrol: Gate | None = None,
) -> Enrolled | StartedElsewhere:
    """Resume or enrol the person visiting the public link with these query parameters.

    ``returning_token`` is the participant token this browser was given on an
    earlier visit (the link's cookie).
    """
    with ctx.db.read() as s:
        study = study_by_key(s, study_key)
        study_id = study.id
        protocol = ctx.protocol_of(study)
    params = entry_parameters(protocol, query)
    external_id = params.get(protocol.entry.external_id or "") or None
    if external_id is None and protocol.entry.require_external_id:
        raise InvalidInput(
            f"this study link needs the {protocol.entry.external_id} parameter your panel adds; "
            "open the study from the panel's page"
        )
    return _enrol(
        ctx,
        study_id,
        external_id=external_id,
        params=params,
        returning_token=returning_token,
        source=ParticipantSource.public_link,
        simulated=False,
        may_enrol=may_enrol,
    )


def enrol(
    *,
    ctx: ServerContext,
    study_id: int,
    external_id: str | None,
    parameters: Mapping[str, str],
    simulated: bool = False,
) -> Enrolled:
    """The researcher API's enrolment (a panel integration, ``preflab pilot``): as a visit to
    the public link with these parameters would, except that the researcher's program is
    trusted with an existing id (it is given that participant's link)."""
    with ctx.db.read() as s:
        protocol = ctx.protocol_of(study_or_404(s, study_id))
    params = entry_parameters(protocol, parameters)
    if external_id is not None and (
        len(external_id) > MAX_PARAM_LENGTH or not _PARAM_VALUE.match(external_id)
    ):
        raise InvalidInput(f"external_id {external_id[:40]!r} is not a valid id")
    enrolled = _enrol(
        ctx,
        study_id,
        external_id=external_id,
        params=params,
        returning_token=None,
        source=ParticipantSource.enrol,
        simulated=simulated,
    )
    assert isinstance(enrolled, Enrolled)  # a trusted enrolment has no conflicts
    return enrolled


def _enrol(
    ctx: ServerContext,
    study_id: int,
    *,
    external_id: str | None,
    params: Mapping[str, str],
    returning_token: str | None,
    source: ParticipantSource,
    simulated: bool,
    may_enrol: Gate | None = None,
) -> Enrolled | StartedElsewhere:
    trusted = source == ParticipantSource.enrol
    for _ in range(2):
        try:
            with ctx.db.write() as s:
                # The claim serialises enrolments of the study: the look-up below and the
                # place counted are current, and two arrivals never take one last place.
                study = claim_study(s, study_id)
                protocol = ctx.protocol_of(study)
                attempt = params.get(protocol.entry.attempt_id or "") or None
                key = canonical_id(external_id) if external_id is not None else None
                same_browser = _by_token(s, study, returning_token)
                holder = _holder(s, study, key) if key is not None else same_browser
                if holder is not None:
                    attempts = _attempts(s, holder, protocol)
                    if (
                        trusted
                        or holder is same_browser
                        or (attempt is not None and attempt in attempts)
                    ):
                        if attempt is not None and attempt not in attempts:
                            _arrive(s, holder, ArrivalOutcome.resumed, attempt, params)
                        return Enrolled(holder.id, holder.token, resumed=True)
                    if may_enrol is not None:
                        may_enrol(s)
                    conflict = _arrive(s, holder, ArrivalOutcome.conflict, attempt, params)
                    return StartedElsewhere(f"C{conflict.id}", protocol.outcomes.started_elsewhere)
                _check_accepting(study)
                if may_enrol is not None:
                    may_enrol(s)
                now = utcnow()
                mark_timed_out(s, study, protocol, now)
                number = next_number(s, study.id)
                places = places_of(s, study, protocol, simulated=simulated)
                order = choose_condition(
                    protocol, places, seed=study.seed, participant_number=number
                )
                p = new_participant(
                    s,
                    study,
                    protocol,
                    label=_label(s, study, external_id, number),
                    number=number,
                    order=order,
                    simulated=simulated,
                    source=source,
                    external_id=external_id,
                    entry_params=params,
                )
                _arrive(s, p, ArrivalOutcome.enrolled, attempt, params)
                return Enrolled(p.id, p.token, resumed=False)
        except IntegrityError:
            # The same external id enrolled by another server process in the meantime
            # (the unique constraint caught it): the next round finds it.
            continue
    raise StudyFull("could not enrol: the study was changing too fast; try the link again")


def _holder(s: Session, study: Study, key: str) -> Participant | None:
    """The participant of this study whose panel id is ``key`` (canonical form)."""
    return s.scalar(
        select(Participant).where(Participant.study_id == study.id, Participant.external_key == key)
    )


def _by_token(s: Session, study: Study, token: str | None) -> Participant | None:
    """The participant of this study whose link token this browser holds, if any."""
    if not token:
        return None
    p = s.scalar(select(Participant).where(Participant.token_hash == hash_token(token)))
    if p is None or p.study_id != study.id or not hmac.compare_digest(p.token, token):
        return None
    return p


def _attempts(s: Session, p: Participant, protocol: Protocol) -> set[str]:
    """The panel attempt ids ``p`` arrived with (a conflict's do not count)."""
    found = set(
        s.scalars(
            select(Arrival.attempt_id).where(
                Arrival.participant_id == p.id,
                Arrival.outcome != ArrivalOutcome.conflict,
                Arrival.attempt_id.is_not(None),
            )
        )
    )
    # Participants enrolled before arrivals were kept have their first one here.
    first = (p.entry_params or {}).get(protocol.entry.attempt_id or "")
    if first:
        found.add(first)
    return {a for a in found if a}


def _arrive(
    s: Session,
    p: Participant,
    outcome: ArrivalOutcome,
    attempt: str | None,
    params: Mapping[str, str],
) -> Arrival:
    arrival = Arrival(
        participant_id=p.id,
        outcome=outcome,
        attempt_id=attempt,
        entry_params=dict(params),
        created_at=utcnow(),
    )
    s.add(arrival)
    s.flush()
    return arrival


def _check_accepting(study: Study) -> None:
    if study.enrolment == EnrolmentStatus.paused:
        raise EnrolmentClosed("this study is paused and takes no new participants at the moment")
    if study.enrolment == EnrolmentStatus.closed:
        raise EnrolmentClosed("this study is closed and takes no new participants")


def _label(s: Session, study: Study, external_id: str | None, number: int) -> str:
    """The researcher's name for an enrolled participant: the panel id, else J<number>."""
    taken = set(s.scalars(select(Participant.label).where(Participant.study_id == study.id)))
    base = external_id[:90] if external_id else f"J{number + 1:04d}"
    label, n = base, 2
    while label in taken:
        label, n = f"{base}-{n}", n + 1
    return label


# ------------------------------------------------------------------ researcher


def set_enrolment(*, ctx: ServerContext, study_id: int, status: str) -> Enrolment:
    if status not in EnrolmentStatus.__members__:
        raise InvalidInput(f"status must be one of {', '.join(EnrolmentStatus)}, not {status!r}")
    with ctx.db.write() as s:
        study = study_or_404(s, study_id)
        study.enrolment = EnrolmentStatus(status)
    with ctx.db.read() as s:
        return enrolment_state(ctx, s, study_or_404(s, study_id))


def enrolment_state(ctx: ServerContext, s: Session, study: Study) -> Enrolment:
    """Whether the public link takes people now, and if not, why."""
    protocol = ctx.protocol_of(study)
    places = places_of(s, study, protocol, simulated=False)
    reason = None
    if study.enrolment != EnrolmentStatus.open:
        reason = f"enrolment is {study.enrolment}"
    else:
        try:
            choose_condition(protocol, places, seed=study.seed, participant_number=0)
        except StudyFull as exc:
            reason = exc.message
    return Enrolment(
        status=EnrolmentStatus(study.enrolment),
        accepting=reason is None,
        reason=reason,
        held=places.total_held,
        total_cap=protocol.assignment.total_cap,
        per_condition_cap=protocol.assignment.per_condition_cap,
    )


def join_path(study: Study) -> str:
    return f"/join/{study.study_key}"


def no_places_page(*, ctx: ServerContext, study_key: str) -> OutcomePage:
    """The protocol's page for a visit that finds no place."""
    with ctx.db.read() as s:
        return ctx.protocol_of(study_by_key(s, study_key)).outcomes.no_places
