"""Exporting a study: CSV tables, a data dictionary, the protocol, as files or one zip.

Every table is derived from the stored events. Cells are written for
spreadsheets as well as for analysis code: timestamps in ISO 8601 UTC, lists
as JSON, and any text cell that a spreadsheet would run as a formula (it
starts with = + - @, a tab or a carriage return) is prefixed with an
apostrophe. Numbers are written as numbers (a negative number is data, not a
formula).
"""

from __future__ import annotations

import csv
import io
import json
import zipfile
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from sqlalchemy.orm import Session

from preflab import __version__
from preflab.db.models import (
    Study,
)
from preflab.errors import NotFound
from preflab.protocols import Protocol
from preflab.services.context import ServerContext
from preflab.services.export.model import StudyData, Table
from preflab.services.export.online import ONLINE_TABLES
from preflab.services.export.tables import STUDY_TABLES
from preflab.services.lookups import study_or_404
from preflab.services.quality import FLAGS

TABLES: tuple[Table, ...] = STUDY_TABLES + ONLINE_TABLES
TABLE_NAMES = tuple(t.name for t in TABLES)

_FORMULA_START = ("=", "+", "-", "@", "\t", "\r")


def neutralise(text: str) -> str:
    """Keep spreadsheet programs from evaluating a text cell as a formula."""
    return "'" + text if text.startswith(_FORMULA_START) else text


def cell(value: Any) -> Any:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float):
        return repr(value) if isinstance(value, float) else value
    if isinstance(value, datetime):
        return value.astimezone(UTC).isoformat(timespec="milliseconds").replace("+00:00", "Z")
    if isinstance(value, list | dict):
        return neutralise(json.dumps(value, separators=(",", ":")))
    return neutralise(str(value))


def _table(name: str) -> Table:
    for t in TABLES:
        if t.name == name:
            return t
    raise NotFound(f"no export table {name!r}; tables: {', '.join(TABLE_NAMES)}")


def _study_data(s: Session, ctx: ServerContext, study_id: int) -> StudyData:
    study = study_or_404(s, study_id)
    return StudyData(ctx, s, study, ctx.protocol_of(study))


def _csv(table: Table, data: StudyData) -> str:
    out = io.StringIO()
    writer = csv.writer(out)
    writer.writerow(table.column_names)
    for record in table.records(data):
        writer.writerow([cell(c.value(record, data)) for c in table.columns])
    return out.getvalue()


def export_table(*, ctx: ServerContext, study_id: int, table: str) -> str:
    t = _table(table)
    with ctx.db.read() as s:
        return _csv(t, _study_data(s, ctx, study_id))


def data_dictionary(study: Study, protocol: Protocol) -> str:
    lines = [
        f"# Data dictionary: study {study.id} ({study.name})",
        "",
        f"Protocol `{study.protocol_name}` (file `{_protocol_file_name(study)}` in this archive), "
        f"study seed {study.seed}, created {cell(study.created_at)}.",
        "",
        "All tables are UTF-8 CSV with a header row. Times are ISO 8601 in UTC. Lists are "
        "JSON. Text cells that would start with = + - @ (or a tab / carriage return) carry "
        "a leading apostrophe so that spreadsheets do not run them as formulas. "
        "`trajectory_id` is the row of the domain's feature matrix "
        "(`GET /api/v1/domains/{name}`).",
        "",
    ]
    for t in TABLES:
        lines += [f"## {t.name}.csv", "", t.description, "", "| column | meaning |", "|---|---|"]
        lines += [f"| `{c.name}` | {c.meaning} |" for c in t.columns]
        lines.append("")
    lines += ["## Data-quality flags", "", "| flag | raised when |", "|---|---|"]
    lines += [
        f"| `{name}` | {meaning[0].upper()}{meaning[1:]}. |" for name, meaning in FLAGS.items()
    ]
    lines.append("")
    return "\n".join(lines)


def _protocol_file_name(study: Study) -> str:
    src = Path(study.protocol_source).name
    return src if src.endswith((".yaml", ".yml")) else f"{study.protocol_name}.yaml"


def export_files(*, ctx: ServerContext, study_id: int) -> dict[str, str]:
    """Every file of the export, by name (all tables, the dictionary, protocol, study.json)."""
    with ctx.db.read() as s:
        data = _study_data(s, ctx, study_id)
        study = data.study
        files = {f"{t.name}.csv": _csv(t, data) for t in TABLES}
        files["data_dictionary.md"] = data_dictionary(study, data.protocol)
        files[_protocol_file_name(study)] = study.protocol_yaml
        files["study.json"] = json.dumps(
            {
                "id": study.id,
                "name": study.name,
                "protocol_name": study.protocol_name,
                "protocol_source": study.protocol_source,
                "seed": study.seed,
                "created_at": cell(study.created_at),
                "domains": study.domains,
                "exported_at": cell(datetime.now(UTC)),
                "preflab_version": __version__,
            },
            indent=2,
        )
        return files


def export_zip(*, ctx: ServerContext, study_id: int) -> bytes:
    files = export_files(ctx=ctx, study_id=study_id)
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for name, text in files.items():
            zf.writestr(f"study-{study_id}/{name}", text)
    return buffer.getvalue()


def export_to_dir(*, ctx: ServerContext, study_id: int, out: Path) -> list[Path]:
    files = export_files(ctx=ctx, study_id=study_id)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for name, text in files.items():
        path = out / name
        path.write_text(text, encoding="utf-8", newline="")
        written.append(path)
    return written


__all__ = [
    "TABLES",
    "TABLE_NAMES",
    "cell",
    "data_dictionary",
    "export_files",
    "export_table",
    "export_to_dir",
    "export_zip",
    "neutralise",
]
