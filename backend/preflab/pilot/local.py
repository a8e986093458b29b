"""A study server in a child process on a free loopback port, for pilots and benchmarks.

``LocalServer`` runs ``preflab serve`` exactly as a lab would (uvicorn, the
given number of worker processes, migrations on start) with every path and
secret passed through ``PREFLAB_*`` variables, and can stop it gracefully or
kill it outright (SIGKILL to its whole process group, workers included), which
is what a crash test needs.
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from types import TracebackType
from typing import IO

import httpx

from preflab.pilot.http import PilotError


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class LocalServer:
    def __init__(
        self,
        *,
        database_url: str,
        workdir: Path,
        admin_token: str,
        workers: int = 1,
        port: int | None = None,
        protocols_dir: Path | None = None,
        domains_dir: Path | None = None,
        clips: bool = False,
        env: dict[str, str] | None = None,
        log_level: str = "warning",
    ) -> None:
        self.database_url = database_url
        self.workdir = Path(workdir)
        self.admin_token = admin_token
        self.workers = workers
        self.port = port or free_port()
        self.protocols_dir = protocols_dir
        self.domains_dir = domains_dir or self.workdir / "domains"
        self.clips = clips
        self.extra_env = dict(env or {})
        self.log_level = log_level
        self.log_path = self.workdir / f"server-{self.port}.log"
        self.process: subprocess.Popen[bytes] | None = None
        self._log: IO[bytes] | None = None
        self.starts = 0

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def environment(self) -> dict[str, str]:
        env = {k: v for k, v in os.environ.items() if not k.startswith("PREFLAB_")}
        env.update(
            {
                "PREFLAB_DATABASE_URL": self.database_url,
                "PREFLAB_ADMIN_TOKEN": self.admin_token,
                "PREFLAB_DOMAINS_DIR": str(self.domains_dir),
                "PREFLAB_FRONTEND_DIST": str(self.workdir / "dist"),
                "PREFLAB_CLIPS_ENABLED": "true" if self.clips else "false",
                "PREFLAB_CLIP_CACHE_DIR": str(self.workdir / "clips"),
            }
        )
        if self.protocols_dir is not None:
            env["PREFLAB_PROTOCOLS_DIR"] = str(self.protocols_dir)
        env.update(self.extra_env)
        return env

    def start(self, timeout: float = 90.0) -> LocalServer:
        """Start (or restart, on the same port and database) and wait until it answers."""
        if self.process is not None and self.process.poll() is None:
            raise PilotError("the server is already running")
        self.workdir.mkdir(parents=True, exist_ok=True)
        self._log = open(self.log_path, "ab")  # noqa: SIM115 - kept open while it runs
        cmd = [
            sys.executable,
            "-m",
            "preflab.cli",
            "serve",
            "--host",
            "127.0.0.1",
            "--port",
            str(self.port),
            "--workers",
            str(self.workers),
            "--log-level",
            self.log_level,
        ]
        self.process = subprocess.Popen(
            cmd,
            env=self.environment(),
            cwd=self.workdir,
            stdout=self._log,
            stderr=subprocess.STDOUT,
            start_new_session=True,  # its own process group: kill() reaches the workers too
        )
        self.starts += 1
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.process.poll() is not None:
                raise PilotError(
                    f"the server exited with status {self.process.returncode}:\n{self.log_tail()}"
                )
            try:
                if httpx.get(f"{self.url}/api/v1/health", timeout=2).status_code == 200:
                    return self
            except httpx.HTTPError:
                pass
            time.sleep(0.1)
        self.kill()
        raise PilotError(f"the server did not answer within {timeout:.0f} s:\n{self.log_tail()}")

    def kill(self) -> None:
        """SIGKILL the server's whole process group (no shutdown code runs)."""
        self._signal(signal.SIGKILL)
        self._reap(10.0)

    def stop(self, timeout: float = 30.0) -> None:
        """Graceful stop (SIGTERM), then SIGKILL if it does not end in time."""
        self._signal(signal.SIGTERM)
        if not self._reap(timeout):
            self.kill()

    def _signal(self, sig: signal.Signals) -> None:
        if self.process is None:
            return
        with contextlib.suppress(ProcessLookupError):
            os.killpg(self.process.pid, sig)

    def _reap(self, timeout: float) -> bool:
        """Wait for the supervisor and every worker of its group to be gone."""
        if self.process is None:
            return True
        try:
            self.process.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            return False
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and _group_alive(self.process.pid):
            time.sleep(0.05)
        if self._log is not None:
            self._log.close()
            self._log = None
        return not _group_alive(self.process.pid)

    def log_tail(self, lines: int = 40) -> str:
        try:
            text = self.log_path.read_text(errors="replace")
        except OSError:
            return ""
        return "\n".join(text.splitlines()[-lines:])

    def __enter__(self) -> LocalServer:
        return self.start()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.stop()


def _group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True
