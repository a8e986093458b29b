"""Researcher use cases: studies, participants, protocols and domains."""

from __future__ import annotations

import secrets

import numpy as np
from sqlalchemy import func, select
from sqlalchemy.orm import Session

from preflab.db.models import Participant, Study
from preflab.db.types import utcnow
from preflab.domains import Domain
from preflab.errors import Conflict, InvalidInput, NotFound, PrefLabError, ProtocolError
from preflab.protocols import (
    LoadedProtocol,
    condition_orders,
    list_protocol_files,
    load_protocol_file,
    resolve_protocol,
)
from preflab.protocols.counterbalance import describe_design
from preflab.protocols.loader import protocol_error, suggestion
from preflab.schemas.researcher import (
    BlockSummary,
    ConditionFill,
    DomainDetail,
    DomainPublic,
    ProtocolFile,
    ProtocolProblem,
    ProtocolValidation,
    StudyDetail,
    StudyProtocol,
    StudyPublic,
)
from preflab.services.context import ServerContext
from preflab.services.enrolment import enrolment_state, join_path
from preflab.services.lookups import study_or_404
from preflab.services.optimizer import TrialOptimizer, trial_seed
from preflab.services.participants import list_participants_in, places_of
from preflab.services.prerender import prerender_new_study
from preflab.text import WRITING_MARKS, hidden_characters

MAX_PARTICIPANTS_PER_REQUEST = 1000


# ------------------------------------------------------------------ protocols


def list_protocols(*, ctx: ServerContext) -> list[ProtocolFile]:
    """The protocol files a study can be created from, each with its validation result."""
    out = []
    directory = str(ctx.settings.protocols_dir)
    for path in list_protocol_files(ctx.settings.protocols_dir):
        try:
            loaded = load_protocol_file(path)
            _check_domains(ctx, loaded)
        except PrefLabError as exc:
            entry = ProtocolFile(
                file=path.name,
                directory=directory,
                name=None,
                title=None,
                description=None,
                error=exc.message,
            )
        else:
            p = loaded.protocol
            entry = ProtocolFile(
                file=path.name,
                directory=directory,
                name=p.name,
                title=p.title,
                description=p.description,
                error=None,
            )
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
        except NotFound:
            known = [d.name for d in ctx.domains.all()]
            problems.append(
                (
                    f"blocks.{b}.domain",
                    f"unknown domain {block.domain!r}{suggestion(block.domain, known)} "
                    f"(registered: {', '.join(known)})",
                )
            )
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
                        f"domain {domain.name!r} has no variant {variant.name!r}"
                        f"{suggestion(variant.name, domain.variants)} "
                        f"(it has {', '.join(domain.variants)})",
                    )
                )
    if problems:
        raise protocol_error(loaded.source, loaded.text, problems)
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
        raise protocol_error(loaded.source, loaded.text, problems)


def validate_protocol(
    *, ctx: ServerContext, protocol: str, source_name: str | None = None
) -> ProtocolValidation:
    """Every problem of a protocol (file name or YAML text), or how its design balances.

    ``source_name`` names pasted text in the messages (e.g. the file it came from)."""
    protocols_dir = str(ctx.settings.protocols_dir)
    try:
        loaded = resolve_protocol(
            protocol, protocols_dir=ctx.settings.protocols_dir, source_name=source_name
        )
        _check_domains(ctx, loaded)
        _dry_run(ctx, loaded, loaded.protocol.seed or 0)
    except ProtocolError as exc:
        return ProtocolValidation(
            ok=False,
            source=exc.source,
            problems=[ProtocolProblem.model_validate(p) for p in exc.problems],
            design=[],
            warnings=[],
            protocols_dir=protocols_dir,
        )
    summary = describe_design(loaded.protocol)
    return ProtocolValidation(
        ok=True,
        source=loaded.source,
        problems=[],
        design=summary.lines(),
        warnings=list(summary.warnings),
        protocols_dir=protocols_dir,
    )


# -------------------------------------------------------------------- studies


def create_study(
    *,
    ctx: ServerContext,
    protocol: str,
    name: str | None = None,
    source_name: str | None = None,
    allow_duplicate_name: bool = True,
) -> StudyPublic:
    """Validate the protocol (file name or YAML text) against the domains, dry-run it, then
    store the study. A name another study has needs ``allow_duplicate_name``."""
    loaded = resolve_protocol(
        protocol, protocols_dir=ctx.settings.protocols_dir, source_name=source_name
    )
    fingerprints = _check_domains(ctx, loaded)
    p = loaded.protocol
    study_name = (name or p.title).strip()
    if not study_name or len(study_name) > 200:
        raise InvalidInput("name must have 1 to 200 characters")
    # A name, but by default the protocol's title: the marks of right-to-left writing pass
    # as in the title (preflab.text), line breaks and everything else hidden do not.
    problem = hidden_characters(study_name, allow=WRITING_MARKS)
    if problem:
        raise InvalidInput(f"name: {problem}")
    if not allow_duplicate_name:
        with ctx.db.read() as s:
            same = s.scalar(select(Study.id).where(Study.name == study_name).limit(1))
        if same is not None:
            raise Conflict(
                f"study {same} is already called {study_name!r}; choose another name, or "
                "create it anyway (--allow-duplicate-name on the command line)"
            )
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
        public = _study_public(ctx, s, study)
    prerender_new_study(ctx, public.id)
    return public


