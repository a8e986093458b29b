"""Every write of a participant's session, one named function each, and the reads beside them.

A ranking ends here: ``engine.run_action`` claims the participant
(:func:`claim_participant`), the ranking step (``ranking.RankingStep``)
stores the next query (:func:`add_query`) and the optimizer state
(:func:`write_parts`), and, once the answer is built, the ranking with it
(:func:`add_ranking`). A trial's start stores its first query and state the
same way; favorites and events (plays, views, client reports) have theirs.

These rows are written with plain statements, built once (no unit of work):
they are never changed again in the transaction that writes them, and a
ranking's write is on every participant's critical path. The rows of the
snapshot itself (the participant, its trials, the pending query) are changed
as objects by the steps and written by the engine's one flush; the answers of
the forms (questionnaire, block ranking, device check, comprehension, survey)
are added as objects by their actions.
"""

from __future__ import annotations

from collections.abc import Mapping
from datetime import datetime
from functools import cache
from typing import Any

import numpy as np
from sqlalchemy import Insert, Table, bindparam, delete, insert, select, update
from sqlalchemy.orm import Session
from sqlalchemy.orm.attributes import set_committed_value

from preflab.db.models import (
    Candidate,
    FavoriteEvent,
    OptimizerStatePart,
    Participant,
    Query,
    Ranking,
    new_candidate_id,
    new_query_id,
    table_of,
)
from preflab.enums import QueryStatus
from preflab.services.optimizer import checksum

# Built once and executed with parameters: building a statement with its values inside
# the write transaction (on SQLite, under the process's one write lock) cost about as
# much as executing it.
_participants = table_of(Participant)
_CLAIM = (
    update(_participants)
    .where(
        _participants.c.id == bindparam("claimed_id"),
        _participants.c.version == bindparam("claimed_version"),
    )
    .values(version=bindparam("new_version"), last_seen_at=bindparam("now"))
)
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
_INSERT_RANKING = insert(table_of(Ranking))
_INSERT_FAVORITE = insert(table_of(FavoriteEvent))
# A ranking's resend is found by its client event id (every ranking asks).
_EARLIER_RANKING = select(Ranking).where(
    Ranking.participant_id == bindparam("participant_id"),
    Ranking.client_event_id == bindparam("client_event_id"),
)


def claim_participant(s: Session, participant_id: int, version: int, now: datetime) -> bool:
    """Claim the participant as of ``version`` (the snapshot's): bump the version and mark
    the participant seen, unless another request changed it since (then False)."""
    result = s.connection().execute(
        _CLAIM,
        {
            "claimed_id": participant_id,
            "claimed_version": version,
            "new_version": version + 1,
            "now": now,
        },
    )
    return result.rowcount == 1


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


def add_ranking(s: Session, values: Mapping[str, Any], *, answer: dict[str, Any]) -> None:
    """Store a ranking (``values``: its columns) with ``answer``, the session document it
    was answered with: a resend of it is answered the same (:func:`find_ranking`)."""
    s.connection().execute(_INSERT_RANKING, {**values, "answer": answer})


def find_ranking(s: Session, participant_id: int, client_event_id: str) -> Ranking | None:
    """The participant's stored ranking sent with ``client_event_id``, if any."""
    return s.scalar(
        _EARLIER_RANKING, {"participant_id": participant_id, "client_event_id": client_event_id}
    )


def add_favorite_event(s: Session, values: Mapping[str, Any]) -> None:
    """Log a choice of favorite (``values``: its columns)."""
    s.connection().execute(_INSERT_FAVORITE, values)


@cache
def _insert_event(table: Table) -> Insert:
    """An insert of event rows returning their ids in the order given."""
    return insert(table).returning(table.c.id, sort_by_parameter_order=True)


def append_event(s: Session, row: type[Any], values: Mapping[str, Any]) -> int:
    """Insert one event row (of the model ``row``) and return its id.

    A plain statement on the table, neither the unit of work nor the ORM's
    bulk insert: an event row is never changed again, and a flush of a new
    object was a fifth of an event's server time.
    """
    return int(s.connection().execute(_insert_event(table_of(row)), values).scalar_one())


def append_events(s: Session, row: type[Any], rows: list[dict[str, Any]]) -> list[int]:
    """Insert event rows (of the model ``row``) in one statement; their ids, in order."""
    stored = s.connection().execute(_insert_event(table_of(row)), rows).scalars().all()
    return [int(i) for i in stored]


def mark_seen(s: Session, participant: Participant, changes: dict[str, Any]) -> None:
    """Store ``changes`` of the participant's columns (its last seen time, and whether it is
    active again) after an event.

    One plain UPDATE, with the loaded row told the stored values: the unit of
    work's flush of this one changed row was the largest single cost of an
    event after the reads.
    """
    table = table_of(Participant)
    s.connection().execute(update(table).where(table.c.id == participant.id), changes)
    for name, value in changes.items():
        set_committed_value(participant, name, value)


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
