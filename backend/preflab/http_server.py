"""The HTTP server under the app: uvicorn with h11, bounded against clients that never finish.

uvicorn's default parser (httptools) reads a request head of any size, and
neither of its parsers times out a client that sends its head or body slowly:
a 20 MB header was read whole, four unterminated 100 MB headers grew the
server by 260 MB, and 300 connections with half-sent heads stayed open for
minutes. :class:`GuardedH11Protocol` is uvicorn's h11 protocol with

- at most ``max_header_bytes`` of a head (request line and headers) still
  arriving buffered, answered 431 beyond it, so memory stays bounded (a whole
  head that arrived in one read is measured once parsed, by RequestLimits);
- a deadline for the whole head, from its first byte (``header_timeout_s``,
  408) and for the whole body, from the end of the head (``body_timeout_s``,
  408): a client trickling one byte at a time gains nothing;
- at most ``max_connections`` open connections per server process (503 and
  closed at once beyond it).

The size of a parsed head, the number of its headers and the length of its
target are checked by :class:`preflab.api.middleware.RequestLimits`.
:func:`server_config` is what ``preflab serve`` and the tests run.
"""

from __future__ import annotations

import asyncio
import http
from dataclasses import dataclass
from typing import Any

import h11
import uvicorn
from uvicorn.protocols.http.h11_impl import H11Protocol

from preflab.logs import log_config
from preflab.settings import Settings


@dataclass(frozen=True)
class HttpLimits:
    max_header_bytes: int
    header_timeout_s: float
    body_timeout_s: float
    max_connections: int

    @classmethod
    def from_settings(cls, settings: Settings) -> HttpLimits:
        return cls(
            max_header_bytes=settings.max_header_bytes,
            header_timeout_s=settings.header_timeout_s,
            body_timeout_s=settings.body_timeout_s,
            max_connections=settings.max_connections,
        )


class ServerConfig(uvicorn.Config):
    """A uvicorn Config that carries PrefLab's limits (to every worker process, pickled)."""

    def __init__(self, app: Any, *, limits: HttpLimits, **kwargs: Any) -> None:
        super().__init__(
            app,
            http=GuardedH11Protocol,
            h11_max_incomplete_event_size=limits.max_header_bytes,
            **kwargs,
        )
        self.limits = limits


def _plain_answer(status: int, text: str) -> bytes:
    """A complete HTTP/1.1 answer that closes the connection."""
    body = text.encode()
    reason = http.HTTPStatus(status).phrase
    return (
        f"HTTP/1.1 {status} {reason}\r\ncontent-type: text/plain; charset=utf-8\r\n"
        f"content-length: {len(body)}\r\nconnection: close\r\n\r\n"
    ).encode() + body


class _Connection(h11.Connection):
    """h11's connection, remembering the status h11 suggests for a malformed request."""

    error_status = 400

    def next_event(self) -> Any:
        try:
            return super().next_event()
        except h11.RemoteProtocolError as exc:
            self.error_status = exc.error_status_hint
            raise


class GuardedH11Protocol(H11Protocol):
    """uvicorn's h11 protocol with the limits of the module docstring."""

    def __init__(self, config: uvicorn.Config, *args: Any, **kwargs: Any) -> None:
        super().__init__(config, *args, **kwargs)
        limits = getattr(config, "limits", None)
        if not isinstance(limits, HttpLimits):
            raise TypeError("GuardedH11Protocol needs a preflab.http_server.ServerConfig")
        self.limits = limits
        self.conn = self.guarded = _Connection(h11.SERVER, limits.max_header_bytes)
        self._head_timer: asyncio.TimerHandle | None = None
        self._body_timer: asyncio.TimerHandle | None = None
        self._refused = False

    def connection_made(self, transport: asyncio.Transport) -> None:  # type: ignore[override]
        if len(self.server_state.connections) >= self.limits.max_connections:
            self._refused = True
            transport.write(
                _plain_answer(503, "the server has too many open connections; try again")
            )
            transport.close()
            return
        super().connection_made(transport)
        self._head_timer = self.loop.call_later(self.limits.header_timeout_s, self._head_late)

    def connection_lost(self, exc: Exception | None) -> None:
        self._cancel_timers()
        if self._refused:
            return
        super().connection_lost(exc)

    def data_received(self, data: bytes) -> None:
        if self.conn.their_state is h11.IDLE and self._head_timer is None:
            # The first bytes of the next request on a kept-alive connection.
            self._head_timer = self.loop.call_later(self.limits.header_timeout_s, self._head_late)
        super().data_received(data)
        if self.transport.is_closing():
            self._cancel_timers()
            return
        state = self.conn.their_state
        if state is not h11.IDLE and self._head_timer is not None:
            self._head_timer.cancel()
            self._head_timer = None
        if state is h11.SEND_BODY:
            if self._body_timer is None:
                self._body_timer = self.loop.call_later(self.limits.body_timeout_s, self._body_late)
        elif self._body_timer is not None:
            self._body_timer.cancel()
            self._body_timer = None

    def send_400_response(self, msg: str) -> None:
        status = self.guarded.error_status
        if status == 431:
            msg = f"the request head exceeds {self.limits.max_header_bytes} bytes"
        self.transport.write(_plain_answer(status, msg))
        self.transport.close()

    def _head_late(self) -> None:
        self._head_timer = None
        if self.conn.their_state is h11.IDLE and not self.transport.is_closing():
            self.transport.write(
                _plain_answer(
                    408, f"the request head took longer than {self.limits.header_timeout_s:g} s"
                )
            )
            self.transport.close()

    def _body_late(self) -> None:
        self._body_timer = None
        if self.conn.their_state is not h11.SEND_BODY or self.transport.is_closing():
            return
        if self.cycle is None or not self.cycle.response_started:
            self.transport.write(
                _plain_answer(
                    408, f"the request body took longer than {self.limits.body_timeout_s:g} s"
                )
            )
        self.transport.close()

    def _cancel_timers(self) -> None:
        for timer in (self._head_timer, self._body_timer):
            if timer is not None:
                timer.cancel()
        self._head_timer = self._body_timer = None


def server_config(
    app: Any,
    settings: Settings,
    *,
    host: str,
    port: int,
    workers: int = 1,
    log_level: str = "info",
    factory: bool = False,
) -> ServerConfig:
    """The uvicorn configuration of a PrefLab server (``preflab serve`` and the tests)."""
    return ServerConfig(
        app,
        limits=HttpLimits.from_settings(settings),
        factory=factory,
        host=host,
        port=port,
        workers=workers,
        log_level=log_level,
        log_config=log_config(),
        access_log=settings.access_log,
        # Longer than a client's think time between requests, so a kept-alive
        # connection is not closed just as the participant's next request reuses it.
        timeout_keep_alive=settings.keep_alive_s,
        proxy_headers=True,
        forwarded_allow_ips=[a.strip() for a in settings.trusted_proxies.split(",") if a.strip()],
        server_header=False,
    )


def run(config: ServerConfig) -> None:
    """Serve until stopped: in this process, or in ``config.workers`` worker processes."""
    from uvicorn.supervisors import Multiprocess

    if config.workers > 1:
        Multiprocess(config, sockets=[config.bind_socket()]).run()
        return
    server = uvicorn.Server(config)
    server.run()
    if not server.started:
        # The app did not start (uvicorn has logged why): fail like `uvicorn.run` does.
        raise SystemExit(3)
