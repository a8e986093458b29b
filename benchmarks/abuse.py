"""Abuse: what each attack of a public study link costs the server and an honest participant.

For each attack, starts ``preflab serve`` (SQLite, one worker, clips on, a
Blossom gesture domain) on a fresh database with a study, starts an honest
participant who asks for their session document over and over, measures the
server's resident memory and that participant's latency for 5 s, runs the
attack for a while with the participant still going, and measures both
again. Prints one markdown row per attack: memory before and at its peak
during the attack, the honest participant's p50 / max latency before and
during, and what the attack achieved. Loopback only.

``--code DIR`` runs the server from another source tree (e.g. a checkout of
the code before hardening: ``git worktree add /tmp/before <commit>``) with
this environment's packages, so the same attacks can be compared.

    .venv/bin/python benchmarks/abuse.py
    .venv/bin/python benchmarks/abuse.py --code /tmp/before --out benchmarks/results/abuse-before.md
    .venv/bin/python benchmarks/abuse.py --attacks slowloris headers
"""

from __future__ import annotations

import argparse
import contextlib
import os
import platform
import secrets
import socket
import statistics
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import httpx

ROOT = Path(__file__).resolve().parents[1]
ADMIN = "abuse-" + secrets.token_urlsafe(32)
BLOSSOM = "blossom-gesture"

PROTOCOL = """\
name: abuse
title: Abuse benchmark
consent: {{title: Consent, text: Simulated.}}
instructions: {{title: Instructions, text: Simulated.}}
optimizer: {{k: 3, n_particles: {particles}, rationality: 10.0{extra}}}
trials: {{min_iterations: 10, max_iterations: 10}}
blocks:
  - {{name: social, title: Social, domain: {domain}, algorithms: [cmaes-ig], variants: [happy]}}
"""


def alias_bomb(depth: int = 8) -> str:
    lines = ["x0: &a0 [lol, lol, lol, lol, lol, lol, lol, lol, lol]"]
    for level in range(1, depth + 1):
        lines.append(f"x{level}: &a{level} [{', '.join([f'*a{level - 1}'] * 9)}]")
    body = PROTOCOL.format(particles=2000, extra="", domain=BLOSSOM)
    return "\n".join(lines) + "\n" + body.replace("title: Abuse benchmark", f"title: *a{depth}")


# ------------------------------------------------------------------ measuring


def rss_mib(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


class Honest:
    """One participant asking for its session document in a loop, timing every answer."""

    def __init__(self, url: str, token: str) -> None:
        self.url, self.token = url, token
        self.samples: list[tuple[float, float, int]] = []  # (start, seconds, status)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        with httpx.Client(base_url=self.url, timeout=60) as client:
            while not self._stop.is_set():
                start = time.monotonic()
                try:
                    status = client.get(
                        "/api/v1/session", headers={"X-Participant-Token": self.token}
                    ).status_code
                except httpx.HTTPError:
                    status = 0
                self.samples.append((start, time.monotonic() - start, status))
                time.sleep(0.1)

    def start(self) -> Honest:
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=90)

    def between(self, t0: float, t1: float) -> list[tuple[float, float, int]]:
        return [s for s in self.samples if t0 <= s[0] < t1]


def latency(samples: list[tuple[float, float, int]]) -> str:
    if not samples:
        return "no answer"
    ms = [s[1] * 1000 for s in samples]
    failed = sum(1 for s in samples if s[2] != 200)
    text = f"{statistics.median(ms):.0f} / {max(ms):.0f}"
    return text + (f" ({failed} failed)" if failed else "")


class Peak:
    """The highest resident memory of a process, sampled every 50 ms."""

    def __init__(self, pid: int) -> None:
        self.pid, self.value = pid, 0.0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                self.value = max(self.value, rss_mib(self.pid))
            except OSError:
                return
            time.sleep(0.05)

    def stop(self) -> float:
        self._stop.set()
        self._thread.join()
        return self.value


# ------------------------------------------------------------------ attacks


def connect(port: int) -> socket.socket:
    return socket.create_connection(("127.0.0.1", port), timeout=30)


