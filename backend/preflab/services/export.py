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
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from datetime import UTC, datetime
from functools import cached_property
from operator import attrgetter
from pathlib import Path
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from preflab import __version__
from preflab.db.models import (
    BlockRankingAnswer,
    Candidate,
    ClientEvent,
    FavoriteEvent,
    Participant,
    PlayEvent,
    PredictedBestView,
    Query,
    QuestionnaireAnswer,
    Ranking,
    Study,
    Trial,
)
from preflab.enums import PlayKind, Step, TrialStatus, values
from preflab.errors import NotFound
from preflab.protocols import Protocol
from preflab.services.context import ServerContext
from preflab.services.lookups import participants_of, study_or_404, trials_of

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


@dataclass(frozen=True)
class Column:
    """One export column: its name, its meaning (for the data dictionary) and its value."""

    name: str
    meaning: str
    value: Callable[[Any, StudyData], Any]  # (the table's record, the study's data) -> cell


def attr(name: str, meaning: str) -> Column:
    """A column holding the record's attribute of the same name."""
    get = attrgetter(name)
    return Column(name, meaning, lambda record, data: get(record))


@dataclass(frozen=True)
class Table:
    """An export table: where its records come from and, once, its columns."""

    name: str
    description: str
    records: Callable[[StudyData], Iterable[Any]]
    columns: tuple[Column, ...]

    @property
    def column_names(self) -> list[str]:
        return [c.name for c in self.columns]


class StudyData:
    """What one export reads of a study, each part read once and shared by every table."""

    def __init__(self, s: Session, study: Study, protocol: Protocol) -> None:
        self.s, self.study, self.protocol = s, study, protocol

    @cached_property
    def participants(self) -> list[Participant]:
        return participants_of(self.s, self.study.id)

    @cached_property
    def labels(self) -> dict[int, str]:
        return {p.id: p.label for p in self.participants}

    @cached_property
    def trials(self) -> dict[str, Trial]:
        """The study's trials by id, by participant then each participant's order."""
        return {t.id: t for t in trials_of(self.s, self.study.id)}

    @cached_property
    def trial_order(self) -> dict[str, int]:
        return {tid: i for i, tid in enumerate(self.trials)}

    def of_trials(self, model: Any) -> list[Any]:
        """The rows of ``model`` (which has a ``trial_id``) that belong to the study's trials."""
        return list(self.s.scalars(select(model).where(model.trial_id.in_(list(self.trials)))))


# ---------------------------------------------------------------- records


def _query_records(data: StudyData) -> list[tuple[Query, Candidate]]:
    rows = list(
        data.s.execute(
            select(Query, Candidate)
            .join(Candidate, Candidate.query_id == Query.id)
            .where(Query.trial_id.in_(list(data.trials)))
        ).tuples()
    )
    rows.sort(key=lambda r: (data.trial_order[r[0].trial_id], r[0].iteration, r[1].position))
    return rows


def _ranking_records(data: StudyData) -> Iterator[tuple[Ranking, int, Candidate]]:
    """(response, rank from 1, candidate) for every candidate of every ranking."""
    responses = data.of_trials(Ranking)
    responses.sort(key=lambda r: (data.trial_order[r.trial_id], r.iteration))
    candidates = {
        c.id: c
        for c in data.s.scalars(
            select(Candidate).where(Candidate.query_id.in_([r.query_id for r in responses]))
        )
    }
    for r in responses:
        for rank, cid in enumerate(r.ranking, start=1):
            yield r, rank, candidates[cid]


def _event_records(model: Any) -> Callable[[StudyData], list[Any]]:
    def records(data: StudyData) -> list[Any]:
        events = data.of_trials(model)
        # Insertion order (the id), not the wall clock, which can step backwards.
        events.sort(key=lambda e: (data.trial_order[e.trial_id], e.id))
        return events

    return records


