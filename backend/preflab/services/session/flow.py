"""The session's flow: its steps, which actions each step allows, and where each leads.

Steps, in order (those in brackets only when the protocol asks for them):
[``device_check``] -> ``consent`` -> [``survey`` when before the trials] ->
``instructions`` -> [``comprehension``] -> for every trial ``ranking``
(repeated queries) -> [``questionnaire``]; after the last trial of a block
[``block_ranking``] (if enabled and the block has two trials or more); after
the last block [``survey`` when after the trials]; finally ``done``.

A session ends (``done``) with an outcome: ``completed``; ``declined`` (consent
declined); ``screened_out`` (a failing device check, or every comprehension
attempt failed); ``timed_out`` (see ``services.enrolment``).

The flow only names steps (``RULES``) and where each leads (a
``Transition``), as oTree's ``page_sequence`` only lists pages; what an
action does is a plan of steps (``engine.PlanStep``): a ranking is
``ranking.RankingStep``, a transition becomes ``engine.Move`` or
``trial_start.TrialStart`` (``trial_start.plan_transition``), and every write
is in ``store``.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum
from typing import TYPE_CHECKING

from preflab.enums import Outcome, Step
from preflab.protocols import Protocol

if TYPE_CHECKING:
    from preflab.services.session.snapshot import Snapshot

# The steps at which the participant is inside a trial (a current trial exists).
TRIAL_STEPS = frozenset({Step.ranking, Step.questionnaire, Step.block_ranking})


class Action(StrEnum):
    """What a participant's client can ask of the session."""

    check_device = "check_device"
    consent = "consent"
    answer_survey = "answer_survey"
    finish_instructions = "finish_instructions"
    answer_comprehension = "answer_comprehension"
    submit_ranking = "submit_ranking"
    set_favorite = "set_favorite"
    log_play = "log_play"
    log_view = "log_view"
    log_events = "log_events"
    view_predicted_best = "view_predicted_best"
    finish_trial = "finish_trial"
    answer_questionnaire = "answer_questionnaire"
    rank_block = "rank_block"
    log_client_event = "log_client_event"


@dataclass(frozen=True)
class Rule:
    step: Step | None  # the one step the action belongs to; None: any step
    what: str  # the action as an error message names it


# The one table of which actions each step allows.
RULES: dict[Action, Rule] = {
    Action.check_device: Rule(Step.device_check, "the device check"),
    Action.consent: Rule(Step.consent, "consent"),
    Action.answer_survey: Rule(Step.survey, "survey answers"),
    Action.finish_instructions: Rule(Step.instructions, "finishing the instructions"),
    Action.answer_comprehension: Rule(Step.comprehension, "comprehension answers"),
    Action.submit_ranking: Rule(Step.ranking, "a ranking"),
    Action.set_favorite: Rule(Step.ranking, "choosing a favorite"),
    Action.log_play: Rule(Step.ranking, "playing a clip"),
    Action.log_view: Rule(Step.ranking, "a viewing record"),
    Action.log_events: Rule(Step.ranking, "clip plays and viewing records"),
    Action.view_predicted_best: Rule(Step.ranking, "viewing the predicted best"),
    Action.finish_trial: Rule(Step.ranking, "finishing a trial"),
    Action.answer_questionnaire: Rule(Step.questionnaire, "questionnaire answers"),
    Action.rank_block: Rule(Step.block_ranking, "a block ranking"),
    # Reports of what the browser saw may arrive at any step; events.log_client_event
    # stores none once the session is done.
    Action.log_client_event: Rule(None, "a client event"),
}


def refusal(action: Action, step: str) -> str | None:
    """Why ``action`` is not allowed at ``step``, or None if it is."""
    rule = RULES[action]
    if rule.step is None or rule.step == step:
        return None
    return (
        f"{rule.what} belongs to the {rule.step.value!r} step, but this session is at step {step!r}"
    )


# ------------------------------------------------------------------ transitions


@dataclass(frozen=True)
class Transition:
    """Where the participant goes next.

    Either a step, or (``start`` set) the beginning of the trial at that
    position, which needs its first query and puts the participant at
    ``ranking``. A transition to ``done`` carries the session's outcome (and,
    when screened out, the reason shown and stored).
    """

    step: Step
    start: int | None = None
    outcome: Outcome | None = None
    reason: str | None = None


def start_trial(position: int) -> Transition:
    return Transition(Step.ranking, start=position)


def done(outcome: Outcome, reason: str | None = None) -> Transition:
    return Transition(Step.done, outcome=outcome, reason=reason)


def first_step(protocol: Protocol) -> Step:
    """Where a new participant starts."""
    return Step.device_check if protocol.device_check is not None else Step.consent


def after_device_check(*, passed: bool, reason: str | None) -> Transition:
    return Transition(Step.consent) if passed else done(Outcome.screened_out, reason)


def after_consent(protocol: Protocol, *, agree: bool) -> Transition:
    if not agree:
        return done(Outcome.declined)
    if protocol.survey is not None and protocol.survey.when == "before_trials":
        return Transition(Step.survey)
    return Transition(Step.instructions)


def after_survey(protocol: Protocol) -> Transition:
    assert protocol.survey is not None
    if protocol.survey.when == "before_trials":
        return Transition(Step.instructions)
    return done(Outcome.completed)


def after_instructions(protocol: Protocol) -> Transition:
    if protocol.comprehension is not None:
        return Transition(Step.comprehension)
    return start_trial(0)


def after_comprehension(protocol: Protocol, *, passed: bool, attempt: int) -> Transition:
    """After comprehension attempt ``attempt`` (1-based): on, again, or screened out."""
    assert protocol.comprehension is not None
    if passed:
        return start_trial(0)
    if attempt < protocol.comprehension.max_attempts:
        return Transition(Step.comprehension)
    return done(
        Outcome.screened_out,
        f"the comprehension questions were not all answered correctly in {attempt} "
        f"attempt{'s' if attempt != 1 else ''}",
    )


def after_last_block(protocol: Protocol) -> Transition:
    if protocol.survey is not None and protocol.survey.when == "after_trials":
        return Transition(Step.survey)
    return done(Outcome.completed)


def after_block(snap: Snapshot, position: int) -> Transition:
    """Once the block whose last trial is at ``position`` is over."""
    if position + 1 < len(snap.trials):
        return start_trial(position + 1)
    return after_last_block(snap.protocol)


def after_trial(snap: Snapshot, position: int) -> Transition:
    """Once trial ``position`` is finished and its questionnaire answered."""
    trial = snap.trials[position]
    if (
        position + 1 < len(snap.trials)
        and snap.trials[position + 1].block_position == trial.block_position
    ):
        return start_trial(position + 1)
    if snap.protocol.block_ranking.enabled and len(snap.block_trials(trial.block_position)) >= 2:
        return Transition(Step.block_ranking)
    return after_block(snap, position)


def after_finish(snap: Snapshot, position: int) -> Transition:
    """Once trial ``position`` has ended (finish pressed or its last ranking received)."""
    if snap.protocol.questionnaire is not None:
        return Transition(Step.questionnaire)
    return after_trial(snap, position)