def _study_public(ctx: ServerContext, s: Session, study: Study) -> StudyPublic:
    protocol = ctx.protocol_of(study)
    counts = s.execute(
        select(Participant.step, func.count(Participant.id))
        .where(Participant.study_id == study.id, Participant.preview.is_(False))
        .group_by(Participant.step)
    ).all()
    by_step = {step: int(n) for step, n in counts}
    return StudyPublic(
        id=study.id,
        name=study.name,
        protocol_name=study.protocol_name,
        protocol_source=study.protocol_source,
        title=protocol.title,
        description=protocol.description,
        seed=study.seed,
        created_at=study.created_at,
        counterbalancing=protocol.counterbalancing.method,
        blocks=[
            BlockSummary(
                name=b.name,
                title=b.title,
                domain=b.domain,
                algorithms=list(b.algorithms),
                variants=[v.name for v in b.variants],
            )
            for b in protocol.blocks
        ],
        domains=dict(study.domains),
        n_participants=sum(by_step.values()),
        participants_by_step=by_step,
        archived_at=study.archived_at,
    )


def list_studies(*, ctx: ServerContext) -> list[StudyPublic]:
    with ctx.db.read() as s:
        return [_study_public(ctx, s, st) for st in s.scalars(select(Study).order_by(Study.id))]


def get_study(*, ctx: ServerContext, study_id: int, base_url: str) -> StudyDetail:
    """The study with every participant's progress and the fill of each condition order."""
    with ctx.db.read() as s:
        study = study_or_404(s, study_id)
        participants = list_participants_in(ctx, s, study, base_url=base_url)
        protocol = ctx.protocol_of(study)
        filled: dict[str, int] = {}
        for p in participants:
            # A researcher's preview is not a participant of the study, even when assigned.
            if not p.preview:
                filled[p.condition_key] = filled.get(p.condition_key, 0) + 1
        places = places_of(s, study, protocol, simulated=False)

        def fill(index: int | None, key: str) -> ConditionFill:
            return ConditionFill(
                index=index,
                key=key,
                participants=filled.get(key, 0),
                completed=places.completed[key],
                active=places.active[key],
                dropped=places.dropped[key],
            )

        if protocol.counterbalancing.method == "balanced_latin_square":
            conditions = [fill(o.index, o.key) for o in condition_orders(protocol)]
        else:
            conditions = [fill(None, key) for key in sorted(filled)]
        return StudyDetail(
            **dict(_study_public(ctx, s, study)),
            participants=participants,
            conditions=conditions,
            join_url=base_url.rstrip("/") + join_path(study),
            enrolment=enrolment_state(ctx, s, study),
        )


def get_study_protocol(*, ctx: ServerContext, study_id: int) -> StudyProtocol:
    """The protocol a study was created with: its file name, its YAML text, and as the server
    runs it (validated, every default filled in)."""
    with ctx.db.read() as s:
        study = study_or_404(s, study_id)
        file_name = (
            study.protocol_source
            if study.protocol_source.endswith((".yaml", ".yml"))
            else f"{study.protocol_name}.yaml"
        )
        return StudyProtocol(
            file_name=file_name, yaml=study.protocol_yaml, protocol=dict(study.protocol)
        )


# -------------------------------------------------------------------- domains


def _domain_public(ctx: ServerContext, domain: Domain) -> DomainPublic:
    inspector = ctx.domains.inspector_of(domain) == "viser"
    return DomainPublic(
        name=domain.name,
        dim=domain.dim,
        n_items=domain.n_items,
        variants=domain.variants,
        synthetic=domain.synthetic,
        has_clips=domain.has_clips,
        stimulus_kind=domain.stimulus_kind,
        live_renderer=domain.live_renderer,
        # One inspector process shows one domain, started by the researcher (it loads
        # MuJoCo and the whole dataset, which the study server never does).
        inspector_url=ctx.settings.inspector_url if inspector else None,
        inspector_command=f"preflab inspect {domain.name}" if inspector else None,
        description=domain.description,
        source=domain.source,
        fingerprint=domain.fingerprint,
    )


def list_domains(*, ctx: ServerContext) -> list[DomainPublic]:
    return [_domain_public(ctx, d) for d in ctx.domains.all()]


def get_domain(*, ctx: ServerContext, name: str) -> DomainDetail:
    domain = ctx.domains.get(name)
    return DomainDetail(
        **dict(_domain_public(ctx, domain)),
        metadata=domain.metadata,
        features=domain.features.tolist(),
    )


def archive_study(*, ctx: ServerContext, study_id: int, archived: bool) -> StudyPublic:
    """Archive a study (read-only: no new participants, sessions cannot go on) or restore it."""
    with ctx.db.write() as s:
        study = study_or_404(s, study_id)
        study.archived_at = (study.archived_at or utcnow()) if archived else None
        s.flush()
        return _study_public(ctx, s, study)
