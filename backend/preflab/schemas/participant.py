"""Wire schemas of the participant API v1 (fixed: other clients rely on these names)."""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, StrictBool, StrictStr, StringConstraints

from preflab.enums import ClientEventKind, Outcome, PlayKind, Step, StimulusKind, ViewEventKind
from preflab.schemas.common import (
    NO_CONTROL,
    Answer,
    EventId,
    Id,
    Milliseconds,
    PlayCount,
    TrajectoryId,
)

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


class StimulusOut(_Out):
    """What the participant is shown for one item: a media file, or a live drawing."""

    kind: StimulusKind
    url: str | None = Field(
        description="signed link of the media file (video, image, audio); null for live"
    )
    mime_type: str | None = Field(description="the media file's type, e.g. audio/wav")
    renderer: str | None = Field(
        description="live only: the front-end renderer module that draws it, e.g. pylips-face"
    )
    parameters: list[float] | None = Field(
        description="live only: the item's parameters the renderer draws it from"
    )
    parameter_names: list[str] | None = Field(
        description="live only: what each parameter is, in order"
    )
    renderer_options: dict[str, Any] | None = Field(
        description="live only: what the domain's items share (e.g. a face's fixed colours)",
    )


class CandidateOut(_Out):
    id: str = Field(description="opaque candidate id, used in rankings, plays and favorites")
    trajectory_id: int = Field(description="row of the domain's feature matrix")
    clip_url: str | None = Field(
        description="the video clip of this item (equal to stimulus.url for video); null "
        "for other kinds and without clips"
    )
    stimulus: StimulusOut | None = Field(
        description="what is shown for this item; null when the domain has none"
    )


class QueryOut(_Out):
    id: str
    candidates: list[CandidateOut]
    require_full_view: bool = Field(
        description="Submit needs every candidate's clip watched to the end once"
    )
    min_watched_fraction: float = Field(
        description="watched to the end: ended with at least this share of the clip played"
    )


class FavoriteOut(_Out):
    candidate_id: str | None
    trajectory_id: int
    clip_url: str | None
    stimulus: StimulusOut | None


class QuestionnaireItem(_Out):
    id: str
    text: str
    # `construct` on the wire (the attribute name avoids BaseModel.construct).
    construct_name: str = Field(alias="construct")
    attention_check: bool = Field(
        description="an instructed-response item (its text says which answer to give)"
    )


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
    """A trial to rank, with what reminds the participant of it (never its algorithm)."""

    id: str
    label: str
    variant: str = Field(description="the trial's variant (e.g. the object handed over)")
    prompt: str = Field(description="what the participant was asked to rank in it")
    rankings: int = Field(description="rankings the participant submitted in it")
    favorite: FavoriteOut | None = Field(description="the favorite it ended with, if any")


class BlockRankingOut(_Out):
    title: str
    prompt: str
    trials: list[BlockRankingTrial]


# The device screen's test clip: H.264 Main profile in MP4 with its index first, as every
# study clip (frontend/public/device-test.mp4, made by scripts/make-device-test-clip).
DEVICE_TEST_CLIP = "/device-test.mp4"
CLIP_TYPE = 'video/mp4; codecs="avc1.4D401F"'


class DeviceCheckOut(_Out):
    min_width: int = Field(description="viewport width needed, CSS px (0: any)")
    min_height: int = Field(description="viewport height needed, CSS px (0: any)")
    pointer: list[Literal["mouse", "touch"]] = Field(description="input devices allowed")
    test_clip_url: str | None = Field(description="a clip the browser must load and play")
    clip_type: str = Field(description="the clips' MIME type, for canPlayType")
    problems: list[str] = Field(description="why the previous check failed (empty at first)")


class ChoiceQuestionOut(_Out):
    id: str
    text: str
    options: list[str]


class ComprehensionOut(_Out):
    title: str
    prompt: str
    instructions: PageText = Field(description="the instructions, to read again")
    questions: list[ChoiceQuestionOut]
    attempt: int = Field(description="the attempt this answer will be (1-based)")
    max_attempts: int
    wrong: list[str] = Field(description="questions answered wrongly in the previous attempt")


class SurveyItemOut(_Out):
    id: str
    kind: Literal["single", "multiple", "number", "text"]
    text: str
    options: list[str]
    min: float | None
    max: float | None
    integer: bool
    max_length: int
    required: bool
    prefer_not_to_say: bool


class SurveyOut(_Out):
    title: str
    prompt: str
    items: list[SurveyItemOut]


class Completion(_Out):
    status: Outcome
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
    device_check: DeviceCheckOut | None
    comprehension: ComprehensionOut | None
    survey: SurveyOut | None
    progress: Progress
    prefetch_urls: list[str] = Field(
        default_factory=list,
        description="clip links a coming screen will show (the next trial's first query, once "
        "known): fetch them ahead, after the clips of this screen",
    )


class ErrorBody(BaseModel):
    detail: str
    code: str


class ConflictBody(ErrorBody):
    """A 409 answer: besides detail and code, the fields of the current session document."""

    model_config = ConfigDict(extra="allow")


