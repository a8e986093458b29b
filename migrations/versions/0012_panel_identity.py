"""Panel identity: ids in canonical form, every arrival at the public link, shared limits.

Revision: 0012 (after 0011)

A panel id identifies a person in canonical form (``external_key``), so "ABC"
and "abc" are one participant. Each visit to the public link that enrols,
resumes with a new panel attempt id, or is refused for a conflict is kept in
``arrivals``. ``rate_events`` counts failed authentications and enrolments
per network for every server process of one database.

Existing participants get their key from their id; where two already differ
only in case, the earlier keeps the key and the later gets none (it stays as
it is, and the earlier is the one a returning id finds).
"""

from __future__ import annotations

import sqlalchemy as sa
from alembic import op

revision = "0012"
down_revision = "0011"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("participants") as batch:
        batch.add_column(sa.Column("external_key", sa.String(length=128), nullable=True))
    participants = sa.table(
        "participants",
        sa.column("id", sa.Integer()),
        sa.column("study_id", sa.Integer()),
        sa.column("external_id", sa.String()),
        sa.column("external_key", sa.String()),
    )
    conn = op.get_bind()
    rows = conn.execute(
        sa.select(participants.c.id, participants.c.study_id, participants.c.external_id)
        .where(participants.c.external_id.is_not(None))
        .order_by(participants.c.id)
    )
    seen: set[tuple[int, str]] = set()
    for pid, study_id, external_id in rows.fetchall():
        key = external_id.strip().lower()
        if (study_id, key) in seen:
            continue
        seen.add((study_id, key))
        conn.execute(participants.update().where(participants.c.id == pid).values(external_key=key))
    with op.batch_alter_table("participants") as batch:
        batch.drop_constraint("uq_participants_study_id_external_id", type_="unique")
        batch.create_unique_constraint(
            batch.f("uq_participants_study_id_external_key"), ["study_id", "external_key"]
        )

    op.create_table(
        "arrivals",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("participant_id", sa.Integer(), nullable=False),
        sa.Column("outcome", sa.String(length=16), nullable=False),
        sa.Column("attempt_id", sa.String(length=200), nullable=True),
        sa.Column("entry_params", sa.JSON(), nullable=False),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.CheckConstraint(
            "outcome IN ('enrolled', 'resumed', 'conflict')", name=op.f("ck_arrivals_outcome")
        ),
        sa.ForeignKeyConstraint(
            ["participant_id"],
            ["participants.id"],
            name=op.f("fk_arrivals_participant_id_participants"),
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_arrivals")),
    )
    with op.batch_alter_table("arrivals") as batch:
        batch.create_index(batch.f("ix_arrivals_participant_id"), ["participant_id"])

    op.create_table(
        "rate_events",
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("kind", sa.String(length=16), nullable=False),
        sa.Column("network", sa.String(length=64), nullable=False),
        sa.Column("at", sa.Double(), nullable=False),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_rate_events")),
    )
    op.create_index("ix_rate_events_kind_network_at", "rate_events", ["kind", "network", "at"])


def downgrade() -> None:
    op.drop_index("ix_rate_events_kind_network_at", table_name="rate_events")
    op.drop_table("rate_events")
    with op.batch_alter_table("arrivals") as batch:
        batch.drop_index(batch.f("ix_arrivals_participant_id"))
    op.drop_table("arrivals")
    with op.batch_alter_table("participants") as batch:
        batch.drop_constraint("uq_participants_study_id_external_key", type_="unique")
        batch.create_unique_constraint(
            batch.f("uq_participants_study_id_external_id"), ["study_id", "external_id"]
        )
        batch.drop_column("external_key")