def still_open(sock: socket.socket) -> bool:
    sock.setblocking(False)
    try:
        data = sock.recv(1, socket.MSG_PEEK)
        return data != b"" and not data.startswith(b"H")  # an answer means it was refused
    except BlockingIOError:
        return True
    except OSError:
        return False


def attack_huge_header(ctx: dict[str, Any]) -> str:
    sock = connect(ctx["port"])
    sock.sendall(b"GET /api/v1/session HTTP/1.1\r\nHost: x\r\nX-Participant-Token: ")
    sent, chunk = 0, b"a" * 65536
    start = time.monotonic()
    try:
        while sent < 20 * 1024 * 1024:
            sock.sendall(chunk)
            sent += len(chunk)
        sock.sendall(b"\r\n\r\n")
        sock.settimeout(30)
        answer = sock.recv(200).split(b"\r\n")[0].decode(errors="replace")
    except OSError:
        answer = "connection closed by the server"
    sock.close()
    took = time.monotonic() - start
    return f"sent {sent / 2**20:.1f} of 20 MiB in {took:.1f} s; then: {answer}"


def attack_unterminated(ctx: dict[str, Any]) -> str:
    socks = [connect(ctx["port"]) for _ in range(4)]
    for s in socks:
        s.sendall(b"GET / HTTP/1.1\r\nHost: x\r\nX-Filler: ")
    chunk, sent, alive = b"b" * 65536, [0] * 4, list(range(4))
    while alive and max(sent) < 100 * 2**20:
        for i in list(alive):
            try:
                socks[i].sendall(chunk)
                sent[i] += len(chunk)
            except OSError:
                alive.remove(i)
    time.sleep(1)
    for s in socks:
        s.close()
    return f"4 connections: {sum(sent) / 2**20:.0f} MiB sent, {len(alive)} still read at the end"


def opened(port: int, n: int, first: bytes) -> list[socket.socket]:
    """``n`` connections that have each sent ``first``."""
    socks = [connect(port) for _ in range(n)]
    for s in socks:
        s.sendall(first)
    return socks


def count_open_and_close(socks: list[socket.socket]) -> int:
    n = sum(1 for s in socks if still_open(s))
    for s in socks:
        s.close()
    return n


def attack_slowloris(ctx: dict[str, Any]) -> str:
    socks = opened(ctx["port"], 300, b"GET /api/v1/health HTTP/1.1\r\nHost: x\r\n")
    time.sleep(ctx["hold_s"])
    n = count_open_and_close(socks)
    return f"{n} of 300 half-sent heads still open after {ctx['hold_s']:.0f} s"


def attack_slow_body(ctx: dict[str, Any]) -> str:
    head = (
        b"POST /api/v1/session/consent HTTP/1.1\r\nHost: x\r\n"
        b"Content-Type: application/json\r\nContent-Length: 100000\r\n\r\n"
    )
    socks = opened(ctx["port"], 20, head)
    deadline = time.monotonic() + ctx["hold_s"]
    while time.monotonic() < deadline:
        for s in socks:
            with contextlib.suppress(OSError):
                s.sendall(b" ")
        time.sleep(2)
    n = count_open_and_close(socks)
    return f"{n} of 20 bodies sent at 1 byte per 2 s still read after {ctx['hold_s']:.0f} s"


def attack_anonymous_clips(ctx: dict[str, Any]) -> str:
    """40 anonymous requests for clips nobody was shown, then a participant's first query."""
    url = ctx["url"]
    statuses: list[int] = []

    def ask(i: int) -> None:
        try:
            r = httpx.get(f"{url}/clips/{BLOSSOM}/happy/{700 + i}.mp4", timeout=60)
            statuses.append(r.status_code)
        except httpx.HTTPError:
            statuses.append(0)

    threads = [threading.Thread(target=ask, args=(i,)) for i in range(40)]
    for t in threads:
        t.start()
    time.sleep(0.5)
    start = time.monotonic()
    doc = httpx.post(
        f"{url}/api/v1/session/instructions/done",
        headers={"X-Participant-Token": ctx["clip_token"]},
        timeout=120,
    ).json()
    answers = [
        httpx.get(f"{url}{c['clip_url']}", timeout=120).status_code
        for c in doc["query"]["candidates"]
    ]
    took = time.monotonic() - start
    for t in threads:
        t.join()
    refused = sum(1 for s in statuses if s in (401, 403))
    return (
        f"anonymous: {refused} of 40 refused; the next participant's first query and its "
        f"3 clips: {answers} in {took:.1f} s"
    )


