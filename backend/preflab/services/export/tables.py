"""The study's tables: participants, trials, queries, rankings and the trial events."""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from typing import Any

from sqlalchemy import select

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
    Trial,
)
from preflab.enums import PlayKind, Step, TrialStatus, values
from preflab.services.export.model import Column, StudyData, Table, attr

# ---------------------------------------------------------------- records


def _query_records(data: StudyData) -> list[tuple[Query, Candidate]]:
    rows: list[tuple[Query, Candidate]] = [
        (q, c)
        for q, c in data.s.execute(
            select(Query, Candidate)
            .join(Candidate, Candidate.query_id == Query.id)
            .where(Query.trial_id.in_(list(data.trials)))
        )
    ]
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
    events = data.s.scalars(
        select(ClientEvent)
        .join(Participant, ClientEvent.participant_id == Participant.id)
        .where(Participant.study_id == data.study.id)
        .order_by(Participant.number, ClientEvent.id)
    )
    return [e for e in events if e.participant_id in data.participant_ids]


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


def _outcome_code(data: StudyData, outcome: str | None) -> str | None:
    return None if outcome is None else data.protocol.completion_page(outcome).code


def _attention(data: StudyData) -> dict[str, int]:
    q = data.protocol.questionnaire
    return {
        i.id: i.attention_check for i in (q.items if q else []) if i.attention_check is not None
    }


def _timing(r: Ranking, key: str) -> float | None:
    value = (r.client_timing or {}).get(key)
    return None if value is None else float(value)


def _span(r: Ranking, start: str, end: str) -> float | None:
    a, b = _timing(r, start), _timing(r, end)
    return None if a is None or b is None else round(b - a, 3)


# ---------------------------------------------------------------- tables

_ID = "participant_id"
_PARTICIPANT_ID = attr(_ID, "Participant id.")
_TRIAL_ID = attr("trial_id", "Trial id.")

STUDY_TABLES: tuple[Table, ...] = (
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
            attr(
                "source",
                "How the participant came: researcher (a link the researcher made), join "
                "(the public study link) or enrol (the researcher API's enrol endpoint).",
            ),
            attr("external_id", "The panel's id of the person (e.g. PROLIFIC_PID), if any."),
            attr("entry_params", "The public link's captured query parameters (JSON)."),
            Column(
                "outcome",
                "How the session ended: completed, declined, screened_out or timed_out; "
                "empty while it goes on. timed_out also for a participant from the public "
                "link idle past the protocol's activity timeout at export time.",
                lambda p, d: d.outcome(p),
            ),
            attr("outcome_at", "When the outcome was recorded (UTC)."),
            attr("outcome_reason", "Why, for screened_out and timed_out."),
            Column(
                "outcome_code",
                "The code shown for that outcome (the protocol's), if any.",
                lambda p, d: _outcome_code(d, d.outcome(p)),
            ),
            attr("preview", "true for a researcher trying the study (exported only when asked)."),
            Column(
                "excluded",
                "true when the researcher excluded the participant from analysis.",
                lambda p, d: p.excluded_at is not None,
            ),
            attr("excluded_at", "When the participant was excluded (UTC)."),
            attr("exclusion_reason", "Why the researcher excluded the participant."),
            Column(
                "quality_flags",
                "Data-quality flags raised for the participant, ';'-separated (see "
                "quality_flags.csv).",
                lambda p, d: ";".join(d.flags_by_participant.get(p.id, [])),
            ),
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
                "Time from showing the query to submitting, as the client measured it: it "
                "includes waiting for clips, and restarts when the page is reloaded (see the "
                "client_* columns for the parts).",
                lambda r, d: r[0].elapsed_ms,
            ),
            Column(
                "query_created_at",
                "Server clock: when the server made the query and first sent it (UTC).",
                lambda r, d: d.query_created.get(r[0].query_id),
            ),
            Column(
                "first_play_at",
                "Server clock: when the first play of one of the query's candidates was logged.",
                lambda r, d: d.first_play.get(r[0].query_id),
            ),
            Column(
                "client_query_shown_ms",
                "Browser clock (performance.now(), ms since that page loaded; comparable only "
                "with the other client_* columns of the row): the query appeared.",
                lambda r, d: _timing(r[0], "query_shown_ms"),
            ),
            Column(
                "client_clips_ready_ms",
                "Browser clock: every candidate's clip could play.",
                lambda r, d: _timing(r[0], "clips_ready_ms"),
            ),
            Column(
                "client_first_play_ms",
                "Browser clock: the first clip played.",
                lambda r, d: _timing(r[0], "first_play_ms"),
            ),
            Column(
                "client_submitted_ms",
                "Browser clock: Submit was pressed.",
                lambda r, d: _timing(r[0], "submitted_ms"),
            ),
            Column(
                "client_clip_wait_ms",
                "client_clips_ready_ms - client_query_shown_ms: waiting for clips.",
                lambda r, d: _span(r[0], "query_shown_ms", "clips_ready_ms"),
            ),
            Column(
                "client_decision_ms",
                "client_submitted_ms - client_clips_ready_ms: watching and ranking, once the "
                "clips could play.",
                lambda r, d: _span(r[0], "clips_ready_ms", "submitted_ms"),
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
                "attention_check",
                "For an attention-check item: the value the item asked for; else empty.",
                lambda r, d: _attention(d).get(r[0].item_id),
            ),
            Column(
                "attention_passed",
                "For an attention-check item: whether the answer was the one asked for.",
                lambda r, d: (
                    r[0].value == _attention(d)[r[0].item_id]
                    if r[0].item_id in _attention(d)
                    else None
                ),
            ),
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
                "rank",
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
