"""A participant's session: where they are in the study and what they may do next.

Steps, in order: ``consent`` -> ``instructions`` -> for every trial
``ranking`` (repeated queries) -> ``questionnaire``; after the last trial of a
block ``block_ranking``; finally ``done``.

How a change is made (the same for every participant action that changes
state):

1. read the participant's state in one consistent snapshot and decide what
   the action does (validation errors are raised here, before any work);
2. do the expensive part, if any (stepping the optimizer, generating the next
   query), outside any database transaction;
3. in one short write transaction, *claim* the participant with
   ``UPDATE participants SET version = v + 1 WHERE id = ? AND version = v``
   (``v`` from step 1) and store everything: the response, the next query,
   the optimizer state and the new step. If the claim fails, another request
   (possibly in another server process) changed this participant in the
   meantime: everything is discarded and the action is decided afresh from
   the new state (so a duplicate submit then finds its own earlier response).

Within a process, requests of one participant also queue on a lock, so the
retry in 3 only happens across processes.
"""

from __future__ import annotations

import hmac
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from datetime import datetime
from typing import Any

import numpy as np
from sqlalchemy import bindparam, delete, insert, select, update
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from preflab.db.models import (
    BlockRankingAnswer,
    Candidate,
    ClientEvent,
    FavoriteEvent,
    OptimizerStatePart,
    Participant,
    PlayEvent,
    PredictedBestView,
    Query,
    QuestionnaireAnswer,
    Ranking,
    Study,
    Trial,
    new_candidate_id,
    new_query_id,
)
from preflab.db.types import utcnow
from preflab.domains import Domain
from preflab.errors import (
    ConcurrentUpdate,
    Conflict,
    InvalidAnswers,
    InvalidInput,
    InvalidRanking,
    PrefLabError,
    StaleQuery,
    TooEarlyToFinish,
    Unauthorized,
    WrongStep,
)
from preflab.protocols import Protocol
from preflab.services.auth import hash_token
from preflab.services.context import ServerContext
from preflab.services.optimizer import CachedOptimizer, TrialOptimizer, checksum, split_parts

STEPS = ("consent", "instructions", "ranking", "questionnaire", "block_ranking", "done")
PLAY_KINDS = ("candidate", "favorite", "predicted_best")
CLIENT_EVENT_KINDS = ("clip_error",)


# --------------------------------------------------------------------- state


@dataclass
class _State:
    """One consistent view of a participant, read in a single transaction."""

    participant: Participant
    study: Study
    protocol: Protocol
    trials: list[Trial]
    query: Query | None  # the pending query of the current trial (step "ranking")
    candidates: list[Candidate]  # of that query, in display order

    @property
    def step(self) -> str:
        return self.participant.step

    @property
    def trial(self) -> Trial | None:
        if self.step in ("ranking", "questionnaire", "block_ranking"):
            return self.trials[self.participant.trial_position]
        return None

    def rows(self) -> list[Any]:
        """The ORM rows of this state (the study is shared, read-only, and not among them)."""
        rows: list[Any] = [self.participant, *self.trials, *self.candidates]
        return rows if self.query is None else [*rows, self.query]

    def block_trials(self, block_position: int) -> list[Trial]:
        return [t for t in self.trials if t.block_position == block_position]


def _find_participant(s: Session, token: str) -> Participant:
    """The participant whose token this is (looked up by hash, compared in constant time)."""
    participant = s.scalar(select(Participant).where(Participant.token_hash == hash_token(token)))
    if participant is None or not hmac.compare_digest(participant.token, token):
        raise Unauthorized("unknown participant token; use the link you were given")
    return participant


def _load(s: Session, ctx: ServerContext, *, token: str) -> _State:
    participant = _find_participant(s, token)
    study = ctx.study(s, participant.study_id)
    trials = list(
        s.scalars(
            select(Trial).where(Trial.participant_id == participant.id).order_by(Trial.position)
        )
    )
    query = None
    candidates: list[Candidate] = []
    if participant.step == "ranking":
        trial = trials[participant.trial_position]
        query = s.scalar(select(Query).where(Query.trial_id == trial.id, Query.status == "pending"))
        assert query is not None, f"trial {trial.id} is active without a pending query"
        candidates = list(
            s.scalars(
                select(Candidate).where(Candidate.query_id == query.id).order_by(Candidate.position)
            )
        )
    return _State(participant, study, ctx.protocol_of(study), trials, query, candidates)


# ------------------------------------------------------------------ document


