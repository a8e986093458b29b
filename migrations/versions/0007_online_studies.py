"""Online studies: the public study link, enrolment, outcomes, checks and viewing records.

Revision: 0007 (after 0006)

Studies get a public link key and an enrolment status; participants their
source, the panel's id and entry parameters, and how their session ended.
New tables hold the device screen's results, comprehension attempts, survey
answers and the clip player's viewing events. The step check constraints
take the new steps (device_check, comprehension, survey).
"""

from __future__ import annotations

import secrets

import sqlalchemy as sa
from alembic import op

revision = "0007"
down_revision = "0006"
branch_labels = None
depends_on = None

# The named values at this revision (see 0006 for why they are written out).
OLD_STEPS = ("consent", "instructions", "ranking", "questionnaire", "block_ranking", "done")
STEPS = (
    "device_check", "consent", "instructions", "comprehension", "ranking", "questionnaire",
    "block_ranking", "survey", "done",
)  # fmt: skip
OUTCOMES = ("completed", "declined", "screened_out", "timed_out")


def _in(column: str, allowed: tuple[str, ...], *, nullable: bool = False) -> str:
    listed = ", ".join(f"'{v}'" for v in allowed)
    condition = f"{column} IN ({listed})"
    return f"{column} IS NULL OR {condition}" if nullable else condition


