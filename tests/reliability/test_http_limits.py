"""The server bounds what an unauthenticated client can make it hold: header size and count,
request-target length, idle and slow clients, and connections.

Each test starts ``preflab serve`` exactly as a lab would (a child process on
a loopback port, see ``preflab.pilot.local``) with short timeouts set through
``PREFLAB_*`` variables, and talks to it over raw sockets. Every wait is
bounded: a test that would hang without the limit fails at its bound instead.
"""

from __future__ import annotations

import socket
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import httpx
import pytest
from factories import ADMIN_TOKEN, PROTOCOLS_DIR, migrated_sqlite

from preflab.pilot.local import LocalServer

HEADER_TIMEOUT_S = 1.0
BODY_TIMEOUT_S = 2.0
# Every wait below ends here at the latest: many times the timeouts under test.
BOUND_S = 15.0


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Callable[..., LocalServer]]:
    """A ``preflab serve`` with these settings, started once per module and settings: a
    test only opens and closes connections, which leave nothing behind for the next."""
    started: dict[tuple[tuple[str, str], ...], LocalServer] = {}
    tmp_path = tmp_path_factory.mktemp("limits")

    def start(**env: str) -> LocalServer:
        values = {
            "PREFLAB_HEADER_TIMEOUT_S": str(HEADER_TIMEOUT_S),
            "PREFLAB_BODY_TIMEOUT_S": str(BODY_TIMEOUT_S),
            **env,
        }
        key = tuple(sorted(values.items()))
        if key not in started:
            n = len(started)
            started[key] = LocalServer(
                database_url=migrated_sqlite(tmp_path / f"limits{n}.db"),
                workdir=tmp_path / f"server{n}",
                admin_token=ADMIN_TOKEN,
                protocols_dir=PROTOCOLS_DIR,
                env=values,
            ).start()
        return started[key]

    yield start
    for s in started.values():
        s.stop()


def connect(s: LocalServer) -> socket.socket:
    sock = socket.create_connection(("127.0.0.1", s.port), timeout=BOUND_S)
    return sock


def read_answer(sock: socket.socket, bound: float = BOUND_S) -> bytes:
    """Everything the server sends until it closes the connection (or ``bound`` s pass)."""
    sock.settimeout(bound)
    data = b""
    deadline = time.monotonic() + bound
    while time.monotonic() < deadline:
        try:
            chunk = sock.recv(65536)
        except TimeoutError:
            raise AssertionError(f"the server kept the connection open for {bound} s") from None
        except ConnectionResetError:
            break
        if not chunk:
            break
        data += chunk
    return data


def status_of(answer: bytes) -> int:
    assert answer.startswith(b"HTTP/1.1 "), answer[:200]
    return int(answer.split(b" ", 2)[1])