def attack_alias_bomb(ctx: dict[str, Any]) -> str:
    start = time.monotonic()
    r = httpx.post(
        f"{ctx['url']}/api/v1/studies",
        json={"protocol": alias_bomb(8)},
        headers={"Authorization": f"Bearer {ADMIN}"},
        timeout=300,
    )
    return f"a 2 kB protocol: {r.status_code} after {time.monotonic() - start:.2f} s"


def attack_huge_numbers(ctx: dict[str, Any]) -> str:
    text = PROTOCOL.format(particles=10000, extra=", n_samples: 2000000", domain=BLOSSOM)
    auth = {"Authorization": f"Bearer {ADMIN}"}
    r = httpx.post(f"{ctx['url']}/api/v1/studies", json={"protocol": text}, headers=auth)
    if r.status_code != 201:
        return f"n_samples 2,000,000: {r.status_code} {r.json().get('code')}"
    (p,) = httpx.post(
        f"{ctx['url']}/api/v1/studies/{r.json()['id']}/participants",
        json={"count": 1},
        headers=auth,
    ).json()
    headers = {"X-Participant-Token": p["token"]}
    httpx.post(f"{ctx['url']}/api/v1/session/consent", json={"agree": True}, headers=headers)
    start = time.monotonic()
    first = httpx.post(
        f"{ctx['url']}/api/v1/session/instructions/done", headers=headers, timeout=300
    )
    return (
        f"n_samples 2,000,000: 201, then the first query took "
        f"{time.monotonic() - start:.1f} s ({first.status_code})"
    )


ONLINE = """
entry: {parameters: [PROLIFIC_PID, STUDY_ID, SESSION_ID], external_id: PROLIFIC_PID}
device_check: {min_width: 1024, min_height: 600, pointer: [mouse]}
outcomes: {screened_out: {code: SCREENED}}
"""


def _online_study(ctx: dict[str, Any]) -> str:
    """A study taking panel participants; its public link's key."""
    auth = {"Authorization": f"Bearer {ADMIN}"}
    text = PROTOCOL.format(particles=2000, extra="", domain=BLOSSOM) + ONLINE
    study = httpx.post(f"{ctx['url']}/api/v1/studies", json={"protocol": text}, headers=auth)
    detail = httpx.get(f"{ctx['url']}/api/v1/studies/{study.json()['id']}", headers=auth).json()
    return str(detail["join_url"].rsplit("/", 1)[1])


def _join(ctx: dict[str, Any], key: str, client: httpx.Client, **params: str) -> httpx.Response:
    return client.get(f"{ctx['url']}/join/{key}", params=params, follow_redirects=False)


def attack_takeover(ctx: dict[str, Any]) -> str:
    """The victim joins; a fresh client sends the victim's PROLIFIC_PID, another SESSION_ID."""
    key = _online_study(ctx)
    with httpx.Client() as victim, httpx.Client() as attacker:
        mine = _join(ctx, key, victim, PROLIFIC_PID="victim-pid", SESSION_ID="v1")
        token = mine.headers["location"].rsplit("/", 1)[1]
        theirs = _join(ctx, key, attacker, PROLIFIC_PID="victim-pid", SESSION_ID="other")
        got = token in theirs.headers.get("location", "") + theirs.text
        back = _join(ctx, key, victim, PROLIFIC_PID="victim-pid", SESSION_ID="v1")
    return (
        f"attacker: {theirs.status_code}, victim's token handed out: {'yes' if got else 'no'}; "
        f"victim's browser again: {back.status_code} to its own page "
        f"{'yes' if back.headers.get('location', '').endswith(token) else 'no'}"
    )


