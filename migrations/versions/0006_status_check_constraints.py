"""Check constraints on the columns that hold named values (steps, statuses, kinds).

Revision: 0006 (after 0005)

The values are those of ``preflab.enums`` at this revision (written out here,
so that a later change of the enums needs a migration of its own); a row with
a value outside them (a typo in a service, a hand edit) is refused by the
database instead of reaching an export.
"""

from __future__ import annotations

from alembic import op

revision = "0006"
down_revision = "0005"
branch_labels = None
depends_on = None


STEPS = ("consent", "instructions", "ranking", "questionnaire", "block_ranking", "done")


def _in(column: str, allowed: tuple[str, ...], *, nullable: bool = False) -> str:
    listed = ", ".join(f"'{v}'" for v in allowed)
    condition = f"{column} IN ({listed})"
    return f"{column} IS NULL OR {condition}" if nullable else condition


# table -> [(constraint name suffix, condition)]
CONSTRAINTS = {
    "participants": [("step", _in("step", STEPS))],
    "trials": [
        ("status", _in("status", ("pending", "active", "finished"))),
        ("finish_reason", _in("finish_reason", ("participant", "max_iterations"), nullable=True)),
    ],
    "queries": [("status", _in("status", ("pending", "answered", "closed")))],
    "play_events": [("kind", _in("kind", ("candidate", "favorite", "predicted_best")))],
    "client_events": [("step", _in("step", STEPS)), ("kind", _in("kind", ("clip_error",)))],
}


def upgrade() -> None:
    for table, checks in CONSTRAINTS.items():
        with op.batch_alter_table(table) as batch:
            for name, condition in checks:
                batch.create_check_constraint(batch.f(f"ck_{table}_{name}"), condition)


def downgrade() -> None:
    for table, checks in CONSTRAINTS.items():
        with op.batch_alter_table(table) as batch:
            for name, _ in checks:
                batch.drop_constraint(batch.f(f"ck_{table}_{name}"), type_="check")
