"""HTTP for the pilot: one shared async client, latencies per endpoint, retries over outages.

Only the public HTTP APIs are used (the participant API v1 with
``X-Participant-Token``, the researcher API with a bearer token), exactly as a
browser or a lab's own client would use them.
"""

from __future__ import annotations

import asyncio
import json as json_module
import threading
import time
from collections import defaultdict
from dataclasses import dataclass, field
from typing import Any

import aiohttp
import numpy as np

# Answers that mean "the server is not there right now" (a restart, a proxy
# without a live upstream): worth retrying the same request when allowed.
RETRYABLE_STATUS = frozenset({502, 503, 504})


class PilotError(Exception):
    """The pilot cannot run (bad arguments, unreachable server, rejected token)."""


class Stopped(Exception):
    """The run was asked to stop (:meth:`preflab.pilot.runner.PilotRun.stop`)."""


@dataclass
class LatencyLog:
    """Round-trip times (seconds) per endpoint, e.g. ``POST /api/v1/session/rankings``."""

    samples: dict[str, list[float]] = field(default_factory=lambda: defaultdict(list))
    statuses: dict[str, dict[int, int]] = field(
        default_factory=lambda: defaultdict(lambda: defaultdict(int))
    )
    transport_errors: dict[str, int] = field(default_factory=lambda: defaultdict(int))
    # Where the server says the time went (its Server-Timing header, ms per phase),
    # for the endpoints that send one: the rest of a round trip is queueing and transit.
    server_phases: dict[str, list[dict[str, float]]] = field(
        default_factory=lambda: defaultdict(list)
    )

    def add(
        self, endpoint: str, seconds: float, status: int, server_timing: str | None = None
    ) -> None:
        self.samples[endpoint].append(seconds)
        self.statuses[endpoint][status] += 1
        if server_timing:
            self.server_phases[endpoint].append(parse_server_timing(server_timing))

    def table(self) -> list[dict[str, Any]]:
        """One row per endpoint: count, p50/p95/p99/max in milliseconds, statuses seen."""
        rows = []
        for endpoint in sorted(self.samples, key=_endpoint_order):
            ms = np.asarray(self.samples[endpoint]) * 1000.0
            rows.append(
                {
                    "endpoint": endpoint,
                    "n": int(ms.size),
                    "p50_ms": float(np.percentile(ms, 50)),
                    "p95_ms": float(np.percentile(ms, 95)),
                    "p99_ms": float(np.percentile(ms, 99)),
                    "max_ms": float(ms.max()),
                    "statuses": {str(k): v for k, v in sorted(self.statuses[endpoint].items())},
                    "transport_errors": self.transport_errors.get(endpoint, 0),
                    **self._server_columns(endpoint),
                }
            )
        return rows

    def _server_columns(self, endpoint: str) -> dict[str, Any]:
        phases = self.server_phases.get(endpoint)
        if not phases:
            return {}
        names = list(dict.fromkeys(name for p in phases for name in p))
        # "app" is the whole answer's time, the phases are parts of it (older servers
        # send the phases only).
        totals = np.array([p["app"] if "app" in p else sum(p.values()) for p in phases])
        return {
            "server_p50_ms": float(np.percentile(totals, 50)),
            "server_p95_ms": float(np.percentile(totals, 95)),
            "server_phase_p50_ms": {
                name: float(np.percentile([p.get(name, 0.0) for p in phases], 50)) for name in names
            },
            "server_phase_p95_ms": {
                name: float(np.percentile([p.get(name, 0.0) for p in phases], 95)) for name in names
            },
        }


def parse_server_timing(header: str) -> dict[str, float]:
    """``wait;dur=0.02, read;dur=1.3, ...`` -> {"wait": 0.02, "read": 1.3, ...} (ms)."""
    out = {}
    for part in header.split(","):
        name, _, dur = part.strip().partition(";dur=")
        try:
            out[name] = float(dur)
        except ValueError:
            continue  # a metric without a duration says nothing about time
    return out


_ORDER = ("rankings", "session", "plays", "favorite", "predicted-best")


