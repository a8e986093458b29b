"""Wire schemas of the researcher API v1."""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Any, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    StrictBool,
    StrictInt,
    StrictStr,
    StringConstraints,
    WithJsonSchema,
)

from preflab.enums import (
    ClipsState,
    Correction,
    EnrolmentStatus,
    Outcome,
    ParticipantSource,
    StimulusKind,
    ZeroMethod,
)
from preflab.export_tables import TABLE_NAMES
from preflab.schemas.common import Label, Name

# A table of the study export, listed in the OpenAPI document as an enum of the
# export's table names (preflab.export_tables, so clients get them from the schema).
# It is checked by the export service, not here: an unknown name keeps its 404 that names the
# tables, rather than becoming a request-validation 422.
ExportTable = Annotated[str, WithJsonSchema({"type": "string", "enum": list(TABLE_NAMES)})]


class _Out(BaseModel):
    model_config = ConfigDict(extra="forbid")


class _In(BaseModel):
    model_config = ConfigDict(extra="forbid")


class ProtocolFile(_Out):
    file: str
    directory: str = Field(description="the server's protocols folder, which holds the file")
    name: str | None
    title: str | None
    description: str | None
    error: str | None = Field(description="why the file cannot be used now, else null")


SourceName = Annotated[StrictStr, StringConstraints(min_length=1, max_length=255)]


class ProtocolIn(_In):
    protocol: StrictStr = Field(
        min_length=1,
        max_length=512 * 1024,
        description="a protocol file name in the protocols folder or YAML text",
    )
    source_name: SourceName | None = Field(
        default=None, description="the file pasted text came from, to name it in messages"
    )


class ProtocolProblem(_Out):
    field: str = Field(description="dotted path of the field, e.g. blocks.0.domain ('' = file)")
    line: int | None = Field(description="1-based line in the file")
    column: int | None = Field(default=None, description="1-based column in the file")
    message: str


class ProtocolValidation(_Out):
    ok: bool = Field(description="the protocol can be used to create a study")
    source: str = Field(description="the file name, or <inline> for pasted text")
    problems: list[ProtocolProblem]
    design: list[str] = Field(description="how many condition orders, what is balanced")
    warnings: list[str] = Field(description="where a factor is tied to a trial position")
    protocols_dir: str = Field(description="the server's protocols folder")


class StudyCreate(_In):
    protocol: StrictStr = Field(
        min_length=1,
        max_length=512 * 1024,
        description="a protocol file name in study_protocols/ (e.g. 'quick-pilot') or YAML text",
    )
    name: Name | None = Field(
        default=None, description="the study's name (default: protocol title)"
    )
    source_name: SourceName | None = Field(
        default=None, description="the file pasted text came from, to name it in messages"
    )
    refuse_duplicate_name: StrictBool = Field(
        default=False,
        description="answer 409 instead when another study has this name (the dashboard and "
        "the command line ask first; scripts may create studies of one name)",
    )


class BlockSummary(_Out):
    name: str
    title: str
    domain: str
    algorithms: list[str]
    variants: list[str]


class StudyPublic(_Out):
    id: int
    name: str
    protocol_name: str
    protocol_source: str
    title: str
    description: str
    seed: int
    created_at: datetime
    counterbalancing: str
    blocks: list[BlockSummary]
    domains: dict[str, str] = Field(description="domain name -> fingerprint at creation")
    n_participants: int
    participants_by_step: dict[str, int]
    archived_at: datetime | None = Field(description="archived: read-only, listed apart")


class ParticipantsCreate(_In):
    count: StrictInt | None = Field(default=None, ge=1, le=1000)
    simulated: StrictBool = Field(
        default=False, description="created by a pilot or load test, not a real person"
    )
    labels: list[Label] | None = Field(
        default=None,
        min_length=1,
        max_length=1000,
        description="labels for the participants; an existing label returns that participant",
    )


class ParticipantPublic(_Out):
    id: int
    label: str
    simulated: bool
    token: str
    url: str = Field(description="the participant's link")
    condition_index: int | None
    condition_key: str
    condition_order: dict[str, Any]
    created_at: datetime


class ParticipantProgress(ParticipantPublic):
    step: str
    block_index: int | None
    block_name: str | None
    trial_id: str | None
    trial_index: int | None
    algorithm: str | None
    variant: str | None
    iteration: int | None
    trials_completed: int
    n_trials: int
    consented_at: datetime | None
    completed_at: datetime | None
    last_seen_at: datetime | None
    source: ParticipantSource = Field(description="researcher link, public link or enrol API")
    external_id: str | None = Field(description="the panel's id of the person (PROLIFIC_PID)")
    outcome: Outcome | None = Field(description="how the session ended; null while it goes on")
    quality_flags: list[str] = Field(description="data-quality flags (see the data dictionary)")
    preview: bool = Field(description="a researcher trying the study (never counted)")
    excluded_at: datetime | None = Field(description="when excluded from analysis, if so")
    exclusion_reason: str | None


