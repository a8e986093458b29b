"""Client events: what a participant's browser reports (clips that failed to load).

Revision: 0005 (after 0004)
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0005"
down_revision = "0004"
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.create_table(
        "client_events",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("participant_id", sa.Integer(), nullable=False),
        sa.Column("client_event_id", sa.String(length=100), nullable=False),
        sa.Column("step", sa.String(length=16), nullable=False),
        sa.Column("trial_id", sa.String(length=24), nullable=True),
        sa.Column("query_id", sa.String(length=24), nullable=True),
        sa.Column("iteration", sa.Integer(), nullable=True),
        sa.Column("kind", sa.String(length=32), nullable=False),
        sa.Column("clip_url", sa.String(length=512), nullable=True),
        sa.Column("message", sa.String(length=500), nullable=False),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.ForeignKeyConstraint(
            ["participant_id"],
            ["participants.id"],
            name=op.f("fk_client_events_participant_id_participants"),
        ),
        sa.ForeignKeyConstraint(
            ["trial_id"], ["trials.id"], name=op.f("fk_client_events_trial_id_trials")
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_client_events")),
        sa.UniqueConstraint(
            "participant_id",
            "client_event_id",
            name=op.f("uq_client_events_participant_id_client_event_id"),
        ),
    )
    with op.batch_alter_table("client_events", schema=None) as batch_op:
        batch_op.create_index(
            batch_op.f("ix_client_events_participant_id"), ["participant_id"], unique=False
        )


def downgrade() -> None:
    with op.batch_alter_table("client_events", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_client_events_participant_id"))
    op.drop_table("client_events")
