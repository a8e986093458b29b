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
from preflab.export_tables import TABLE_NAMES
from preflab.protocols import Protocol
from preflab.services.context import ServerContext
from preflab.services.export import items
from preflab.services.export.model import StudyData, Table
from preflab.services.export.online import ONLINE_TABLES
from preflab.services.export.tables import STUDY_TABLES
from preflab.services.lookups import study_or_404
from preflab.services.quality import FLAGS

TABLES: tuple[Table, ...] = STUDY_TABLES + ONLINE_TABLES
# The names the API declares (preflab.export_tables) are the tables built here.
if tuple(t.name for t in TABLES) != TABLE_NAMES:
    raise RuntimeError(
        f"preflab.export_tables.TABLE_NAMES {TABLE_NAMES} differs from the tables the export "
        f"builds {tuple(t.name for t in TABLES)}"
    )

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


def _study_data(
    s: Session, ctx: ServerContext, study_id: int, include_preview: bool = False
) -> StudyData:
    study = study_or_404(s, study_id)
    return StudyData(ctx, s, study, ctx.protocol_of(study), include_preview=include_preview)


def _csv(table: Table, data: StudyData) -> str:
    out = io.StringIO()
    writer = csv.writer(out)
    writer.writerow(table.column_names)
    for record in table.records(data):
        writer.writerow([cell(c.value(record, data)) for c in table.columns])
    return out.getvalue()


def _items_csv(data: StudyData, domain_name: str, shown: set[int]) -> str:
    out = io.StringIO()
    writer = csv.writer(out)
    names = [c for c, _ in items.COLUMNS]
    writer.writerow(names)
    for row in items.items_rows(data, domain_name, shown):
        writer.writerow([cell(row[c]) for c in names])
    return out.getvalue()


def export_table(
    *, ctx: ServerContext, study_id: int, table: str, include_preview: bool = False
) -> str:
    t = _table(table)
    with ctx.db.read() as s:
        return _csv(t, _study_data(s, ctx, study_id, include_preview))


def _markdown_text(text: str) -> str:
    """``text`` as literal Markdown: every character with a meaning in Markdown (or HTML)
    escaped, and line breaks made spaces, so a study's name cannot add markup or links."""
    flat = " ".join(text.split())
    return "".join(f"\\{ch}" if ch in "\\`*_{}[]()<>#+-.!|~&" else ch for ch in flat)


def data_dictionary(study: Study, protocol: Protocol) -> str:
    lines = [
        f"# Data dictionary: study {study.id} ({_markdown_text(study.name)})",
        "",
        f"Protocol `{study.protocol_name}` (file `{_protocol_file_name(study)}` in this archive), "
        f"study seed {study.seed}, created {cell(study.created_at)}.",
        "",
        "All tables are UTF-8 CSV with a header row. Times are ISO 8601 in UTC. Lists are "
        "JSON. Text cells that would start with = + - @ (or a tab / carriage return) carry "
        "a leading apostrophe so that spreadsheets do not run them as formulas. "
        "`trajectory_id` is the row of the domain's feature matrix "
        "(`GET /api/v1/domains/{name}`; `items-<domain>.csv` below).",
        "",
        "## Conventions",
        "",
        "One meaning per word, in every table, the API and the participant's screens:",
        "",
        "- **rank**: 1 = most preferred ... n = least preferred (`rankings.rank`, "
        "`block_rankings.rank`). `paper_rank` is the paper's coding of the block ranking: "
        "0 = least preferred ... n-1 = most preferred. On the ranking screen the slots run "
        "from least liked (left) to most liked (right), as in the paper's interface, and are "
        "labelled with these ranks (rank 1, most preferred, is the rightmost slot; the number "
        "keys and the boxes' rank buttons use the same numbers).",
        "- **position** (`position`, `display_position`, `block_position`, `trial_index`): a "
        "0-based place in an order (the session's trials, the candidates as displayed).",
        "- **iteration**: 0-based; the number of rankings the trial had received when "
        "something happened (the first query is iteration 0). Screens count queries from 1 "
        '("Query 1" is iteration 0).',
        "- **Clocks**: `*_at` columns are the server's clock, in UTC. `client_*_ms` columns "
        "are the participant's browser clock (`performance.now()`, milliseconds since that "
        "page loaded): comparable within a row, not with the server's clock.",
        "",
    ]
    for t in TABLES:
        lines += [f"## {t.name}.csv", "", t.description, "", "| column | meaning |", "|---|---|"]
        lines += [f"| `{c.name}` | {c.meaning} |" for c in t.columns]
        lines.append("")
    lines += items.dictionary_section()
    lines += ["## Data-quality flags", "", "| flag | raised when |", "|---|---|"]
    lines += [
        f"| `{name}` | {meaning[0].upper()}{meaning[1:]}. |" for name, meaning in FLAGS.items()
    ]
    lines.append("")
    return "\n".join(lines)


def _protocol_file_name(study: Study) -> str:
    src = Path(study.protocol_source).name
    return src if src.endswith((".yaml", ".yml")) else f"{study.protocol_name}.yaml"


def export_files(
    *, ctx: ServerContext, study_id: int, include_preview: bool = False
) -> dict[str, str]:
    """Every file of the export, by name (all tables, the dictionary, protocol, study.json)."""
    with ctx.db.read() as s:
        data = _study_data(s, ctx, study_id, include_preview)
        study = data.study
        files = {f"{t.name}.csv": _csv(t, data) for t in TABLES}
        for domain_name, shown in sorted(items.shown_items(data).items()):
            files[f"items-{domain_name}.csv"] = _items_csv(data, domain_name, shown)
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


def export_zip(*, ctx: ServerContext, study_id: int, include_preview: bool = False) -> bytes:
    files = export_files(ctx=ctx, study_id=study_id, include_preview=include_preview)
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for name, text in files.items():
            zf.writestr(f"study-{study_id}/{name}", text)
    return buffer.getvalue()


def export_to_dir(
    *, ctx: ServerContext, study_id: int, out: Path, include_preview: bool = False
) -> list[Path]:
    files = export_files(ctx=ctx, study_id=study_id, include_preview=include_preview)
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