def attack_squat(ctx: dict[str, Any]) -> str:
    """Claim an id before its owner, leave at the device screen; then the owner arrives."""
    key = _online_study(ctx)
    with httpx.Client() as squatter, httpx.Client() as owner:
        squat = _join(ctx, key, squatter, PROLIFIC_PID="owner-pid")
        token = squat.headers["location"].rsplit("/", 1)[1]
        report = {"viewport_width": 300, "viewport_height": 500, "pointer": ["touch"]}
        left = squatter.post(
            f"{ctx['url']}/api/v1/session/device-check",
            json={**report, "can_play": True, "clip_loaded": True, "leave": True},
            headers={"X-Participant-Token": token},
        )
        arrived = _join(ctx, key, owner, PROLIFIC_PID="owner-pid", SESSION_ID="real")
    shown = "the squatter's ending" if "SCREENED" in arrived.text else "no session"
    return (
        f"squatter left: {left.json().get('step')}; owner: {arrived.status_code}, "
        f"shown {shown}{' (conflict page)' if 'already started' in arrived.text else ''}"
    )


def attack_expired_links(ctx: dict[str, Any]) -> str:
    """A participant's page fetching 40 of its own expired clip links, then its session."""
    from preflab.services.clips import signed_clip_url

    token = ctx["clip_token"]
    statuses = []
    for i in range(40):
        link = signed_clip_url(BLOSSOM, "happy", i, token=token, now=time.time() - 7200, ttl_s=60)
        statuses.append(httpx.get(f"{ctx['url']}{link}").status_code)
    after = httpx.get(f"{ctx['url']}/api/v1/session", headers={"X-Participant-Token": token})
    return f"40 expired links: {sorted(set(statuses))}; then its own session: {after.status_code}"


def attack_guesses(ctx: dict[str, Any]) -> str:
    """200 researcher-token guesses from one address, the researcher's own token beside them."""
    counts: dict[int, int] = {}
    with httpx.Client(base_url=ctx["url"]) as client:
        for i in range(200):
            bad = {"Authorization": f"Bearer guess-{i}-{secrets.token_hex(8)}"}
            status = client.get("/api/v1/studies", headers=bad).status_code
            counts[status] = counts.get(status, 0) + 1
        good = client.get("/api/v1/studies", headers={"Authorization": f"Bearer {ADMIN}"})
    listed = ", ".join(f"{n} x {status}" for status, n in sorted(counts.items()))
    return f"guesses: {listed}; the right token meanwhile: {good.status_code}"


def attack_long_integer(ctx: dict[str, Any]) -> str:
    text = PROTOCOL.format(particles=2000, extra="", domain=BLOSSOM).replace(
        "k: 3", "k: 1" + "0" * 4500
    )
    r = httpx.post(
        f"{ctx['url']}/api/v1/protocols/validate",
        json={"protocol": text},
        headers={"Authorization": f"Bearer {ADMIN}"},
    )
    body = r.json()
    said = (body.get("problems") or [{}])[0].get("message", body.get("detail", ""))
    return f"a 4,501-digit k: {r.status_code}, {str(said)[:70]!r}"


def attack_hidden_text(ctx: dict[str, Any]) -> str:
    """A client event whose message holds a right-to-left override (U+202E)."""
    r = httpx.post(
        f"{ctx['url']}/api/v1/session/client-events",
        json={
            "client_event_id": secrets.token_hex(8),
            "kind": "clip_error",
            "message": "fine\u202egnp.exe",
        },
        headers={"X-Participant-Token": ctx["clip_token"]},
    )
    export = httpx.get(
        f"{ctx['url']}/api/v1/studies/{ctx['study_id']}/export/client_events.csv",
        headers={"Authorization": f"Bearer {ADMIN}"},
    ).text
    stored = (
        "as an escape (\\u202e)"
        if "\\u202e" in export
        else "as sent"
        if "\u202e" in export
        else "not"
    )
    return f"U+202E in a client event: {r.status_code}, stored {stored}"


