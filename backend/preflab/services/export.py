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
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from datetime import UTC, datetime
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
from preflab.errors import NotFound
from preflab.protocols import Protocol
from preflab.services.context import ServerContext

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
class Table:
    name: str
    description: str
    columns: tuple[tuple[str, str], ...]  # (column, meaning)
    rows: Callable[[Session, Study, Protocol], Iterator[dict[str, Any]]]


# ---------------------------------------------------------------- row sources


def _participants(s: Session, study: Study) -> list[Participant]:
    return list(
        s.scalars(
            select(Participant).where(Participant.study_id == study.id).order_by(Participant.number)
        )
    )


def _trials(s: Session, study: Study) -> dict[str, Trial]:
    rows = s.scalars(
        select(Trial)
        .join(Participant, Trial.participant_id == Participant.id)
        .where(Participant.study_id == study.id)
        .order_by(Participant.number, Trial.position)
    )
    return {t.id: t for t in rows}


def _participant_rows(s: Session, study: Study, protocol: Protocol) -> Iterator[dict[str, Any]]:
    for p in _participants(s, study):
        consent = "agreed" if p.consented_at else "declined" if p.consent_declined_at else ""
        yield {
            "participant_id": p.id,
            "label": p.label,
            "simulated": p.simulated,
            "number": p.number,
            "condition_index": p.condition_index,
            "condition_key": p.condition_key,
            "block_order": ";".join(b["name"] for b in p.condition_order["blocks"]),
            "step": p.step,
            "consent": consent,
            "created_at": p.created_at,
            "consented_at": p.consented_at,
            "consent_declined_at": p.consent_declined_at,
            "instructions_done_at": p.instructions_done_at,
            "completed_at": p.completed_at,
            "completion_code": protocol.completion.code if p.completed_at else None,
            "last_seen_at": p.last_seen_at,
        }


def _trial_rows(s: Session, study: Study, protocol: Protocol) -> Iterator[dict[str, Any]]:
    labels = {p.id: p.label for p in _participants(s, study)}
    for t in _trials(s, study).values():
        yield {
            "trial_id": t.id,
            "participant_id": t.participant_id,
            "participant_label": labels[t.participant_id],
            "position": t.position,
            "block_position": t.block_position,
            "block_name": t.block_name,
            "trial_index": t.trial_index,
            "trial_label": t.label,
            "algorithm": t.algorithm,
            "variant": t.variant,
            "domain": t.domain,
            "seed": t.seed,
            "status": t.status,
            "n_rankings": t.iterations,
            "started_at": t.started_at,
            "finished_at": t.finished_at,
            "finish_reason": t.finish_reason,
            "favorite_trajectory_id": t.favorite_trajectory_id,
            "predicted_best": t.predicted_best if t.status != "pending" else None,
            "belief_mean": t.belief_mean,
            "questionnaire_done_at": t.questionnaire_done_at,
        }


def _query_rows(s: Session, study: Study, protocol: Protocol) -> Iterator[dict[str, Any]]:
    trials = _trials(s, study)
    rows = list(
        s.execute(
            select(Query, Candidate)
            .join(Candidate, Candidate.query_id == Query.id)
            .where(Query.trial_id.in_(list(trials)))
        ).all()
    )
    order = {tid: i for i, tid in enumerate(trials)}
    rows.sort(key=lambda r: (order[r[0].trial_id], r[0].iteration, r[1].position))
    for q, c in rows:
        yield {
            "query_id": q.id,
            "trial_id": q.trial_id,
            "participant_id": trials[q.trial_id].participant_id,
            "iteration": q.iteration,
            "status": q.status,
            "created_at": q.created_at,
            "candidate_id": c.id,
            "display_position": c.position,
            "trajectory_id": c.trajectory_id,
            "features": c.features,
            "query_point": q.points[c.position],
        }


