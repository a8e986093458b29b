"""Researcher API v1. Auth: ``Authorization: Bearer <researcher token>``."""

from __future__ import annotations

from typing import Annotated, Any, Literal

from fastapi import APIRouter, Depends, Path, Query
from fastapi.responses import Response

from preflab.analysis.analyze import Options
from preflab.api.deps import BaseUrl, ContextDep, ResearcherName, require_researcher
from preflab.enums import Correction
from preflab.schemas.participant import ErrorBody
from preflab.schemas.researcher import (
    ArchiveIn,
    DomainDetail,
    DomainPublic,
    EnrolIn,
    Enrolled,
    Enrolment,
    EnrolmentIn,
    Exclusion,
    ExclusionIn,
    ExportTable,
    ParticipantProgress,
    ParticipantPublic,
    ParticipantsCreate,
    ProtocolFile,
    ProtocolIn,
    ProtocolValidation,
    StudyAnalysis,
    StudyCreate,
    StudyDetail,
    StudyProtocol,
    StudyPublic,
    StudySummary,
    Timeline,
    WithdrawalOut,
    WithdrawIn,
)
from preflab.services import (
    analysis,
    enrolment,
    export,
    participants,
    studies,
    summary,
    withdrawal,
)
from preflab.services.participants import participant_url

_ERRORS: dict[int | str, dict[str, Any]] = {
    401: {"model": ErrorBody, "description": "missing or invalid researcher token"},
    404: {"model": ErrorBody, "description": "no such study, participant, domain or table"},
    422: {"model": ErrorBody, "description": "the request names the problem"},
}

router = APIRouter(
    prefix="/api/v1",
    tags=["researcher"],
    dependencies=[Depends(require_researcher)],
    responses=_ERRORS,
)

TableName = Annotated[ExportTable, Path(description="one of: " + ", ".join(export.TABLE_NAMES))]
StudyId = Annotated[int, Path(ge=1, le=2**31 - 1, description="the study's id")]
ParticipantId = Annotated[int, Path(ge=1, le=2**31 - 1, description="the participant's id")]
IncludePreview = Annotated[
    bool, Query(description="include the researcher's preview participants (left out by default)")
]


@router.get("/protocols", response_model=list[ProtocolFile])
def list_protocols(ctx: ContextDep) -> list[ProtocolFile]:
    """Protocol files in the protocols folder, each with its validation result."""
    return studies.list_protocols(ctx=ctx)


@router.post("/protocols/validate", response_model=ProtocolValidation)
def validate_protocol(body: ProtocolIn, ctx: ContextDep) -> ProtocolValidation:
    """Check a protocol as creating a study would, without creating it: every problem with
    its line, or the design's balance."""
    return studies.validate_protocol(ctx=ctx, protocol=body.protocol, source_name=body.source_name)


@router.post("/studies", response_model=StudyPublic, status_code=201)
def create_study(body: StudyCreate, ctx: ContextDep) -> StudyPublic:
    """Create a study from a protocol file name or protocol YAML (validated first)."""
    return studies.create_study(
        ctx=ctx,
        protocol=body.protocol,
        name=body.name,
        source_name=body.source_name,
        allow_duplicate_name=not body.refuse_duplicate_name,
    )


@router.get("/studies", response_model=list[StudyPublic])
def list_studies(ctx: ContextDep) -> list[StudyPublic]:
    """All studies, with participant counts per step."""
    return studies.list_studies(ctx=ctx)


@router.get("/studies/{study_id}", response_model=StudyDetail)
def get_study(study_id: StudyId, ctx: ContextDep, base: BaseUrl) -> StudyDetail:
    """A study with each participant's progress and the fill of each condition order."""
    return studies.get_study(ctx=ctx, study_id=study_id, base_url=base)


@router.post(
    "/studies/{study_id}/participants", response_model=list[ParticipantPublic], status_code=201
)
def create_participants(
    study_id: StudyId, body: ParticipantsCreate, ctx: ContextDep, base: BaseUrl
) -> list[ParticipantPublic]:
    """Create participants (counterbalanced, least-filled condition first); a label that
    already exists returns that participant."""
    return participants.create_participants(
        ctx=ctx,
        study_id=study_id,
        count=body.count,
        labels=body.labels,
        simulated=body.simulated,
        base_url=base,
    )


