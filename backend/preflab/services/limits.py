"""Limits per client network that every server process of one database shares.

Two things are counted per network over a sliding window: credentials that
were tried and are unknown or forged (``guess``), and new participants
enrolled through a public study link (``enrolment``). They live in the study
database (``rate_events``), not in a process's memory, so a server with N
workers, or N servers on one database, allow what one would, not N times as
much.

A network is an IPv4 address, or the /64 an IPv6 address belongs to: one
subscriber usually holds a whole /64, and counting single IPv6 addresses would
let one client rotate through 2^64 of them. Only a hash of it is stored, and
only for the length of the window.
"""

from __future__ import annotations

import hashlib
import ipaddress
import math
import time
from collections.abc import Callable
from enum import StrEnum

from sqlalchemy import delete, func, select
from sqlalchemy.orm import Session

from preflab.db.models import RateEvent


class RateKind(StrEnum):
    guess = "guess"  # an unknown or forged credential (errors.PrefLabError.counts_as_guess)
    enrolment = "join"  # a new participant, or a refused identity conflict, at a public link


def network_of(host: str) -> str:
    """The hashed network ``host`` counts for: an IPv4 address, or an IPv6 address's /64.

    >>> network_of("2001:db8:1:2:aaaa::1") == network_of("2001:db8:1:2:ffff::9")
    True
    >>> network_of("2001:db8:1:2::1") == network_of("2001:db8:1:3::1")
    False
    >>> network_of("::ffff:192.0.2.7") == network_of("192.0.2.7")
    True
    """
    try:
        address = ipaddress.ip_address(host)
    except ValueError:
        name = host  # not an address (a test client's "testclient", a Unix socket)
    else:
        if isinstance(address, ipaddress.IPv6Address) and address.ipv4_mapped is not None:
            address = address.ipv4_mapped
        if isinstance(address, ipaddress.IPv6Address):
            name = str(ipaddress.IPv6Network((address, 64), strict=False))
        else:
            name = str(address)
    return hashlib.sha256(name.encode()).hexdigest()


class SharedLimit:
    """At most ``limit`` events of one kind per network within ``window_s`` seconds.

    Every method takes the caller's database session, so a check and its count
    can share the caller's transaction (an enrolment counts itself inside the
    transaction that makes the participant). ``clock`` is the wall clock,
    which every server process reads alike; tests pass their own.
    """

    def __init__(
        self,
        kind: RateKind,
        *,
        limit: int,
        window_s: float,
        clock: Callable[[], float] = time.time,
    ) -> None:
        self.kind = kind
        self.limit = limit
        self.window_s = window_s
        self.clock = clock

    def retry_after(self, s: Session, network: str) -> int:
        """Whole seconds until ``network`` is under the limit again (0: it is now)."""
        now = self.clock()
        times = s.scalars(
            select(RateEvent.at)
            .where(
                RateEvent.kind == self.kind,
                RateEvent.network == network,
                RateEvent.at > now - self.window_s,
            )
            .order_by(RateEvent.at.desc())
            .limit(self.limit)
        ).all()
        if len(times) < self.limit:
            return 0
        # The limit-th most recent event leaves the window first among those that count.
        return max(1, math.ceil(times[-1] + self.window_s - now))

    def count(self, s: Session, network: str) -> None:
        """Record one event of ``network``, and forget every event the window has passed."""
        now = self.clock()
        s.execute(
            delete(RateEvent).where(
                RateEvent.kind == self.kind, RateEvent.at <= now - self.window_s
            )
        )
        s.add(RateEvent(kind=self.kind, network=network, at=now))
        s.flush()

    def events(self, s: Session, network: str) -> int:
        """Events of ``network`` within the window (for tests and the benchmarks)."""
        now = self.clock()
        return int(
            s.scalar(
                select(func.count(RateEvent.id)).where(
                    RateEvent.kind == self.kind,
                    RateEvent.network == network,
                    RateEvent.at > now - self.window_s,
                )
            )
            or 0
        )