def _ranking_rows(s: Session, study: Study, protocol: Protocol) -> Iterator[dict[str, Any]]:
    trials = _trials(s, study)
    order = {tid: i for i, tid in enumerate(trials)}
    responses = list(s.scalars(select(Ranking).where(Ranking.trial_id.in_(list(trials)))))
    responses.sort(key=lambda r: (order[r.trial_id], r.iteration))
    candidates = {
        c.id: c
        for c in s.scalars(
            select(Candidate).where(Candidate.query_id.in_([r.query_id for r in responses]))
        )
    }
    for r in responses:
        for rank, cid in enumerate(r.ranking, start=1):
            c = candidates[cid]
            yield {
                "response_id": r.id,
                "participant_id": r.participant_id,
                "trial_id": r.trial_id,
                "query_id": r.query_id,
                "iteration": r.iteration,
                "client_event_id": r.client_event_id,
                "received_at": r.received_at,
                "elapsed_ms": r.elapsed_ms,
                "candidate_id": cid,
                "trajectory_id": c.trajectory_id,
                "display_position": c.position,
                "rank": rank,
                "n_candidates": len(r.ranking),
                "plays": r.plays.get(cid, 0),
                "predicted_best_after": r.predicted_best,
                "belief_mean_after": r.belief_mean,
            }


def _event_rows(model: Any, fields: tuple[str, ...]) -> Callable[..., Iterator[dict[str, Any]]]:
    def rows(s: Session, study: Study, protocol: Protocol) -> Iterator[dict[str, Any]]:
        trials = _trials(s, study)
        order = {tid: i for i, tid in enumerate(trials)}
        events = list(s.scalars(select(model).where(model.trial_id.in_(list(trials)))))
        # Insertion order (the id), not the wall clock, which can step backwards.
        events.sort(key=lambda e: (order[e.trial_id], e.id))
        for e in events:
            yield {f: getattr(e, f) for f in fields}

    return rows


_CLIENT_EVENT_FIELDS = (
    "id",
    "participant_id",
    "client_event_id",
    "step",
    "trial_id",
    "query_id",
    "iteration",
    "kind",
    "clip_url",
    "message",
    "created_at",
)


def _client_event_rows(s: Session, study: Study, protocol: Protocol) -> Iterator[dict[str, Any]]:
    # By participant, then insertion order; an event need not belong to a trial,
    # so it is found through its participant, in one query for the whole study.
    events = s.scalars(
        select(ClientEvent)
        .join(Participant, ClientEvent.participant_id == Participant.id)
        .where(Participant.study_id == study.id)
        .order_by(Participant.number, ClientEvent.id)
    )
    for e in events:
        yield {f: getattr(e, f) for f in _CLIENT_EVENT_FIELDS}


def _questionnaire_rows(s: Session, study: Study, protocol: Protocol) -> Iterator[dict[str, Any]]:
    trials = _trials(s, study)
    order = {tid: i for i, tid in enumerate(trials)}
    texts = {
        item.id: item.text
        for item in (protocol.questionnaire.items if protocol.questionnaire else [])
    }
    scale = protocol.questionnaire.scale if protocol.questionnaire else None
    answers = list(
        s.scalars(select(QuestionnaireAnswer).where(QuestionnaireAnswer.trial_id.in_(list(trials))))
    )
    answers.sort(key=lambda a: (order[a.trial_id], a.display_position))
    for a in answers:
        t = trials[a.trial_id]
        yield {
            "participant_id": a.participant_id,
            "trial_id": a.trial_id,
            "block_name": t.block_name,
            "trial_label": t.label,
            "algorithm": t.algorithm,
            "variant": t.variant,
            "item_id": a.item_id,
            "construct": a.construct,
            "item_text": texts.get(a.item_id),
            "display_position": a.display_position,
            "value": a.value,
            "scale_min": scale.min if scale else None,
            "scale_max": scale.max if scale else None,
            "submitted_at": a.submitted_at,
        }


