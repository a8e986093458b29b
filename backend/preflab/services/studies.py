"""Researcher use cases: studies, participants, protocols and domains."""

from __future__ import annotations

import secrets
import unicodedata
from collections.abc import Sequence
from typing import Any

import numpy as np
from sqlalchemy import func, select, update
from sqlalchemy.orm import Session

from preflab.db.models import Participant, Study, Trial
from preflab.db.types import utcnow
from preflab.errors import Conflict, InvalidInput, NotFound, PrefLabError, ProtocolError
from preflab.protocols import (
    LoadedProtocol,
    Protocol,
    assign_condition,
    condition_orders,
    list_protocol_files,
    load_protocol_file,
    resolve_protocol,
)
from preflab.services.auth import hash_token
from preflab.services.context import ServerContext
from preflab.services.lookups import participants_of, study_or_404, trials_of
from preflab.services.optimizer import TrialOptimizer, trial_seed

MAX_PARTICIPANTS_PER_REQUEST = 1000


# ------------------------------------------------------------------ protocols


def list_protocols(*, ctx: ServerContext) -> list[dict[str, Any]]:
    """The protocol files a study can be created from, each with its validation result."""
    out = []
    for path in list_protocol_files(ctx.settings.protocols_dir):
        entry: dict[str, Any] = {
            "file": path.name,
            "name": None,
            "title": None,
            "description": None,
            "error": None,
        }
        try:
            loaded = load_protocol_file(path)
            _check_domains(ctx, loaded)
        except PrefLabError as exc:
            entry["error"] = exc.message
        else:
            p = loaded.protocol
            entry.update(name=p.name, title=p.title, description=p.description)
        out.append(entry)
    return out


def _check_domains(ctx: ServerContext, loaded: LoadedProtocol) -> dict[str, str]:
    """Every block's domain must exist and fit the block; returns name -> fingerprint."""
    protocol = loaded.protocol
    problems: list[tuple[str, str]] = []
    fingerprints: dict[str, str] = {}
    for b, block in enumerate(protocol.blocks):
        try:
            domain = ctx.domains.get(block.domain)
        except NotFound as exc:
            problems.append((f"blocks.{b}.domain", exc.message))
            continue
        fingerprints[domain.name] = domain.fingerprint
        if domain.n_items < protocol.optimizer.k:
            problems.append(
                (
                    f"blocks.{b}.domain",
                    f"domain {domain.name!r} has {domain.n_items} items, fewer than k = "
                    f"{protocol.optimizer.k}",
                )
            )
        for v, variant in enumerate(block.variants):
            if not domain.accepts_variant(variant.name):
                problems.append(
                    (
                        f"blocks.{b}.variants.{v}.name",
                        f"domain {domain.name!r} has no variant {variant.name!r} "
                        f"(it has {domain.variants})",
                    )
                )
    if problems:
        lines = "\n".join(f"  {field}: {msg}" for field, msg in problems)
        raise ProtocolError(
            f"{loaded.source}: protocol does not fit the registered domains:\n{lines}",
            source=loaded.source,
            problems=[{"field": f, "line": None, "message": m} for f, m in problems],
        )
    return fingerprints


def _dry_run(ctx: ServerContext, loaded: LoadedProtocol, seed: int) -> None:
    """Run one short simulated trial of every (block, algorithm) before a study is accepted.

    The schema bounds every number, but only running the optimizer proves that
    its settings work together on the block's domain: without this, a protocol
    the optimizer cannot run would be accepted and then fail for every
    participant at their first trial. Each trial is a first query, a ranking of
    it, and the next query; every belief mean and query must be finite.
    """
    protocol = loaded.protocol
    problems: list[tuple[str, str]] = []
    for b, block in enumerate(protocol.blocks):
        domain = ctx.domains.get(block.domain)
        for a, algorithm in enumerate(block.algorithms):
            where = f"blocks.{b}.algorithms.{a}"
            try:
                opt = TrialOptimizer.fresh(
                    algorithm=algorithm,
                    dim=domain.dim,
                    settings=protocol.optimizer,
                    seed=trial_seed(study_seed=seed, participant_number=b, position=a),
                )
                for _ in range(2):
                    points, items = opt.ask(domain.features)
                    if not np.isfinite(points).all():
                        raise ValueError("the generator proposed a query that is not finite")
                    shown = domain.features[items]
                    opt.tell(shown, list(range(len(items))))
                    mean, _ = opt.estimate(domain.features)
                    if not np.isfinite(mean).all():
                        raise ValueError("the belief mean is not finite after a ranking")
            except Exception as exc:
                detail = str(exc).splitlines()[0][:200] if str(exc) else ""
                problems.append(
                    (
                        where,
                        f"dry run of block {block.name!r} with algorithm {algorithm!r} failed: "
                        f"{type(exc).__name__}{': ' + detail if detail else ''}",
                    )
                )
    if problems:
        lines = "\n".join(f"  {field}: {msg}" for field, msg in problems)
        raise ProtocolError(
            f"{loaded.source}: the optimizer cannot run this protocol:\n{lines}",
            source=loaded.source,
            problems=[{"field": f, "line": None, "message": m} for f, m in problems],
        )


