"""A study's export, read back for analysis: from a folder, a zip, or the export service.

The analysis reads only what ``preflab export`` writes (the CSV tables,
``study.json`` and the protocol file), so an export made on another machine,
or years later, gives the same analysis as the live database.
"""

from __future__ import annotations

import csv
import io
import json
import zipfile
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from preflab.errors import InvalidExport, ProtocolError
from preflab.protocols import Protocol, parse_protocol

# The tables the analysis needs; the others (plays, favorites, ...) are optional.
REQUIRED_TABLES = ("participants", "trials", "questionnaire", "block_rankings")
OPTIONAL_TABLES = ("rankings", "queries", "quality_flags")
_MAX_ZIP_BYTES = 2 * 1024**3  # a zip that unpacks beyond this is refused


@dataclass(frozen=True)
class Participant:
    id: int
    label: str
    simulated: bool
    step: str
    consent: str  # agreed, declined, or "" while undecided
    completed: bool
    flags: frozenset[str] = frozenset()
    preview: bool = False  # a researcher trying the study (in an export only when asked)
    exclusion: str | None = None  # the researcher's reason, when excluded on the dashboard


@dataclass(frozen=True)
class TrialRecord:
    id: str
    participant_id: int
    block_name: str
    block_position: int
    algorithm: str
    variant: str
    domain: str
    status: str
    n_rankings: int
    belief_mean: list[float] | None


@dataclass
class StudyExport:
    """The tables of one study's export, parsed, with the protocol stored with the study."""

    study: dict[str, Any]
    protocol: Protocol
    participants: list[Participant]
    trials: dict[str, TrialRecord]
    # trial id -> item id -> answer, as stored (before reverse-keyed recoding)
    answers: dict[str, dict[str, float]]
    # (participant id, block name) -> algorithm -> paper rank (0 = lowest)
    block_ranks: dict[tuple[int, str], dict[str, float]]
    # (trial id, iteration) -> belief mean after that ranking
    beliefs: dict[tuple[str, int], list[float]] = field(default_factory=dict)
    # (trial id, iteration) -> feature vectors of the query shown
    queries: dict[tuple[str, int], list[list[float]]] = field(default_factory=dict)

    # ------------------------------------------------------------ construction

    @classmethod
    def from_files(cls, files: dict[str, str], *, source: str = "export") -> StudyExport:
        """From the export's files by name (``export_files`` of the export service)."""
        missing = [f"{t}.csv" for t in REQUIRED_TABLES if f"{t}.csv" not in files]
        if "study.json" not in files:
            missing.append("study.json")
        if missing:
            raise InvalidExport(
                f"{source} is not a complete PrefLab export: missing {', '.join(missing)}"
            )
        try:
            study = json.loads(files["study.json"])
        except json.JSONDecodeError as exc:
            raise InvalidExport(f"{source}: study.json is not valid JSON ({exc})") from None
        if not isinstance(study, dict):
            raise InvalidExport(f"{source}: study.json must hold an object")
        protocol = _protocol(files, study, source)
        tables = {
            name: _rows(files[f"{name}.csv"], f"{source}/{name}.csv")
            for name in (*REQUIRED_TABLES, *OPTIONAL_TABLES)
            if f"{name}.csv" in files
        }
        try:
            return cls._parse(study, protocol, tables)
        except (KeyError, ValueError) as exc:
            raise InvalidExport(
                f"{source}: a table does not have the export's columns ({exc})"
            ) from None

    @classmethod
    def from_path(cls, path: Path) -> StudyExport:
        """From an export folder (``preflab export --out DIR``) or zip (``--zip``)."""
        if path.is_dir():
            files = {
                p.name: p.read_text(encoding="utf-8")
                for p in sorted(path.iterdir())
                if p.is_file() and p.suffix in {".csv", ".json", ".yaml", ".yml"}
            }
            return cls.from_files(files, source=str(path))
        if path.is_file() and zipfile.is_zipfile(path):
            return cls.from_files(_zip_files(path), source=str(path))
        if path.exists():
            raise InvalidExport(f"{path} is neither an export folder nor a zip file")
        raise InvalidExport(f"{path} does not exist")

    @classmethod
    def _parse(
        cls, study: dict[str, Any], protocol: Protocol, tables: dict[str, list[dict[str, str]]]
    ) -> StudyExport:
        flags = _flags(tables)
        participants = [
            Participant(
                id=int(r["participant_id"]),
                label=r["label"],
                simulated=r["simulated"] == "true",
                step=r["step"],
                consent=r["consent"],
                completed=r["completed_at"] != "",
                flags=frozenset(flags.get(int(r["participant_id"]), ())),
                preview=r.get("preview") == "true",
                exclusion=(r.get("exclusion_reason") or "(no reason given)")
                if r.get("excluded") == "true"
                else None,
            )
            for r in tables["participants"]
        ]
        trials = {
            r["trial_id"]: TrialRecord(
                id=r["trial_id"],
                participant_id=int(r["participant_id"]),
                block_name=r["block_name"],
                block_position=int(r["block_position"]),
                algorithm=r["algorithm"],
                variant=r["variant"],
                domain=r["domain"],
                status=r["status"],
                n_rankings=int(r["n_rankings"] or 0),
                belief_mean=json.loads(r["belief_mean"]) if r["belief_mean"] else None,
            )
            for r in tables["trials"]
        }
        answers: dict[str, dict[str, float]] = defaultdict(dict)
        for r in tables["questionnaire"]:
            answers[r["trial_id"]][r["item_id"]] = float(r["value"])
        block_ranks: dict[tuple[int, str], dict[str, float]] = defaultdict(dict)
        for r in tables["block_rankings"]:
            block_ranks[(int(r["participant_id"]), r["block_name"])][r["algorithm"]] = float(
                r["paper_rank"]
            )
        beliefs = {
            (r["trial_id"], int(r["iteration"])): json.loads(r["belief_mean_after"])
            for r in tables.get("rankings", [])
            if r["belief_mean_after"]
        }
        queries: dict[tuple[str, int], list[list[float]]] = defaultdict(list)
        for r in tables.get("queries", []):
            queries[(r["trial_id"], int(r["iteration"]))].append(json.loads(r["features"]))
        return cls(
            study=study,
            protocol=protocol,
            participants=participants,
            trials=trials,
            answers=dict(answers),
            block_ranks=dict(block_ranks),
            beliefs=beliefs,
            queries=dict(queries),
        )


