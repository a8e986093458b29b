"""The session's writes of queries and optimizer state, and the state's read.

Queries, candidates and state parts are written with plain statements (no
unit of work): these rows are never changed again in the transaction that
writes them, and a ranking's write is on every participant's critical path.
"""

from __future__ import annotations

from collections.abc import Mapping
from datetime import datetime
from typing import Any

import numpy as np
from sqlalchemy import bindparam, delete, insert, select, update
from sqlalchemy.orm import Session

from preflab.db.models import (
    Candidate,
    OptimizerStatePart,
    Query,
    new_candidate_id,
    new_query_id,
    table_of,
)
from preflab.enums import QueryStatus
from preflab.services.optimizer import checksum

# Built once and executed with parameters: building a statement with its values inside
# the write transaction cost about as much as executing it.
_INSERT_QUERY = insert(table_of(Query))
_INSERT_CANDIDATES = insert(table_of(Candidate))
_parts = table_of(OptimizerStatePart)
_PART_VALUES: dict[str, Any] = {
    "digest": bindparam("digest"),
    "data": bindparam("data"),
    "updated_at": bindparam("updated_at"),
}
_UPDATE_PARTS = (
    update(_parts)
    .where(_parts.c.trial_id == bindparam("part_trial"), _parts.c.name == bindparam("part_name"))
    .values(**_PART_VALUES)
)
_INSERT_PARTS = insert(_parts).values(
    trial_id=bindparam("part_trial"), name=bindparam("part_name"), **_PART_VALUES
)


def add_query(
    s: Session,
    *,
    trial_id: str,
    iteration: int,
    points: list[list[float]],
    items: list[int],
    features: np.ndarray,
    now: datetime,
) -> tuple[Query, list[Candidate]]:
    # Written with plain inserts (no unit of work: these rows are never changed in
    # this transaction); the returned objects only feed the session document.
    query = Query(
        id=new_query_id(),
        trial_id=trial_id,
        iteration=iteration,
        points=points,
        status=QueryStatus.pending,
        created_at=now,
    )
    candidates = [
        Candidate(
            id=new_candidate_id(),
            query_id=query.id,
            position=position,
            trajectory_id=item,
            features=features[item].tolist(),
        )
        for position, item in enumerate(items)
    ]
    connection = s.connection()
    connection.execute(
        _INSERT_QUERY,
        {
            "id": query.id,
            "trial_id": trial_id,
            "iteration": iteration,
            "points": points,
            "status": QueryStatus.pending,
            "created_at": now,
        },
    )
    connection.execute(
        _INSERT_CANDIDATES,
        [
            {
                "id": c.id,
                "query_id": query.id,
                "position": c.position,
                "trajectory_id": c.trajectory_id,
                "features": c.features,
            }
            for c in candidates
        ],
    )
    return query, candidates


def write_parts(
    s: Session,
    trial_id: str,
    parts: Mapping[str, bytes],
    *,
    old: Mapping[str, bytes],
    now: datetime,
) -> None:
    """Store the parts that changed (byte comparison); drop parts that no longer exist.

    The changed parts go in one statement each for updates and inserts (an
    executemany, which psycopg pipelines): a ranking changes several parts,
    and on PostgreSQL each extra round trip was a measurable share of the write.
    """
    connection = s.connection()
    updates: list[dict[str, Any]] = []
    inserts: list[dict[str, Any]] = []
    for name, data in parts.items():
        if old.get(name) == data:
            continue
        values = {"part_name": name, "digest": checksum(data), "data": data, "updated_at": now}
        (updates if name in old else inserts).append(values)
    if updates:
        connection.execute(_UPDATE_PARTS, [{**u, "part_trial": trial_id} for u in updates])
    if inserts:
        connection.execute(_INSERT_PARTS, [{**i, "part_trial": trial_id} for i in inserts])
    gone = [name for name in old if name not in parts]
    if gone:
        connection.execute(
            delete(_parts).where(_parts.c.trial_id == trial_id, _parts.c.name.in_(gone))
        )


def load_state_parts(s: Session, trial_id: str) -> dict[str, bytes]:
    """A trial's stored optimizer state parts, each checked against its checksum."""
    rows = s.execute(
        select(OptimizerStatePart.name, OptimizerStatePart.digest, OptimizerStatePart.data).where(
            OptimizerStatePart.trial_id == trial_id
        )
    )
    parts = {}
    for name, check, data in rows:
        data = bytes(data)
        if checksum(data) != check:
            raise RuntimeError(f"stored optimizer state {name!r} of trial {trial_id} is corrupt")
        parts[name] = data
    return parts


def shown_item_sets(s: Session, trial_id: str) -> list[list[int]]:
    """The dataset items of each query the trial has shown, in order (for a generator that
    never shows a set twice)."""
    rows = s.execute(
        select(Query.iteration, Candidate.position, Candidate.trajectory_id)
        .join(Candidate, Candidate.query_id == Query.id)
        .where(Query.trial_id == trial_id)
        .order_by(Query.iteration, Candidate.position)
    )
    sets: dict[int, list[int]] = {}
    for iteration, _, item in rows:
        sets.setdefault(int(iteration), []).append(int(item))
    return [sets[i] for i in sorted(sets)]