# -------------------------------------------------------------------- studies


def create_study(*, ctx: ServerContext, protocol: str, name: str | None = None) -> dict[str, Any]:
    """Validate the protocol (file name or YAML text) against the domains, dry-run it, then
    store the study."""
    loaded = resolve_protocol(protocol, protocols_dir=ctx.settings.protocols_dir)
    fingerprints = _check_domains(ctx, loaded)
    p = loaded.protocol
    study_name = (name or p.title).strip()
    if not study_name or len(study_name) > 200:
        raise InvalidInput("name must have 1 to 200 characters")
    problem = hidden_characters(study_name)
    if problem:
        raise InvalidInput(f"name: {problem}")
    seed = p.seed if p.seed is not None else secrets.randbelow(2**31)
    _dry_run(ctx, loaded, seed)
    with ctx.db.write() as s:
        study = Study(
            name=study_name,
            protocol_name=p.name,
            protocol_source=loaded.source,
            protocol_yaml=loaded.text,
            protocol=p.model_dump(mode="json", by_alias=True),
            seed=seed,
            domains=fingerprints,
            created_at=utcnow(),
        )
        s.add(study)
        s.flush()
        return _study_public(ctx, s, study)


def _study_public(ctx: ServerContext, s: Session, study: Study) -> dict[str, Any]:
    protocol = ctx.protocol_of(study)
    counts = s.execute(
        select(Participant.step, func.count(Participant.id))
        .where(Participant.study_id == study.id)
        .group_by(Participant.step)
    ).all()
    by_step = {step: int(n) for step, n in counts}
    return {
        "id": study.id,
        "name": study.name,
        "protocol_name": study.protocol_name,
        "protocol_source": study.protocol_source,
        "title": protocol.title,
        "description": protocol.description,
        "seed": study.seed,
        "created_at": study.created_at,
        "counterbalancing": protocol.counterbalancing.method,
        "blocks": [
            {
                "name": b.name,
                "title": b.title,
                "domain": b.domain,
                "algorithms": list(b.algorithms),
                "variants": [v.name for v in b.variants],
            }
            for b in protocol.blocks
        ],
        "domains": dict(study.domains),
        "n_participants": sum(by_step.values()),
        "participants_by_step": by_step,
    }


def list_studies(*, ctx: ServerContext) -> list[dict[str, Any]]:
    with ctx.db.read() as s:
        return [_study_public(ctx, s, st) for st in s.scalars(select(Study).order_by(Study.id))]


def get_study(*, ctx: ServerContext, study_id: int, base_url: str) -> dict[str, Any]:
    """The study with every participant's progress and the fill of each condition order."""
    with ctx.db.read() as s:
        study = study_or_404(s, study_id)
        out = _study_public(ctx, s, study)
        participants = list_participants_in(ctx, s, study, base_url=base_url)
        out["participants"] = participants
        protocol = ctx.protocol_of(study)
        filled: dict[str, int] = {}
        for p in participants:
            filled[p["condition_key"]] = filled.get(p["condition_key"], 0) + 1
        if protocol.counterbalancing.method == "balanced_latin_square":
            out["conditions"] = [
                {"index": o.index, "key": o.key, "participants": filled.get(o.key, 0)}
                for o in condition_orders(protocol)
            ]
        else:
            out["conditions"] = [
                {"index": None, "key": key, "participants": n} for key, n in sorted(filled.items())
            ]
        return out


def get_study_protocol(*, ctx: ServerContext, study_id: int) -> tuple[str, str]:
    """(file name, YAML text) of the protocol a study was created with."""
    with ctx.db.read() as s:
        study = study_or_404(s, study_id)
        file_name = (
            study.protocol_source
            if study.protocol_source.endswith((".yaml", ".yml"))
            else f"{study.protocol_name}.yaml"
        )
        return file_name, study.protocol_yaml


