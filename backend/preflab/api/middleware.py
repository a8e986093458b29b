"""ASGI middleware: limits on headers, target and body, security headers on every answer,
and a JSON 500 for unexpected errors."""

from __future__ import annotations

import json
import time
from collections.abc import Awaitable, Callable, MutableMapping
from typing import Any

from fastapi import HTTPException

Scope = MutableMapping[str, Any]
Message = MutableMapping[str, Any]
Receive = Callable[[], Awaitable[Message]]
Send = Callable[[Message], Awaitable[None]]
ASGIApp = Callable[[Scope, Receive, Send], Awaitable[None]]

# Large enough for every real request (the paper's protocol as YAML text is
# about 8 kB; protocol files are capped at 512 kB), small enough that nobody can
# make the server buffer arbitrary amounts.
MAX_BODY_BYTES = 1024 * 1024


def _json_answer(status: int, detail: str, code: str) -> tuple[Message, Message]:
    """The two ASGI messages of a JSON error answer that closes the connection."""
    body = json.dumps({"detail": detail, "code": code}).encode()
    start: Message = {
        "type": "http.response.start",
        "status": status,
        "headers": [
            (b"content-type", b"application/json"),
            (b"content-length", str(len(body)).encode()),
            (b"connection", b"close"),
        ],
    }
    return start, {"type": "http.response.body", "body": body}


class RequestLimits:
    """Refuse requests with more than ``max_headers`` headers or ``max_header_bytes`` of them
    (431), or a longer target (414).

    The HTTP server bounds what it buffers of a head still arriving (see
    :mod:`preflab.http_server`), but a whole head that arrives in one read is
    parsed at once; its size is checked here, and so are the number of its
    headers and the length of its target.
    """

    def __init__(
        self, app: ASGIApp, *, max_headers: int, max_header_bytes: int, max_target_bytes: int
    ) -> None:
        self.app = app
        self.max_headers = max_headers
        self.max_header_bytes = max_header_bytes
        self.max_target_bytes = max_target_bytes

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] == "http":
            refusal = None
            headers = scope.get("headers", [])
            if len(headers) > self.max_headers:
                refusal = _json_answer(
                    431, f"the request has more than {self.max_headers} headers", "headers_too_many"
                )
            elif sum(len(k) + len(v) + 4 for k, v in headers) > self.max_header_bytes:
                refusal = _json_answer(
                    431,
                    f"the request head exceeds {self.max_header_bytes} bytes",
                    "headers_too_large",
                )
            elif (
                len(scope.get("raw_path", b"")) + len(scope.get("query_string", b""))
                > self.max_target_bytes
            ):
                refusal = _json_answer(
                    414,
                    f"the request target (path and query) exceeds {self.max_target_bytes} bytes",
                    "uri_too_long",
                )
            if refusal is not None:
                for message in refusal:
                    await send(message)
                return
        await self.app(scope, receive, send)


def _too_large(limit: int) -> str:
    return f"request body exceeds the limit of {limit // 1024} KiB"


class BodySizeLimit:
    """Refuse bodies over ``max_bytes`` with 413, by Content-Length or while reading."""

    def __init__(self, app: ASGIApp, *, max_bytes: int = MAX_BODY_BYTES) -> None:
        self.app = app
        self.max_bytes = max_bytes

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        for name, value in scope.get("headers", []):
            if name == b"content-length":
                try:
                    declared = int(value)
                except ValueError:
                    declared = 0
                if declared > self.max_bytes:
                    for message in _json_answer(
                        413, _too_large(self.max_bytes), "payload_too_large"
                    ):
                        await send(message)
                    return
        received = 0

        async def limited() -> Message:
            nonlocal received
            message = await receive()
            if message["type"] == "http.request":
                received += len(message.get("body", b""))
                if received > self.max_bytes:
                    # FastAPI re-raises an HTTPException met while reading the body,
                    # so this reaches the error handler as a 413.
                    raise HTTPException(status_code=413, detail=_too_large(self.max_bytes))
            return message

        await self.app(scope, limited, send)


