"""Wire schemas of the participant API v1 (fixed: other clients rely on these names)."""

from __future__ import annotations

from datetime import datetime
from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field, StrictBool, StrictStr, StringConstraints

from preflab.api.schemas.common import (
    NO_CONTROL,
    Answer,
    EventId,
    Id,
    Milliseconds,
    PlayCount,
    TrajectoryId,
)
from preflab.enums import ClientEventKind, CompletionStatus, PlayKind, Step

# A clip link as the session document gives it (/clips/...?p=...&exp=...&sig=...), never a
# full URL; stored without its query (the signature is a short-lived secret).
ClipUrl = Annotated[
    StrictStr,
    StringConstraints(
        min_length=1, max_length=512, pattern=r"^/clips/[A-Za-z0-9._/-]+(\?[A-Za-z0-9._~=&%-]*)?$"
    ),
]


class _Out(BaseModel):
    model_config = ConfigDict(extra="forbid")


class _In(BaseModel):
    model_config = ConfigDict(extra="forbid")


# ------------------------------------------------------------ session document


class StudyInfo(_Out):
    title: str


class PageText(_Out):
    title: str
    text: str = Field(description="Markdown-like plain text; paragraphs separated by blank lines")
    button_label: str


class ConsentPage(PageText):
    decline_label: str


class BlockInfo(_Out):
    index: int = Field(description="0-based position of the block in this participant's order")
    name: str
    title: str
    description: str
    n_blocks: int
    n_trials: int = Field(description="trials in this block")


class TrialInfo(_Out):
    id: str
    index: int = Field(description="0-based position of the trial within its block")
    label: str = Field(description="how to name the trial to the participant, e.g. 'Trial 1'")
    variant: str
    prompt: str = Field(description="what the participant is asked to rank for this variant")
    domain: str
    iteration: int = Field(description="rankings submitted so far in this trial")
    min_iterations: int
    max_iterations: int
    can_finish: bool = Field(description="whether 'finish' is allowed now")
    can_view_predicted_best: bool = Field(
        description="whether 'View Predicted Best' is available: from the trial's first ranking "
        "on (before it the belief is the prior, under which no item is predicted better)"
    )


class CandidateOut(_Out):
    id: str = Field(description="opaque candidate id, used in rankings, plays and favorites")
    trajectory_id: int = Field(description="row of the domain's feature matrix")
    clip_url: str | None = Field(description="the clip of this item; null without clips")


class QueryOut(_Out):
    id: str
    candidates: list[CandidateOut]


class FavoriteOut(_Out):
    candidate_id: str | None
    trajectory_id: int
    clip_url: str | None


class QuestionnaireItem(_Out):
    id: str
    text: str
    # `construct` on the wire (the attribute name avoids BaseModel.construct).
    construct_name: str = Field(alias="construct")


class ScaleLabel(_Out):
    value: int
    label: str


class Scale(_Out):
    min: int
    max: int
    labels: list[ScaleLabel] = Field(description="anchor labels for some scale values")


class QuestionnaireOut(_Out):
    trial_id: str
    title: str
    prompt: str
    items: list[QuestionnaireItem]
    scale: Scale


class BlockRankingTrial(_Out):
    id: str
    label: str


class BlockRankingOut(_Out):
    title: str
    prompt: str
    trials: list[BlockRankingTrial]


class Completion(_Out):
    status: CompletionStatus
    message: str
    code: str | None
    redirect_url: str | None


class Progress(_Out):
    trials_completed: int
    n_trials: int


class SessionDocument(_Out):
    """Everything the client shows at the participant's current step; fields of other steps are
    null."""

    step: Step
    study: StudyInfo
    consent: ConsentPage | None
    instructions: PageText | None
    block: BlockInfo | None
    trial: TrialInfo | None
    query: QueryOut | None
    favorite: FavoriteOut | None
    questionnaire: QuestionnaireOut | None
    block_ranking: BlockRankingOut | None
    completion: Completion | None
    progress: Progress


class ErrorBody(BaseModel):
    detail: str
    code: str


class ConflictBody(ErrorBody):
    """A 409 answer: besides detail and code, the fields of the current session document."""

    model_config = ConfigDict(extra="allow")


# ------------------------------------------------------------------- requests


class ConsentIn(_In):
    agree: StrictBool


class RankingIn(_In):
    query_id: Id
    ranking: list[Id] = Field(max_length=16, description="candidate ids, most preferred first")
    client_event_id: EventId = Field(description="a fresh UUID per ranking; resending it is safe")
    plays: dict[Id, PlayCount] = Field(
        default_factory=dict,
        max_length=16,
        description="candidate id -> times played before submitting",
    )
    elapsed_ms: Milliseconds | None = Field(
        default=None, description="time from showing to submitting"
    )


class PlayIn(_In):
    kind: PlayKind
    candidate_id: Id | None = None
    trajectory_id: TrajectoryId | None = None


class PlayOut(_Out):
    id: int
    kind: PlayKind
    candidate_id: str | None
    trajectory_id: int
    iteration: int
    created_at: datetime


class ClientEventIn(_In):
    client_event_id: EventId = Field(description="the client's id; a resend is stored once")
    kind: ClientEventKind = Field(description="clip_error: a clip failed to load")
    message: Annotated[
        StrictStr, StringConstraints(min_length=1, max_length=500, pattern=NO_CONTROL)
    ] = Field(description="what the client saw, e.g. 'HTTP 503'")
    clip_url: ClipUrl | None = Field(default=None, description="the clip concerned")


class ClientEventOut(_Out):
    id: int
    client_event_id: str
    kind: ClientEventKind
    step: Step = Field(description="the session step when the event was stored")
    trial_id: str | None
    iteration: int | None
    created_at: datetime


class FavoriteIn(_In):
    candidate_id: Id | None = Field(description="a candidate of the current query; null clears")


class PredictedBestOut(_Out):
    trajectory_id: int
    clip_url: str | None


class QuestionnaireIn(_In):
    answers: dict[Id, Answer] = Field(
        max_length=500, description="item id -> answer on the scale; all items"
    )


class BlockRankingIn(_In):
    ranking: list[Id] = Field(
        max_length=32, description="the block's trial ids, most preferred first"
    )
