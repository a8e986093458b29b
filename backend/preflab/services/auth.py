"""Who is asking: researcher tokens (created by `preflab admin create-token`, stored as
SHA-256 hashes) and participants' link tokens."""

from __future__ import annotations

import hashlib
import hmac
import secrets
from typing import Any

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from preflab.db.engine import Database
from preflab.db.models import AdminToken, Participant
from preflab.db.types import utcnow
from preflab.errors import ConfigurationError, NotFound, Unauthorized
from preflab.settings import Settings

TOKEN_PREFIX = "pfl_"


def hash_token(token: str) -> str:
    return hashlib.sha256(token.encode("utf-8")).hexdigest()


def new_token() -> str:
    return TOKEN_PREFIX + secrets.token_urlsafe(32)


def create_admin_token(*, db: Database, name: str) -> tuple[int, str]:
    """A new researcher token; the clear token is returned once and never stored."""
    token = new_token()
    with db.write() as s:
        row = AdminToken(name=name, token_hash=hash_token(token), created_at=utcnow())
        s.add(row)
        s.flush()
        return row.id, token


def list_admin_tokens(*, db: Database) -> list[dict[str, Any]]:
    with db.read() as s:
        rows = s.scalars(select(AdminToken).order_by(AdminToken.id))
        return [
            {"id": r.id, "name": r.name, "created_at": r.created_at, "revoked_at": r.revoked_at}
            for r in rows
        ]


def revoke_admin_token(*, db: Database, token_id: int) -> None:
    with db.write() as s:
        row = s.get(AdminToken, token_id)
        if row is None:
            raise NotFound(f"no researcher token with id {token_id}")
        if row.revoked_at is None:
            row.revoked_at = utcnow()


MIN_TOKEN_LENGTH = 16
# Values that appear in examples and templates; a study must not be guarded by one.
_DEFAULTS = {"admin", "secret", "password", "token", "default", "preflab", "test", "example"}


def weak_token_reason(token: str) -> str | None:
    """Why ``token`` is a default or guessable researcher token, or None if it is not."""
    normalised = "".join(ch for ch in token.lower() if ch.isalnum())
    if "changeme" in normalised or normalised in _DEFAULTS:
        return "a default placeholder value"
    if len(token.strip()) < MIN_TOKEN_LENGTH:
        return f"shorter than {MIN_TOKEN_LENGTH} characters"
    return None


def check_admin_token(settings: Settings, *, stored_tokens: int) -> None:
    """Outside development mode, refuse to run unguarded or with a default-looking token."""
    if settings.dev:
        return
    if settings.admin_token is not None:
        reason = weak_token_reason(settings.admin_token.get_secret_value())
        if reason:
            raise ConfigurationError(
                f"PREFLAB_ADMIN_TOKEN is {reason}, like a default secret: it would let anyone "
                "in. Set a random one (e.g. `python -c 'import secrets; "
                "print(secrets.token_urlsafe(32))'`), create one with `preflab admin "
                "create-token`, or start in development mode (--dev)"
            )
    elif stored_tokens == 0:
        raise ConfigurationError(
            "no researcher token is configured: set PREFLAB_ADMIN_TOKEN or create one with "
            "`preflab admin create-token`, or start in development mode (--dev)"
        )


def count_active_tokens(*, db: Database) -> int:
    with db.read() as s:
        return int(
            s.scalar(select(func.count(AdminToken.id)).where(AdminToken.revoked_at.is_(None))) or 0
        )


def verify_researcher(*, db: Database, settings: Settings, token: str | None) -> None:
    """Accept the configured token or any unrevoked stored one; else :class:`Unauthorized`."""
    if not token:
        raise Unauthorized("researcher endpoints need 'Authorization: Bearer <token>'")
    configured = settings.admin_token.get_secret_value() if settings.admin_token else None
    if configured and hmac.compare_digest(token.encode(), configured.encode()):
        return
    with db.read() as s:
        found = s.scalar(
            select(AdminToken.id).where(
                AdminToken.token_hash == hash_token(token), AdminToken.revoked_at.is_(None)
            )
        )
    if found is None:
        raise Unauthorized("the researcher token is not valid (unknown or revoked)")


def find_participant(s: Session, token: str) -> Participant:
    """The participant whose link token this is.

    Looked up by the token's hash (an index walk whose timing says nothing
    about how close a guess was), then compared in constant time.
    """
    participant = s.scalar(select(Participant).where(Participant.token_hash == hash_token(token)))
    if participant is None or not hmac.compare_digest(participant.token, token):
        raise Unauthorized("unknown participant token; use the link you were given")
    return participant


def researcher_name(*, db: Database, settings: Settings, token: str) -> str:
    """Who a (verified) researcher token belongs to, for records of what they did."""
    configured = settings.admin_token.get_secret_value() if settings.admin_token else None
    if configured and hmac.compare_digest(token.encode(), configured.encode()):
        return "the configured researcher token (PREFLAB_ADMIN_TOKEN)"
    with db.read() as s:
        name = s.scalar(select(AdminToken.name).where(AdminToken.token_hash == hash_token(token)))
    return f"researcher token {name!r}" if name else "an unknown researcher token"