@router.get("/studies/{study_id}/protocol", response_model=StudyProtocol)
def get_protocol(study_id: StudyId, ctx: ContextDep) -> StudyProtocol:
    """The protocol the study was created with: its file name, its YAML and as validated."""
    return studies.get_study_protocol(ctx=ctx, study_id=study_id)


@router.post("/studies/{study_id}/enrol", response_model=Enrolled, status_code=201)
def enrol(study_id: StudyId, body: EnrolIn, ctx: ContextDep, base: BaseUrl) -> Enrolled:
    """Enrol a person as the public link would (balance, caps, enrolment status); the same
    external id returns its existing participant (``resumed``)."""
    done = enrolment.enrol(
        ctx=ctx,
        study_id=study_id,
        external_id=body.external_id,
        parameters=body.parameters,
        simulated=body.simulated,
    )
    return Enrolled(
        participant_id=done.participant_id,
        token=done.token,
        url=participant_url(base, done.token),
        resumed=done.resumed,
    )


@router.put("/studies/{study_id}/enrolment", response_model=Enrolment)
def set_enrolment(study_id: StudyId, body: EnrolmentIn, ctx: ContextDep) -> Enrolment:
    """Open, pause or close the study's public link (people already in it continue)."""
    return enrolment.set_enrolment(ctx=ctx, study_id=study_id, status=body.status)


@router.put("/studies/{study_id}/archive", response_model=StudyPublic)
def archive_study(study_id: StudyId, body: ArchiveIn, ctx: ContextDep) -> StudyPublic:
    """Archive a study (read-only, listed apart) or bring it back."""
    return studies.archive_study(ctx=ctx, study_id=study_id, archived=body.archived)


@router.post("/studies/{study_id}/preview", response_model=ParticipantPublic, status_code=201)
def create_preview(study_id: StudyId, ctx: ContextDep, base: BaseUrl) -> ParticipantPublic:
    """A link to try the study as a participant; previews never count for balance and are
    left out of exports, plots and analyses unless asked for."""
    return withdrawal.create_preview(ctx=ctx, study_id=study_id, base_url=base)


@router.put("/studies/{study_id}/participants/{participant_id}/exclusion", response_model=Exclusion)
def set_exclusion(
    study_id: StudyId, participant_id: ParticipantId, body: ExclusionIn, ctx: ContextDep
) -> Exclusion:
    """Exclude a participant from analysis with a reason (their data stay), or take it back."""
    return withdrawal.exclude_participant(
        ctx=ctx,
        study_id=study_id,
        participant_id=participant_id,
        reason=body.reason,
        excluded=body.excluded,
    )


@router.post(
    "/studies/{study_id}/participants/{participant_id}/withdraw", response_model=WithdrawalOut
)
def withdraw(
    study_id: StudyId,
    participant_id: ParticipantId,
    body: WithdrawIn,
    ctx: ContextDep,
    who: ResearcherName,
) -> WithdrawalOut:
    """Delete every row of the participant from every table (the deletion is recorded).
    ``confirm_label`` must repeat the participant's label."""
    return withdrawal.withdraw_participant(
        ctx=ctx,
        study_id=study_id,
        participant_id=participant_id,
        withdrawn_by=who,
        reason=body.reason,
        confirm_label=body.confirm_label,
    )


@router.get("/studies/{study_id}/withdrawals", response_model=list[WithdrawalOut])
def list_withdrawals(study_id: StudyId, ctx: ContextDep) -> list[WithdrawalOut]:
    """The participants whose data were withdrawn: who, when, by whom."""
    return withdrawal.list_withdrawals(ctx=ctx, study_id=study_id)


@router.get("/studies/{study_id}/participants", response_model=list[ParticipantProgress])
def list_participants(
    study_id: StudyId, ctx: ContextDep, base: BaseUrl
) -> list[ParticipantProgress]:
    """The study's participants with their links and progress."""
    return participants.list_participants(ctx=ctx, study_id=study_id, base_url=base)


@router.get("/studies/{study_id}/participants/{participant_id}/timeline", response_model=Timeline)
def participant_timeline(
    study_id: StudyId, participant_id: ParticipantId, ctx: ContextDep
) -> Timeline:
    """Everything one participant did, in time order."""
    return summary.participant_timeline(ctx=ctx, study_id=study_id, participant_id=participant_id)