def _document(ctx: ServerContext, st: _State) -> dict[str, Any]:
    """The session document: everything the participant's client shows at this step."""
    p, protocol = st.participant, st.protocol
    doc: dict[str, Any] = {
        "step": p.step,
        "study": {"title": protocol.title},
        "consent": None,
        "instructions": None,
        "block": None,
        "trial": None,
        "query": None,
        "favorite": None,
        "questionnaire": None,
        "block_ranking": None,
        "completion": None,
        "progress": {
            "trials_completed": sum(
                1
                for t in st.trials
                if t.status == "finished"
                and (t.questionnaire_done_at or not protocol.questionnaire)
            ),
            "n_trials": len(st.trials),
        },
    }
    if p.step == "consent":
        c = protocol.consent
        doc["consent"] = {
            "title": c.title,
            "text": c.text,
            "button_label": c.button_label,
            "decline_label": c.decline_label,
        }
    elif p.step == "instructions":
        i = protocol.instructions
        doc["instructions"] = {"title": i.title, "text": i.text, "button_label": i.button_label}
    elif p.step == "done":
        doc["completion"] = _completion(protocol, declined=p.consent_declined_at is not None)
    else:
        trial = st.trial
        assert trial is not None
        block = protocol.block(trial.block_name)
        doc["block"] = {
            "index": trial.block_position,
            "name": block.name,
            "title": block.title,
            "description": block.description,
            "n_blocks": len(protocol.blocks),
            "n_trials": block.n_trials,
        }
        if p.step in ("ranking", "questionnaire"):
            doc["trial"] = _trial_document(protocol, trial)
        if p.step == "ranking":
            domain = ctx.domain_of(st.study, trial.domain)
            assert st.query is not None
            doc["query"] = {
                "id": st.query.id,
                "candidates": [
                    {
                        "id": c.id,
                        "trajectory_id": c.trajectory_id,
                        "clip_url": ctx.clip_url(domain, trial.variant, c.trajectory_id),
                    }
                    for c in st.candidates
                ],
            }
            if trial.favorite_trajectory_id is not None:
                doc["favorite"] = {
                    "candidate_id": trial.favorite_candidate_id,
                    "trajectory_id": trial.favorite_trajectory_id,
                    "clip_url": ctx.clip_url(domain, trial.variant, trial.favorite_trajectory_id),
                }
        elif p.step == "questionnaire":
            q = protocol.questionnaire
            assert q is not None
            doc["questionnaire"] = {
                "trial_id": trial.id,
                "title": q.title,
                "prompt": q.prompt,
                "items": [
                    {"id": item.id, "text": item.text, "construct": item.construct_name}
                    for item in _questionnaire_items(protocol, trial)
                ],
                "scale": {
                    "min": q.scale.min,
                    "max": q.scale.max,
                    "labels": [{"value": lab.value, "label": lab.label} for lab in q.scale.labels],
                },
            }
        elif p.step == "block_ranking":
            br = protocol.block_ranking
            doc["block_ranking"] = {
                "title": br.title,
                "prompt": br.prompt,
                "trials": [
                    {"id": t.id, "label": trial_label(t)}
                    for t in st.block_trials(trial.block_position)
                ],
            }
    return doc


def trial_label(trial: Trial) -> str:
    """How a trial is named to participants: by its place in the block, never its algorithm."""
    return f"Trial {trial.trial_index + 1}"


def _trial_document(protocol: Protocol, trial: Trial) -> dict[str, Any]:
    block = protocol.block(trial.block_name)
    prompt = next((v.prompt for v in block.variants if v.name == trial.variant), "")
    return {
        "id": trial.id,
        "index": trial.trial_index,
        "label": trial_label(trial),
        "variant": trial.variant,
        "prompt": prompt,
        "domain": trial.domain,
        "iteration": trial.iterations,
        "min_iterations": protocol.trials.min_iterations,
        "max_iterations": protocol.trials.max_iterations,
        "can_finish": trial.status == "active"
        and trial.iterations >= protocol.trials.min_iterations,
    }


def _questionnaire_items(protocol: Protocol, trial: Trial) -> list[Any]:
    q = protocol.questionnaire
    assert q is not None
    items = list(q.items)
    if q.shuffle_items:
        order = np.random.default_rng([trial.seed, 1]).permutation(len(items))
        items = [items[int(i)] for i in order]
    return items


def _completion(protocol: Protocol, *, declined: bool) -> dict[str, Any]:
    if declined:
        return {
            "status": "declined",
            "message": "You chose not to take part. Thank you for your time; you can close "
            "this page.",
            "code": None,
            "redirect_url": None,
        }
    c = protocol.completion
    redirect = c.redirect_url.replace("{code}", c.code or "") if c.redirect_url else None
    return {"status": "completed", "message": c.message, "code": c.code, "redirect_url": redirect}


# --------------------------------------------------------------- transitions

# A transition says where the participant goes next: a step name, or
# ("start", position) to begin that trial (which needs its first query).
Transition = tuple[str, int | None]