def _client_event_records(data: StudyData) -> Iterable[ClientEvent]:
    # By participant, then insertion order; an event need not belong to a trial,
    # so it is found through its participant, in one query for the whole study.
    return data.s.scalars(
        select(ClientEvent)
        .join(Participant, ClientEvent.participant_id == Participant.id)
        .where(Participant.study_id == data.study.id)
        .order_by(Participant.number, ClientEvent.id)
    )


def _questionnaire_records(data: StudyData) -> list[tuple[QuestionnaireAnswer, Trial]]:
    answers = data.of_trials(QuestionnaireAnswer)
    answers.sort(key=lambda a: (data.trial_order[a.trial_id], a.display_position))
    return [(a, data.trials[a.trial_id]) for a in answers]


def _block_ranking_records(data: StudyData) -> list[tuple[BlockRankingAnswer, Trial, int]]:
    """(answer, its trial, the number of trials ranked in that block ranking)."""
    answers = data.of_trials(BlockRankingAnswer)
    participant_order: dict[int, int] = {}
    for t in data.trials.values():
        participant_order.setdefault(t.participant_id, len(participant_order))
    answers.sort(key=lambda a: (participant_order[a.participant_id], a.block_position, a.position))
    sizes: dict[tuple[int, int], int] = {}
    for a in answers:
        key = (a.participant_id, a.block_position)
        sizes[key] = sizes.get(key, 0) + 1
    return [
        (a, data.trials[a.trial_id], sizes[(a.participant_id, a.block_position)]) for a in answers
    ]


def _consent(p: Participant) -> str:
    return "agreed" if p.consented_at else "declined" if p.consent_declined_at else ""


def _scale(data: StudyData) -> Any:
    return data.protocol.questionnaire.scale if data.protocol.questionnaire else None


def _item_texts(data: StudyData) -> dict[str, str]:
    q = data.protocol.questionnaire
    return {item.id: item.text for item in (q.items if q else [])}


# ---------------------------------------------------------------- tables

_ID = "participant_id"
_PARTICIPANT_ID = attr(_ID, "Participant id.")
_TRIAL_ID = attr("trial_id", "Trial id.")

