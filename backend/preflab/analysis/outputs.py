"""Everything `preflab analyze` writes: analysis.json, report.md, report.html, figures."""

from __future__ import annotations

import io
import json
import tempfile
import zipfile
from pathlib import Path
from typing import Any

from preflab.analysis.analyze import Options, analyse, participant_scores
from preflab.analysis.data import StudyExport
from preflab.analysis.figures import write_figures
from preflab.analysis.report import document, html_report, markdown


def write_analysis(
    data: StudyExport, *, out: Path, options: Options | None = None
) -> tuple[dict[str, Any], list[Path]]:
    """Analyse ``data`` and write every output into ``out``; returns the analysis and the paths."""
    analysis = analyse(data, options)
    _, scores = participant_scores(data, options)
    out.mkdir(parents=True, exist_ok=True)
    figures = write_figures(analysis, scores, out / "figures")
    doc = document(analysis, figures)
    paths = [out / "analysis.json", out / "report.md", out / "report.html"]
    paths[0].write_text(json.dumps(analysis, indent=2) + "\n", encoding="utf-8")
    paths[1].write_text(markdown(doc, figures, out), encoding="utf-8")
    paths[2].write_text(html_report(doc, figures), encoding="utf-8")
    for png in figures.values():
        paths += [png, png.with_suffix(".svg")]
    return analysis, paths


def analysis_zip(data: StudyExport, *, options: Options | None = None, prefix: str) -> bytes:
    """The same outputs as one zip, each file under ``prefix/``."""
    with tempfile.TemporaryDirectory(prefix="preflab-analysis-") as tmp:
        root = Path(tmp)
        _, paths = write_analysis(data, out=root, options=options)
        buffer = io.BytesIO()
        with zipfile.ZipFile(buffer, "w", compression=zipfile.ZIP_DEFLATED) as zf:
            for path in paths:
                zf.write(path, f"{prefix}/{path.relative_to(root).as_posix()}")
        return buffer.getvalue()