def _endpoint_order(endpoint: str) -> tuple[int, str]:
    for i, word in enumerate(_ORDER):
        if endpoint.endswith("/" + word):
            return (i, endpoint)
    return (len(_ORDER), endpoint)


@dataclass
class Reply:
    status: int
    body: Any
    retried: bool  # an earlier attempt failed in transit: the server may have applied it

    @property
    def ok(self) -> bool:
        return 200 <= self.status < 300


class Http:
    """An ``aiohttp`` client session that times every request and retries across outages.

    ``retry_for`` seconds: how long one request keeps being resent (same body:
    the participant API makes that safe, rankings by their client_event_id)
    after connection failures or 502/503/504. 0 disables retries.

    aiohttp rather than httpx: with hundreds of simulated people at once,
    httpx's connection pool walked every connection on each request, and the
    pilot then spent more CPU per request than the server it measures, on the
    same cores (``benchmarks/load.py`` reports the pilot's share).
    Create it inside the running event loop.
    """

    def __init__(
        self,
        base_url: str,
        *,
        concurrency: int,
        timeout: float,
        retry_for: float,
        stop: threading.Event,
        latencies: LatencyLog,
    ) -> None:
        self.base_url = base_url.rstrip("/")
        self.session = aiohttp.ClientSession(
            connector=aiohttp.TCPConnector(limit=concurrency + 4, limit_per_host=0),
            timeout=aiohttp.ClientTimeout(total=timeout),
            # Cookies are the server's business with a browser; the pilot sends tokens.
            cookie_jar=aiohttp.DummyCookieJar(),
        )
        self.retry_for = retry_for
        self.stop = stop
        self.latencies = latencies

    async def close(self) -> None:
        await self.session.close()

    async def request(
        self,
        method: str,
        path: str,
        *,
        headers: dict[str, str],
        json: Any = None,
        endpoint: str | None = None,
    ) -> Reply:
        endpoint = endpoint or f"{method} {path}"
        deadline = time.monotonic() + self.retry_for
        delay = 0.1
        retried = False
        url = path if path.startswith(("http://", "https://")) else self.base_url + path
        while True:
            if self.stop.is_set():
                raise Stopped()
            started = time.perf_counter()
            try:
                async with self.session.request(
                    method, url, headers=headers, json=json, allow_redirects=False
                ) as response:
                    raw = await response.read()
                    elapsed = time.perf_counter() - started
                    status = response.status
                    kind = response.headers.get("content-type", "")
                    timing = response.headers.get("server-timing")
            except (TimeoutError, aiohttp.ClientError) as exc:
                self.latencies.transport_errors[endpoint] += 1
                # One immediate resend is always allowed, as browsers do: the usual cause
                # is a kept-alive connection the server closed just as it was reused.
                if (retried or not _is_connection_error(exc)) and (
                    time.monotonic() + delay > deadline
                ):
                    if isinstance(exc, aiohttp.ClientConnectorError):
                        what = f"cannot reach the server at {self.base_url}"
                    else:
                        what = type(exc).__name__
                    raise PilotError(f"{endpoint}: {what}: {exc or 'timed out'}") from exc
            else:
                self.latencies.add(endpoint, elapsed, status, timing)
                if status not in RETRYABLE_STATUS or (time.monotonic() + delay > deadline):
                    return Reply(status, _body(kind, raw), retried)
            retried = True
            await asyncio.sleep(delay)
            delay = min(delay * 2, 2.0)


def _is_connection_error(exc: BaseException) -> bool:
    """The connection failed or was dropped (a timeout is not one: the server may be busy)."""
    return isinstance(exc, aiohttp.ClientConnectionError) and not isinstance(
        exc, aiohttp.ServerTimeoutError
    )


def _body(kind: str, raw: bytes) -> Any:
    if kind.startswith("application/json"):
        try:
            return json_module.loads(raw)
        except ValueError:
            return raw.decode("utf-8", "replace")
    if kind.startswith("text/"):
        return raw.decode("utf-8", "replace")
    return raw  # a clip: only its arrival matters
