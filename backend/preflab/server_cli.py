"""Study-server commands: serve, export, verify, admin, study, domains and db.

Heavy imports (FastAPI, SQLAlchemy, uvicorn) happen inside the handlers so that
``preflab --help`` stays fast.
"""

from __future__ import annotations

import argparse
import importlib
import json
import os
import secrets
import sys
from pathlib import Path
from typing import Any

DEMO_STUDY_NAME = "Demo: quick pilot (synthetic domain)"
# The demo with clips (study_protocols/robot-demo.yaml), when the robot domains are built.
DEMO_ROBOTS_NAME = "Demo: two robots (JACO handover, Blossom gesture)"
DEMO_ROBOT_DOMAINS = ("jaco-handover", "blossom-gesture")
DEMO_LABELS = ("demo-1", "demo-2", "demo-3")
DEV_TOKEN_FILE = Path("var/dev-admin-token")


def register(subparsers: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    serve = subparsers.add_parser("serve", help="run the study server (uvicorn)")
    serve.add_argument("--host", default="127.0.0.1")
    serve.add_argument("--port", type=int, default=8000)
    serve.add_argument("--workers", type=int, default=1, help="server processes (default 1)")
    serve.add_argument(
        "--dev",
        action="store_true",
        help="development mode: without a configured researcher token, use a generated one "
        f"(kept in {DEV_TOKEN_FILE})",
    )
    serve.add_argument(
        "--demo",
        action="store_true",
        help="ensure a demo study (two robots with clips when their domains are built, else "
        "quick-pilot on a synthetic domain) and print its links",
    )
    serve.add_argument("--log-level", default="info")
    serve.set_defaults(handler=_serve)

    export = subparsers.add_parser("export", help="write a study's CSV tables and dictionary")
    export.add_argument("study_id", type=int)
    export.add_argument("--out", type=Path, required=True, help="folder to write into")
    export.add_argument("--zip", action="store_true", help="write one zip file into --out")
    export.set_defaults(handler=_export)

    verify = subparsers.add_parser(
        "verify",
        help="replay every trial of a study from its seed and compare with the stored state",
    )
    verify.add_argument("study_id", type=int)
    verify.set_defaults(handler=_verify)

    admin = subparsers.add_parser("admin", help="researcher tokens")
    admin_sub = admin.add_subparsers(dest="admin_command", metavar="ACTION", required=True)
    admin_sub.add_parser(
        "token",
        help="print a new random token for PREFLAB_ADMIN_TOKEN (256 bits; nothing is stored)",
    ).set_defaults(handler=_print_token)
    create = admin_sub.add_parser("create-token", help="create a researcher token (printed once)")
    create.add_argument("--name", default="researcher", help="who or what the token is for")
    create.set_defaults(handler=_create_token)
    admin_sub.add_parser("list-tokens", help="list researcher tokens").set_defaults(
        handler=_list_tokens
    )
    revoke = admin_sub.add_parser("revoke-token", help="revoke a researcher token by id")
    revoke.add_argument("token_id", type=int)
    revoke.set_defaults(handler=_revoke_token)

    study = subparsers.add_parser("study", help="create and list studies, add participants")
    study_sub = study.add_subparsers(dest="study_command", metavar="ACTION", required=True)
    screate = study_sub.add_parser("create", help="create a study from a protocol")
    screate.add_argument("protocol", help="file name in study_protocols/ or a path to YAML")
    screate.add_argument("--name")
    screate.add_argument(
        "--allow-duplicate-name",
        action="store_true",
        help="create it even if another study already has this name",
    )
    screate.set_defaults(handler=_study_create)
    study_sub.add_parser("list", help="list studies").set_defaults(handler=_study_list)
    svalidate = study_sub.add_parser(
        "validate", help="check a protocol file: every problem, or how its design balances"
    )
    svalidate.add_argument("protocol", help="file name in the protocols folder or a path")
    svalidate.set_defaults(handler=_study_validate)
    sref = study_sub.add_parser(
        "reference", help="write the protocol reference (every key) generated from the schema"
    )
    sref.add_argument("--out", type=Path, default=None, help="file to write (default: print)")
    sref.set_defaults(handler=_study_reference)
    padd = study_sub.add_parser("add-participants", help="create participants, print links")
    padd.add_argument("study_id", type=int)
    padd.add_argument("--count", type=int)
    padd.add_argument("--labels", nargs="+")
    padd.add_argument(
        "--base-url",
        default=None,
        help="where participants reach the server, for their links (default: "
        "PREFLAB_PUBLIC_URL; one of the two is needed)",
    )
    padd.add_argument(
        "--tsv",
        action="store_true",
        help="print label, link and condition order tab-separated, without a header (scripts)",
    )
    padd.set_defaults(handler=_add_participants)

    domains = subparsers.add_parser(
        "domains", help="list domains, build, import or write domain files"
    )
    domains_sub = domains.add_subparsers(dest="domains_command", metavar="ACTION", required=True)
    domains_sub.add_parser("list", help="list registered domains").set_defaults(
        handler=_domains_list
    )
    synth = domains_sub.add_parser(
        "synthetic", help="write a synthetic domain file (seeded points in the unit ball)"
    )
    synth.add_argument("--dim", type=int, required=True)
    synth.add_argument("--n-items", type=int, default=1500)
    synth.add_argument("--seed", type=int, default=0)
    synth.add_argument("--name", help="default: synthetic-d<dim>-n<n>-s<seed>")
    synth.add_argument("--out", type=Path, help="folder (default: the domains folder)")
    synth.set_defaults(handler=_domains_synthetic)
    # The builders live with the robots (heavy, optional imports); looked up by name like
    # the other command modules in preflab.cli.
    robots_cli = importlib.import_module("preflab_robots.cli")
    robots_cli.add_domain_build(domains_sub)
    robots_cli.add_domain_import(domains_sub)

    openapi = subparsers.add_parser(
        "openapi",
        help="print the server's OpenAPI document as JSON (built without serving; "
        "the front end's API types are generated from it)",
    )
    openapi.add_argument("--out", type=Path, help="write to this file instead of stdout")
    openapi.set_defaults(handler=_openapi)

    db = subparsers.add_parser("db", help="database schema")
    db_sub = db.add_subparsers(dest="db_command", metavar="ACTION", required=True)
    db_sub.add_parser("upgrade", help="apply pending migrations").set_defaults(handler=_db_upgrade)
    backup = db_sub.add_parser(
        "backup",
        help="copy the database to OUT while the server runs (SQLite: online backup API; "
        "PostgreSQL: pg_dump, custom format); never overwrites",
    )
    backup.add_argument("out", type=Path)
    backup.set_defaults(handler=_db_backup)
    db_sub.add_parser("current", help="show the schema revision").set_defaults(handler=_db_current)


# ------------------------------------------------------------------ helpers


def _fail(message: str) -> int:
    print(f"error: {message}", file=sys.stderr)
    return 2


def _settings(**overrides: Any) -> Any:
    from preflab.settings import Settings

    return Settings(**overrides)


def _context(settings: Any) -> Any:
    """A ServerContext for commands that use the services without serving HTTP."""
    from preflab.db.engine import Database
    from preflab.db.migrate import ensure_schema
    from preflab.domains import DomainRegistry
    from preflab.services.context import ServerContext

    db = Database(settings.database_url)
    ensure_schema(db.engine, settings.database_url, auto_migrate=settings.auto_migrate)
    return ServerContext(settings=settings, db=db, domains=DomainRegistry(settings.domains_dir))


def _guard(fn: Any) -> Any:
    """Turn PrefLab errors into one clear line on stderr and exit status 2."""

    def run(args: argparse.Namespace) -> int:
        from preflab.errors import PrefLabError

        try:
            return int(fn(args) or 0)
        except PrefLabError as exc:
            return _fail(exc.message)

    return run


# ----------------------------------------------------------------- commands


@_guard
def _serve(args: argparse.Namespace) -> int:
    from preflab import http_server
    from preflab.enums import ApiDocs
    from preflab.errors import ConfigurationError
    from preflab.services.auth import check_admin_token, count_active_tokens
    from preflab.settings import DEFAULT_DATABASE_URL

    if args.dev:
        os.environ["PREFLAB_DEV"] = "true"
    settings = _settings()
    ctx = _context(settings)
    try:
        stored = count_active_tokens(db=ctx.db)
        try:
            check_admin_token(settings, stored_tokens=stored)
        except ConfigurationError as exc:
            return _fail(exc.message)
        configured = bool(settings.admin_token and settings.admin_token.get_secret_value())
        dev_token = None
        if not configured and stored == 0:
            dev_token = _dev_token()
            # The worker processes read their settings from the environment.
            os.environ["PREFLAB_ADMIN_TOKEN"] = dev_token
        base = f"http://{'127.0.0.1' if args.host in ('0.0.0.0', '::') else args.host}:{args.port}"
        print(f"PrefLab study server on {base}  (database: {_redacted(settings.database_url)})")
        if args.demo:
            if settings.database_url != DEFAULT_DATABASE_URL:
                print("note: --demo uses the configured database, not the SQLite default")
            _ensure_demo(ctx, base)
        if dev_token:
            print(f"Researcher token (dev): {dev_token}")
        elif args.demo and settings.admin_token is not None:
            print(f"Researcher token: {settings.admin_token.get_secret_value()}")
        if not settings.dev and not settings.public_url and args.host not in ("127.0.0.1", "::1"):
            print(
                "note: PREFLAB_PUBLIC_URL is not set, so participant links are made only for "
                f"requests to {settings.allowed_hosts} (PREFLAB_ALLOWED_HOSTS); set it to the "
                "address participants use"
            )
        print(f"Dashboard: {base}/admin")
        if settings.api_docs_mode != ApiDocs.off:
            print(f"API docs:  {base}/docs")
        sys.stdout.flush()
    finally:
        ctx.db.dispose()
    config = http_server.server_config(
        "preflab.app:create_app_from_env",
        settings,
        factory=True,
        host=args.host,
        port=args.port,
        workers=args.workers,
        log_level=args.log_level,
    )
    http_server.run(config)
    return 0


def _dev_token() -> str:
    """The development token: generated once, then reused so printed links stay valid."""
    if DEV_TOKEN_FILE.is_file():
        token = DEV_TOKEN_FILE.read_text().strip()
        if token:
            return token
    DEV_TOKEN_FILE.parent.mkdir(parents=True, exist_ok=True)
    token = "dev_" + secrets.token_urlsafe(24)
    fd = os.open(DEV_TOKEN_FILE, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(token + "\n")
    return token


def _ensure_demo(ctx: Any, base: str) -> None:
    from sqlalchemy import select

    from preflab.db.models import Study
    from preflab.services import participants, studies

    robots, missing = _demo_robots(ctx)
    if robots:
        name, protocol, what = DEMO_ROBOTS_NAME, "robot-demo", "robot-demo with clips"
    else:
        name, protocol, what = DEMO_STUDY_NAME, "quick-pilot", "quick-pilot on synthetic-d6"
        print(f"note: the demo runs on a synthetic domain without clips ({missing})")
    with ctx.db.read() as s:
        study_id = s.scalar(select(Study.id).where(Study.name == name).order_by(Study.id))
    if study_id is None:
        study_id = studies.create_study(ctx=ctx, protocol=protocol, name=name)["id"]
        print(f"Created demo study {study_id} ({what})")
    else:
        print(f"Demo study {study_id} ({what})")
    people = participants.create_participants(
        ctx=ctx, study_id=study_id, labels=list(DEMO_LABELS), base_url=base
    )
    print("Participant links:")
    for p in people:
        print(f"  {p['label']}: {p['url']}")


def _demo_robots(ctx: Any) -> tuple[bool, str]:
    """Whether the robot demo can run here (its domains built, clips on), else why not."""
    import importlib.util

    if not ctx.settings.clips_enabled:
        return False, "clips are off (PREFLAB_CLIPS_ENABLED)"
    if importlib.util.find_spec("preflab_robots") is None:
        return False, "the robots package is not installed"
    names = ctx.domains.names()
    absent = [d for d in DEMO_ROBOT_DOMAINS if d not in names or not ctx.domains.get(d).has_clips]
    if absent:
        return False, (
            f"{' and '.join(absent)} not built in {ctx.settings.domains_dir}; "
            "`preflab robots build --domain all` builds them"
        )
    return True, ""


def _redacted(url: str) -> str:
    from sqlalchemy.engine import make_url

    return make_url(url).render_as_string(hide_password=True)


def _openapi(args: argparse.Namespace) -> int:
    from preflab.app import openapi_document

    text = json.dumps(openapi_document(), indent=2) + "\n"
    if args.out is None:
        sys.stdout.write(text)
    else:
        args.out.write_text(text)
    return 0


@_guard
def _export(args: argparse.Namespace) -> int:
    from preflab.services import export

    ctx = _context(_settings())
    try:
        if args.zip:
            args.out.mkdir(parents=True, exist_ok=True)
            path = args.out / f"study-{args.study_id}.zip"
            path.write_bytes(export.export_zip(ctx=ctx, study_id=args.study_id))
            print(path)
        else:
            for path in export.export_to_dir(ctx=ctx, study_id=args.study_id, out=args.out):
                print(path)
    finally:
        ctx.db.dispose()
    return 0


@_guard
def _verify(args: argparse.Namespace) -> int:
    from preflab.services.replay import verify_study

    ctx = _context(_settings())
    try:
        reports = verify_study(ctx=ctx, study_id=args.study_id)
    finally:
        ctx.db.dispose()
    bad = [r for r in reports if not r["match"]]
    for r in reports:
        status = "ok" if r["match"] else "MISMATCH"
        print(f"{r['trial_id']}  {r['algorithm']:<9} rankings={r['n_rankings']:<3} {status}")
        for problem in r["problems"]:
            print(f"    {problem}")
    print(f"{len(reports) - len(bad)} of {len(reports)} trials reproduce their stored state")
    return 1 if bad else 0


def _print_token(args: argparse.Namespace) -> int:
    from preflab.services.auth import generated_admin_token

    print(generated_admin_token())
    return 0


@_guard
def _create_token(args: argparse.Namespace) -> int:
    from preflab.services.auth import create_admin_token

    ctx = _context(_settings())
    try:
        token_id, token = create_admin_token(db=ctx.db, name=args.name)
    finally:
        ctx.db.dispose()
    print(f"Researcher token {token_id} ({args.name}); it is shown only now:")
    print(token)
    return 0


@_guard
def _list_tokens(args: argparse.Namespace) -> int:
    from preflab.services.auth import list_admin_tokens

    ctx = _context(_settings())
    try:
        for t in list_admin_tokens(db=ctx.db):
            state = f"revoked {t['revoked_at']:%Y-%m-%d}" if t["revoked_at"] else "active"
            print(
                f"{t['id']:>4}  {t['name']:<24} created {t['created_at']:%Y-%m-%d %H:%M}  {state}"
            )
    finally:
        ctx.db.dispose()
    return 0


@_guard
def _revoke_token(args: argparse.Namespace) -> int:
    from preflab.services.auth import revoke_admin_token

    ctx = _context(_settings())
    try:
        revoke_admin_token(db=ctx.db, token_id=args.token_id)
    finally:
        ctx.db.dispose()
    print(f"revoked researcher token {args.token_id}")
    return 0


@_guard
def _study_create(args: argparse.Namespace) -> int:
    from preflab.services import studies

    spec = args.protocol
    path = Path(spec)
    source_name = None
    if path.suffix in {".yaml", ".yml"} and path.is_file() and path.parent != Path("."):
        spec, source_name = path.read_text(encoding="utf-8"), str(path)
    ctx = _context(_settings())
    try:
        study = studies.create_study(
            ctx=ctx,
            protocol=spec,
            name=args.name,
            source_name=source_name,
            allow_duplicate_name=args.allow_duplicate_name,  # people are asked first
        )
    finally:
        ctx.db.dispose()
    print(f"created study {study['id']}: {study['name']} (protocol {study['protocol_name']})")
    return 0


@_guard
def _study_list(args: argparse.Namespace) -> int:
    from preflab.services import studies

    ctx = _context(_settings())
    try:
        rows = [
            (
                str(st["id"]),
                st["name"],
                st["protocol_name"],
                str(st["n_participants"]),
                "archived" if st.get("archived_at") else "",
            )
            for st in studies.list_studies(ctx=ctx)
        ]
        if not rows:
            print("no studies yet: create one with `preflab study create PROTOCOL`")
            return 0
        header = ("id", "name", "protocol", "participants", "")
        widths = [max(len(r[i]) for r in [header, *rows]) for i in range(len(header))]
        for row in [header, *rows]:
            cells = [
                row[0].rjust(widths[0]),
                *(row[i].ljust(widths[i]) for i in (1, 2)),
                row[3].rjust(widths[3]),
                row[4],
            ]
            print("  ".join(cells).rstrip())
    finally:
        ctx.db.dispose()
    return 0


def _study_reference(args: argparse.Namespace) -> int:
    from preflab.protocols.reference import reference_markdown

    text = reference_markdown(_settings().protocols_dir)
    if args.out is None:
        print(text, end="")
    else:
        args.out.write_text(text, encoding="utf-8")
        print(f"wrote {args.out}")
    return 0


@_guard
def _study_validate(args: argparse.Namespace) -> int:
    from preflab.services import studies

    spec = args.protocol
    path = Path(spec)
    text = path.read_text(encoding="utf-8") if path.is_file() else spec
    ctx = _context(_settings())
    try:
        result = studies.validate_protocol(
            ctx=ctx, protocol=text, source_name=str(path) if path.is_file() else None
        )
    finally:
        ctx.db.dispose()
    source = result["source"]
    if not result["ok"]:
        n = len(result["problems"])
        print(f"{source}: {n} problem{'s' if n != 1 else ''}:", file=sys.stderr)
        for pr in result["problems"]:
            where = f"line {pr['line']}" if pr.get("line") else ""
            if pr.get("line") and pr.get("column"):
                where += f", column {pr['column']}"
            field = pr.get("field") or ""
            place = ": ".join(x for x in (where, field) if x)
            print(f"  {place + ': ' if place else ''}{pr['message']}", file=sys.stderr)
        return 1
    print(f"{source}: valid")
    for line in result["design"]:
        print(f"  {line}")
    return 0


@_guard
def _add_participants(args: argparse.Namespace) -> int:
    from preflab.services import participants

    settings = _settings()
    base_url = args.base_url or settings.public_url
    if not base_url:
        return _fail(
            "the participants' links need the address they reach the server at: pass "
            "--base-url https://study.example.org (or set PREFLAB_PUBLIC_URL)"
        )
    if args.count is None and not args.labels:
        return _fail("say how many participants (--count N) or give their --labels")
    ctx = _context(settings)
    try:
        people = participants.create_participants(
            ctx=ctx,
            study_id=args.study_id,
            count=args.count,
            labels=args.labels,
            base_url=base_url,
        )
    finally:
        ctx.db.dispose()
    if args.tsv:
        for p in people:
            print(f"{p['label']}\t{p['url']}\t{p['condition_key']}")
        return 0
    width = max((len(p["label"]) for p in people), default=5)
    print(f"{'label':<{width}}  link  (condition order)")
    for p in people:
        print(f"{p['label']:<{width}}  {p['url']}  ({p['condition_key']})")
    return 0


@_guard
def _domains_list(args: argparse.Namespace) -> int:
    from preflab.domains import DomainRegistry

    registry = DomainRegistry(_settings().domains_dir)
    for d in registry.all():
        kind = d.stimulus_kind or "no stimuli"
        print(f"{d.name:<24} {d.n_items:>6} x {d.dim:<3} {kind:<10} {d.source}")
    return 0


@_guard
def _domains_synthetic(args: argparse.Namespace) -> int:
    from preflab.domains import synthetic_domain, write_domain_file

    name = args.name or f"synthetic-d{args.dim}-n{args.n_items}-s{args.seed}"
    if not name.startswith("synthetic-"):
        return _fail("a synthetic domain's name must start with 'synthetic-'")
    try:
        domain = synthetic_domain(args.dim, n_items=args.n_items, seed=args.seed, name=name)
    except ValueError as exc:
        return _fail(str(exc))
    out = args.out or _settings().domains_dir
    path = write_domain_file(domain, out / f"{name}.npz")
    print(
        json.dumps(
            {
                "path": str(path),
                "name": name,
                "dim": domain.dim,
                "n_items": domain.n_items,
                "fingerprint": domain.fingerprint,
            }
        )
    )
    return 0


@_guard
def _db_upgrade(args: argparse.Namespace) -> int:
    from preflab.db.migrate import head_revision, upgrade

    settings = _settings()
    upgrade(settings.database_url)
    print(f"{_redacted(settings.database_url)} is at revision {head_revision()}")
    return 0


@_guard
def _db_current(args: argparse.Namespace) -> int:
    from preflab.db.engine import Database
    from preflab.db.migrate import current_revision, head_revision

    settings = _settings()
    db = Database(settings.database_url)
    try:
        current = current_revision(db.engine)
    finally:
        db.dispose()
    print(f"current: {current or 'none (empty database)'}; code needs: {head_revision()}")
    return 0


@_guard
def _db_backup(args: argparse.Namespace) -> int:
    from preflab.db.backup import backup_database

    settings = _settings()
    out = backup_database(settings.database_url, args.out)
    print(f"backed up {_redacted(settings.database_url)} to {out}")
    return 0
