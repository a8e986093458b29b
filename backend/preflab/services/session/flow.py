"""The session's flow: its steps, which actions each step allows, and where each leads.

Steps, in order: ``consent`` -> ``instructions`` -> for every trial
``ranking`` (repeated queries) -> ``questionnaire`` (if the protocol has one);
after the last trial of a block ``block_ranking`` (if enabled and the block
has two trials or more); finally ``done``. Declining consent goes straight to
``done``.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum
from typing import TYPE_CHECKING

from preflab.enums import Step

if TYPE_CHECKING:
    from preflab.services.session.snapshot import Snapshot

# The steps at which the participant is inside a trial (a current trial exists).
TRIAL_STEPS = frozenset({Step.ranking, Step.questionnaire, Step.block_ranking})


class Action(StrEnum):
    """What a participant's client can ask of the session."""

    consent = "consent"
    finish_instructions = "finish_instructions"
    submit_ranking = "submit_ranking"
    set_favorite = "set_favorite"
    log_play = "log_play"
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
    Action.consent: Rule(Step.consent, "consent"),
    Action.finish_instructions: Rule(Step.instructions, "finishing the instructions"),
    Action.submit_ranking: Rule(Step.ranking, "a ranking"),
    Action.set_favorite: Rule(Step.ranking, "choosing a favorite"),
    Action.log_play: Rule(Step.ranking, "playing a clip"),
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
    ``ranking``.
    """

    step: Step
    start: int | None = None


def start_trial(position: int) -> Transition:
    return Transition(Step.ranking, start=position)


def after_consent(*, agree: bool) -> Transition:
    return Transition(Step.instructions if agree else Step.done)


def after_instructions() -> Transition:
    return start_trial(0)


def after_block(snap: Snapshot, position: int) -> Transition:
    """Once the block whose last trial is at ``position`` is over."""
    return start_trial(position + 1) if position + 1 < len(snap.trials) else Transition(Step.done)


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
