"""ASGI middleware: a request-body size limit, security headers on every answer, and a
JSON 500 for unexpected errors."""

from __future__ import annotations

import json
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
                    body = json.dumps(
                        {"detail": _too_large(self.max_bytes), "code": "payload_too_large"}
                    ).encode()
                    await send(
                        {
                            "type": "http.response.start",
                            "status": 413,
                            "headers": [
                                (b"content-type", b"application/json"),
                                (b"content-length", str(len(body)).encode()),
                                (b"connection", b"close"),
                            ],
                        }
                    )
                    await send({"type": "http.response.body", "body": body})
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


def _headers_for(path: str) -> list[tuple[bytes, bytes]]:
    common = [(b"x-content-type-options", b"nosniff"), (b"referrer-policy", b"no-referrer")]
    if path.startswith("/api/"):
        return [
            *common,
            (b"content-security-policy", _API_POLICY.encode()),
            (b"x-frame-options", b"DENY"),
            (b"cache-control", b"no-store"),
        ]
    if path == "/p" or path.startswith("/p/"):
        # The dashboard (same origin) may show a participant's page in a frame.
        return [
            *common,
            (b"content-security-policy", _PAGE_POLICY.format(ancestors="'self'").encode()),
            (b"x-frame-options", b"SAMEORIGIN"),
        ]
    if path in ("/", "/admin") or path.startswith("/admin/"):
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