TABLES: tuple[Table, ...] = (
    Table(
        "participants",
        "One row per participant.",
        lambda data: data.participants,
        (
            Column(_ID, "Participant id (integer; also in every other table).", lambda p, d: p.id),
            attr("label", "The researcher's label for the participant (unique in the study)."),
            attr(
                "simulated",
                "true for participants created by a pilot or load test (`preflab "
                "pilot`), not by a real person; leave them out of analyses.",
            ),
            attr("number", "0-based creation order within the study."),
            attr(
                "condition_index",
                "Index of the counterbalanced condition order (empty when the "
                "protocol draws orders at random).",
            ),
            attr(
                "condition_key",
                "The condition order: blocks in order, each with its trials as "
                "algorithm:variant in order.",
            ),
            Column(
                "block_order",
                "Block names in the order this participant did them, ';'-separated.",
                lambda p, d: ";".join(b["name"] for b in p.condition_order["blocks"]),
            ),
            attr(
                "step",
                "Where the participant is: " + ", ".join(values(Step)[:-1]) + " or done.",
            ),
            Column(
                "consent", "agreed, declined, or empty while undecided.", lambda p, d: _consent(p)
            ),
            attr("created_at", "When the participant was created (UTC)."),
            attr("consented_at", "When consent was given (UTC)."),
            attr("consent_declined_at", "When consent was declined (UTC)."),
            attr("instructions_done_at", "When the instructions were confirmed (UTC)."),
            attr("completed_at", "When the last step was finished (UTC)."),
            Column(
                "completion_code",
                "The protocol's completion code, for completed participants.",
                lambda p, d: d.protocol.completion.code if p.completed_at else None,
            ),
            attr("last_seen_at", "Time of the participant's latest recorded action (UTC)."),
        ),
    ),
    Table(
        "trials",
        "One row per trial (a block's pairing of one algorithm with one variant), "
        "in each participant's order; planned trials appear with status pending.",
        lambda data: data.trials.values(),
        (
            Column("trial_id", "Trial id (opaque string).", lambda t, d: t.id),
            _PARTICIPANT_ID,
            Column(
                "participant_label", "Participant label.", lambda t, d: d.labels[t.participant_id]
            ),
            attr("position", "0-based position of the trial in the participant's whole session."),
            attr("block_position", "0-based position of the block in this participant's order."),
            attr("block_name", "Block name from the protocol."),
            attr("trial_index", "0-based position of the trial within its block."),
            Column(
                "trial_label",
                "How the trial was named to the participant (Trial 1, 2, ...).",
                lambda t, d: t.label,
            ),
            attr(
                "algorithm",
                "Query generator (cmaes-ig, cmaes, infogain, random); never shown to participants.",
            ),
            attr("variant", "Task variant (e.g. marker, happy)."),
            attr("domain", "Domain (dataset) the trial's items come from."),
            attr("seed", "Trial seed: the generator and belief are seeded from it."),
            attr("status", "pending (not reached), active, or finished."),
            Column("n_rankings", "Rankings received in this trial.", lambda t, d: t.iterations),
            attr("started_at", "When the trial's first query was made (UTC)."),
            attr("finished_at", "When the trial ended (UTC)."),
            attr("finish_reason", "participant (pressed finish) or max_iterations."),
            attr("favorite_trajectory_id", "The favorite at the end (or now), if any."),
            Column(
                "predicted_best",
                "Item maximising features @ belief mean after the latest ranking.",
                lambda t, d: t.predicted_best if t.status != TrialStatus.pending else None,
            ),
            attr(
                "belief_mean",
                "Posterior mean of the reward weights after the latest ranking (JSON).",
            ),
            attr("questionnaire_done_at", "When the trial's questionnaire was answered (UTC)."),
        ),
    ),
    Table(
        "queries",
        "One row per candidate of every query shown (k rows per query).",
        _query_records,
        (
            Column("query_id", "Query id.", lambda r, d: r[0].id),
            Column("trial_id", "Trial id.", lambda r, d: r[0].trial_id),
            Column(_ID, "Participant id.", lambda r, d: d.trials[r[0].trial_id].participant_id),
            Column(
                "iteration",
                "Rankings the trial had received when the query was made (0 = first).",
                lambda r, d: r[0].iteration,
            ),
            Column(
                "status",
                "answered, pending (awaiting a ranking) or closed (trial finished "
                "without ranking it).",
                lambda r, d: r[0].status,
            ),
            Column("created_at", "When the query was made (UTC).", lambda r, d: r[0].created_at),
            Column(
                "candidate_id",
                "Candidate id (what the participant's client sends back).",
                lambda r, d: r[1].id,
            ),
            Column(
                "display_position",
                "0-based position of the candidate in the query as shown.",
                lambda r, d: r[1].position,
            ),
            Column(
                "trajectory_id",
                "Row of the domain's feature matrix shown as this candidate.",
                lambda r, d: r[1].trajectory_id,
            ),
            Column(
                "features",
                "That row's feature vector (JSON), as shown and told to the optimizer.",
                lambda r, d: r[1].features,
            ),
            Column(
                "query_point",
                "The generator's point for this candidate before projection to the dataset (JSON).",
                lambda r, d: r[0].points[r[1].position],
            ),
        ),
    ),
    Table(
        "rankings",
        "One row per candidate of every ranking received (long format).",
        _ranking_records,
        (
            Column("response_id", "Ranking response id.", lambda r, d: r[0].id),
            Column(_ID, "Participant id.", lambda r, d: r[0].participant_id),
            Column("trial_id", "Trial id.", lambda r, d: r[0].trial_id),
            Column("query_id", "The query ranked.", lambda r, d: r[0].query_id),
            Column(
                "iteration",
                "0-based index of the ranking within its trial.",
                lambda r, d: r[0].iteration,
            ),
            Column(
                "client_event_id",
                "The client's id for the submission (duplicates are applied once).",
                lambda r, d: r[0].client_event_id,
            ),
            Column(
                "received_at",
                "When the server received the ranking (UTC).",
                lambda r, d: r[0].received_at,
            ),
            Column(
                "elapsed_ms",
                "Time from showing the query to submitting, as the client measured it.",
                lambda r, d: r[0].elapsed_ms,
            ),
            Column("candidate_id", "Candidate id.", lambda r, d: r[2].id),
            Column("trajectory_id", "The candidate's item.", lambda r, d: r[2].trajectory_id),
            Column(
                "display_position",
                "0-based position of the candidate as shown.",
                lambda r, d: r[2].position,
            ),
            Column(
                "rank", "1 = most preferred ... n_candidates = least preferred.", lambda r, d: r[1]
            ),
            Column("n_candidates", "Candidates in the query (k).", lambda r, d: len(r[0].ranking)),
            Column(
                "plays",
                "Times the participant played this candidate before submitting, as the "
                "client counted.",
                lambda r, d: r[0].plays.get(r[2].id, 0),
            ),
            Column(
                "predicted_best_after",
                "Predicted best item after this ranking.",
                lambda r, d: r[0].predicted_best,
            ),
            Column(
                "belief_mean_after",
                "Posterior mean of the reward weights after this ranking (JSON).",
                lambda r, d: r[0].belief_mean,
            ),
        ),
    ),
    Table(
        "plays",
        "One row per clip play logged by the client.",
        _event_records(PlayEvent),
        (
            attr("id", "Play event id."),
            _PARTICIPANT_ID,
            _TRIAL_ID,
            attr("query_id", "The query pending when the clip was played."),
            attr("iteration", "Rankings the trial had received at the time."),
            attr("kind", ", ".join(values(PlayKind)[:-1]) + f" or {values(PlayKind)[-1]}."),
            attr(
                "candidate_id",
                "The candidate played (kind candidate), else empty or the favorite's.",
            ),
            attr("trajectory_id", "The item played."),
            attr("created_at", "When the play was logged (UTC)."),
        ),
    ),
    Table(
        "favorites",
        "One row per change of a trial's favorite.",
        _event_records(FavoriteEvent),
        (
            attr("id", "Favorite event id."),
            _PARTICIPANT_ID,
            _TRIAL_ID,
            attr("query_id", "The query the favorite was chosen from."),
            attr("iteration", "Rankings the trial had received at the time."),
            attr("candidate_id", "The candidate marked as favorite (empty: favorite cleared)."),
            attr("trajectory_id", "Its item (empty: favorite cleared)."),
            attr("created_at", "When the change was made (UTC)."),
        ),
    ),
    Table(
        "predicted_best",
        "One row per 'view predicted best' request.",
        _event_records(PredictedBestView),
        (
            attr("id", "View id."),
            _PARTICIPANT_ID,
            _TRIAL_ID,
            attr("iteration", "Rankings the trial had received (the belief the prediction used)."),
            attr("trajectory_id", "The item shown: argmax of features @ belief mean."),
            attr("created_at", "When it was requested (UTC)."),
        ),
    ),
    Table(
        "client_events",
        "One row per event the participant's browser reported (e.g. a clip that failed to load).",
        _client_event_records,
        (
            attr("id", "Client event id (server side)."),
            _PARTICIPANT_ID,
            attr("client_event_id", "The client's id for the event (resends are stored once)."),
            attr("step", "The session step at the time (consent, ranking, ...)."),
            attr("trial_id", "The current trial, if any."),
            attr("query_id", "The pending query, if any."),
            attr("iteration", "Rankings the trial had received at the time, if any."),
            attr("kind", "clip_error: a clip failed to load in the browser."),
            attr("clip_url", "The clip concerned."),
            attr("message", "What the browser saw (e.g. the HTTP status)."),
            attr("created_at", "When the server stored the event (UTC)."),
        ),
    ),
    Table(
        "questionnaire",
        "One row per questionnaire item answered (long format).",
        _questionnaire_records,
        (
            Column(_ID, "Participant id.", lambda r, d: r[0].participant_id),
            Column("trial_id", "The trial the answers are about.", lambda r, d: r[0].trial_id),
            Column("block_name", "Its block.", lambda r, d: r[1].block_name),
            Column(
                "trial_label",
                "How the trial was named to the participant.",
                lambda r, d: r[1].label,
            ),
            Column("algorithm", "The trial's algorithm.", lambda r, d: r[1].algorithm),
            Column("variant", "The trial's variant.", lambda r, d: r[1].variant),
            Column("item_id", "Item id from the protocol.", lambda r, d: r[0].item_id),
            Column(
                "construct",
                "The construct the item measures (e.g. BA, EOU).",
                lambda r, d: r[0].construct,
            ),
            Column("item_text", "The item's text.", lambda r, d: _item_texts(d).get(r[0].item_id)),
            Column(
                "display_position",
                "0-based position at which the item was shown.",
                lambda r, d: r[0].display_position,
            ),
            Column("value", "The answer on the protocol's scale.", lambda r, d: r[0].value),
            Column(
                "scale_min",
                "Lowest scale value.",
                lambda r, d: _scale(d).min if _scale(d) else None,
            ),
            Column(
                "scale_max",
                "Highest scale value.",
                lambda r, d: _scale(d).max if _scale(d) else None,
            ),
            Column(
                "submitted_at",
                "When the answers were submitted (UTC).",
                lambda r, d: r[0].submitted_at,
            ),
        ),
    ),
    Table(
        "block_rankings",
        "One row per trial in each end-of-block ranking (long format).",
        _block_ranking_records,
        (
            Column(_ID, "Participant id.", lambda r, d: r[0].participant_id),
            Column(
                "block_position",
                "0-based position of the block in the participant's order.",
                lambda r, d: r[0].block_position,
            ),
            Column("block_name", "Block name.", lambda r, d: r[0].block_name),
            Column("trial_id", "The trial ranked.", lambda r, d: r[0].trial_id),
            Column(
                "trial_label",
                "How the trial was named to the participant.",
                lambda r, d: r[1].label,
            ),
            Column("algorithm", "The trial's algorithm.", lambda r, d: r[1].algorithm),
            Column("variant", "The trial's variant.", lambda r, d: r[1].variant),
            Column(
                "position",
                "1 = most preferred ... n = least preferred, as submitted.",
                lambda r, d: r[0].position + 1,
            ),
            Column(
                "paper_rank",
                "The paper's coding: 0 = lowest ranked ... n-1 = highest ranked.",
                lambda r, d: r[2] - 1 - r[0].position,
            ),
            Column(
                "submitted_at",
                "When the ranking was submitted (UTC).",
                lambda r, d: r[0].submitted_at,
            ),
        ),
    ),
)
TABLE_NAMES = tuple(t.name for t in TABLES)


def _table(name: str) -> Table:
    for t in TABLES:
        if t.name == name:
            return t
    raise NotFound(f"no export table {name!r}; tables: {', '.join(TABLE_NAMES)}")


def _study_data(s: Session, ctx: ServerContext, study_id: int) -> StudyData:
    study = study_or_404(s, study_id)
    return StudyData(s, study, ctx.protocol_of(study))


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
        "(`GET /api/v1/domains/{name}`).",
        "",
    ]
    for t in TABLES:
        lines += [f"## {t.name}.csv", "", t.description, "", "| column | meaning |", "|---|---|"]
        lines += [f"| `{c.name}` | {c.meaning} |" for c in t.columns]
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