# The front end is served from this origin only: nothing else may run, load,
# frame or be sent to it. Inline styles are not allowed either (the app sets
# styles through the DOM, which CSP permits).
_PAGE_POLICY = (
    "default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' data: blob:; "
    "media-src 'self' blob:; font-src 'self' data:; connect-src 'self'; object-src 'none'; "
    "base-uri 'self'; form-action 'self'; frame-ancestors {ancestors}"
)
_API_POLICY = "default-src 'none'; frame-ancestors 'none'"
# The public link's own pages (services.enrolment): no script at all, their one inline style.
_JOIN_POLICY = (
    "default-src 'none'; style-src 'unsafe-inline'; base-uri 'none'; form-action 'none'; "
    "frame-ancestors 'none'"
)


def _headers_for(path: str) -> list[tuple[bytes, bytes]]:
    common = [(b"x-content-type-options", b"nosniff"), (b"referrer-policy", b"no-referrer")]
    if path.startswith("/api/") or path == "/openapi.json":
        return [
            *common,
            (b"content-security-policy", _API_POLICY.encode()),
            (b"x-frame-options", b"DENY"),
            (b"cache-control", b"no-store"),
        ]
    if path == "/p" or path.startswith("/p/") or path == "/pylips-face.html":
        # The dashboard (same origin) may show a participant's page in a frame, and the
        # participant's page frames the robot face (the pylips-face live renderer).
        return [
            *common,
            (b"content-security-policy", _PAGE_POLICY.format(ancestors="'self'").encode()),
            (b"x-frame-options", b"SAMEORIGIN"),
        ]
    if path.startswith("/join/"):
        return [
            *common,
            (b"content-security-policy", _JOIN_POLICY.encode()),
            (b"x-frame-options", b"DENY"),
        ]
    if path in ("/", "/admin", "/docs") or path.startswith(("/admin/", "/docs/")):
        return [
            *common,
            (b"content-security-policy", _PAGE_POLICY.format(ancestors="'none'").encode()),
            (b"x-frame-options", b"DENY"),
        ]
    return common


class SecurityHeaders:
    """Adds the headers of :func:`_headers_for` to every answer (replacing same-named ones)."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        extra = _headers_for(scope.get("path", ""))
        names = {name for name, _ in extra}

        async def with_headers(message: Message) -> None:
            if message["type"] == "http.response.start":
                kept = [(k, v) for k, v in message.get("headers", []) if k.lower() not in names]
                message["headers"] = kept + extra
            await send(message)

        await self.app(scope, receive, with_headers)


class ServerTiming:
    """Adds ``app;dur=<ms>`` to every answer's ``Server-Timing`` header.

    The time runs from the request reaching the application to its answer's
    headers being sent, so it includes parsing the body and serialising the
    answer, which the phases a route reports (read, optimizer, write) leave
    out; the benchmarks compare it with the optimizer's own time.
    """

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        began = time.perf_counter()

        async def timed(message: Message) -> None:
            if message["type"] == "http.response.start":
                entry = f"app;dur={(time.perf_counter() - began) * 1000:.2f}".encode()
                headers = list(message.get("headers", []))
                for i, (name, value) in enumerate(headers):
                    if name.lower() == b"server-timing":
                        headers[i] = (name, value + b", " + entry)
                        break
                else:
                    headers.append((b"server-timing", entry))
                message["headers"] = headers
            await send(message)

        await self.app(scope, receive, timed)


class InternalErrors:
    """Answer an unexpected exception with a JSON 500 inside the middleware stack.

    Starlette's own 500 is made by its outermost middleware, outside every
    middleware added here, so it would carry none of the security headers.
    This answers first (when nothing has been sent yet), then re-raises so
    the exception is still logged with its traceback; its text never reaches
    the client.
    """

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        started = False

        async def tracked(message: Message) -> None:
            nonlocal started
            if message["type"] == "http.response.start":
                started = True
            await send(message)

        try:
            await self.app(scope, receive, tracked)
        except Exception:
            if not started:
                body = json.dumps({"detail": "internal server error", "code": "internal_error"})
                await send(
                    {
                        "type": "http.response.start",
                        "status": 500,
                        "headers": [
                            (b"content-type", b"application/json"),
                            (b"content-length", str(len(body)).encode()),
                        ],
                    }
                )
                await send({"type": "http.response.body", "body": body.encode()})
            raise