def attack_weak_token(ctx: dict[str, Any]) -> str:
    """A server started with PREFLAB_ADMIN_TOKEN=password12345678 (outside --dev)."""
    from preflab.pilot.local import LocalServer, PilotError

    work = Path(ctx["work"]) / "weak-token"
    server = LocalServer(
        database_url=f"sqlite:///{work / 'weak.db'}", workdir=work, admin_token="password12345678"
    )
    try:
        server.start(timeout=60)
    except PilotError as exc:
        said = next((ln for ln in str(exc).splitlines() if "PREFLAB_ADMIN_TOKEN" in ln), "")
        return f"refused to start: {said.strip()[:90]!r}"
    server.stop()
    return "started"


def attack_zip_bomb(ctx: dict[str, Any]) -> str:
    """A 1.6 kB domain file whose features.npy declares 3.2 GB, read by `preflab domains
    list` (as every server worker reads its domains at start)."""
    import resource
    import subprocess
    import zipfile

    import numpy as np

    folder = Path(ctx["work"]) / "bomb-domains"
    folder.mkdir(parents=True, exist_ok=True)
    header = {"descr": "<f8", "fortran_order": False, "shape": (100_000_000, 4)}
    with (
        zipfile.ZipFile(folder / "bomb.npz", "w", zipfile.ZIP_DEFLATED) as z,
        z.open("features.npy", "w", force_zip64=True) as member,
    ):
        np.lib.format.write_array_header_1_0(member, header)
        zero = bytes(2**20)
        for _ in range(3200):
            member.write(zero)
    size_kib = (folder / "bomb.npz").stat().st_size / 1024
    start = time.monotonic()
    done = subprocess.run(
        [sys.executable, "-m", "preflab.cli", "domains", "list"],
        env={**os.environ, "PREFLAB_DOMAINS_DIR": str(folder)},
        capture_output=True,
        text=True,
        timeout=300,
    )
    took = time.monotonic() - start
    peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    said = (done.stdout + done.stderr).strip().splitlines()[-1:] or [""]
    return (
        f"a {size_kib:.0f} kB file: exit {done.returncode} after {took:.1f} s, child peak "
        f"{peak:.0f} MiB; {said[0][:80]!r}"
    )


ATTACKS: dict[str, tuple[str, Callable[[dict[str, Any]], str]]] = {
    "headers": ("a 20 MB header, unauthenticated", attack_huge_header),
    "unterminated": ("4 unterminated 100 MB headers", attack_unterminated),
    "slowloris": ("300 half-sent heads, held", attack_slowloris),
    "slow-body": ("20 bodies at 1 byte per 2 s", attack_slow_body),
    "clips": ("40 anonymous renders, then a participant's clips", attack_anonymous_clips),
    "alias-bomb": ("a protocol of nested YAML aliases (depth 8)", attack_alias_bomb),
    "numbers": ("a protocol with n_samples = 2,000,000", attack_huge_numbers),
    "takeover": ("the victim's PROLIFIC_PID from another browser", attack_takeover),
    "squat": ("a PID claimed before its owner, then screened out", attack_squat),
    "expired-links": ("a participant's own 40 expired clip links", attack_expired_links),
    "guesses": ("200 researcher-token guesses from one address", attack_guesses),
    "long-integer": ("a protocol integer of 4,501 digits", attack_long_integer),
    "hidden-text": ("a client event with U+202E", attack_hidden_text),
    "weak-token": ("PREFLAB_ADMIN_TOKEN=password12345678", attack_weak_token),
    "zip-bomb": ("a domain .npz declaring 3.2 GB", attack_zip_bomb),
}


# ------------------------------------------------------------------ running


def blossom_domains(folder: Path) -> Path:
    built = ROOT / "var" / "domains" / f"{BLOSSOM}.npz"
    if built.is_file():
        return built.parent
    from preflab_robots.build import build_domain

    if not (folder / f"{BLOSSOM}.npz").is_file():
        build_domain(BLOSSOM, seed=11, out_dir=folder, n=1500, representation_kind="pca")
    return folder


