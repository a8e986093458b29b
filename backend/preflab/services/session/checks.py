"""The checks a protocol may put around the trials: the device screen, the comprehension
questions and the survey (demographics, free text)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from datetime import datetime
from typing import Any

from sqlalchemy.orm import Session

from preflab.db.models import ComprehensionAttempt, DeviceCheckResult, SurveyAnswer
from preflab.errors import InvalidAnswers
from preflab.protocols.online import DeviceCheck, Survey, SurveyItem
from preflab.schemas.participant import SessionDocument
from preflab.services.context import ServerContext
from preflab.services.session import flow
from preflab.services.session.engine import Change, Plan, require_allowed, run_action
from preflab.services.session.flow import Action
from preflab.services.session.snapshot import Snapshot
from preflab.services.session.trial_start import plan_transition
from preflab.text import FREE_TEXT, hidden_characters

_POINTER_NAMES = {"mouse": "a mouse or trackpad", "touch": "a touch screen"}


def device_problems(check: DeviceCheck, report: Mapping[str, Any]) -> list[str]:
    """Why the reported device does not meet the protocol's device check (empty: it does)."""
    problems = []
    width, height = int(report["viewport_width"]), int(report["viewport_height"])
    if width < check.min_width or height < check.min_height:
        problems.append(
            f"this study needs a browser window of at least {check.min_width} × "
            f"{check.min_height} pixels; this one is {width} × {height}"
        )
    if not set(check.pointer) & set(report["pointer"]):
        needed = " or ".join(_POINTER_NAMES[p] for p in check.pointer)
        problems.append(f"this study needs {needed}")
    if not report["can_play"]:
        problems.append("this browser cannot play the study's videos (H.264 in MP4)")
    if check.test_clip and not report.get("clip_loaded"):
        problems.append("the test video did not load and play in this browser")
    return problems


def check_device(
    *, ctx: ServerContext, token: str, report: Mapping[str, Any], leave: bool = False
) -> SessionDocument:
    """Record one run of the device screen; passing goes on to consent.

    A failing run keeps the participant on the screen with the reasons (they
    may resize the window or switch devices and check again) unless they
    ``leave``, which screens them out.
    """

    def prepare(s: Session, snap: Snapshot) -> Plan:
        require_allowed(ctx, snap, Action.check_device)
        check = snap.protocol.device_check
        assert check is not None
        problems = device_problems(check, report)
        passed = not problems

        def mutate(s: Session, snap: Snapshot, now: datetime) -> None:
            result = DeviceCheckResult(
                participant_id=snap.participant.id,
                passed=passed,
                reasons=problems,
                report=dict(report),
                created_at=now,
            )
            s.add(result)
            snap.last_device_check = result  # the answer's document shows this run

        if not passed and not leave:
            return Plan([Change(mutate)])  # stays at the device check, showing the reasons
        reason = "; ".join(problems) if problems else None
        transition = flow.after_device_check(passed=passed, reason=reason)
        return plan_transition(ctx, snap, transition, mutate)

    return run_action(ctx, token, prepare)


def answer_comprehension(
    *, ctx: ServerContext, token: str, answers: Mapping[str, str]
) -> SessionDocument:
    def prepare(s: Session, snap: Snapshot) -> Plan:
        require_allowed(ctx, snap, Action.answer_comprehension)
        c = snap.protocol.comprehension
        assert c is not None
        ids = [q.id for q in c.questions]
        problems = []
        missing = [i for i in ids if i not in answers]
        unknown = sorted(set(answers) - set(ids))
        if missing:
            problems.append(f"missing answers for questions {missing}")
        if unknown:
            problems.append(f"unknown questions {unknown}")
        for q in c.questions:
            if q.id in answers and answers[q.id] not in q.options:
                problems.append(f"{q.id}: {answers[q.id]!r} is not one of its options")
        if problems:
            raise InvalidAnswers("comprehension: " + "; ".join(problems))
        wrong = [q.id for q in c.questions if answers[q.id] != q.correct]
        attempt = len(snap.comprehension_attempts) + 1

        def mutate(s: Session, snap: Snapshot, now: datetime) -> None:
            row = ComprehensionAttempt(
                participant_id=snap.participant.id,
                attempt=attempt,
                answers={q: answers[q] for q in ids},
                wrong=wrong,
                passed=not wrong,
                submitted_at=now,
            )
            s.add(row)
            snap.comprehension_attempts.append(row)  # the answer's document counts it

        transition = flow.after_comprehension(snap.protocol, passed=not wrong, attempt=attempt)
        return plan_transition(ctx, snap, transition, mutate)

    return run_action(ctx, token, prepare)