def rss_kib(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    raise AssertionError("no VmRSS")


# ------------------------------------------------------------------ headers


def test_a_huge_header_is_refused_before_it_is_read(server: Callable[..., LocalServer]) -> None:
    s = server()
    sock = connect(s)
    sock.sendall(b"GET /api/v1/session HTTP/1.1\r\nHost: x\r\nX-Participant-Token: ")
    sent = 0
    chunk = b"a" * 65536
    try:
        while sent < 20 * 1024 * 1024:
            sock.sendall(chunk)
            sent += len(chunk)
    except (BrokenPipeError, ConnectionResetError):
        pass
    answer = read_answer(sock)
    sock.close()
    assert sent < 20 * 1024 * 1024, "the server read a 20 MB header to its end"
    # The 431 may be lost to the reset of a connection closed with unread data.
    assert answer == b"" or status_of(answer) == 431, answer[:200]


def test_unterminated_headers_do_not_grow_the_servers_memory(
    server: Callable[..., LocalServer],
) -> None:
    s = server()
    assert s.process is not None
    before = rss_kib(s.process.pid)
    socks = [connect(s) for _ in range(4)]
    for sock in socks:
        sock.sendall(b"GET / HTTP/1.1\r\nHost: x\r\nX-Filler: ")
    chunk = b"b" * 65536
    open_socks = list(socks)
    for _ in range(25 * 16):  # up to 25 MiB per connection
        for sock in list(open_socks):
            try:
                sock.sendall(chunk)
            except (BrokenPipeError, ConnectionResetError):
                open_socks.remove(sock)
        if not open_socks:
            break
    grown = rss_kib(s.process.pid) - before
    for sock in socks:
        sock.close()
    assert not open_socks, "the server kept reading unterminated headers"
    assert grown < 32 * 1024, f"the server's memory grew by {grown / 1024:.0f} MiB"


def test_too_large_a_head_too_many_headers_and_too_long_a_target_are_refused(
    server: Callable[..., LocalServer],
) -> None:
    s = server()
    sock = connect(s)  # a head of 20 KiB, sent whole: read, then refused
    sock.sendall(f"GET /api/v1/health HTTP/1.1\r\nHost: x\r\nX-Big: {'c' * 20000}\r\n\r\n".encode())
    answer = read_answer(sock)
    assert status_of(answer) == 431 and b"head exceeds 16384 bytes" in answer, answer[:300]
    sock.close()
    many = "".join(f"X-H{i}: v\r\n" for i in range(200))
    sock = connect(s)
    sock.sendall(f"GET /api/v1/health HTTP/1.1\r\nHost: x\r\n{many}\r\n".encode())
    assert status_of(read_answer(sock)) == 431
    sock.close()
    sock = connect(s)
    sock.sendall(f"GET /api/v1/health?{'q' * 10000} HTTP/1.1\r\nHost: x\r\n\r\n".encode())
    assert status_of(read_answer(sock)) == 414
    sock.close()
    assert httpx.get(f"{s.url}/api/v1/health", headers={"X-A": "b" * 4000}).status_code == 200


# ------------------------------------------------------------- slow clients


def test_half_sent_headers_are_closed_after_the_header_timeout(
    server: Callable[..., LocalServer],
) -> None:
    s = server()
    socks = [connect(s) for _ in range(50)]
    for sock in socks:
        sock.sendall(b"GET /api/v1/health HTTP/1.1\r\nHost: x\r\n")
    silent = connect(s)  # sends nothing at all
    trickle = connect(s)  # one byte at a time, each well inside the timeout
    trickle.settimeout(0.2)
    closed_trickle = False
    deadline = time.monotonic() + BOUND_S
    for byte in b"GET /api/v1/health HTTP/1.1\r\nHost: x\r\nX-Slow: " + b"z" * 200:
        try:
            trickle.sendall(bytes([byte]))
            if trickle.recv(1024) == b"":
                closed_trickle = True
                break
        except TimeoutError:
            pass
        except (BrokenPipeError, ConnectionResetError):
            closed_trickle = True
            break
        if time.monotonic() > deadline:
            break
    assert closed_trickle, "a client sending one byte at a time kept its connection"
    for sock in [*socks, silent]:
        answer = read_answer(sock)
        assert answer == b"" or status_of(answer) == 408, answer[:200]
        sock.close()
    trickle.close()
    assert httpx.get(f"{s.url}/api/v1/health").status_code == 200


def test_a_slow_body_is_cut_off_after_the_body_timeout(
    server: Callable[..., LocalServer],
) -> None:
    s = server()
    sock = connect(s)
    sock.sendall(
        b"POST /api/v1/session/consent HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\n"
        b"Content-Length: 1000\r\n\r\n"
    )
    sock.settimeout(0.5)
    cut = False
    deadline = time.monotonic() + BOUND_S
    while time.monotonic() < deadline:
        try:
            sock.sendall(b" ")
            data = sock.recv(4096)
            if data == b"" or data.startswith(b"HTTP/1.1 408"):
                cut = True
                break
        except TimeoutError:
            continue
        except (BrokenPipeError, ConnectionResetError):
            cut = True
            break
    sock.close()
    assert cut, "a body sent one byte every half second was still being read"


def test_a_kept_alive_connection_outlives_the_header_timeout_between_requests(
    server: Callable[..., LocalServer],
) -> None:
    s = server()
    with httpx.Client(base_url=s.url) as client:
        assert client.get("/api/v1/health").status_code == 200
        time.sleep(HEADER_TIMEOUT_S * 2)
        assert client.get("/api/v1/health").status_code == 200
        r = client.post(
            "/api/v1/studies",
            content=b'{"protocol": "quick-pilot"}',
            headers={"Authorization": f"Bearer {ADMIN_TOKEN}", "Content-Type": "application/json"},
        )
        assert r.status_code == 201, r.text


# -------------------------------------------------------------- connections


def test_connections_beyond_the_limit_are_refused_and_the_rest_served(
    server: Callable[..., LocalServer],
) -> None:
    s = server(PREFLAB_MAX_CONNECTIONS="20", PREFLAB_HEADER_TIMEOUT_S="30")
    idle = [connect(s) for _ in range(20)]
    time.sleep(0.5)  # accepted by the server's loop
    extra = connect(s)  # answered at once, before it could send anything
    assert status_of(read_answer(extra)) == 503
    extra.close()
    for sock in idle[:5]:
        sock.close()
    time.sleep(0.5)
    assert httpx.get(f"{s.url}/api/v1/health").status_code == 200
    for sock in idle[5:]:
        sock.close()
