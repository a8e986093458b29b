"""The initial schema: studies, participants, trials, queries, responses and events.

Revision: 0001 (the first)
Created: 2026-12-13 01:50:21.520740
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0001"
down_revision = None
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.create_table(
        "admin_tokens",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("name", sa.String(length=100), nullable=False),
        sa.Column("token_hash", sa.String(length=64), nullable=False),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("last_used_at", sa.DateTime(timezone=True), nullable=True),
        sa.Column("revoked_at", sa.DateTime(timezone=True), nullable=True),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_admin_tokens")),
        sa.UniqueConstraint("token_hash", name=op.f("uq_admin_tokens_token_hash")),
    )
    op.create_table(
        "studies",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("name", sa.String(length=200), nullable=False),
        sa.Column("protocol_name", sa.String(length=64), nullable=False),
        sa.Column("protocol_source", sa.String(length=255), nullable=False),
        sa.Column("protocol_yaml", sa.Text(), nullable=False),
        sa.Column("protocol", sa.JSON(), nullable=False),
        sa.Column("seed", sa.BigInteger(), nullable=False),
        sa.Column("domains", sa.JSON(), nullable=False),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("version", sa.Integer(), nullable=False),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_studies")),
    )
    op.create_table(
        "participants",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("study_id", sa.Integer(), nullable=False),
        sa.Column("number", sa.Integer(), nullable=False),
        sa.Column("label", sa.String(length=100), nullable=False),
        sa.Column("token", sa.String(length=64), nullable=False),
        sa.Column("condition_index", sa.Integer(), nullable=True),
        sa.Column("condition_key", sa.Text(), nullable=False),
        sa.Column("condition_order", sa.JSON(), nullable=False),
        sa.Column("step", sa.String(length=20), nullable=False),
        sa.Column("trial_position", sa.Integer(), nullable=False),
        sa.Column("consented_at", sa.DateTime(timezone=True), nullable=True),
        sa.Column("consent_declined_at", sa.DateTime(timezone=True), nullable=True),
        sa.Column("instructions_done_at", sa.DateTime(timezone=True), nullable=True),
        sa.Column("completed_at", sa.DateTime(timezone=True), nullable=True),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("last_seen_at", sa.DateTime(timezone=True), nullable=True),
        sa.Column("version", sa.Integer(), nullable=False),
        sa.ForeignKeyConstraint(
            ["study_id"], ["studies.id"], name=op.f("fk_participants_study_id_studies")
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_participants")),
        sa.UniqueConstraint("study_id", "label", name=op.f("uq_participants_study_id_label")),
        sa.UniqueConstraint("study_id", "number", name=op.f("uq_participants_study_id_number")),
        sa.UniqueConstraint("token", name=op.f("uq_participants_token")),
    )
    with op.batch_alter_table("participants", schema=None) as batch_op:
        batch_op.create_index(batch_op.f("ix_participants_study_id"), ["study_id"], unique=False)

    op.create_table(
        "trials",
        sa.Column("id", sa.String(length=24), nullable=False),
        sa.Column("participant_id", sa.Integer(), nullable=False),
        sa.Column("position", sa.Integer(), nullable=False),
        sa.Column("block_position", sa.Integer(), nullable=False),
        sa.Column("block_name", sa.String(length=64), nullable=False),
        sa.Column("trial_index", sa.Integer(), nullable=False),
        sa.Column("algorithm", sa.String(length=32), nullable=False),
        sa.Column("variant", sa.String(length=64), nullable=False),
        sa.Column("domain", sa.String(length=64), nullable=False),
        sa.Column("seed", sa.BigInteger(), nullable=False),
        sa.Column("status", sa.String(length=16), nullable=False),
        sa.Column("iterations", sa.Integer(), nullable=False),
        sa.Column("started_at", sa.DateTime(timezone=True), nullable=True),
        sa.Column("finished_at", sa.DateTime(timezone=True), nullable=True),
        sa.Column("finish_reason", sa.String(length=32), nullable=True),
        sa.Column("favorite_candidate_id", sa.String(length=24), nullable=True),
        sa.Column("favorite_trajectory_id", sa.Integer(), nullable=True),
        sa.Column("belief_mean", sa.JSON(), nullable=True),
        sa.Column("predicted_best", sa.Integer(), nullable=True),
        sa.Column("questionnaire_done_at", sa.DateTime(timezone=True), nullable=True),
        sa.Column("state_version", sa.Integer(), nullable=False),
        sa.ForeignKeyConstraint(
            ["participant_id"],
            ["participants.id"],
            name=op.f("fk_trials_participant_id_participants"),
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_trials")),
        sa.UniqueConstraint(
            "participant_id", "position", name=op.f("uq_trials_participant_id_position")
        ),
    )
    with op.batch_alter_table("trials", schema=None) as batch_op:
        batch_op.create_index(
            batch_op.f("ix_trials_participant_id"), ["participant_id"], unique=False
        )

    op.create_table(
        "block_ranking_answers",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("participant_id", sa.Integer(), nullable=False),
        sa.Column("block_position", sa.Integer(), nullable=False),
        sa.Column("block_name", sa.String(length=64), nullable=False),
        sa.Column("trial_id", sa.String(length=24), nullable=False),
        sa.Column("position", sa.Integer(), nullable=False),
        sa.Column("submitted_at", sa.DateTime(timezone=True), nullable=False),
        sa.ForeignKeyConstraint(
            ["participant_id"],
            ["participants.id"],
            name=op.f("fk_block_ranking_answers_participant_id_participants"),
        ),
        sa.ForeignKeyConstraint(
            ["trial_id"], ["trials.id"], name=op.f("fk_block_ranking_answers_trial_id_trials")
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_block_ranking_answers")),
        sa.UniqueConstraint(
            "participant_id",
            "block_position",
            "position",
            name=op.f("uq_block_ranking_answers_participant_id_block_position_position"),
        ),
    )
    with op.batch_alter_table("block_ranking_answers", schema=None) as batch_op:
        batch_op.create_index(
            batch_op.f("ix_block_ranking_answers_participant_id"), ["participant_id"], unique=False
        )
        batch_op.create_index("ix_block_ranking_answers_trial", ["trial_id"], unique=True)

    op.create_table(
        "favorite_events",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("participant_id", sa.Integer(), nullable=False),
        sa.Column("trial_id", sa.String(length=24), nullable=False),
        sa.Column("query_id", sa.String(length=24), nullable=True),
        sa.Column("iteration", sa.Integer(), nullable=False),
        sa.Column("candidate_id", sa.String(length=24), nullable=True),
        sa.Column("trajectory_id", sa.Integer(), nullable=True),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.ForeignKeyConstraint(
            ["participant_id"],
            ["participants.id"],
            name=op.f("fk_favorite_events_participant_id_participants"),
        ),
        sa.ForeignKeyConstraint(
            ["trial_id"], ["trials.id"], name=op.f("fk_favorite_events_trial_id_trials")
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_favorite_events")),
    )
    with op.batch_alter_table("favorite_events", schema=None) as batch_op:
        batch_op.create_index(
            batch_op.f("ix_favorite_events_participant_id"), ["participant_id"], unique=False
        )
        batch_op.create_index(batch_op.f("ix_favorite_events_trial_id"), ["trial_id"], unique=False)

    op.create_table(
        "optimizer_state_parts",
        sa.Column("trial_id", sa.String(length=24), nullable=False),
        sa.Column("name", sa.String(length=64), nullable=False),
        sa.Column("digest", sa.String(length=32), nullable=False),
        sa.Column("data", sa.LargeBinary(), nullable=False),
        sa.Column("updated_at", sa.DateTime(timezone=True), nullable=False),
        sa.ForeignKeyConstraint(
            ["trial_id"], ["trials.id"], name=op.f("fk_optimizer_state_parts_trial_id_trials")
        ),
        sa.PrimaryKeyConstraint("trial_id", "name", name=op.f("pk_optimizer_state_parts")),
    )
    op.create_table(
        "play_events",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("participant_id", sa.Integer(), nullable=False),
        sa.Column("trial_id", sa.String(length=24), nullable=False),
        sa.Column("query_id", sa.String(length=24), nullable=True),
        sa.Column("iteration", sa.Integer(), nullable=False),
        sa.Column("kind", sa.String(length=16), nullable=False),
        sa.Column("candidate_id", sa.String(length=24), nullable=True),
        sa.Column("trajectory_id", sa.Integer(), nullable=False),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.ForeignKeyConstraint(
            ["participant_id"],
            ["participants.id"],
            name=op.f("fk_play_events_participant_id_participants"),
        ),
        sa.ForeignKeyConstraint(
            ["trial_id"], ["trials.id"], name=op.f("fk_play_events_trial_id_trials")
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_play_events")),
    )
    with op.batch_alter_table("play_events", schema=None) as batch_op:
        batch_op.create_index(
            batch_op.f("ix_play_events_participant_id"), ["participant_id"], unique=False
        )
        batch_op.create_index(batch_op.f("ix_play_events_trial_id"), ["trial_id"], unique=False)

    op.create_table(
        "predicted_best_views",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("participant_id", sa.Integer(), nullable=False),
        sa.Column("trial_id", sa.String(length=24), nullable=False),
        sa.Column("iteration", sa.Integer(), nullable=False),
        sa.Column("trajectory_id", sa.Integer(), nullable=False),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.ForeignKeyConstraint(
            ["participant_id"],
            ["participants.id"],
            name=op.f("fk_predicted_best_views_participant_id_participants"),
        ),
        sa.ForeignKeyConstraint(
            ["trial_id"], ["trials.id"], name=op.f("fk_predicted_best_views_trial_id_trials")
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_predicted_best_views")),
    )
    with op.batch_alter_table("predicted_best_views", schema=None) as batch_op:
        batch_op.create_index(
            batch_op.f("ix_predicted_best_views_participant_id"), ["participant_id"], unique=False
        )
        batch_op.create_index(
            batch_op.f("ix_predicted_best_views_trial_id"), ["trial_id"], unique=False
        )

    op.create_table(
        "queries",
        sa.Column("id", sa.String(length=24), nullable=False),
        sa.Column("trial_id", sa.String(length=24), nullable=False),
        sa.Column("iteration", sa.Integer(), nullable=False),
        sa.Column("points", sa.JSON(), nullable=False),
        sa.Column("status", sa.String(length=16), nullable=False),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.ForeignKeyConstraint(
            ["trial_id"], ["trials.id"], name=op.f("fk_queries_trial_id_trials")
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_queries")),
        sa.UniqueConstraint("trial_id", "iteration", name=op.f("uq_queries_trial_id_iteration")),
    )
    with op.batch_alter_table("queries", schema=None) as batch_op:
        batch_op.create_index(batch_op.f("ix_queries_trial_id"), ["trial_id"], unique=False)

    op.create_table(
        "questionnaire_answers",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("participant_id", sa.Integer(), nullable=False),
        sa.Column("trial_id", sa.String(length=24), nullable=False),
        sa.Column("item_id", sa.String(length=64), nullable=False),
        sa.Column("construct", sa.String(length=64), nullable=False),
        sa.Column("display_position", sa.Integer(), nullable=False),
        sa.Column("value", sa.Integer(), nullable=False),
        sa.Column("submitted_at", sa.DateTime(timezone=True), nullable=False),
        sa.ForeignKeyConstraint(
            ["participant_id"],
            ["participants.id"],
            name=op.f("fk_questionnaire_answers_participant_id_participants"),
        ),
        sa.ForeignKeyConstraint(
            ["trial_id"], ["trials.id"], name=op.f("fk_questionnaire_answers_trial_id_trials")
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_questionnaire_answers")),
        sa.UniqueConstraint(
            "trial_id", "item_id", name=op.f("uq_questionnaire_answers_trial_id_item_id")
        ),
    )
    with op.batch_alter_table("questionnaire_answers", schema=None) as batch_op:
        batch_op.create_index(
            batch_op.f("ix_questionnaire_answers_participant_id"), ["participant_id"], unique=False
        )
        batch_op.create_index(
            batch_op.f("ix_questionnaire_answers_trial_id"), ["trial_id"], unique=False
        )

    op.create_table(
        "candidates",
        sa.Column("id", sa.String(length=24), nullable=False),
        sa.Column("query_id", sa.String(length=24), nullable=False),
        sa.Column("position", sa.Integer(), nullable=False),
        sa.Column("trajectory_id", sa.Integer(), nullable=False),
        sa.Column("features", sa.JSON(), nullable=False),
        sa.ForeignKeyConstraint(
            ["query_id"], ["queries.id"], name=op.f("fk_candidates_query_id_queries")
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_candidates")),
        sa.UniqueConstraint("query_id", "position", name=op.f("uq_candidates_query_id_position")),
    )
    with op.batch_alter_table("candidates", schema=None) as batch_op:
        batch_op.create_index(batch_op.f("ix_candidates_query_id"), ["query_id"], unique=False)

    op.create_table(
        "rankings",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("participant_id", sa.Integer(), nullable=False),
        sa.Column("trial_id", sa.String(length=24), nullable=False),
        sa.Column("query_id", sa.String(length=24), nullable=False),
        sa.Column("iteration", sa.Integer(), nullable=False),
        sa.Column("client_event_id", sa.String(length=100), nullable=False),
        sa.Column("ranking", sa.JSON(), nullable=False),
        sa.Column("plays", sa.JSON(), nullable=False),
        sa.Column("elapsed_ms", sa.BigInteger(), nullable=True),
        sa.Column("received_at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("belief_mean", sa.JSON(), nullable=False),
        sa.Column("predicted_best", sa.Integer(), nullable=False),
        sa.Column("answer", sa.JSON(), nullable=False),
        sa.ForeignKeyConstraint(
            ["participant_id"],
            ["participants.id"],
            name=op.f("fk_rankings_participant_id_participants"),
        ),
        sa.ForeignKeyConstraint(
            ["query_id"], ["queries.id"], name=op.f("fk_rankings_query_id_queries")
        ),
        sa.ForeignKeyConstraint(
            ["trial_id"], ["trials.id"], name=op.f("fk_rankings_trial_id_trials")
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_rankings")),
        sa.UniqueConstraint(
            "participant_id",
            "client_event_id",
            name=op.f("uq_rankings_participant_id_client_event_id"),
        ),
        sa.UniqueConstraint("query_id", name=op.f("uq_rankings_query_id")),
    )
    with op.batch_alter_table("rankings", schema=None) as batch_op:
        batch_op.create_index(
            batch_op.f("ix_rankings_participant_id"), ["participant_id"], unique=False
        )
        batch_op.create_index(batch_op.f("ix_rankings_trial_id"), ["trial_id"], unique=False)


def downgrade() -> None:
    with op.batch_alter_table("rankings", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_rankings_trial_id"))
        batch_op.drop_index(batch_op.f("ix_rankings_participant_id"))

    op.drop_table("rankings")
    with op.batch_alter_table("candidates", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_candidates_query_id"))

    op.drop_table("candidates")
    with op.batch_alter_table("questionnaire_answers", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_questionnaire_answers_trial_id"))
        batch_op.drop_index(batch_op.f("ix_questionnaire_answers_participant_id"))

    op.drop_table("questionnaire_answers")
    with op.batch_alter_table("queries", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_queries_trial_id"))

    op.drop_table("queries")
    with op.batch_alter_table("predicted_best_views", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_predicted_best_views_trial_id"))
        batch_op.drop_index(batch_op.f("ix_predicted_best_views_participant_id"))

    op.drop_table("predicted_best_views")
    with op.batch_alter_table("play_events", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_play_events_trial_id"))
        batch_op.drop_index(batch_op.f("ix_play_events_participant_id"))

    op.drop_table("play_events")
    op.drop_table("optimizer_state_parts")
    with op.batch_alter_table("favorite_events", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_favorite_events_trial_id"))
        batch_op.drop_index(batch_op.f("ix_favorite_events_participant_id"))

    op.drop_table("favorite_events")
    with op.batch_alter_table("block_ranking_answers", schema=None) as batch_op:
        batch_op.drop_index("ix_block_ranking_answers_trial")
        batch_op.drop_index(batch_op.f("ix_block_ranking_answers_participant_id"))

    op.drop_table("block_ranking_answers")
    with op.batch_alter_table("trials", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_trials_participant_id"))

    op.drop_table("trials")
    with op.batch_alter_table("participants", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_participants_study_id"))

    op.drop_table("participants")
    op.drop_table("studies")
    op.drop_table("admin_tokens")
