"""Who is asking: researcher tokens (created by `preflab admin create-token`, stored as
SHA-256 hashes) and participants' link tokens."""

from __future__ import annotations

import hashlib
import hmac
import math
import secrets
from datetime import datetime
from typing import TypedDict

from sqlalchemy import bindparam, func, select
from sqlalchemy.orm import Session

from preflab.db.engine import Database
from preflab.db.models import AdminToken, Participant, Study
from preflab.db.types import utcnow
from preflab.errors import ConfigurationError, NotFound, Unauthorized, UnknownCredential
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


class AdminTokenRow(TypedDict):
    """A researcher token as `preflab admin list-tokens` shows it (never the token itself)."""

    id: int
    name: str
    created_at: datetime
    revoked_at: datetime | None


def list_admin_tokens(*, db: Database) -> list[AdminTokenRow]:
    with db.read() as s:
        rows = s.scalars(select(AdminToken).order_by(AdminToken.id))
        return [
            AdminTokenRow(id=r.id, name=r.name, created_at=r.created_at, revoked_at=r.revoked_at)
            for r in rows
        ]


def revoke_admin_token(*, db: Database, token_id: int) -> None:
    with db.write() as s:
        row = s.get(AdminToken, token_id)
        if row is None:
            raise NotFound(f"no researcher token with id {token_id}")
        if row.revoked_at is None:
            row.revoked_at = utcnow()


# A researcher token guards every study's data, so a guess must be hopeless: at least
# 128 bits, as much as 22 random characters of Base64 (secrets.token_urlsafe(16)) or 32
# random hex digits. `preflab admin token` prints a 256-bit one.
MIN_TOKEN_BITS = 128
# Values that appear in examples and templates; a study must not be guarded by one.
_DEFAULTS = {"admin", "secret", "password", "token", "default", "preflab", "test", "example"}
# zxcvbn judges at most 72 characters (its matching is quadratic in the length); a longer
# token is judged by its start, which is enough when that start alone holds MIN_TOKEN_BITS.
_ESTIMATE_CHARS = 72


def _alphabet_bits(run: str) -> float:
    """Bits per character of a stretch no pattern explains, by the alphabet it draws from.

    A stretch of hex digits counts 4 bits a character, not the log2(36) of
    letters and digits, so 32 hex digits (128 random bits) count as 128.
    """
    hexdigits = set("0123456789abcdef")
    if set(run.lower()) <= hexdigits and (run.islower() or run.isupper() or run.isdigit()):
        return 3.32 if run.isdigit() else 4.0
    size = 0
    size += 26 if any(c.islower() for c in run) else 0
    size += 26 if any(c.isupper() for c in run) else 0
    size += 10 if any(c.isdigit() for c in run) else 0
    size += 2 if any(c in "-_" for c in run) else 0  # Base64url's two symbols
    size += 31 if any(not c.isalnum() and c not in "-_" for c in run) else 0
    return math.log2(max(size, 2))


def estimated_entropy_bits(token: str) -> float:
    """How many bits a guesser must search to find ``token``, estimated.

    zxcvbn splits the token into the patterns a guesser tries first (dictionary
    and common words, keyboard walks, repeats, sequences, years and dates) and
    prices each by its guesses; what no pattern explains counts as random
    characters of its alphabet. Words, walks and years so count for little.
    """
    from zxcvbn import zxcvbn

    bits = 0.0
    for match in zxcvbn(token[:_ESTIMATE_CHARS])["sequence"]:
        if match["pattern"] == "bruteforce":
            bits += len(match["token"]) * _alphabet_bits(match["token"])
        else:
            bits += math.log2(max(float(match["guesses"]), 1.0))
    return bits


def weak_token_reason(token: str) -> str | None:
    """Why ``token`` is a default or guessable researcher token, or None if it is not."""
    normalised = "".join(ch for ch in token.lower() if ch.isalnum())
    if "changeme" in normalised or normalised in _DEFAULTS:
        return "a default placeholder value"
    stripped = token.strip()
    if not stripped:
        return "empty"
    bits = estimated_entropy_bits(stripped)
    if bits < MIN_TOKEN_BITS:
        return (
            f"guessable: about {bits:.0f} bits of estimated entropy, where at least "
            f"{MIN_TOKEN_BITS} are needed (dictionary words, keyboard walks, years and "
            "repeats count for little)"
        )
    return None


def generated_admin_token() -> str:
    """A token for PREFLAB_ADMIN_TOKEN: 256 random bits (``preflab admin token``)."""
    return secrets.token_urlsafe(32)


def check_admin_token(settings: Settings, *, stored_tokens: int) -> None:
    """Outside development mode, refuse to run unguarded or with a default-looking token."""
    if settings.dev:
        return
    if settings.admin_token is not None:
        reason = weak_token_reason(settings.admin_token.get_secret_value())
        if reason:
            raise ConfigurationError(
                f"PREFLAB_ADMIN_TOKEN is {reason}: it would let a guesser in. Set a "
                "generated one (`preflab admin token` prints one), create a stored one with "
                "`preflab admin create-token`, or start in development mode (--dev)"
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
        raise UnknownCredential("the researcher token is not valid (unknown or revoked)")


# Every participant request looks its participant up: built once, executed with the
# token's hash (building a statement cost about as much as running it).
_PARTICIPANT = select(Participant).where(Participant.token_hash == bindparam("token_hash"))
_PARTICIPANT_AND_ARCHIVE = (
    select(Participant, Study.archived_at)
    .join(Study, Study.id == Participant.study_id)
    .where(Participant.token_hash == bindparam("token_hash"))
)


def find_participant(s: Session, token: str) -> Participant:
    """The participant whose link token this is.

    Looked up by the token's hash (an index walk whose timing says nothing
    about how close a guess was), then compared in constant time.
    """
    participant = s.scalar(_PARTICIPANT, {"token_hash": hash_token(token)})
    return _checked(participant, token)


def find_participant_and_archive(s: Session, token: str) -> tuple[Participant, datetime | None]:
    """:func:`find_participant`, with when its study was archived (None: it is not), read
    fresh in the same statement (archiving happens while sessions go on, possibly
    through another server process)."""
    row = s.execute(_PARTICIPANT_AND_ARCHIVE, {"token_hash": hash_token(token)}).first()
    if row is None:
        return _checked(None, token), None
    participant, archived_at = row
    return _checked(participant, token), archived_at


def _checked(participant: Participant | None, token: str) -> Participant:
    if participant is None or not hmac.compare_digest(participant.token, token):
        raise UnknownCredential("unknown participant token; use the link you were given")
    return participant


def researcher_name(*, db: Database, settings: Settings, token: str) -> str:
    """Who a (verified) researcher token belongs to, for records of what they did."""
    configured = settings.admin_token.get_secret_value() if settings.admin_token else None
    if configured and hmac.compare_digest(token.encode(), configured.encode()):
        return "the configured researcher token (PREFLAB_ADMIN_TOKEN)"
    with db.read() as s:
        name = s.scalar(select(AdminToken.name).where(AdminToken.token_hash == hash_token(token)))
    return f"researcher token {name!r}" if name else "an unknown researcher token"