class ConditionFill(_Out):
    index: int | None
    key: str
    participants: int = Field(
        description="every participant given this condition order (pilots too, previews never)"
    )
    completed: int = Field(description="real participants who completed")
    active: int = Field(description="real participants under way (not timed out)")
    dropped: int = Field(
        description="real participants who declined, were screened out or timed out"
    )


class Enrolment(_Out):
    status: EnrolmentStatus
    accepting: bool = Field(description="whether the public link takes new people now")
    reason: str | None = Field(description="why not, when it does not")
    held: int = Field(description="real participants completed or active")
    total_cap: int | None
    per_condition_cap: int | None


class StudyDetail(StudyPublic):
    participants: list[ParticipantProgress]
    conditions: list[ConditionFill]
    join_url: str = Field(description="the public study link to give a panel")
    enrolment: Enrolment


class StudyProtocol(_Out):
    file_name: str
    yaml: str = Field(description="the protocol file exactly as the study was created from it")
    protocol: dict[str, Any] = Field(description="the validated protocol, every default filled")


class EnrolmentIn(_In):
    status: EnrolmentStatus


class EnrolIn(_In):
    external_id: Annotated[StrictStr, StringConstraints(min_length=1, max_length=200)] | None = (
        Field(default=None, description="the panel's id of the person; the same id resumes")
    )
    parameters: dict[
        Annotated[StrictStr, StringConstraints(max_length=64)],
        Annotated[StrictStr, StringConstraints(max_length=200)],
    ] = Field(default_factory=dict, max_length=20, description="entry parameters, as in the link")
    simulated: StrictBool = Field(default=False, description="a pilot's or load test's person")


class Enrolled(_Out):
    participant_id: int
    token: str
    url: str
    resumed: bool = Field(description="true when this external id already had a participant")


class DomainPublic(_Out):
    name: str
    dim: int
    n_items: int
    variants: list[str]
    synthetic: bool
    has_clips: bool
    stimulus_kind: StimulusKind | None = Field(
        description="what participants are shown per item; null for domains without (synthetic)"
    )
    live_renderer: str | None = Field(description="live domains: the front-end renderer")
    inspector_url: str | None = Field(
        description="the domain's 3-D inspector (viser, for MuJoCo domains); null without one"
    )
    inspector_command: str | None = Field(
        description="the command that starts the inspector behind inspector_url"
    )
    description: str
    source: str
    fingerprint: str


class DomainDetail(DomainPublic):
    metadata: dict[str, Any]
    features: list[list[float]] = Field(description="n_items rows of dim features")


class MeanSE(_Out):
    mean: float | None
    se: float | None = Field(description="standard error over participants; null for n < 2")
    n: int = Field(description="participants contributing")


class IterationReward(MeanSE):
    iteration: int


class ConstructScore(MeanSE):
    # `construct` on the wire (the attribute name avoids BaseModel.construct).
    construct_name: str = Field(alias="construct")


class AlgorithmSummary(_Out):
    algorithm: str
    n_trials_started: int
    n_trials_finished: int
    reward_by_iteration: list[IterationReward]
    likert: list[ConstructScore]
    block_rank: MeanSE


class SummaryScale(_Out):
    min: int
    max: int


class StudySummary(_Out):
    study_id: int
    participants: str = Field(description="whose data: all, real or simulated")
    n_participants: int = Field(description="participants summarised")
    n_simulated: int
    n_completed: int
    n_excluded: int = Field(
        description="of the chosen kind, participants excluded from analysis (summarised only "
        "with include_excluded)"
    )
    include_excluded: bool
    scale: SummaryScale | None = Field(
        description="the questionnaire's scale (plots of its scores start at its minimum)"
    )
    reward_definition: str
    block_rank_coding: str
    algorithms: list[AlgorithmSummary]


class TimelineEvent(_Out):
    at: datetime
    kind: str = Field(
        description="created, consent, instructions_done, trial_started, query_shown, ranking, "
        "play, favorite, predicted_best, trial_finished, questionnaire, block_ranking, completed"
    )
    trial_id: str | None
    trial_label: str | None
    block_name: str | None
    algorithm: str | None
    variant: str | None
    iteration: int | None
    data: dict[str, Any]


class Timeline(_Out):
    participant_id: int
    label: str
    simulated: bool
    step: str
    condition_key: str
    events: list[TimelineEvent]


