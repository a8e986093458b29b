"""Plays may carry the client's event id, so a resent batch of events stores a play once.

Revision: 0011 (after 0010)
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0011"
down_revision = "0010"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("play_events") as batch:
        batch.add_column(sa.Column("client_event_id", sa.String(length=100), nullable=True))
        batch.create_unique_constraint(
            batch.f("uq_play_events_participant_id_client_event_id"),
            ["participant_id", "client_event_id"],
        )


def downgrade() -> None:
    with op.batch_alter_table("play_events") as batch:
        batch.drop_constraint(
            batch.f("uq_play_events_participant_id_client_event_id"), type_="unique"
        )
        batch.drop_column("client_event_id")