def _after_block(st: _State, position: int) -> Transition:
    return ("start", position + 1) if position + 1 < len(st.trials) else ("done", None)


def _after_trial(st: _State, position: int) -> Transition:
    """Once trial ``position`` is finished and its questionnaire answered."""
    trial = st.trials[position]
    if (
        position + 1 < len(st.trials)
        and st.trials[position + 1].block_position == trial.block_position
    ):
        return ("start", position + 1)
    if st.protocol.block_ranking.enabled and len(st.block_trials(trial.block_position)) >= 2:
        return ("block_ranking", None)
    return _after_block(st, position)


def _after_finish(st: _State, position: int) -> Transition:
    """Once trial ``position`` has ended (finish pressed or its last ranking received)."""
    if st.protocol.questionnaire is not None:
        return ("questionnaire", None)
    return _after_trial(st, position)


# --------------------------------------------------------------------- plans


@dataclass
class _TrialStart:
    """Beginning a trial: a fresh optimizer from the trial seed and its first query."""

    ctx: ServerContext
    protocol: Protocol
    trial_id: str
    algorithm: str
    seed: int
    variant: str
    domain: Domain
    optimizer: TrialOptimizer | None = None
    points: list[list[float]] = field(default_factory=list)
    items: list[int] = field(default_factory=list)
    mean: list[float] = field(default_factory=list)
    best: int = 0
    parts: dict[str, bytes] = field(default_factory=dict)
    state_version: int = 1

    def compute(self) -> None:
        opt = TrialOptimizer.fresh(
            algorithm=self.algorithm,
            dim=self.domain.dim,
            settings=self.protocol.optimizer,
            seed=self.seed,
        )
        self.mean, self.best = opt.estimate(self.domain.features)
        self.points, self.items = opt.ask(self.domain.features)
        self.parts = split_parts(opt.state_dicts())
        self.optimizer = opt

    def apply(self, s: Session, st: _State, now: datetime) -> None:
        trial = st.trials[[t.id for t in st.trials].index(self.trial_id)]
        trial.status = "active"
        trial.started_at = now
        trial.belief_mean = self.mean
        trial.predicted_best = self.best
        st.query, st.candidates = _add_query(
            s,
            trial_id=trial.id,
            iteration=0,
            points=self.points,
            items=self.items,
            features=self.domain.features,
            now=now,
        )
        _write_parts(s, trial.id, self.parts, old={}, now=now)
        trial.state_version = self.state_version = trial.state_version + 1
        st.participant.step = "ranking"
        st.participant.trial_position = trial.position

    def after_commit(self) -> None:
        assert self.optimizer is not None
        self.ctx.optimizers.put(
            self.trial_id, CachedOptimizer(self.state_version, self.optimizer, self.parts)
        )
        self.ctx.prefetch(self.domain, self.variant, self.items)