def upgrade() -> None:
    op.create_table(
        "comprehension_attempts",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("participant_id", sa.Integer(), nullable=False),
        sa.Column("attempt", sa.Integer(), nullable=False),
        sa.Column("answers", sa.JSON(), nullable=False),
        sa.Column("wrong", sa.JSON(), nullable=False),
        sa.Column("passed", sa.Boolean(), nullable=False),
        sa.Column("submitted_at", sa.DateTime(timezone=True), nullable=False),
        sa.ForeignKeyConstraint(
            ["participant_id"],
            ["participants.id"],
            name=op.f("fk_comprehension_attempts_participant_id_participants"),
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_comprehension_attempts")),
        sa.UniqueConstraint(
            "participant_id",
            "attempt",
            name=op.f("uq_comprehension_attempts_participant_id_attempt"),
        ),
    )
    with op.batch_alter_table("comprehension_attempts", schema=None) as batch_op:
        batch_op.create_index(
            batch_op.f("ix_comprehension_attempts_participant_id"), ["participant_id"], unique=False
        )

    op.create_table(
        "device_checks",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("participant_id", sa.Integer(), nullable=False),
        sa.Column("passed", sa.Boolean(), nullable=False),
        sa.Column("reasons", sa.JSON(), nullable=False),
        sa.Column("report", sa.JSON(), nullable=False),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.ForeignKeyConstraint(
            ["participant_id"],
            ["participants.id"],
            name=op.f("fk_device_checks_participant_id_participants"),
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_device_checks")),
    )
    with op.batch_alter_table("device_checks", schema=None) as batch_op:
        batch_op.create_index(
            batch_op.f("ix_device_checks_participant_id"), ["participant_id"], unique=False
        )

    op.create_table(
        "survey_answers",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("participant_id", sa.Integer(), nullable=False),
        sa.Column("item_id", sa.String(length=64), nullable=False),
        sa.Column("kind", sa.String(length=16), nullable=False),
        sa.Column("value", sa.JSON(), nullable=True),
        sa.Column("prefer_not_to_say", sa.Boolean(), nullable=False),
        sa.Column("display_position", sa.Integer(), nullable=False),
        sa.Column("submitted_at", sa.DateTime(timezone=True), nullable=False),
        sa.ForeignKeyConstraint(
            ["participant_id"],
            ["participants.id"],
            name=op.f("fk_survey_answers_participant_id_participants"),
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_survey_answers")),
        sa.UniqueConstraint(
            "participant_id", "item_id", name=op.f("uq_survey_answers_participant_id_item_id")
        ),
    )
    with op.batch_alter_table("survey_answers", schema=None) as batch_op:
        batch_op.create_index(
            batch_op.f("ix_survey_answers_participant_id"), ["participant_id"], unique=False
        )

    op.create_table(
        "view_events",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("participant_id", sa.Integer(), nullable=False),
        sa.Column("client_event_id", sa.String(length=100), nullable=False),
        sa.Column("trial_id", sa.String(length=24), nullable=False),
        sa.Column("query_id", sa.String(length=24), nullable=True),
        sa.Column("iteration", sa.Integer(), nullable=False),
        sa.Column("clip_kind", sa.String(length=16), nullable=False),
        sa.Column("candidate_id", sa.String(length=24), nullable=True),
        sa.Column("trajectory_id", sa.Integer(), nullable=False),
        sa.Column("kind", sa.String(length=16), nullable=False),
        sa.Column("position_s", sa.Double(), nullable=False),
        sa.Column("duration_s", sa.Double(), nullable=True),
        sa.Column("watched_fraction", sa.Double(), nullable=False),
        sa.Column("client_time_ms", sa.Double(), nullable=True),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.CheckConstraint(
            "clip_kind IN ('candidate', 'favorite', 'predicted_best')",
            name=op.f("ck_view_events_clip_kind"),
        ),
        sa.CheckConstraint(
            "kind IN ('play', 'pause', 'seek', 'ended')", name=op.f("ck_view_events_kind")
        ),
        sa.ForeignKeyConstraint(
            ["participant_id"],
            ["participants.id"],
            name=op.f("fk_view_events_participant_id_participants"),
        ),
        sa.ForeignKeyConstraint(
            ["trial_id"], ["trials.id"], name=op.f("fk_view_events_trial_id_trials")
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_view_events")),
        sa.UniqueConstraint(
            "participant_id",
            "client_event_id",
            name=op.f("uq_view_events_participant_id_client_event_id"),
        ),
    )
    with op.batch_alter_table("view_events", schema=None) as batch_op:
        batch_op.create_index(
            batch_op.f("ix_view_events_participant_id"), ["participant_id"], unique=False
        )
        batch_op.create_index(batch_op.f("ix_view_events_trial_id"), ["trial_id"], unique=False)

    with op.batch_alter_table("participants", schema=None) as batch_op:
        batch_op.add_column(
            sa.Column("source", sa.String(length=16), server_default="researcher", nullable=False)
        )
        batch_op.add_column(sa.Column("external_id", sa.String(length=128), nullable=True))
        batch_op.add_column(sa.Column("entry_params", sa.JSON(), nullable=True))
        batch_op.add_column(sa.Column("outcome", sa.String(length=16), nullable=True))
        batch_op.add_column(sa.Column("outcome_at", sa.DateTime(timezone=True), nullable=True))
        batch_op.add_column(sa.Column("outcome_reason", sa.String(length=500), nullable=True))
        batch_op.create_unique_constraint(
            batch_op.f("uq_participants_study_id_external_id"), ["study_id", "external_id"]
        )
        batch_op.drop_constraint(batch_op.f("ck_participants_step"), type_="check")
        batch_op.create_check_constraint(batch_op.f("ck_participants_step"), _in("step", STEPS))
        batch_op.create_check_constraint(
            batch_op.f("ck_participants_source"), _in("source", ("researcher", "join", "enrol"))
        )
        batch_op.create_check_constraint(
            batch_op.f("ck_participants_outcome"), _in("outcome", OUTCOMES, nullable=True)
        )
    # Sessions that ended before outcomes were stored: completed or declined.
    op.execute(
        "UPDATE participants SET outcome = 'completed', outcome_at = completed_at "
        "WHERE completed_at IS NOT NULL"
    )
    op.execute(
        "UPDATE participants SET outcome = 'declined', outcome_at = consent_declined_at "
        "WHERE consent_declined_at IS NOT NULL"
    )

    with op.batch_alter_table("client_events", schema=None) as batch_op:
        batch_op.drop_constraint(batch_op.f("ck_client_events_step"), type_="check")
        batch_op.create_check_constraint(batch_op.f("ck_client_events_step"), _in("step", STEPS))

    # Every existing study gets its public link key (random, like new ones).
    with op.batch_alter_table("studies", schema=None) as batch_op:
        batch_op.add_column(sa.Column("study_key", sa.String(length=32), nullable=True))
        batch_op.add_column(
            sa.Column("enrolment", sa.String(length=16), server_default="open", nullable=False)
        )
    connection = op.get_bind()
    studies = sa.table("studies", sa.column("id"), sa.column("study_key"))
    for (study_id,) in connection.execute(sa.select(studies.c.id)).all():
        connection.execute(
            studies.update()
            .where(studies.c.id == study_id)
            .values(study_key=secrets.token_urlsafe(16))
        )
    with op.batch_alter_table("studies", schema=None) as batch_op:
        batch_op.alter_column("study_key", existing_type=sa.String(length=32), nullable=False)
        batch_op.create_unique_constraint(batch_op.f("uq_studies_study_key"), ["study_key"])
        batch_op.create_check_constraint(
            batch_op.f("ck_studies_enrolment"), _in("enrolment", ("open", "paused", "closed"))
        )


def downgrade() -> None:
    with op.batch_alter_table("client_events", schema=None) as batch_op:
        batch_op.drop_constraint(batch_op.f("ck_client_events_step"), type_="check")
        batch_op.create_check_constraint(
            batch_op.f("ck_client_events_step"), _in("step", OLD_STEPS)
        )
    with op.batch_alter_table("studies", schema=None) as batch_op:
        batch_op.drop_constraint(batch_op.f("ck_studies_enrolment"), type_="check")
        batch_op.drop_constraint(batch_op.f("uq_studies_study_key"), type_="unique")
        batch_op.drop_column("enrolment")
        batch_op.drop_column("study_key")

    with op.batch_alter_table("participants", schema=None) as batch_op:
        batch_op.drop_constraint(batch_op.f("ck_participants_outcome"), type_="check")
        batch_op.drop_constraint(batch_op.f("ck_participants_source"), type_="check")
        batch_op.drop_constraint(batch_op.f("ck_participants_step"), type_="check")
        batch_op.create_check_constraint(batch_op.f("ck_participants_step"), _in("step", OLD_STEPS))
        batch_op.drop_constraint(batch_op.f("uq_participants_study_id_external_id"), type_="unique")
        batch_op.drop_column("outcome_reason")
        batch_op.drop_column("outcome_at")
        batch_op.drop_column("outcome")
        batch_op.drop_column("entry_params")
        batch_op.drop_column("external_id")
        batch_op.drop_column("source")

    with op.batch_alter_table("view_events", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_view_events_trial_id"))
        batch_op.drop_index(batch_op.f("ix_view_events_participant_id"))

    op.drop_table("view_events")
    with op.batch_alter_table("survey_answers", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_survey_answers_participant_id"))

    op.drop_table("survey_answers")
    with op.batch_alter_table("device_checks", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_device_checks_participant_id"))

    op.drop_table("device_checks")
    with op.batch_alter_table("comprehension_attempts", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_comprehension_attempts_participant_id"))

    op.drop_table("comprehension_attempts")
