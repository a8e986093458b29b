"""Studies created before design version 2 keep the condition orders they began with.

Revision: 0008 (after 0007)

Counterbalancing's design version 2 balances the variants' trial positions on
their own (see ``preflab.protocols.counterbalance``), which changes the list
of condition orders. A study that already has participants must go on with
the orders they were assigned from, so every existing study's stored
protocol gets ``counterbalancing.version: 1``.
"""

from __future__ import annotations

import json

import sqlalchemy as sa
from alembic import op

revision = "0008"
down_revision = "0007"
branch_labels = None
depends_on = None


def _set_version(version: int | None) -> None:
    connection = op.get_bind()
    studies = sa.table("studies", sa.column("id"), sa.column("protocol", sa.JSON()))
    for study_id, protocol in connection.execute(sa.select(studies.c.id, studies.c.protocol)):
        data = json.loads(protocol) if isinstance(protocol, str) else dict(protocol)
        cb = dict(data.get("counterbalancing") or {})
        if version is None:
            cb.pop("version", None)
        else:
            cb["version"] = version
        data["counterbalancing"] = cb
        connection.execute(studies.update().where(studies.c.id == study_id).values(protocol=data))


def upgrade() -> None:
    _set_version(1)


def downgrade() -> None:
    _set_version(None)