@router.get("/studies/{study_id}/summary", response_model=StudySummary)
def study_summary(
    study_id: StudyId,
    ctx: ContextDep,
    participants: Annotated[
        Literal["all", "real", "simulated"],
        Query(description="whose data to summarise (simulated: pilots and load tests)"),
    ] = "all",
    include_excluded: Annotated[
        bool, Query(description="summarise participants excluded from analysis too")
    ] = False,
) -> StudySummary:
    """Per algorithm: estimated reward of ranked queries by iteration, questionnaire
    constructs and end-of-block rank (paper coding), each as mean, standard error and n."""
    return summary.study_summary(
        ctx=ctx, study_id=study_id, participants=participants, include_excluded=include_excluded
    )


@router.get(
    "/studies/{study_id}/export/{table}.csv",
    response_class=Response,
    responses={200: {"content": {"text/csv": {}}}},
)
def export_table(
    study_id: StudyId, table: TableName, ctx: ContextDep, include_preview: IncludePreview = False
) -> Response:
    """One table of the study's data as CSV (see data_dictionary.md in the zip)."""
    text = export.export_table(
        ctx=ctx, study_id=study_id, table=table, include_preview=include_preview
    )
    return Response(
        text,
        media_type="text/csv; charset=utf-8",
        headers={"Content-Disposition": f'attachment; filename="study-{study_id}-{table}.csv"'},
    )


@router.get(
    "/studies/{study_id}/export.zip",
    response_class=Response,
    responses={200: {"content": {"application/zip": {}}}},
)
def export_zip(
    study_id: StudyId, ctx: ContextDep, include_preview: IncludePreview = False
) -> Response:
    """All tables, data_dictionary.md, the protocol file and study.json in one zip."""
    data = export.export_zip(ctx=ctx, study_id=study_id, include_preview=include_preview)
    return Response(
        data,
        media_type="application/zip",
        headers={"Content-Disposition": f'attachment; filename="study-{study_id}.zip"'},
    )


def _analysis_options(
    include_simulated: Annotated[
        bool | None,
        Query(description="analyse simulated participants too (default: the protocol's rule)"),
    ] = None,
    include_incomplete: Annotated[
        bool | None,
        Query(description="analyse unfinished participants with their data so far"),
    ] = None,
    correction: Annotated[
        Correction | None,
        Query(description="correction over each family of pairwise tests (default: protocol)"),
    ] = None,
) -> Options:
    return Options(
        include_simulated=include_simulated,
        include_incomplete=include_incomplete,
        correction=correction,
    )


AnalysisOptions = Annotated[Options, Depends(_analysis_options)]


@router.get("/studies/{study_id}/analysis", response_model=StudyAnalysis)
def study_analysis(study_id: StudyId, ctx: ContextDep, options: AnalysisOptions) -> StudyAnalysis:
    """The paper's RQ3 analysis of the study's data so far (what `preflab analyze` writes to
    analysis.json): reliability, Friedman and pairwise Wilcoxon tests with Hedges' g."""
    return analysis.study_analysis(ctx=ctx, study_id=study_id, options=options)


@router.get(
    "/studies/{study_id}/analysis.zip",
    response_class=Response,
    responses={200: {"content": {"application/zip": {}}}},
)
def study_analysis_zip(study_id: StudyId, ctx: ContextDep, options: AnalysisOptions) -> Response:
    """The analysis report as one zip: analysis.json, report.md, report.html, figures."""
    data = analysis.study_analysis_zip(ctx=ctx, study_id=study_id, options=options)
    return Response(
        data,
        media_type="application/zip",
        headers={"Content-Disposition": f'attachment; filename="study-{study_id}-analysis.zip"'},
    )


@router.get("/domains", response_model=list[DomainPublic])
def list_domains(ctx: ContextDep) -> list[DomainPublic]:
    """Registered domains (files and built-in synthetic ones)."""
    return studies.list_domains(ctx=ctx)


@router.get("/domains/{name}", response_model=DomainDetail)
def get_domain(name: str, ctx: ContextDep) -> DomainDetail:
    """A domain with its feature matrix (row i = trajectory_id i)."""
    return studies.get_domain(ctx=ctx, name=name)