def _rows(text: str, source: str) -> list[dict[str, str]]:
    reader = csv.DictReader(io.StringIO(text))
    if reader.fieldnames is None:
        raise InvalidExport(f"{source} is empty (no header row)")
    return list(reader)


def _protocol(files: dict[str, str], study: dict[str, Any], source: str) -> Protocol:
    candidates = sorted(n for n in files if n.endswith((".yaml", ".yml")))
    if not candidates:
        raise InvalidExport(f"{source} holds no protocol file (*.yaml)")
    wanted = {
        Path(str(study.get("protocol_source", ""))).name,
        f"{study.get('protocol_name')}.yaml",
    }
    name = next((n for n in candidates if n in wanted), candidates[0])
    try:
        return parse_protocol(files[name], source=f"{source}/{name}")
    except ProtocolError as exc:
        raise InvalidExport(f"the export's protocol does not validate: {exc.message}") from None


def _flags(tables: dict[str, list[dict[str, str]]]) -> dict[int, set[str]]:
    """Data-quality flags per participant, when the export has them.

    Read from a ``quality_flags.csv`` table (columns ``participant_id`` and
    ``flag``) or a ``quality_flags`` column of participants.csv (a JSON list or
    ``;``-separated names).
    """
    out: dict[int, set[str]] = defaultdict(set)
    for r in tables.get("quality_flags", []):
        if r.get("flag"):
            out[int(r["participant_id"])].add(r["flag"])
    for r in tables["participants"]:
        raw = (r.get("quality_flags") or "").strip()
        if not raw:
            continue
        names = json.loads(raw) if raw.startswith("[") else raw.split(";")
        out[int(r["participant_id"])].update(str(n).strip() for n in names if str(n).strip())
    return out


def _zip_files(path: Path) -> dict[str, str]:
    with zipfile.ZipFile(path) as zf:
        infos = [i for i in zf.infolist() if not i.is_dir()]
        if sum(i.file_size for i in infos) > _MAX_ZIP_BYTES:
            raise InvalidExport(f"{path} unpacks to more than 2 GiB; unpack it and pass the folder")
        files = {}
        for info in infos:
            name = Path(info.filename).name
            if Path(name).suffix in {".csv", ".json", ".yaml", ".yml"}:
                files[name] = zf.read(info).decode("utf-8")
        return files
