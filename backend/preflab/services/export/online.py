"""The tables of online studies: viewing records, the checks, the survey, quality flags."""

from __future__ import annotations

from sqlalchemy import select

from preflab.db.models import (
    Arrival,
    ComprehensionAttempt,
    DeviceCheckResult,
    SurveyAnswer,
    ViewEvent,
    Withdrawal,
)
from preflab.enums import PlayKind, ViewEventKind, values
from preflab.services.export.model import Column, StudyData, Table, attr
from preflab.services.quality import FLAGS

_PARTICIPANT_ID = attr("participant_id", "Participant id.")
_TRIAL_ID = attr("trial_id", "Trial id.")
_ID = "participant_id"


ONLINE_TABLES: tuple[Table, ...] = (
    Table(
        "arrivals",
        "One row per visit to the public study link that enrolled a participant, resumed one "
        "with a panel attempt id not seen before, or was refused as a conflict.",
        lambda data: data.of_participants(Arrival),
        (
            attr("id", "Arrival id; a conflict's reference is C followed by it."),
            _PARTICIPANT_ID,
            attr(
                "outcome",
                "enrolled (a new participant), resumed (the same browser, or an attempt id on "
                "record, with a new attempt id) or conflict (this participant's panel id from "
                "another browser and another attempt: refused, shown nothing of theirs).",
            ),
            attr(
                "attempt_id",
                "The panel's attempt id of the visit (the protocol's entry.attempt_id, e.g. "
                "Prolific's SESSION_ID), if any.",
            ),
            attr("entry_params", "The visit's captured query parameters (JSON)."),
            attr("created_at", "When the visit arrived (UTC)."),
        ),
    ),
    Table(
        "views",
        "One row per event of the clip player (play, pause, seek, ended).",
        lambda data: data.of_trials_in_order(ViewEvent),
        (
            attr("id", "View event id."),
            _PARTICIPANT_ID,
            _TRIAL_ID,
            attr("query_id", "The query pending at the time."),
            attr("iteration", "Rankings the trial had received at the time."),
            attr("clip_kind", ", ".join(values(PlayKind)) + ": which clip."),
            attr("candidate_id", "The candidate played, for a candidate's clip."),
            attr("trajectory_id", "The item whose clip it is."),
            attr("kind", ", ".join(values(ViewEventKind)) + "."),
            attr("position_s", "Playback position at the event (seconds)."),
            attr("duration_s", "The clip's duration (seconds), when known."),
            attr(
                "watched_fraction",
                "Share of the clip played so far in this page (union of the played "
                "intervals / duration).",
            ),
            attr(
                "client_time_ms",
                "The browser's monotonic clock at the event (performance.now(), ms since the "
                "page loaded; comparable within one page load only).",
            ),
            attr(
                "created_at",
                "When the server stored the event (UTC). The participant app sends its "
                "records in batches, up to 10 s after they happened: client_time_ms orders them.",
            ),
        ),
    ),
    Table(
        "device_checks",
        "One row per run of the device screen.",
        lambda data: data.of_participants(DeviceCheckResult),
        (
            attr("id", "Device check id."),
            _PARTICIPANT_ID,
            attr("passed", "Whether the device met the protocol's device check."),
            attr("reasons", "Why it did not (JSON list of sentences)."),
            Column(
                "viewport_width",
                "Browser viewport width, CSS px.",
                lambda r, d: r.report.get("viewport_width"),
            ),
            Column(
                "viewport_height",
                "Browser viewport height, CSS px.",
                lambda r, d: r.report.get("viewport_height"),
            ),
            Column(
                "pointer",
                "Input devices reported (JSON: mouse, touch).",
                lambda r, d: r.report.get("pointer"),
            ),
            Column(
                "can_play",
                "Whether the browser said it can play the clips' format.",
                lambda r, d: r.report.get("can_play"),
            ),
            Column(
                "clip_loaded",
                "Whether the test clip loaded and played (empty: not asked).",
                lambda r, d: r.report.get("clip_loaded"),
            ),
            Column(
                "user_agent", "The browser's user agent.", lambda r, d: r.report.get("user_agent")
            ),
            attr("created_at", "When the check was stored (UTC)."),
        ),
    ),
    Table(
        "comprehension",
        "One row per question of every comprehension attempt.",
        lambda data: _comprehension_records(data),
        (
            Column(_ID, "Participant id.", lambda r, d: r[0].participant_id),
            Column("attempt", "1-based attempt.", lambda r, d: r[0].attempt),
            Column("question_id", "Question id from the protocol.", lambda r, d: r[1]),
            Column("answer", "The option chosen.", lambda r, d: r[0].answers.get(r[1])),
            Column(
                "correct", "Whether it was the correct option.", lambda r, d: r[1] not in r[0].wrong
            ),
            Column(
                "attempt_passed",
                "Whether every answer of the attempt was correct.",
                lambda r, d: r[0].passed,
            ),
            Column(
                "submitted_at",
                "When the attempt was submitted (UTC).",
                lambda r, d: r[0].submitted_at,
            ),
        ),
    ),
    Table(
        "survey",
        "One row per survey item answered (or skipped, or preferred not to say).",
        lambda data: data.of_participants(SurveyAnswer),
        (
            _PARTICIPANT_ID,
            attr("item_id", "Item id from the protocol."),
            attr("kind", "single, multiple, number or text."),
            Column("item_text", "The item's text.", lambda r, d: _survey_texts(d).get(r.item_id)),
            attr(
                "value",
                "The answer: an option, a JSON list of options, a number or the text; empty "
                "when skipped or preferred not to say.",
            ),
            attr("prefer_not_to_say", "Whether 'Prefer not to say' was chosen."),
            attr("display_position", "0-based position at which the item was shown."),
            attr("submitted_at", "When the survey was submitted (UTC)."),
        ),
    ),
    Table(
        "quality_flags",
        "One row per data-quality flag raised (see the list below the tables).",
        lambda data: data.quality_flags,
        (
            _PARTICIPANT_ID,
            attr("trial_id", "The trial concerned, if the flag is about one."),
            attr("flag", "The flag: " + ", ".join(FLAGS) + "."),
            attr("detail", "What raised it."),
        ),
    ),
    Table(
        "withdrawals",
        "One row per participant whose data were withdrawn: their rows are deleted from "
        "every other table; this records that it happened.",
        lambda data: data.s.scalars(
            select(Withdrawal).where(Withdrawal.study_id == data.study.id).order_by(Withdrawal.id)
        ),
        (
            attr("participant_id", "The id the participant had."),
            attr("participant_label", "Their label."),
            attr("condition_key", "Their condition order."),
            attr("withdrawn_at", "When the data were deleted (UTC)."),
            attr("withdrawn_by", "The researcher token that withdrew them (its name)."),
            attr("reason", "The reason given, if any."),
            attr("rows_deleted", "Rows deleted per table (JSON)."),
        ),
    ),
)


def _survey_texts(data: StudyData) -> dict[str, str]:
    survey = data.protocol.survey
    return {i.id: i.text for i in (survey.items if survey else [])}


def _comprehension_records(data: StudyData) -> list[tuple[ComprehensionAttempt, str]]:
    c = data.protocol.comprehension
    ids = [q.id for q in c.questions] if c else []
    return [
        (a, qid)
        for a in data.of_participants(ComprehensionAttempt)
        for qid in (ids or list(a.answers))
    ]
