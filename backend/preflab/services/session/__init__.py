"""A participant's session: where they are in the study and what they may do next.

- ``flow``: the steps, which actions each step allows, and where each leads;
- ``snapshot``: the participant's state as read in one go;
- ``document``: the session document the client renders, built from a snapshot;
- ``engine``: the plan / claim / retry machinery that stores a change;
- ``store``: the writes of queries and optimizer state, and the state's read;
- ``actions``: the public actions that change where the participant is;
- ``checks``: the device screen, comprehension questions and survey;
- ``events``: the public actions that only append an event row.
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
