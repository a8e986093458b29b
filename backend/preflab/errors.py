"""Errors of the study server, as types.

Services raise these; one handler in :mod:`preflab.api.errors` turns them into
HTTP responses, so a service never needs to know about HTTP and a route never
needs a ``try``. Each class carries the status it maps to and a stable
machine-readable ``code`` that clients can branch on (the human ``message``
may change wording; the code does not).
"""

from __future__ import annotations

from typing import Any, ClassVar


class PrefLabError(Exception):
    """Base class: a failure with a message meant for the person who caused it."""

    status_code: ClassVar[int] = 400
    code: ClassVar[str] = "bad_request"
    # A credential that was tried and is unknown or forged: counted by the limit on
    # failed authentications (services.limits). A missing or expired one is not a guess.
    counts_as_guess: ClassVar[bool] = False

    def __init__(self, message: str, *, extra: dict[str, Any] | None = None) -> None:
        super().__init__(message)
        self.message = message
        # Extra fields merged into the JSON error body (e.g. the current session
        # document on a participant conflict, so the client can re-render).
        self.extra: dict[str, Any] = dict(extra or {})

    def body(self) -> dict[str, Any]:
        return {"detail": self.message, "code": self.code, **self.extra}


class NotFound(PrefLabError):
    status_code = 404
    code = "not_found"


class ClipNotReady(PrefLabError):
    """A clip is still rendering: ask again after ``retry_after`` seconds (HTTP Retry-After)."""

    status_code = 503
    code = "clip_not_ready"

    def __init__(self, message: str, *, retry_after: int) -> None:
        super().__init__(message, extra={"retry_after": retry_after})
        self.retry_after = retry_after


class ClipFailed(PrefLabError):
    """Rendering a clip failed; the next request for it renders it afresh."""

    status_code = 500
    code = "clip_failed"


class ClipCacheUnwritable(PrefLabError):
    """A clip not rendered yet, on a server that cannot write its clip cache (checked at
    start): nothing is rendered until the cache is fixed and the server restarted, so
    asking again does not help (no Retry-After)."""

    status_code = 503
    code = "clip_cache_unwritable"


class Unauthorized(PrefLabError):
    """No credential where one is needed."""

    status_code = 401
    code = "unauthorized"


class UnknownCredential(Unauthorized):
    """A participant or researcher token that is not (or no longer) valid."""

    counts_as_guess = True


class ClipLinkInvalid(PrefLabError):
    """A clip asked for without a valid link signature (or researcher token)."""

    status_code = 403
    code = "clip_link_invalid"
    counts_as_guess = True


class ClipLinkExpired(ClipLinkInvalid):
    """A clip link whose signature is valid but whose time is up: fetch the session again.

    Not a guess: the participant's own page holds links that expire while it is open.
    """

    code = "clip_link_expired"
    counts_as_guess = False


class TooManyEnrolments(PrefLabError):
    """Too many new participants enrolled from one address through public links recently."""

    status_code = 429
    code = "too_many_enrolments"

    def __init__(self, message: str, *, retry_after: int) -> None:
        super().__init__(message, extra={"retry_after": retry_after})


class TooManyFailures(PrefLabError):
    """Too many unknown or forged credentials from one network: wait ``retry_after`` seconds
    (a valid credential is still accepted meanwhile)."""

    status_code = 429
    code = "too_many_failures"

    def __init__(self, message: str, *, retry_after: int) -> None:
        super().__init__(message, extra={"retry_after": retry_after})
        self.retry_after = retry_after


class Conflict(PrefLabError):
    """The request is well formed but does not fit the current state."""

    status_code = 409
    code = "conflict"


class WrongStep(Conflict):
    """A participant action that belongs to another step of the study."""

    code = "wrong_step"


class StaleQuery(Conflict):
    """A ranking for a query that is no longer the pending one."""

    code = "stale_query"


class TooEarlyToFinish(Conflict):
    code = "too_early_to_finish"


class NoPredictionYet(Conflict):
    """The predicted best was asked for before the trial's first ranking."""

    code = "no_prediction_yet"


class EventLimit(Conflict):
    """A participant has sent as many events of one kind as the server stores."""

    code = "event_limit"


class UntrustedHost(PrefLabError):
    """Links would be built from a Host header the server has not been told to trust."""

    status_code = 400
    code = "untrusted_host"


class StudyFull(Conflict):
    """No place is free: every condition order is at its cap, or the study at its total cap."""

    code = "study_full"


class EnrolmentClosed(Conflict):
    """The study's public link does not take new participants (paused or closed)."""

    code = "enrolment_closed"


class StudyArchived(Conflict):
    """The study is archived: read-only."""

    code = "study_archived"


class ConcurrentUpdate(Conflict):
    """Another request for the same participant kept winning the race."""

    code = "concurrent_update"


class InvalidInput(PrefLabError):
    """Input that can never be valid, whatever the state (HTTP 422)."""

    status_code = 422
    code = "invalid_input"


class InvalidRanking(InvalidInput):
    code = "invalid_ranking"


class InvalidAnswers(InvalidInput):
    code = "invalid_answers"


class InvalidExport(InvalidInput):
    """A study export (folder or zip) that lacks a file or holds one that cannot be read."""

    code = "invalid_export"


class ProtocolError(InvalidInput):
    """A protocol file that does not validate; the message names file and field."""

    code = "invalid_protocol"

    def __init__(self, message: str, *, source: str, problems: list[dict[str, Any]]) -> None:
        super().__init__(message, extra={"source": source, "problems": problems})
        self.source = source
        self.problems = problems


class DomainError(InvalidInput):
    """A domain file that cannot be used, or a reference to a missing domain."""

    code = "invalid_domain"


class DomainChanged(PrefLabError):
    """A study's domain file no longer holds the data the study was created with."""

    status_code = 409
    code = "domain_changed"


class ConfigurationError(PrefLabError):
    """The server cannot start (or a command cannot run) with these settings."""

    status_code = 500
    code = "configuration_error"


class DatabaseNotReady(ConfigurationError):
    """The database schema is not at the revision this code needs."""

    code = "database_not_ready"