@dataclass
class _RankingStep:
    """Telling a trial's optimizer a ranking, then asking for the next query (unless last)."""

    ctx: ServerContext
    protocol: Protocol
    trial: Trial  # the snapshot's row (attached to the write transaction when applied)
    domain: Domain
    query: Query
    candidates: list[Candidate]
    ranking: list[str]
    plays: dict[str, int]
    elapsed_ms: int | None
    client_event_id: str
    cached: CachedOptimizer | None
    stored: dict[str, bytes] | None  # the stored state parts, when not cached
    optimizer: TrialOptimizer | None = None
    mean: list[float] = field(default_factory=list)
    best: int = 0
    next_points: list[list[float]] | None = None
    next_items: list[int] | None = None
    parts: dict[str, bytes] = field(default_factory=dict)
    old_parts: dict[str, bytes] = field(default_factory=dict)
    state_version: int = 0
    row: dict[str, Any] | None = None

    @property
    def is_last(self) -> bool:
        return self.trial.iterations + 1 >= self.protocol.trials.max_iterations

    def compute(self) -> None:
        if self.cached is not None:
            opt, self.old_parts = self.cached.optimizer, self.cached.parts
        else:
            assert self.stored is not None
            opt = TrialOptimizer.from_parts(
                algorithm=self.trial.algorithm,
                dim=self.domain.dim,
                k=self.protocol.optimizer.k,
                parts=self.stored,
            )
            self.old_parts = self.stored
        shown = np.array([c.features for c in self.candidates], dtype=np.float64)
        order = [c.id for c in self.candidates]
        opt.tell(shown, [order.index(cid) for cid in self.ranking])
        self.mean, self.best = opt.estimate(self.domain.features)
        if not self.is_last:
            self.next_points, self.next_items = opt.ask(self.domain.features)
        self.parts = split_parts(opt.state_dicts())
        self.optimizer = opt

    def apply(self, s: Session, st: _State, now: datetime) -> None:
        trial = st.trial
        assert trial is not None and st.query is not None and st.query.id == self.query.id
        st.query.status = "answered"
        # Inserted in finalize(), once the answer it stores is known.
        self.row = {
            "participant_id": st.participant.id,
            "trial_id": trial.id,
            "query_id": self.query.id,
            "iteration": trial.iterations,
            "client_event_id": self.client_event_id,
            "ranking": self.ranking,
            "plays": {c.id: int(self.plays.get(c.id, 0)) for c in self.candidates},
            "elapsed_ms": self.elapsed_ms,
            "received_at": now,
            "belief_mean": self.mean,
            "predicted_best": self.best,
        }
        trial.iterations += 1
        trial.belief_mean = self.mean
        trial.predicted_best = self.best
        if self.next_items is not None:
            assert self.next_points is not None
            st.query, st.candidates = _add_query(
                s,
                trial_id=trial.id,
                iteration=trial.iterations,
                points=self.next_points,
                items=self.next_items,
                features=self.domain.features,
                now=now,
            )
        else:
            st.query, st.candidates = None, []
            trial.status = "finished"
            trial.finished_at = now
            trial.finish_reason = "max_iterations"
        _write_parts(s, trial.id, self.parts, old=self.old_parts, now=now)
        trial.state_version = self.state_version = trial.state_version + 1

    def finalize(self, s: Session, doc: dict[str, Any]) -> None:
        assert self.row is not None
        s.connection().execute(insert(Ranking).values(**self.row, answer=doc))

    def after_commit(self) -> None:
        assert self.optimizer is not None
        if self.next_items is None:
            self.ctx.optimizers.discard(self.trial.id)
            return
        self.ctx.optimizers.put(
            self.trial.id, CachedOptimizer(self.state_version, self.optimizer, self.parts)
        )
        self.ctx.prefetch(self.domain, self.trial.variant, self.next_items)


@dataclass
class _Plan:
    """A change decided from one snapshot; applied only if that snapshot is still current."""

    mutate: Callable[[Session, _State, datetime], None] | None = None
    ranking: _RankingStep | None = None
    transition: Transition | None = None
    start: _TrialStart | None = None

    def compute(self) -> None:
        if self.ranking is not None:
            self.ranking.compute()
        if self.start is not None:
            self.start.compute()

    def apply(self, s: Session, st: _State, now: datetime) -> None:
        if self.mutate is not None:
            self.mutate(s, st, now)
        if self.ranking is not None:
            self.ranking.apply(s, st, now)
        if self.start is not None:
            self.start.apply(s, st, now)
        elif self.transition is not None:
            step, _ = self.transition
            st.participant.step = step
            if step == "done" and st.participant.consent_declined_at is None:
                st.participant.completed_at = now

    def abandon(self) -> None:
        # The optimizer was stepped for a change that was not stored: drop it.
        if self.ranking is not None:
            self.ranking.ctx.optimizers.discard(self.ranking.trial.id)

    def after_commit(self) -> None:
        if self.ranking is not None:
            self.ranking.after_commit()
        if self.start is not None:
            self.start.after_commit()


def _plan_transition(
    ctx: ServerContext,
    st: _State,
    transition: Transition,
    mutate: Callable[[Session, _State, datetime], None] | None = None,
    ranking: _RankingStep | None = None,
) -> _Plan:
    start = None
    step, position = transition
    if step == "start":
        assert position is not None
        trial = st.trials[position]
        start = _TrialStart(
            ctx=ctx,
            protocol=st.protocol,
            trial_id=trial.id,
            algorithm=trial.algorithm,
            seed=trial.seed,
            variant=trial.variant,
            domain=ctx.domain_of(st.study, trial.domain),
        )
    return _Plan(mutate=mutate, ranking=ranking, transition=transition, start=start)


def _claim(s: Session, participant_id: int, version: int, now: datetime) -> bool:
    result = s.connection().execute(
        update(Participant)
        .where(Participant.id == participant_id, Participant.version == version)
        .values(version=version + 1, last_seen_at=now)
    )
    return result.rowcount == 1


