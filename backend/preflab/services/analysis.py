"""The live analysis of a study: `preflab analyze` on the study's current export.

The analysis reads the export service's files (the same tables and protocol
that ``preflab export`` writes), so the dashboard, the API and the command
line give one study the same numbers.
"""

from __future__ import annotations

from preflab.analysis.analyze import Options, analyse
from preflab.analysis.data import StudyExport
from preflab.errors import InvalidInput
from preflab.schemas.researcher import StudyAnalysis
from preflab.services import export
from preflab.services.context import ServerContext


def _data(ctx: ServerContext, study_id: int) -> StudyExport:
    return StudyExport.from_files(
        export.export_files(ctx=ctx, study_id=study_id), source=f"study {study_id}"
    )


def _checked(options: Options) -> Options:
    if options.alpha is not None and not 0 < options.alpha < 1:
        raise InvalidInput(f"alpha must lie between 0 and 1, got {options.alpha}")
    return options


def study_analysis(*, ctx: ServerContext, study_id: int, options: Options) -> StudyAnalysis:
    """Every number of the analysis (the analysis.json document, which `analyse` builds as
    JSON for the file and the report)."""
    return StudyAnalysis.model_validate(analyse(_data(ctx, study_id), _checked(options)))


def study_analysis_zip(*, ctx: ServerContext, study_id: int, options: Options) -> bytes:
    """analysis.json, report.md, report.html and the figures, as one zip."""
    # Imported here: the figures need matplotlib, which the server otherwise never loads.
    from preflab.analysis.outputs import analysis_zip

    return analysis_zip(
        _data(ctx, study_id), options=_checked(options), prefix=f"study-{study_id}-analysis"
    )