def answer_survey(
    *,
    ctx: ServerContext,
    token: str,
    answers: Mapping[str, Any],
    prefer_not_to_say: Sequence[str] = (),
) -> SessionDocument:
    def prepare(s: Session, snap: Snapshot) -> Plan:
        require_allowed(ctx, snap, Action.answer_survey)
        survey = snap.protocol.survey
        assert survey is not None
        rows = survey_rows(survey, answers, prefer_not_to_say)

        def mutate(s: Session, snap: Snapshot, now: datetime) -> None:
            for position, (item, value, declined) in enumerate(rows):
                s.add(
                    SurveyAnswer(
                        participant_id=snap.participant.id,
                        item_id=item.id,
                        kind=item.kind,
                        value=value,
                        prefer_not_to_say=declined,
                        display_position=position,
                        submitted_at=now,
                    )
                )

        return plan_transition(ctx, snap, flow.after_survey(snap.protocol), mutate)

    return run_action(ctx, token, prepare)


def survey_rows(
    survey: Survey, answers: Mapping[str, Any], prefer_not_to_say: Sequence[str]
) -> list[tuple[SurveyItem, Any, bool]]:
    """(item, checked value, preferred not to say) for every item, or InvalidAnswers naming
    every problem."""
    items = {item.id: item for item in survey.items}
    declined = set(prefer_not_to_say)
    problems = []
    unknown = sorted((set(answers) | declined) - set(items))
    if unknown:
        problems.append(f"unknown items {unknown}")
    both = sorted(declined & {k for k, v in answers.items() if v is not None})
    if both:
        problems.append(f"items {both} have an answer and 'prefer not to say'")
    rows = []
    for item in survey.items:
        if item.id in declined:
            if not item.prefer_not_to_say:
                problems.append(f"{item.id}: 'prefer not to say' is not offered for this item")
            rows.append((item, None, True))
            continue
        value = answers.get(item.id)
        if value is None or value == "" or value == []:
            if item.required:
                problems.append(f"{item.id}: an answer is required")
            rows.append((item, None, False))
            continue
        problem = _survey_problem(item, value)
        if problem:
            problems.append(f"{item.id}: {problem}")
        rows.append((item, value, False))
    if problems:
        raise InvalidAnswers("survey: " + "; ".join(problems))
    return rows


def _survey_problem(item: SurveyItem, value: Any) -> str | None:
    if item.kind == "single":
        if not isinstance(value, str) or value not in item.options:
            return f"{value!r} is not one of the options"
    elif item.kind == "multiple":
        if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
            return "the answer must be a list of options"
        outside = [v for v in value if v not in item.options]
        if outside:
            return f"{outside} are not options"
        if len(set(value)) != len(value):
            return "an option is chosen more than once"
    elif item.kind == "number":
        if isinstance(value, bool) or not isinstance(value, int | float):
            return f"the answer must be a number, got {value!r}"
        if not math.isfinite(value):
            return "the answer must be a finite number"
        if item.integer and value != int(value):
            return f"the answer must be a whole number, got {value}"
        if item.min is not None and value < item.min:
            return f"{value:g} is below the lowest accepted value {item.min:g}"
        if item.max is not None and value > item.max:
            return f"{value:g} is above the highest accepted value {item.max:g}"
    elif item.kind == "text":
        if not isinstance(value, str):
            return "the answer must be text"
        if len(value) > item.max_length:
            return f"the answer has {len(value)} characters; at most {item.max_length} are kept"
        # Typed by the participant, so refused (the participant app shows why) rather than
        # changed behind their back; right-to-left writing keeps its marks (preflab.text).
        hidden = hidden_characters(value, allow=FREE_TEXT)
        if hidden:
            # Invisible, so it cannot be found and deleted: say where it likely came from.
            return f"the answer {hidden}, likely pasted with the text; please type it instead"
    return None