# ------------------------------------------------------------------- requests


class ConsentIn(_In):
    agree: StrictBool


ClientMs = Annotated[float, Field(ge=0, le=1e11)]


class RankingTiming(_In):
    """Moments of this query on the browser's monotonic clock (performance.now(), ms since the
    page loaded): comparable with each other, not with the server's clock or another page."""

    query_shown_ms: ClientMs = Field(description="the query appeared on the screen")
    clips_ready_ms: ClientMs | None = Field(
        default=None, description="every candidate's clip could play (null: never, or no clips)"
    )
    first_play_ms: ClientMs | None = Field(default=None, description="the first clip played")
    submitted_ms: ClientMs = Field(description="Submit was pressed")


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
        default=None,
        description="time from showing the query to submitting, as the client measured it "
        "(it includes waiting for clips, and restarts when the page is reloaded)",
    )
    timing: RankingTiming | None = Field(
        default=None, description="the moments of this query on the browser's clock"
    )


QUERY_ID_DESCRIPTION = (
    "the query on the screen when it happened; an event for a query that is no longer "
    "pending is refused (409 with the current document)"
)


class PlayIn(_In):
    client_event_id: EventId | None = Field(
        default=None,
        description="the client's id; a resend is stored once (needed in a batch; without "
        "one every request is a new play)",
    )
    kind: PlayKind
    candidate_id: Id | None = None
    trajectory_id: TrajectoryId | None = None
    query_id: Id | None = Field(default=None, description=QUERY_ID_DESCRIPTION)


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
    ] = Field(
        description="what the client saw, e.g. 'HTTP 503'; invisible and direction-changing "
        "characters are stored as escapes (\\u202e)"
    )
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
    stimulus: StimulusOut | None


class QuestionnaireIn(_In):
    answers: dict[Id, Answer] = Field(
        max_length=500, description="item id -> answer on the scale; all items"
    )


class BlockRankingIn(_In):
    ranking: list[Id] = Field(
        max_length=32, description="the block's trial ids, most preferred first"
    )


class DeviceCheckIn(_In):
    """What the browser found; the server decides whether it meets the protocol."""

    viewport_width: int = Field(ge=0, le=100_000)
    viewport_height: int = Field(ge=0, le=100_000)
    pointer: list[Literal["mouse", "touch"]] = Field(
        max_length=2, description="the input devices the browser reports"
    )
    can_play: bool = Field(description="canPlayType(clip_type) answered probably or maybe")
    clip_loaded: bool | None = Field(
        default=None, description="the test clip loaded and played (null: not asked)"
    )
    user_agent: Annotated[StrictStr, StringConstraints(max_length=500)] = ""
    leave: StrictBool = Field(
        default=False, description="the participant gives up on a failing device"
    )


class ComprehensionIn(_In):
    answers: dict[Id, Annotated[StrictStr, StringConstraints(max_length=500)]] = Field(
        max_length=50, description="question id -> the option chosen"
    )


SurveyValue = (
    StrictBool
    | int
    | float
    | Annotated[StrictStr, StringConstraints(max_length=10_000)]
    | list[Annotated[StrictStr, StringConstraints(max_length=500)]]
    | None
)


class SurveyIn(_In):
    answers: dict[Id, SurveyValue] = Field(
        max_length=200, description="item id -> answer (an option, options, a number or text)"
    )
    prefer_not_to_say: list[Id] = Field(
        default_factory=list, max_length=200, description="items answered 'Prefer not to say'"
    )


class ViewEventIn(_In):
    client_event_id: EventId = Field(description="the client's id; a resend is stored once")
    query_id: Id | None = Field(default=None, description=QUERY_ID_DESCRIPTION)
    clip_kind: PlayKind
    candidate_id: Id | None = None
    trajectory_id: TrajectoryId | None = None
    kind: ViewEventKind
    position_s: float = Field(ge=0, le=86_400, description="playback position at the event")
    duration_s: float | None = Field(default=None, ge=0, le=86_400)
    watched_fraction: float = Field(ge=0, le=1, description="share of the clip played so far")
    client_time_ms: float | None = Field(
        default=None, ge=0, description="the page's performance.now() at the event"
    )


class ViewEventOut(_Out):
    id: int
    client_event_id: str
    kind: ViewEventKind
    clip_kind: PlayKind
    candidate_id: str | None
    trajectory_id: int
    iteration: int
    watched_fraction: float
    created_at: datetime


EVENT_BATCH_MAX = 64  # of each kind; the participant app sends at most 16 events at a time


class EventBatchIn(_In):
    plays: list[PlayIn] = Field(
        default_factory=list,
        max_length=EVENT_BATCH_MAX,
        description="clip plays in the order they happened, each with its client_event_id",
    )
    views: list[ViewEventIn] = Field(
        default_factory=list,
        max_length=EVENT_BATCH_MAX,
        description="viewing records in the order they happened",
    )


class EventBatchOut(_Out):
    plays: list[PlayOut] = Field(description="the stored plays, in the order sent")
    views: list[ViewEventOut] = Field(description="the stored viewing records, in the order sent")
