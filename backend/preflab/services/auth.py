"""Who is asking: researcher tokens (created by `preflab admin create-token`, stored as
SHA-256 hashes) and participants' link tokens."""

from __future__ import annotations

import hashlib
import hmac
import itertools
import secrets
import threading
from collections import OrderedDict, deque
from datetime import datetime
from typing import Any

from sqlalchemy import bindparam, func, select
from sqlalchemy.orm import Session

from preflab.db.engine import Database
from preflab.db.models import AdminToken, Participant, Study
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
# A random token of 16 characters has about 14 different ones (64 symbols) or
# 10 (hex, where fewer than 6 has a chance of 1 in 20,000); fewer was typed.
MIN_DISTINCT_CHARACTERS = 6
# Values that appear in examples and templates; a study must not be guarded by one.
_DEFAULTS = {"admin", "secret", "password", "token", "default", "preflab", "test", "example"}


def weak_token_reason(token: str) -> str | None:
    """Why ``token`` is a default or guessable researcher token, or None if it is not."""
    normalised = "".join(ch for ch in token.lower() if ch.isalnum())
    if "changeme" in normalised or normalised in _DEFAULTS:
        return "a default placeholder value"
    stripped = token.strip()
    if len(stripped) < MIN_TOKEN_LENGTH:
        return f"shorter than {MIN_TOKEN_LENGTH} characters"
    distinct = len(set(stripped))
    if distinct < MIN_DISTINCT_CHARACTERS:
        return f"made of only {distinct} different characters"
    steps = [ord(b) - ord(a) for a, b in itertools.pairwise(stripped)]
    if sum(1 for d in steps if d in (-1, 0, 1)) >= 0.7 * len(steps):
        return "mostly a run of neighbouring characters (like 'abcd...' or '1234...')"
    return None


class FailureLimiter:
    """Counts failed authentications per client address over a sliding window.

    After ``limit`` failures within ``window_s`` seconds an address is refused
    (429) until its oldest counted failure leaves the window: a guessing client
    gets ``limit`` guesses per window, where it could otherwise try hundreds a
    second. Per process, in memory; at most ``max_addresses`` are tracked (the
    least recently failing are forgotten first).
    """

    def __init__(self, *, limit: int, window_s: float, max_addresses: int = 10_000) -> None:
        self.limit = limit
        self.window_s = window_s
        self.max_addresses = max_addresses
        self._failures: OrderedDict[str, deque[float]] = OrderedDict()
        self._lock = threading.Lock()

    def _recent(self, address: str, now: float) -> deque[float] | None:
        times = self._failures.get(address)
        if times is None:
            return None
        while times and times[0] <= now - self.window_s:
            times.popleft()
        if not times:
            del self._failures[address]
            return None
        return times

    def retry_after(self, address: str, *, now: float) -> float:
        """Seconds until ``address`` may try again (0: it may now)."""
        with self._lock:
            times = self._recent(address, now)
            if times is None or len(times) < self.limit:
                return 0.0
            return times[-self.limit] + self.window_s - now

    def failed(self, address: str, *, now: float) -> None:
        with self._lock:
            times = self._recent(address, now)
            if times is None:
                times = self._failures[address] = deque(maxlen=self.limit)
            self._failures.move_to_end(address)
            times.append(now)
            while len(self._failures) > self.max_addresses:
                self._failures.popitem(last=False)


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