# --------------------------------------------------------------- participants


def participant_url(base_url: str, token: str) -> str:
    return f"{base_url.rstrip('/')}/p/{token}"


def _participant_public(p: Participant, *, base_url: str) -> dict[str, Any]:
    return {
        "id": p.id,
        "label": p.label,
        "simulated": p.simulated,
        "token": p.token,
        "url": participant_url(base_url, p.token),
        "condition_index": p.condition_index,
        "condition_key": p.condition_key,
        "condition_order": p.condition_order,
        "created_at": p.created_at,
    }


def list_participants_in(
    ctx: ServerContext, s: Session, study: Study, *, base_url: str
) -> list[dict[str, Any]]:
    protocol = ctx.protocol_of(study)
    participants = participants_of(s, study.id)
    trials = trials_of(s, study.id)
    by_participant: dict[int, list[Trial]] = {}
    for t in trials:
        by_participant.setdefault(t.participant_id, []).append(t)
    out = []
    for p in participants:
        mine = by_participant.get(p.id, [])
        entry = _participant_public(p, base_url=base_url)
        current = (
            mine[p.trial_position]
            if p.step in ("ranking", "questionnaire", "block_ranking") and mine
            else None
        )
        entry.update(
            step=p.step,
            block_index=current.block_position if current else None,
            block_name=current.block_name if current else None,
            trial_id=current.id if current else None,
            trial_index=current.trial_index if current else None,
            algorithm=current.algorithm if current else None,
            variant=current.variant if current else None,
            iteration=current.iterations if current and p.step == "ranking" else None,
            trials_completed=sum(
                1
                for t in mine
                if t.status == "finished"
                and (t.questionnaire_done_at or not protocol.questionnaire)
            ),
            n_trials=len(mine),
            consented_at=p.consented_at,
            completed_at=p.completed_at,
            last_seen_at=p.last_seen_at,
        )
        out.append(entry)
    return out


def list_participants(*, ctx: ServerContext, study_id: int, base_url: str) -> list[dict[str, Any]]:
    with ctx.db.read() as s:
        return list_participants_in(ctx, s, study_or_404(s, study_id), base_url=base_url)


def create_participants(
    *,
    ctx: ServerContext,
    study_id: int,
    count: int | None = None,
    labels: Sequence[str] | None = None,
    simulated: bool = False,
    base_url: str,
) -> list[dict[str, Any]]:
    """Create participants (or return existing ones with the same labels), in request order.

    Each new participant gets the least-filled condition order at that moment,
    counted among participants of its own kind: simulated participants (pilots,
    load tests) never shift the balance of the real ones, nor the other way
    round. Creations for one study are serialised by a claim on the study row.
    """
    wanted = _wanted_labels(count, labels)
    with ctx.db.write() as s:
        claimed = s.execute(
            update(Study)
            .where(Study.id == study_id)
            .values(version=Study.version + 1)
            .execution_options(synchronize_session=False)
        )
        if claimed.rowcount != 1:  # type: ignore[attr-defined]
            raise NotFound(f"no study with id {study_id}")
        study = study_or_404(s, study_id)
        protocol = ctx.protocol_of(study)
        existing = {
            p.label: p
            for p in s.scalars(select(Participant).where(Participant.study_id == study_id))
        }
        counts: dict[str, int] = {}
        for p in existing.values():
            if p.simulated == simulated:
                counts[p.condition_key] = counts.get(p.condition_key, 0) + 1
        number = max((p.number for p in existing.values()), default=-1) + 1
        result = []
        for label in wanted:
            if label is None:
                label = _next_free_label(existing, number)
            elif label in existing:
                if existing[label].simulated != simulated:
                    kind = "a simulated" if existing[label].simulated else "a real"
                    raise Conflict(
                        f"label {label!r} belongs to {kind} participant of study {study_id}; "
                        "real and simulated participants need labels of their own"
                    )
                result.append(existing[label])
                continue
            p = _new_participant(
                s,
                study,
                protocol,
                label=label,
                number=number,
                counts=counts,
                simulated=simulated,
            )
            existing[label] = p
            counts[p.condition_key] = counts.get(p.condition_key, 0) + 1
            number += 1
            result.append(p)
        s.flush()
        return [_participant_public(p, base_url=base_url) for p in result]