def _run(
    ctx: ServerContext,
    token: str,
    prepare: Callable[[Session, _State], _Plan | dict[str, Any]],
    timings: dict[str, float] | None = None,
) -> dict[str, Any]:
    """Decide, compute, then store under the participant's version claim (see module doc).

    ``timings``, when given, receives the seconds spent waiting for the
    participant's lock, reading, computing and writing (summed over retries).
    """
    clock = _Clock(timings)
    with ctx.locks.hold(token):
        clock.lap("wait")
        for _ in range(ctx.settings.submit_retries):
            with ctx.db.read() as s:
                st = _load(s, ctx, token=token)
                plan = prepare(s, st)
                participant_id, version = st.participant.id, st.participant.version
            clock.lap("read")
            if isinstance(plan, dict):
                return plan  # nothing to change (an already-applied request)
            plan.compute()
            clock.lap("optimizer")
            try:
                with ctx.db.write() as s:
                    now = utcnow()
                    if not _claim(s, participant_id, version, now):
                        plan.abandon()
                        continue
                    # The claim proves that nothing of this participant changed since
                    # the snapshot, so its objects are attached here as they were read
                    # (no second load) and the document is built from them once changed.
                    s.add_all(st.rows())
                    plan.apply(s, st, now)
                    s.flush()
                    doc = _document(ctx, st)
                    if plan.ranking is not None:
                        plan.ranking.finalize(s, doc)
            except IntegrityError:
                # A unique constraint caught a race the claim did not (it cannot
                # happen with the claim in place, but never store half a change).
                plan.abandon()
                continue
            except BaseException:
                plan.abandon()
                raise
            finally:
                clock.lap("write")
            plan.after_commit()
            return doc
    raise ConcurrentUpdate(
        "this session is being changed by another request at the same time; try again"
    )


class _Clock:
    """Accumulates elapsed time per phase into ``into`` (does nothing without it)."""

    def __init__(self, into: dict[str, float] | None) -> None:
        self.into = into
        self.last = time.perf_counter()

    def lap(self, phase: str) -> None:
        if self.into is None:
            return
        now = time.perf_counter()
        self.into[phase] = self.into.get(phase, 0.0) + now - self.last
        self.last = now


def _conflict(
    ctx: ServerContext, st: _State, cls: type[PrefLabError], message: str
) -> PrefLabError:
    """A conflict error carrying the current session document, for the client to re-render."""
    return cls(message, extra=_document(ctx, st))


def _require_step(ctx: ServerContext, st: _State, step: str, action: str) -> None:
    if st.step != step:
        raise _conflict(
            ctx,
            st,
            WrongStep,
            f"{action} belongs to the {step!r} step, but this session is at step {st.step!r}",
        )


