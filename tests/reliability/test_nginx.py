"""The nginx configuration in docs/nginx/ in front of a real ``preflab serve``, on loopback.

The site file is used as shipped except for what a loopback test cannot have:
TLS (it listens on a free port over plain HTTP), the redirect server and the
log folder. Checks the limits the docs say the proxy must set (head size, head
timeout, body size, request rate) and that the access log holds no token.
Skipped where nginx is not installed (`make setup` installs Debian's nginx-light).
"""

from __future__ import annotations

import re
import shutil
import socket
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest
from factories import ADMIN_TOKEN, PROTOCOLS_DIR, REPO, free_port, protocol_yaml, sqlite_url

from preflab.pilot.local import LocalServer

NGINX = shutil.which("nginx") or ("/usr/sbin/nginx" if Path("/usr/sbin/nginx").exists() else None)
DOCS = REPO / "docs" / "nginx"

pytestmark = pytest.mark.skipif(NGINX is None, reason="nginx is not installed")


def loopback_site(site: str, *, port: int, upstream: int, logs: Path) -> str:
    """The shipped site file, on a loopback port without TLS, logging into ``logs``."""
    first = site.split("\nserver { listen 80;")[0]
    kept = [
        line
        for line in first.splitlines()
        if not re.match(r"\s*(ssl_certificate|add_header Strict-Transport-Security)", line)
    ]
    text = "\n".join(kept)
    text = text.replace("listen 443 ssl http2;", f"listen 127.0.0.1:{port};")
    text = text.replace("http://127.0.0.1:8000", f"http://127.0.0.1:{upstream}")
    return text.replace("/var/log/nginx/", f"{logs}/")


@pytest.fixture
def proxied(tmp_path: Path) -> Iterator[tuple[str, Path, LocalServer]]:
    server = LocalServer(
        database_url=sqlite_url(tmp_path / "nginx.db"),
        workdir=tmp_path / "server",
        admin_token=ADMIN_TOKEN,
        protocols_dir=PROTOCOLS_DIR,
        env={"PREFLAB_TRUSTED_PROXIES": "127.0.0.1"},
    )
    server.start()
    port = free_port()
    prefix = tmp_path / "nginx"
    (prefix / "logs").mkdir(parents=True)
    site = loopback_site(
        (DOCS / "preflab-site.conf").read_text(),
        port=port,
        upstream=server.port,
        logs=prefix / "logs",
    )
    temp = "".join(
        f"{name}_temp_path {prefix / name};\n"
        for name in ("client_body", "proxy", "fastcgi", "uwsgi", "scgi")
    )
    (prefix / "nginx.conf").write_text(
        f"daemon off;\nworker_processes 1;\npid {prefix / 'nginx.pid'};\n"
        f"error_log {prefix / 'logs' / 'main-error.log'} crit;\n"
        "events { worker_connections 1024; }\n"
        f"http {{\n{temp}include {DOCS / 'preflab-http.conf'};\n{site}\n}}\n"
    )
    assert NGINX is not None
    check = subprocess.run(
        [NGINX, "-t", "-p", str(prefix), "-c", str(prefix / "nginx.conf")],
        capture_output=True,
        text=True,
    )
    assert check.returncode == 0, check.stderr
    proc = subprocess.Popen(
        [NGINX, "-p", str(prefix), "-c", str(prefix / "nginx.conf")],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    base = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline:
            try:
                if httpx.get(f"{base}/api/v1/health", timeout=1).status_code == 200:
                    break
            except httpx.HTTPError:
                time.sleep(0.1)
        yield base, prefix / "logs", server
    finally:
        proc.terminate()
        proc.wait(timeout=20)
        server.stop()


def test_the_documented_nginx_site_enforces_the_proxy_limits(
    proxied: tuple[str, Path, LocalServer],
) -> None:
    base, logs, _ = proxied
    auth = {"Authorization": f"Bearer {ADMIN_TOKEN}"}
    study = httpx.post(f"{base}/api/v1/studies", json={"protocol": protocol_yaml()}, headers=auth)
    assert study.status_code == 201, study.text
    (p,) = httpx.post(
        f"{base}/api/v1/studies/{study.json()['id']}/participants",
        json={"count": 1},
        headers=auth,
    ).json()
    token = p["token"]
    httpx.get(f"{base}/p/{token}")
    httpx.get(f"{base}/p/{token}/x?y=1")
    httpx.get(f"{base}/join/no-such-key?PROLIFIC_PID=pid-5f1a9c")
    assert (
        httpx.get(f"{base}/api/v1/session", headers={"X-Participant-Token": token}).status_code
        == 200
    )

    # A header line over 8 kB: refused by nginx.
    big = httpx.get(f"{base}/api/v1/health", headers={"X-Big": "a" * 9000})
    assert big.status_code in (400, 494)
    # A body over 1 MiB: 413 from nginx.
    body = httpx.post(f"{base}/api/v1/studies", content=b"x" * (1024 * 1024 + 10), headers=auth)
    assert body.status_code == 413
    # Many requests at once from one address: the rate limit answers 503 to some.
    with httpx.Client(base_url=base) as client:
        statuses = [client.get("/api/v1/health").status_code for _ in range(400)]
    assert 503 in statuses and statuses[0] == 200

    # A head that never ends is closed after client_header_timeout (10 s).
    sock = socket.create_connection(("127.0.0.1", int(base.rsplit(":", 1)[1])), timeout=30)
    sock.sendall(b"GET /api/v1/health HTTP/1.1\r\nHost: x\r\n")
    started = time.monotonic()
    sock.settimeout(25)
    try:
        data = sock.recv(1024)
    except TimeoutError:
        data = None
    sock.close()
    assert data is not None, "nginx kept a half-sent head open for 25 s"
    assert time.monotonic() - started < 25

    time.sleep(1)  # nginx writes its access log as requests end
    log = (logs / "preflab.access.log").read_text()
    assert "/p/[redacted]" in log and "/p/[redacted]/x?y=1" in log
    assert token not in log and "pid-5f1a9c" not in log