def _wanted_labels(count: int | None, labels: Sequence[str] | None) -> list[str | None]:
    if labels is None:
        if count is None:
            raise InvalidInput("send 'count' (how many participants) and/or 'labels'")
        if not 1 <= count <= MAX_PARTICIPANTS_PER_REQUEST:
            raise InvalidInput(f"count must be in 1..{MAX_PARTICIPANTS_PER_REQUEST}, got {count}")
        return [None] * count
    cleaned = [label.strip() if isinstance(label, str) else label for label in labels]
    bad = [label for label in cleaned if not isinstance(label, str) or not 1 <= len(label) <= 100]
    if bad:
        raise InvalidInput(f"labels must be strings of 1 to 100 characters; bad: {bad}")
    for i, label in enumerate(cleaned):
        problem = hidden_characters(label)
        if problem:
            raise InvalidInput(f"labels.{i}: {problem}")
    if len(cleaned) > MAX_PARTICIPANTS_PER_REQUEST:
        raise InvalidInput(f"at most {MAX_PARTICIPANTS_PER_REQUEST} labels per request")
    dupes = sorted({label for label in cleaned if cleaned.count(label) > 1})
    if dupes:
        raise InvalidInput(f"labels repeat within the request: {dupes}")
    if count is not None and count != len(cleaned):
        raise InvalidInput(f"count ({count}) differs from the number of labels ({len(cleaned)})")
    return list(cleaned)


def hidden_characters(text: str) -> str | None:
    """What is wrong with ``text`` as a name shown to people, or None.

    Control characters, and format characters (Unicode category Cf): bidi overrides
    such as U+202E, which make a label display reversed, and zero-width ones,
    which make two different labels look the same on the dashboard and in exports.
    """
    for ch in text:
        category = unicodedata.category(ch)
        if category in ("Cc", "Cf"):
            kind = "a control" if category == "Cc" else "an invisible or direction-changing"
            name = unicodedata.name(ch, "unnamed")
            return f"contains {kind} character (U+{ord(ch):04X} {name})"
    return None


def _next_free_label(existing: dict[str, Participant], number: int) -> str:
    n = number + 1
    while f"P{n:03d}" in existing:
        n += 1
    return f"P{n:03d}"


def _new_participant(
    s: Session,
    study: Study,
    protocol: Protocol,
    *,
    label: str,
    number: int,
    counts: dict[str, int],
    simulated: bool,
) -> Participant:
    order = assign_condition(protocol, counts=counts, seed=study.seed, participant_number=number)
    token = secrets.token_urlsafe(24)  # 192 random bits
    p = Participant(
        study_id=study.id,
        number=number,
        label=label,
        token=token,
        token_hash=hash_token(token),
        simulated=simulated,
        condition_index=order.index,
        condition_key=order.key,
        condition_order=order.to_json(),
        step="consent",
        trial_position=0,
        created_at=utcnow(),
        version=0,
    )
    s.add(p)
    s.flush()
    position = 0
    for block_position, block in enumerate(order.blocks):
        domain = protocol.block(block.name).domain
        for trial_index, planned in enumerate(block.trials):
            s.add(
                Trial(
                    participant_id=p.id,
                    position=position,
                    block_position=block_position,
                    block_name=block.name,
                    trial_index=trial_index,
                    algorithm=planned.algorithm,
                    variant=planned.variant,
                    domain=domain,
                    seed=trial_seed(
                        study_seed=study.seed, participant_number=number, position=position
                    ),
                    status="pending",
                )
            )
            position += 1
    return p


# -------------------------------------------------------------------- domains


def _domain_public(domain: Any) -> dict[str, Any]:
    return {
        "name": domain.name,
        "dim": domain.dim,
        "n_items": domain.n_items,
        "variants": domain.variants,
        "synthetic": domain.synthetic,
        "has_clips": domain.has_clips,
        "description": domain.description,
        "source": domain.source,
        "fingerprint": domain.fingerprint,
    }


def list_domains(*, ctx: ServerContext) -> list[dict[str, Any]]:
    return [_domain_public(d) for d in ctx.domains.all()]


def get_domain(*, ctx: ServerContext, name: str) -> dict[str, Any]:
    domain = ctx.domains.get(name)
    return {
        **_domain_public(domain),
        "metadata": domain.metadata,
        "features": domain.features.tolist(),
    }