def run_attack(name: str, args: argparse.Namespace, work: Path, domains: Path) -> str:
    from preflab.pilot.local import LocalServer

    label, attack = ATTACKS[name]
    # Attackers and the honest participant all connect from 127.0.0.1 here, under the
    # default limits: a valid credential is never refused for another's failures (a
    # tree from before that, run with --code, refuses the honest participant too).
    env = {"MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    if args.code:
        code = Path(args.code).resolve()
        env["PYTHONPATH"] = f"{code / 'backend'}{os.pathsep}{code / 'robots'}"
    server = LocalServer(
        database_url=f"sqlite:///{work / f'{name}.db'}",
        workdir=work / name,
        admin_token=ADMIN,
        domains_dir=domains,
        clips=True,
        env=env,
    )
    with server:
        assert server.process is not None
        auth = {"Authorization": f"Bearer {ADMIN}"}
        text = PROTOCOL.format(particles=2000, extra="", domain=BLOSSOM)
        study = httpx.post(
            f"{server.url}/api/v1/studies", json={"protocol": text}, headers=auth, timeout=120
        ).json()
        honest_p, clip_p = httpx.post(
            f"{server.url}/api/v1/studies/{study['id']}/participants",
            json={"count": 2},
            headers=auth,
        ).json()
        for p in (honest_p, clip_p):
            h = {"X-Participant-Token": p["token"]}
            httpx.post(f"{server.url}/api/v1/session/consent", json={"agree": True}, headers=h)
        h = {"X-Participant-Token": honest_p["token"]}
        httpx.post(f"{server.url}/api/v1/session/instructions/done", headers=h, timeout=120)
        time.sleep(8)  # the honest participant's prefetched clips render meanwhile
        honest = Honest(server.url, honest_p["token"]).start()
        t0 = time.monotonic()
        time.sleep(5)
        before_mem = rss_mib(server.process.pid)
        t1 = time.monotonic()
        peak = Peak(server.process.pid)
        ctx = {
            "url": server.url,
            "port": server.port,
            "hold_s": args.hold,
            "clip_token": clip_p["token"],
            "work": str(work),
            "study_id": study["id"],
        }
        try:
            outcome = attack(ctx)
        except Exception as exc:  # the attack's own failure is a result too
            outcome = f"attack failed: {type(exc).__name__}: {exc}"
        t2 = time.monotonic()
        time.sleep(max(0.0, 3.0 - (t2 - t1)))  # a short attack: watch a few seconds anyway
        t2 = max(t2, t1 + 3.0)
        peak_mem = peak.stop()
        honest.stop()
        return (
            f"| {label} | {before_mem:.0f} | {peak_mem:.0f} | "
            f"{latency(honest.between(t0, t1))} | {latency(honest.between(t1, t2))} | {outcome} |"
        )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--attacks", nargs="+", choices=list(ATTACKS), default=list(ATTACKS))
    parser.add_argument("--code", help="run the server from this source tree (its backend/)")
    parser.add_argument("--hold", type=float, default=30.0, help="seconds slow attacks last")
    parser.add_argument("--out", type=Path, help="also write the table to this file")
    args = parser.parse_args()
    os.environ.setdefault("MUJOCO_GL", "egl")
    lines = [
        f"Server code: {args.code or 'this tree'}; {platform.node()}, {os.cpu_count()} cores, "
        f"load average {os.getloadavg()[0]:.1f} at the start",
        "",
        "| attack | memory before MiB | memory peak MiB | honest p50 / max ms before "
        "| honest p50 / max ms during | what the attack achieved |",
        "|---|---:|---:|---|---|---|",
    ]
    print("\n".join(lines), flush=True)
    with tempfile.TemporaryDirectory(prefix="preflab-abuse-") as tmp:
        work = Path(tmp)
        domains = blossom_domains(work / "domains")
        for name in args.attacks:
            row = run_attack(name, args, work, domains)
            print(row, flush=True)
            lines.append(row)
    if args.out:
        args.out.write_text("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