def _add_query(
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
        status="pending",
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
        insert(Query).values(
            id=query.id,
            trial_id=trial_id,
            iteration=iteration,
            points=points,
            status="pending",
            created_at=now,
        )
    )
    connection.execute(
        insert(Candidate),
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


def _write_parts(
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
    part = OptimizerStatePart
    connection = s.connection()
    updates: list[dict[str, Any]] = []
    inserts: list[dict[str, Any]] = []
    for name, data in parts.items():
        if old.get(name) == data:
            continue
        values = {"part_name": name, "digest": checksum(data), "data": data, "updated_at": now}
        (updates if name in old else inserts).append(values)
    if updates:
        connection.execute(
            update(part)
            .where(part.trial_id == trial_id, part.name == bindparam("part_name"))
            .values(
                digest=bindparam("digest"),
                data=bindparam("data"),
                updated_at=bindparam("updated_at"),
            ),
            updates,
        )
    if inserts:
        connection.execute(
            insert(part).values(
                trial_id=trial_id,
                name=bindparam("part_name"),
                digest=bindparam("digest"),
                data=bindparam("data"),
                updated_at=bindparam("updated_at"),
            ),
            inserts,
        )
    gone = [name for name in old if name not in parts]
    if gone:
        connection.execute(delete(part).where(part.trial_id == trial_id, part.name.in_(gone)))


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


# ------------------------------------------------------------ public actions


def get_session(*, ctx: ServerContext, token: str) -> dict[str, Any]:
    with ctx.db.read() as s:
        return _document(ctx, _load(s, ctx, token=token))


def give_consent(*, ctx: ServerContext, token: str, agree: bool) -> dict[str, Any]:
    def prepare(s: Session, st: _State) -> _Plan:
        _require_step(ctx, st, "consent", "consent")

        def mutate(s: Session, st: _State, now: datetime) -> None:
            if agree:
                st.participant.consented_at = now
            else:
                st.participant.consent_declined_at = now

        return _plan_transition(ctx, st, ("instructions" if agree else "done", None), mutate)

    return _run(ctx, token, prepare)


def finish_instructions(*, ctx: ServerContext, token: str) -> dict[str, Any]:
    def prepare(s: Session, st: _State) -> _Plan:
        _require_step(ctx, st, "instructions", "finishing the instructions")

        def mutate(s: Session, st: _State, now: datetime) -> None:
            st.participant.instructions_done_at = now

        return _plan_transition(ctx, st, ("start", 0), mutate)

    return _run(ctx, token, prepare)


def submit_ranking(
    *,
    ctx: ServerContext,
    token: str,
    query_id: str,
    ranking: Sequence[str],
    client_event_id: str,
    plays: Mapping[str, int] | None = None,
    elapsed_ms: int | None = None,
    timings: dict[str, float] | None = None,
) -> dict[str, Any]:
    ranking = list(ranking)
    plays = dict(plays or {})

    def prepare(s: Session, st: _State) -> _Plan | dict[str, Any]:
        earlier = s.scalar(
            select(Ranking).where(
                Ranking.participant_id == st.participant.id,
                Ranking.client_event_id == client_event_id,
            )
        )
        if earlier is not None:
            if earlier.query_id == query_id and earlier.ranking == ranking:
                return earlier.answer  # the same request again: the same answer, applied once
            raise _conflict(
                ctx,
                st,
                Conflict,
                f"client_event_id {client_event_id!r} was already used for a different ranking "
                f"(query {earlier.query_id}); send a new id for a new ranking",
            )
        _require_step(ctx, st, "ranking", "a ranking")
        assert st.query is not None and st.trial is not None
        if query_id != st.query.id:
            raise _conflict(
                ctx,
                st,
                StaleQuery,
                f"query {query_id!r} is not the pending query (that is {st.query.id!r}); "
                "the session document in this answer shows the current one",
            )
        ids = [c.id for c in st.candidates]
        _check_ranking(ranking, ids, what="candidate")
        unknown = sorted(set(plays) - set(ids))
        if unknown:
            raise InvalidInput(f"plays: {unknown} are not candidates of query {query_id}")
        bad = {
            cid: n
            for cid, n in plays.items()
            if isinstance(n, bool) or not isinstance(n, int) or n < 0
        }
        if bad:
            raise InvalidInput(f"plays: counts must be non-negative integers, got {bad}")
        trial = st.trial
        cached = ctx.optimizers.take(trial.id, trial.state_version)
        step = _RankingStep(
            ctx=ctx,
            protocol=st.protocol,
            trial=trial,
            domain=ctx.domain_of(st.study, trial.domain),
            query=st.query,
            candidates=st.candidates,
            ranking=ranking,
            plays=plays,
            elapsed_ms=elapsed_ms,
            client_event_id=client_event_id,
            cached=cached,
            stored=None if cached is not None else load_state_parts(s, trial.id),
        )
        if step.is_last:
            return _plan_transition(ctx, st, _after_finish(st, trial.position), ranking=step)
        return _Plan(ranking=step)

    return _run(ctx, token, prepare, timings)


def _check_ranking(ranking: Sequence[Any], expected: Sequence[str], *, what: str) -> None:
    """``ranking`` must be a permutation of ``expected``; say exactly what is wrong if not."""
    problems = []
    if any(not isinstance(x, str) for x in ranking):
        problems.append(f"every entry must be a {what} id (a string)")
    else:
        dupes = sorted({x for x in ranking if ranking.count(x) > 1})
        unknown = [x for x in ranking if x not in expected]
        missing = [x for x in expected if x not in ranking]
        if dupes:
            problems.append(f"{what}s listed more than once: {dupes}")
        if unknown:
            problems.append(f"unknown {what} ids: {unknown}")
        if missing:
            problems.append(f"missing {what}s: {missing}")
    if len(ranking) != len(expected) and not problems:
        problems.append(f"expected {len(expected)} entries, got {len(ranking)}")
    if problems:
        raise InvalidRanking(
            f"ranking must order all {len(expected)} {what}s {list(expected)} exactly once, "
            f"most preferred first: " + "; ".join(problems)
        )


def finish_trial(*, ctx: ServerContext, token: str) -> dict[str, Any]:
    def prepare(s: Session, st: _State) -> _Plan:
        _require_step(ctx, st, "ranking", "finishing a trial")
        trial = st.trial
        assert trial is not None
        minimum = st.protocol.trials.min_iterations
        if trial.iterations < minimum:
            raise _conflict(
                ctx,
                st,
                TooEarlyToFinish,
                f"this trial can be finished after {minimum} rankings; {trial.iterations} so far",
            )

        def mutate(s: Session, st: _State, now: datetime) -> None:
            current = st.trial
            assert current is not None and st.query is not None
            st.query.status = "closed"  # shown, never ranked
            current.status = "finished"
            current.finished_at = now
            current.finish_reason = "participant"
            ctx.optimizers.discard(current.id)

        return _plan_transition(ctx, st, _after_finish(st, trial.position), mutate)

    return _run(ctx, token, prepare)


def set_favorite(*, ctx: ServerContext, token: str, candidate_id: str | None) -> dict[str, Any]:
    def prepare(s: Session, st: _State) -> _Plan | dict[str, Any]:
        _require_step(ctx, st, "ranking", "choosing a favorite")
        trial = st.trial
        assert trial is not None
        if candidate_id is None:
            trajectory_id = None
        else:
            match = [c for c in st.candidates if c.id == candidate_id]
            if not match:
                raise InvalidInput(
                    f"candidate {candidate_id!r} is not one of the current query's candidates "
                    f"{[c.id for c in st.candidates]}"
                )
            trajectory_id = match[0].trajectory_id
        if trajectory_id == trial.favorite_trajectory_id:
            return _document(ctx, st)  # unchanged: nothing to log

        def mutate(s: Session, st: _State, now: datetime) -> None:
            current = st.trial
            assert current is not None and st.query is not None
            current.favorite_candidate_id = candidate_id
            current.favorite_trajectory_id = trajectory_id
            s.add(
                FavoriteEvent(
                    participant_id=st.participant.id,
                    trial_id=current.id,
                    query_id=st.query.id,
                    iteration=current.iterations,
                    candidate_id=candidate_id,
                    trajectory_id=trajectory_id,
                    created_at=now,
                )
            )

        return _Plan(mutate=mutate)

    return _run(ctx, token, prepare)


def view_predicted_best(*, ctx: ServerContext, token: str) -> dict[str, Any]:
    """The item maximising features @ belief mean for the current trial; the view is logged."""
    with ctx.db.write() as s:
        st = _load(s, ctx, token=token)
        _require_step(ctx, st, "ranking", "viewing the predicted best")
        trial = st.trial
        assert trial is not None and trial.predicted_best is not None
        domain = ctx.domain_of(st.study, trial.domain)
        now = utcnow()
        s.add(
            PredictedBestView(
                participant_id=st.participant.id,
                trial_id=trial.id,
                iteration=trial.iterations,
                trajectory_id=trial.predicted_best,
                created_at=now,
            )
        )
        st.participant.last_seen_at = now
        return {
            "trajectory_id": trial.predicted_best,
            "clip_url": ctx.clip_url(domain, trial.variant, trial.predicted_best),
        }


def log_play(
    *,
    ctx: ServerContext,
    token: str,
    kind: str,
    candidate_id: str | None = None,
    trajectory_id: int | None = None,
) -> dict[str, Any]:
    """Log that the participant played a clip (a candidate, the favorite or the predicted best)."""
    if kind not in PLAY_KINDS:
        raise InvalidInput(f"kind must be one of {list(PLAY_KINDS)}, got {kind!r}")
    if (candidate_id is None) == (trajectory_id is None):
        raise InvalidInput("send exactly one of candidate_id and trajectory_id")
    with ctx.db.write() as s:
        st = _load(s, ctx, token=token)
        _require_step(ctx, st, "ranking", "playing a clip")
        trial = st.trial
        assert trial is not None and st.query is not None
        if candidate_id is not None:
            row = s.scalar(
                select(Candidate)
                .join(Query, Candidate.query_id == Query.id)
                .where(Candidate.id == candidate_id, Query.trial_id == trial.id)
            )
            if row is None:
                raise InvalidInput(f"candidate {candidate_id!r} was not shown in this trial")
            trajectory_id = row.trajectory_id
        assert trajectory_id is not None
        if kind == "candidate" and candidate_id is None:
            ids = {c.trajectory_id: c.id for c in st.candidates}
            if trajectory_id not in ids:
                raise InvalidInput(
                    f"trajectory_id {trajectory_id} is not a candidate of the current query"
                )
            candidate_id = ids[trajectory_id]
        elif kind == "favorite" and trajectory_id != trial.favorite_trajectory_id:
            raise InvalidInput(
                f"trajectory_id {trajectory_id} is not the current favorite "
                f"({trial.favorite_trajectory_id})"
            )
        elif kind == "predicted_best":
            seen = s.scalar(
                select(PredictedBestView.id)
                .where(
                    PredictedBestView.trial_id == trial.id,
                    PredictedBestView.trajectory_id == trajectory_id,
                )
                .limit(1)
            )
            if seen is None:
                raise InvalidInput(
                    f"trajectory_id {trajectory_id} has not been shown as the predicted best in "
                    "this trial (request GET /api/v1/session/predicted-best first)"
                )
        now = utcnow()
        event = PlayEvent(
            participant_id=st.participant.id,
            trial_id=trial.id,
            query_id=st.query.id,
            iteration=trial.iterations,
            kind=kind,
            candidate_id=candidate_id,
            trajectory_id=trajectory_id,
            created_at=now,
        )
        s.add(event)
        st.participant.last_seen_at = now
        s.flush()
        return {
            "id": event.id,
            "kind": kind,
            "candidate_id": candidate_id,
            "trajectory_id": trajectory_id,
            "iteration": trial.iterations,
            "created_at": now,
        }


def log_client_event(
    *,
    ctx: ServerContext,
    token: str,
    client_event_id: str,
    kind: str,
    message: str,
    clip_url: str | None = None,
) -> dict[str, Any]:
    """Store what the participant's browser reports (e.g. a clip that would not load).

    Accepted at any step, with where the session was at the time; a resend
    with the same ``client_event_id`` is stored once and answered the same.
    """
    if kind not in CLIENT_EVENT_KINDS:
        raise InvalidInput(f"kind must be one of {list(CLIENT_EVENT_KINDS)}, got {kind!r}")
    with ctx.db.write() as s:
        st = _load(s, ctx, token=token)
        event = s.scalar(
            select(ClientEvent).where(
                ClientEvent.participant_id == st.participant.id,
                ClientEvent.client_event_id == client_event_id,
            )
        )
        if event is not None:
            if (event.kind, event.message, event.clip_url) != (kind, message, clip_url):
                raise _conflict(
                    ctx,
                    st,
                    Conflict,
                    f"client_event_id {client_event_id!r} was already used for a different "
                    "event; send a new id for a new event",
                )
        else:
            now = utcnow()
            trial = st.trial
            event = ClientEvent(
                participant_id=st.participant.id,
                client_event_id=client_event_id,
                step=st.step,
                trial_id=trial.id if trial is not None else None,
                query_id=st.query.id if st.query is not None else None,
                iteration=trial.iterations if trial is not None else None,
                kind=kind,
                clip_url=clip_url,
                message=message,
                created_at=now,
            )
            s.add(event)
            st.participant.last_seen_at = now
            s.flush()
        return {
            "id": event.id,
            "client_event_id": event.client_event_id,
            "kind": event.kind,
            "step": event.step,
            "trial_id": event.trial_id,
            "iteration": event.iteration,
            "created_at": event.created_at,
        }


def answer_questionnaire(
    *, ctx: ServerContext, token: str, answers: Mapping[str, Any]
) -> dict[str, Any]:
    def prepare(s: Session, st: _State) -> _Plan:
        _require_step(ctx, st, "questionnaire", "questionnaire answers")
        trial = st.trial
        q = st.protocol.questionnaire
        assert trial is not None and q is not None
        items = _questionnaire_items(st.protocol, trial)
        ids = [item.id for item in items]
        problems = []
        missing = [i for i in ids if i not in answers]
        unknown = sorted(set(answers) - set(ids))
        if missing:
            problems.append(f"missing answers for items {missing}")
        if unknown:
            problems.append(f"unknown items {unknown}")
        for item_id in ids:
            value = answers.get(item_id)
            if item_id not in answers:
                continue
            if isinstance(value, bool) or not isinstance(value, int):
                problems.append(f"{item_id}: answer must be an integer, got {value!r}")
            elif not q.scale.min <= value <= q.scale.max:
                problems.append(
                    f"{item_id}: {value} is outside the scale {q.scale.min}..{q.scale.max}"
                )
        if problems:
            raise InvalidAnswers("questionnaire: " + "; ".join(problems))

        def mutate(s: Session, st: _State, now: datetime) -> None:
            current = st.trial
            assert current is not None
            for position, item in enumerate(items):
                s.add(
                    QuestionnaireAnswer(
                        participant_id=st.participant.id,
                        trial_id=current.id,
                        item_id=item.id,
                        construct=item.construct_name,
                        display_position=position,
                        value=int(answers[item.id]),
                        submitted_at=now,
                    )
                )
            current.questionnaire_done_at = now

        return _plan_transition(ctx, st, _after_trial(st, trial.position), mutate)

    return _run(ctx, token, prepare)


def rank_block(*, ctx: ServerContext, token: str, ranking: Sequence[str]) -> dict[str, Any]:
    ranking = list(ranking)

    def prepare(s: Session, st: _State) -> _Plan:
        _require_step(ctx, st, "block_ranking", "a block ranking")
        trial = st.trial
        assert trial is not None
        block_trials = st.block_trials(trial.block_position)
        _check_ranking(ranking, [t.id for t in block_trials], what="trial")

        def mutate(s: Session, st: _State, now: datetime) -> None:
            for position, trial_id in enumerate(ranking):
                s.add(
                    BlockRankingAnswer(
                        participant_id=st.participant.id,
                        block_position=trial.block_position,
                        block_name=trial.block_name,
                        trial_id=trial_id,
                        position=position,
                        submitted_at=now,
                    )
                )

        return _plan_transition(ctx, st, _after_block(st, trial.position), mutate)

    return _run(ctx, token, prepare)
