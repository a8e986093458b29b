"""``preflab serve``: the study server, with a development token and a demo study on request.

Heavy imports (FastAPI, SQLAlchemy, uvicorn) happen inside the handlers so that
``preflab --help`` stays fast.
"""

from __future__ import annotations

import argparse
import os
import secrets
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from preflab.cli import common

if TYPE_CHECKING:
    from preflab.services.context import ServerContext
    from preflab.settings import Settings

DEMO_STUDY_NAME = "Demo: quick pilot (synthetic domain)"
# The demo with clips (study_protocols/robot-demo.yaml), when the robot domains are built.
DEMO_ROBOTS_NAME = "Demo: two robots (JACO handover, Blossom gesture)"
DEMO_ROBOT_DOMAINS = ("jaco-handover", "blossom-gesture")
DEMO_LABELS = ("demo-1", "demo-2", "demo-3")


def register(subparsers: common.Subparsers) -> None:
    serve = subparsers.add_parser(
        "serve",
        help="run the study server (uvicorn)",
        description="Run the study server: the participant app, the researcher dashboard and "
        "both APIs, on the database of PREFLAB_DATABASE_URL (SQLite by default).",
    )
    serve.add_argument(
        "--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1)"
    )
    serve.add_argument("--port", type=int, default=8000, help="port to listen on (default 8000)")
    serve.add_argument("--workers", type=int, default=1, help="server processes (default 1)")
    serve.add_argument(
        "--dev",
        action="store_true",
        help="development mode: without a configured researcher token, use a generated one "
        "(kept in dev-admin-token in the data folder: PREFLAB_HOME, in a checkout var/)",
    )
    serve.add_argument(
        "--demo",
        action="store_true",
        help="ensure a demo study (two robots with clips when their domains are built, else "
        "quick-pilot on a synthetic domain) and print its links",
    )
    serve.add_argument(
        "--log-level",
        default="info",
        help="uvicorn's log level: debug, info, warning, ... (default info)",
    )
    serve.set_defaults(handler=_serve)


@common.guard
def _serve(args: argparse.Namespace) -> int:
    from preflab import http_server

    if args.dev:
        os.environ["PREFLAB_DEV"] = "true"
    settings = common.settings()
    ctx = common.context(settings)
    try:
        refused = _announce(args, settings, ctx)
    finally:
        ctx.db.dispose()
    if refused:
        return refused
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


def _announce(args: argparse.Namespace, settings: Settings, ctx: ServerContext) -> int:
    """Check the researcher token, make the demo and print the addresses; 2: do not serve."""
    from preflab.errors import ConfigurationError
    from preflab.services.auth import check_admin_token, count_active_tokens
    from preflab.settings import default_database_url

    stored = count_active_tokens(db=ctx.db)
    try:
        check_admin_token(settings, stored_tokens=stored)
    except ConfigurationError as exc:
        return common.fail(exc.message)
    configured = bool(settings.admin_token and settings.admin_token.get_secret_value())
    dev_token = None
    if not configured and stored == 0:
        dev_token = _dev_token(settings.dev_token_file)
        # The worker processes read their settings from the environment.
        os.environ["PREFLAB_ADMIN_TOKEN"] = dev_token
    base = f"http://{'127.0.0.1' if args.host in ('0.0.0.0', '::') else args.host}:{args.port}"
    print(f"PrefLab study server on {base}  (database: {common.redacted(settings.database_url)})")
    if args.demo:
        if settings.database_url != default_database_url(settings.home):
            print("note: --demo uses the configured database, not the SQLite default")
        ensure_demo(ctx, base)
    if dev_token:
        print(f"Researcher token (dev): {dev_token}")
    elif args.demo and settings.admin_token is not None:
        print(f"Researcher token: {settings.admin_token.get_secret_value()}")
    _print_addresses(args, settings, base)
    sys.stdout.flush()
    return 0


def _print_addresses(args: argparse.Namespace, settings: Settings, base: str) -> None:
    from preflab.enums import ApiDocs

    if not settings.dev and not settings.public_url and args.host not in ("127.0.0.1", "::1"):
        print(
            "note: PREFLAB_PUBLIC_URL is not set, so participant links are made only for "
            f"requests to {settings.allowed_hosts} (PREFLAB_ALLOWED_HOSTS); set it to the "
            "address participants use"
        )
    print(f"Dashboard: {base}/admin")
    if settings.api_docs_mode != ApiDocs.off:
        print(f"API docs:  {base}/docs")


def _dev_token(path: Path) -> str:
    """The development token: generated once, then reused so printed links stay valid."""
    if path.is_file():
        token = path.read_text().strip()
        if token:
            return token
    path.parent.mkdir(parents=True, exist_ok=True)
    token = "dev_" + secrets.token_urlsafe(24)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(token + "\n")
    return token


def ensure_demo(ctx: ServerContext, base: str) -> None:
    """Create the demo study unless it exists, add its participants and print their links."""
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
        study_id = studies.create_study(ctx=ctx, protocol=protocol, name=name).id
        print(f"Created demo study {study_id} ({what})")
    else:
        print(f"Demo study {study_id} ({what})")
    people = participants.create_participants(
        ctx=ctx, study_id=study_id, labels=list(DEMO_LABELS), base_url=base
    )
    print("Participant links:")
    for p in people:
        print(f"  {p.label}: {p.url}")


def _demo_robots(ctx: ServerContext) -> tuple[bool, str]:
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
