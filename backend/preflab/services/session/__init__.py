"""A participant's session: where they are in the study and what they may do next.

- ``flow``: the steps, which actions each step allows, and where each leads;
- ``snapshot``: the participant's state as read in one go;
- ``document``: the session document the client renders, built from a snapshot;
- ``actions``: the public actions that change where the participant is, each
  checked and planned as steps from a snapshot;
- ``engine``: the plan / claim / retry machinery that stores a change, and the
  step interface (``PlanStep``) every part of a change implements;
- ``ranking``: a ranking's step (the optimizer's tell and ask, the ranking row);
- ``trial_start``: a trial's start (its first query), and the one place a
  transition becomes steps;
- ``store``: every write of the session, one named function each, and the
  optimizer state's read;
- ``checks``: the device screen, comprehension questions and survey;
- ``events``: the public actions that only append an event row;
- ``warm``: the next trial's first clips, rendered ahead.

Where a ranking goes: ``flow`` (the ranking step allows it) -> ``actions.submit_ranking``
(checks it) -> ``engine.run_action`` (claims the participant) ->
``ranking.RankingStep`` (tells the optimizer, asks the next query) -> ``store``
(``add_query``, ``write_parts``, ``add_ranking``).
"""

from preflab.services.session.actions import (
    answer_questionnaire,
    finish_instructions,
    finish_trial,
    get_session,
    give_consent,
    rank_block,
    set_favorite,
    submit_ranking,
)
from preflab.services.session.checks import answer_comprehension, answer_survey, check_device
from preflab.services.session.events import (
    log_client_event,
    log_events,
    log_play,
    log_view,
    view_predicted_best,
)

__all__ = [
    "answer_comprehension",
    "answer_questionnaire",
    "answer_survey",
    "check_device",
    "finish_instructions",
    "finish_trial",
    "get_session",
    "give_consent",
    "log_client_event",
    "log_events",
    "log_play",
    "log_view",
    "rank_block",
    "set_favorite",
    "submit_ranking",
    "view_predicted_best",
]