def _block_ranking_rows(s: Session, study: Study, protocol: Protocol) -> Iterator[dict[str, Any]]:
    trials = _trials(s, study)
    answers = list(
        s.scalars(select(BlockRankingAnswer).where(BlockRankingAnswer.trial_id.in_(list(trials))))
    )
    participant_order: dict[int, int] = {}
    for t in trials.values():
        participant_order.setdefault(t.participant_id, len(participant_order))
    answers.sort(key=lambda a: (participant_order[a.participant_id], a.block_position, a.position))
    sizes: dict[tuple[int, int], int] = {}
    for a in answers:
        key = (a.participant_id, a.block_position)
        sizes[key] = sizes.get(key, 0) + 1
    for a in answers:
        t = trials[a.trial_id]
        n = sizes[(a.participant_id, a.block_position)]
        yield {
            "participant_id": a.participant_id,
            "block_position": a.block_position,
            "block_name": a.block_name,
            "trial_id": a.trial_id,
            "trial_label": t.label,
            "algorithm": t.algorithm,
            "variant": t.variant,
            "position": a.position + 1,
            "paper_rank": n - 1 - a.position,
            "submitted_at": a.submitted_at,
        }


_ID = "participant_id"
TABLES: tuple[Table, ...] = (
    Table(
        "participants",
        "One row per participant.",
        (
            (_ID, "Participant id (integer; also in every other table)."),
            ("label", "The researcher's label for the participant (unique in the study)."),
            (
                "simulated",
                "true for participants created by a pilot or load test (`preflab "
                "pilot`), not by a real person; leave them out of analyses.",
            ),
            ("number", "0-based creation order within the study."),
            (
                "condition_index",
                "Index of the counterbalanced condition order (empty when the "
                "protocol draws orders at random).",
            ),
            (
                "condition_key",
                "The condition order: blocks in order, each with its trials as "
                "algorithm:variant in order.",
            ),
            ("block_order", "Block names in the order this participant did them, ';'-separated."),
            (
                "step",
                "Where the participant is: consent, instructions, ranking, questionnaire, "
                "block_ranking or done.",
            ),
            ("consent", "agreed, declined, or empty while undecided."),
            ("created_at", "When the participant was created (UTC)."),
            ("consented_at", "When consent was given (UTC)."),
            ("consent_declined_at", "When consent was declined (UTC)."),
            ("instructions_done_at", "When the instructions were confirmed (UTC)."),
            ("completed_at", "When the last step was finished (UTC)."),
            ("completion_code", "The protocol's completion code, for completed participants."),
            ("last_seen_at", "Time of the participant's latest recorded action (UTC)."),
        ),
        _participant_rows,
    ),
    Table(
        "trials",
        "One row per trial (a block's pairing of one algorithm with one variant), "
        "in each participant's order; planned trials appear with status pending.",
        (
            ("trial_id", "Trial id (opaque string)."),
            (_ID, "Participant id."),
            ("participant_label", "Participant label."),
            ("position", "0-based position of the trial in the participant's whole session."),
            ("block_position", "0-based position of the block in this participant's order."),
            ("block_name", "Block name from the protocol."),
            ("trial_index", "0-based position of the trial within its block."),
            ("trial_label", "How the trial was named to the participant (Trial 1, 2, ...)."),
            (
                "algorithm",
                "Query generator (cmaes-ig, cmaes, infogain, random); never shown to participants.",
            ),
            ("variant", "Task variant (e.g. marker, happy)."),
            ("domain", "Domain (dataset) the trial's items come from."),
            ("seed", "Trial seed: the generator and belief are seeded from it."),
            ("status", "pending (not reached), active, or finished."),
            ("n_rankings", "Rankings received in this trial."),
            ("started_at", "When the trial's first query was made (UTC)."),
            ("finished_at", "When the trial ended (UTC)."),
            ("finish_reason", "participant (pressed finish) or max_iterations."),
            ("favorite_trajectory_id", "The favorite at the end (or now), if any."),
            ("predicted_best", "Item maximising features @ belief mean after the latest ranking."),
            (
                "belief_mean",
                "Posterior mean of the reward weights after the latest ranking (JSON).",
            ),
            ("questionnaire_done_at", "When the trial's questionnaire was answered (UTC)."),
        ),
        _trial_rows,
    ),
    Table(
        "queries",
        "One row per candidate of every query shown (k rows per query).",
        (
            ("query_id", "Query id."),
            ("trial_id", "Trial id."),
            (_ID, "Participant id."),
            ("iteration", "Rankings the trial had received when the query was made (0 = first)."),
            (
                "status",
                "answered, pending (awaiting a ranking) or closed (trial finished "
                "without ranking it).",
            ),
            ("created_at", "When the query was made (UTC)."),
            ("candidate_id", "Candidate id (what the participant's client sends back)."),
            ("display_position", "0-based position of the candidate in the query as shown."),
            ("trajectory_id", "Row of the domain's feature matrix shown as this candidate."),
            ("features", "That row's feature vector (JSON), as shown and told to the optimizer."),
            (
                "query_point",
                "The generator's point for this candidate before projection to the dataset (JSON).",
            ),
        ),
        _query_rows,
    ),
    Table(
        "rankings",
        "One row per candidate of every ranking received (long format).",
        (
            ("response_id", "Ranking response id."),
            (_ID, "Participant id."),
            ("trial_id", "Trial id."),
            ("query_id", "The query ranked."),
            ("iteration", "0-based index of the ranking within its trial."),
            (
                "client_event_id",
                "The client's id for the submission (duplicates are applied once).",
            ),
            ("received_at", "When the server received the ranking (UTC)."),
            ("elapsed_ms", "Time from showing the query to submitting, as the client measured it."),
            ("candidate_id", "Candidate id."),
            ("trajectory_id", "The candidate's item."),
            ("display_position", "0-based position of the candidate as shown."),
            ("rank", "1 = most preferred ... n_candidates = least preferred."),
            ("n_candidates", "Candidates in the query (k)."),
            (
                "plays",
                "Times the participant played this candidate before submitting, as the "
                "client counted.",
            ),
            ("predicted_best_after", "Predicted best item after this ranking."),
            (
                "belief_mean_after",
                "Posterior mean of the reward weights after this ranking (JSON).",
            ),
        ),
        _ranking_rows,
    ),
    Table(
        "plays",
        "One row per clip play logged by the client.",
        (
            ("id", "Play event id."),
            (_ID, "Participant id."),
            ("trial_id", "Trial id."),
            ("query_id", "The query pending when the clip was played."),
            ("iteration", "Rankings the trial had received at the time."),
            ("kind", "candidate, favorite or predicted_best."),
            (
                "candidate_id",
                "The candidate played (kind candidate), else empty or the favorite's.",
            ),
            ("trajectory_id", "The item played."),
            ("created_at", "When the play was logged (UTC)."),
        ),
        _event_rows(
            PlayEvent,
            (
                "id",
                _ID,
                "trial_id",
                "query_id",
                "iteration",
                "kind",
                "candidate_id",
                "trajectory_id",
                "created_at",
            ),
        ),
    ),
    Table(
        "favorites",
        "One row per change of a trial's favorite.",
        (
            ("id", "Favorite event id."),
            (_ID, "Participant id."),
            ("trial_id", "Trial id."),
            ("query_id", "The query the favorite was chosen from."),
            ("iteration", "Rankings the trial had received at the time."),
            ("candidate_id", "The candidate marked as favorite (empty: favorite cleared)."),
            ("trajectory_id", "Its item (empty: favorite cleared)."),
            ("created_at", "When the change was made (UTC)."),
        ),
        _event_rows(
            FavoriteEvent,
            (
                "id",
                _ID,
                "trial_id",
                "query_id",
                "iteration",
                "candidate_id",
                "trajectory_id",
                "created_at",
            ),
        ),
    ),
    Table(
        "predicted_best",
        "One row per 'view predicted best' request.",
        (
            ("id", "View id."),
            (_ID, "Participant id."),
            ("trial_id", "Trial id."),
            ("iteration", "Rankings the trial had received (the belief the prediction used)."),
            ("trajectory_id", "The item shown: argmax of features @ belief mean."),
            ("created_at", "When it was requested (UTC)."),
        ),
        _event_rows(
            PredictedBestView, ("id", _ID, "trial_id", "iteration", "trajectory_id", "created_at")
        ),
    ),
    Table(
        "client_events",
        "One row per event the participant's browser reported (e.g. a clip that failed to load).",
        (
            ("id", "Client event id (server side)."),
            (_ID, "Participant id."),
            ("client_event_id", "The client's id for the event (resends are stored once)."),
            ("step", "The session step at the time (consent, ranking, ...)."),
            ("trial_id", "The current trial, if any."),
            ("query_id", "The pending query, if any."),
            ("iteration", "Rankings the trial had received at the time, if any."),
            ("kind", "clip_error: a clip failed to load in the browser."),
            ("clip_url", "The clip concerned."),
            ("message", "What the browser saw (e.g. the HTTP status)."),
            ("created_at", "When the server stored the event (UTC)."),
        ),
        _client_event_rows,
    ),
    Table(
        "questionnaire",
        "One row per questionnaire item answered (long format).",
        (
            (_ID, "Participant id."),
            ("trial_id", "The trial the answers are about."),
            ("block_name", "Its block."),
            ("trial_label", "How the trial was named to the participant."),
            ("algorithm", "The trial's algorithm."),
            ("variant", "The trial's variant."),
            ("item_id", "Item id from the protocol."),
            ("construct", "The construct the item measures (e.g. BA, EOU)."),
            ("item_text", "The item's text."),
            ("display_position", "0-based position at which the item was shown."),
            ("value", "The answer on the protocol's scale."),
            ("scale_min", "Lowest scale value."),
            ("scale_max", "Highest scale value."),
            ("submitted_at", "When the answers were submitted (UTC)."),
        ),
        _questionnaire_rows,
    ),
    Table(
        "block_rankings",
        "One row per trial in each end-of-block ranking (long format).",
        (
            (_ID, "Participant id."),
            ("block_position", "0-based position of the block in the participant's order."),
            ("block_name", "Block name."),
            ("trial_id", "The trial ranked."),
            ("trial_label", "How the trial was named to the participant."),
            ("algorithm", "The trial's algorithm."),
            ("variant", "The trial's variant."),
            ("position", "1 = most preferred ... n = least preferred, as submitted."),
            ("paper_rank", "The paper's coding: 0 = lowest ranked ... n-1 = highest ranked."),
            ("submitted_at", "When the ranking was submitted (UTC)."),
        ),
        _block_ranking_rows,
    ),
)
TABLE_NAMES = tuple(t.name for t in TABLES)