class Health(_Out):
    status: str
    version: str
    database: str
    clips: ClipsState = Field(
        description="ok: clips are rendered and served; degraded: the clip cache cannot be "
        "written, so only clips already in it are served (the others answer 503 "
        "clip_cache_unwritable; the server's log says why); off: no clip renderer"
    )


# ------------------------------------------------------------------ analysis
# The analysis.json document (docs/analysis.md, docs/analysis.schema.json).


class AnalysisStudy(_Out):
    id: int | None
    name: str | None
    protocol_name: str
    seed: int | None
    exported_at: str | None


class AnalysisSettings(_Out):
    include_simulated: bool
    include_incomplete: bool
    exclude_flags: list[str]
    correction: Correction
    alpha: float
    zero_method: ZeroMethod
    confidence: float
    wilcoxon_exact_max_n: int


class AnalysisBlock(_Out):
    name: str
    algorithms: list[str]


class AnalysisScaleRange(_Out):
    min: float
    max: float


class AnalysisDesign(_Out):
    algorithms: list[str]
    blocks: list[AnalysisBlock]
    units: list[str] = Field(description="'pooled', then each block when there are several")
    scale: AnalysisScaleRange | None


class ExcludedParticipant(_Out):
    participant_id: int
    label: str
    reasons: list[str]


class AnalysisN(_Out):
    enrolled: int
    consented: int
    declined: int
    completed: int
    in_progress: int
    simulated: int
    analysed: int
    excluded: list[ExcludedParticipant]


class Reliability(_Out):
    cronbach_alpha: float | None
    alpha_ci: list[float] | None
    n_responses: int


class ScaleAnalysis(Reliability):
    items: list[str]
    reverse_keyed: list[str]
    per_block: dict[str, Reliability]


class Descriptive(_Out):
    measure: str = Field(description="a scale name, or block_rank")
    block: str
    algorithm: str
    n: int
    mean: float | None
    sd: float | None
    se: float | None
    median: float | None
    q1: float | None
    q3: float | None
    min: float | None
    max: float | None


class Omnibus(_Out):
    measure: str
    block: str
    algorithms: list[str]
    test: Literal["friedman"]
    n: int
    chi2: float | None
    df: int
    p: float | None
    kendall_w: float | None


class Comparison(_Out):
    measure: str
    block: str = Field(description="a block name or 'pooled'")
    a: str
    b: str
    n: int
    n_zero: int
    W: float | None = Field(description="min(W+, W-)")
    W_plus: float | None
    p: float | None = Field(description="two-sided, uncorrected")
    p_method: Literal["exact", "normal"] | None
    p_adjusted: float | None
    significant: bool | None
    hedges_g: float | None
    cohens_dz: float | None
    mean_a: float | None
    mean_b: float | None
    sd_a: float | None
    sd_b: float | None


class BlockRankAnalysis(_Out):
    coding: str
    means: dict[str, float | None]
    per_block_means: dict[str, dict[str, float | None]]
    omnibus: list[Omnibus]
    comparisons: list[Comparison]


class CurvePoint(_Out):
    iteration: int
    mean: float
    se: float | None
    n: int


class Curves(_Out):
    reference: str
    n_with_hidden_reward: int
    by_algorithm: dict[str, dict[str, list[CurvePoint]]] = Field(
        description="algorithm -> convergence | quality | alignment | quality_true -> points"
    )


class StudyAnalysis(_Out):
    schema_version: str
    generated_at: str
    preflab_version: str
    study: AnalysisStudy
    settings: AnalysisSettings
    design: AnalysisDesign
    n: AnalysisN
    scales: dict[str, ScaleAnalysis]
    descriptives: list[Descriptive]
    omnibus: list[Omnibus]
    comparisons: list[Comparison]
    block_rank: BlockRankAnalysis | None
    curves: Curves | None
    notes: list[str]


class ExclusionIn(_In):
    excluded: StrictBool = Field(description="exclude (true) or take the exclusion back (false)")
    reason: Annotated[StrictStr, StringConstraints(max_length=500)] | None = Field(
        default=None, description="why; required to exclude"
    )


class Exclusion(_Out):
    id: int
    label: str
    excluded_at: datetime | None
    exclusion_reason: str | None


class WithdrawIn(_In):
    confirm_label: Annotated[StrictStr, StringConstraints(min_length=1, max_length=100)] = Field(
        description="the participant's label, typed again: a withdrawal deletes every row"
    )
    reason: Annotated[StrictStr, StringConstraints(max_length=500)] | None = None


class WithdrawalOut(_Out):
    participant_id: int
    participant_label: str
    condition_key: str
    withdrawn_at: datetime
    withdrawn_by: str
    reason: str | None
    rows_deleted: dict[str, int] = Field(description="table -> rows deleted")


class ArchiveIn(_In):
    archived: StrictBool
