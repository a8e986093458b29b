"""Find participants by the SHA-256 of their token.

Revision: 0003 (after 0002)

Looking a participant up by the token itself lets the index walk's timing
depend on how much of a guessed token is right; looking up its hash does not.
Existing participants get their hash computed here.
"""

from __future__ import annotations

import hashlib

import sqlalchemy as sa
from alembic import op

revision = "0003"
down_revision = "0002"
branch_labels = None
depends_on = None


def upgrade() -> None:
    with op.batch_alter_table("participants") as batch:
        batch.add_column(sa.Column("token_hash", sa.String(length=64), nullable=True))
    connection = op.get_bind()
    participants = sa.table(
        "participants", sa.column("id"), sa.column("token"), sa.column("token_hash")
    )
    for row in connection.execute(sa.select(participants.c.id, participants.c.token)).all():
        digest = hashlib.sha256(row.token.encode("utf-8")).hexdigest()
        connection.execute(
            participants.update().where(participants.c.id == row.id).values(token_hash=digest)
        )
    with op.batch_alter_table("participants") as batch:
        batch.alter_column("token_hash", existing_type=sa.String(length=64), nullable=False)
        batch.create_unique_constraint(batch.f("uq_participants_token_hash"), ["token_hash"])


def downgrade() -> None:
    with op.batch_alter_table("participants") as batch:
        batch.drop_constraint(batch.f("uq_participants_token_hash"), type_="unique")
        batch.drop_column("token_hash")
