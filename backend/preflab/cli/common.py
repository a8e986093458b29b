"""What the command modules share: settings, a service context, and error handling.

Heavy imports (SQLAlchemy, the services) happen inside the functions, so that
``preflab --help`` stays fast.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, TypeAlias

if TYPE_CHECKING:
    from preflab.services.context import ServerContext
    from preflab.settings import Settings

# What ``ArgumentParser.add_subparsers`` returns: a command module's ``register`` takes it.
Subparsers: TypeAlias = "argparse._SubParsersAction[argparse.ArgumentParser]"
# A command's handler (``set_defaults(handler=...)``): parsed arguments -> exit status.
Handler: TypeAlias = Callable[[argparse.Namespace], int]


def fail(message: str) -> int:
    """Print one clear line on stderr; the exit status of a refused command (2)."""
    print(f"error: {message}", file=sys.stderr)
    return 2


def settings(**overrides: Any) -> Settings:
    """The server's settings (environment, then ``overrides``)."""
    from preflab.settings import Settings

    return Settings(**overrides)


def context(settings: Settings) -> ServerContext:
    """A ServerContext for commands that use the services without serving HTTP."""
    from preflab.db.engine import Database
    from preflab.db.migrate import ensure_schema
    from preflab.domains import DomainRegistry
    from preflab.services.context import ServerContext

    db = Database(settings.database_url)
    ensure_schema(db.engine, settings.database_url, auto_migrate=settings.auto_migrate)
    return ServerContext(settings=settings, db=db, domains=DomainRegistry(settings.domains_dir))


def guard(fn: Handler) -> Handler:
    """Turn PrefLab errors into one clear line on stderr and exit status 2."""

    def run(args: argparse.Namespace) -> int:
        from preflab.errors import PrefLabError

        try:
            return int(fn(args) or 0)
        except PrefLabError as exc:
            return fail(exc.message)

    return run


def redacted(url: str) -> str:
    """A database URL as it may be printed: without its password."""
    from sqlalchemy.engine import make_url

    return make_url(url).render_as_string(hide_password=True)