def _table(name: str) -> Table:
    for t in TABLES:
        if t.name == name:
            return t
    raise NotFound(f"no export table {name!r}; tables: {', '.join(TABLE_NAMES)}")


def _load_study(s: Session, ctx: ServerContext, study_id: int) -> tuple[Study, Protocol]:
    study = s.get(Study, study_id)
    if study is None:
        raise NotFound(f"no study with id {study_id}")
    return study, ctx.protocol_of(study)


def _csv(table: Table, rows: Iterator[dict[str, Any]]) -> str:
    out = io.StringIO()
    writer = csv.writer(out)
    names = [c for c, _ in table.columns]
    writer.writerow(names)
    for row in rows:
        writer.writerow([cell(row[c]) for c in names])
    return out.getvalue()


def export_table(*, ctx: ServerContext, study_id: int, table: str) -> str:
    t = _table(table)
    with ctx.db.read() as s:
        study, protocol = _load_study(s, ctx, study_id)
        return _csv(t, t.rows(s, study, protocol))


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
        lines += [f"| `{c}` | {m} |" for c, m in t.columns]
        lines.append("")
    return "\n".join(lines)


def _protocol_file_name(study: Study) -> str:
    src = Path(study.protocol_source).name
    return src if src.endswith((".yaml", ".yml")) else f"{study.protocol_name}.yaml"


def export_files(*, ctx: ServerContext, study_id: int) -> dict[str, str]:
    """Every file of the export, by name (all tables, the dictionary, protocol, study.json)."""
    with ctx.db.read() as s:
        study, protocol = _load_study(s, ctx, study_id)
        files = {f"{t.name}.csv": _csv(t, t.rows(s, study, protocol)) for t in TABLES}
        files["data_dictionary.md"] = data_dictionary(study, protocol)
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
