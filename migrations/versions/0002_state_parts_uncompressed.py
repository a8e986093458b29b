"""Store optimizer state parts uncompressed on PostgreSQL.

Revision: 0002 (after 0001)

A part is mostly base64 of random float64s: PostgreSQL's default TOAST
compression (pglz) spends about 4 ms per ranking submit on them for a 25%
saving. EXTERNAL storage keeps them out of line without compressing. SQLite
has no such setting; nothing changes there.
"""

from __future__ import annotations

from alembic import op

revision = "0002"
down_revision = "0001"
branch_labels = None
depends_on = None


def upgrade() -> None:
    if op.get_context().dialect.name == "postgresql":
        op.execute("ALTER TABLE optimizer_state_parts ALTER COLUMN data SET STORAGE EXTERNAL")


def downgrade() -> None:
    if op.get_context().dialect.name == "postgresql":
        op.execute("ALTER TABLE optimizer_state_parts ALTER COLUMN data SET STORAGE EXTENDED")
