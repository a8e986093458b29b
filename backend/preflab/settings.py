"""Server settings, read from ``PREFLAB_*`` environment variables.

A :class:`Settings` object is built explicitly (by ``preflab serve`` or a test)
and handed to :func:`preflab.app.create_app`; nothing reads the environment at
import time. The defaults run on a laptop: SQLite, domains and clips under the data
folder ``home`` (``PREFLAB_HOME``; in a checkout ``var/``, else the user's data
folder), the shipped protocols and front end (``study_protocols/`` and
``frontend/dist`` of the checkout, or a wheel's copies of them; see
:mod:`preflab.resources`). A setting given explicitly always wins. Relative paths
are taken relative to the working directory the server starts in.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from pydantic import Field, SecretStr, field_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

from preflab import resources
from preflab.enums import ApiDocs


def default_database_url(home: Path) -> str:
    """The SQLite file under the data folder (``sqlite:///var/preflab.db`` in a checkout)."""
    return f"sqlite:///{(home / 'preflab.db').as_posix()}"


def _in_home(name: str) -> Any:
    """A default factory: ``name`` under the data folder of the settings being built."""

    def factory(data: dict[str, Any]) -> Path:
        return _home(data) / name

    return factory


def _home(data: dict[str, Any]) -> Path:
    home = data.get("home")  # absent only when the home setting itself was invalid
    return home if isinstance(home, Path) else resources.data_home()


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="PREFLAB_", extra="ignore")

    # First: the defaults of the fields below are made from it.
    home: Path = Field(
        default_factory=resources.data_home,
        description="The data folder: the default SQLite database, domains folder, clip cache "
        "and development token (default: var/ in a checkout, else the user's data folder, "
        "e.g. ~/.local/share/preflab)",
    )
    database_url: str = Field(
        default_factory=lambda data: default_database_url(_home(data)),
        description="SQLAlchemy URL: sqlite:///path.db or postgresql+psycopg://user@host/db "
        "(default: preflab.db in the data folder)",
    )
    admin_token: SecretStr | None = Field(
        default=None,
        description="A researcher token accepted besides those made by `preflab admin`",
    )
    dev: bool = Field(
        default=False, description="Development mode: allows running with a generated token"
    )
    auto_migrate: bool = Field(
        default=True,
        description="Apply Alembic migrations on start (else refuse an outdated database)",
    )
    protocols_dir: Path = Field(
        default_factory=lambda: resources.shipped("study_protocols"),
        description="Protocol YAML files (default: the shipped ones)",
    )
    domains_dir: Path = Field(
        default_factory=_in_home("domains"), description="Domain .npz files to register"
    )
    frontend_dist: Path = Field(
        default_factory=lambda: resources.shipped("frontend_dist"),
        description="The built front end (default: the shipped one)",
    )
    clips_enabled: bool = Field(
        default=True, description="Serve robot clips when the renderer is present"
    )
    clip_cache_dir: Path = Field(
        default_factory=_in_home("clips"), description="Rendered clip cache"
    )
    clip_jobs: int = Field(default=2, ge=1, description="Clip rendering worker processes")
    clip_prerender: bool = Field(
        default=True,
        description="Render the clips of every open study in the background at idle priority "
        "(only while no other render waits), so a study's clips come from the cache",
    )
    clip_wait_s: float = Field(
        default=20.0,
        gt=0,
        description="Seconds a clip request waits for its render before a 503 with Retry-After",
    )
    clip_link_ttl_s: float = Field(
        default=3600.0,
        ge=60,
        description="Seconds a clip link of a session document stays valid at least "
        "(at most 1.5 times as long)",
    )
    inspector_url: str = Field(
        default="http://127.0.0.1:8080/",
        description="Where `preflab inspect DOMAIN` serves its 3-D inspector (its default port); "
        "the dashboard links MuJoCo domains there",
    )
    public_url: str | None = Field(
        default=None,
        description="Base URL put in participant links (default: the request's own origin, "
        "if its host is in allowed_hosts or in development mode)",
    )
    allowed_hosts: str = Field(
        default="127.0.0.1,localhost,::1",
        description="Comma-separated host names whose Host header may start participant links "
        "when public_url is not set (outside development mode)",
    )
    # About 0.5 MB per trial with the shipped protocols' belief (2,000 particles, d = 6),
    # 2.5 MB with 10,000 particles; a trial not held here is decoded from the database
    # (a few milliseconds), so this bounds memory, not correctness.
    optimizer_cache_size: int = Field(
        default=512, ge=0, description="Live optimizer states kept in memory per process (0 = none)"
    )
    max_body_bytes: int = Field(
        default=1024 * 1024, ge=1024, description="Request body limit in bytes (413 above it)"
    )
    submit_retries: int = Field(
        default=8, ge=1, description="Attempts for a participant write that races another process"
    )
    # Limits of the HTTP server (preflab.http_server): a study on the open
    # internet meets clients that send huge or never-ending requests.
    max_header_bytes: int = Field(
        default=16 * 1024,
        ge=1024,
        description="Longest request head (request line and headers) in bytes (431 above it)",
    )
    max_header_count: int = Field(
        default=100, ge=10, description="Most headers in one request (431 above it)"
    )
    max_target_bytes: int = Field(
        default=8 * 1024, ge=256, description="Longest request target, path and query (414)"
    )
    header_timeout_s: float = Field(
        default=10.0, gt=0, description="Seconds a client has to send a request head (408)"
    )
    body_timeout_s: float = Field(
        default=30.0, gt=0, description="Seconds a client has to send a request body (408)"
    )
    keep_alive_s: float = Field(
        default=75.0, gt=0, description="Seconds an idle kept-alive connection stays open"
    )
    max_connections: int = Field(
        default=1000, ge=1, description="Open connections per server process (503 beyond)"
    )
    trusted_proxies: str = Field(
        default="127.0.0.1,::1",
        description="Comma-separated addresses (or CIDR ranges) of reverse proxies whose "
        "X-Forwarded-For and X-Forwarded-Proto are believed; empty: none",
    )
    access_log: bool = Field(default=True, description="Log every request (tokens redacted)")
    auth_failure_limit: int = Field(
        default=20,
        ge=1,
        description="Unknown or forged credentials (participant or researcher tokens, clip "
        "link signatures) from one network (an IPv4 address, an IPv6 /64) within the window, "
        "counted across every server process, after which further ones get 429; a valid "
        "credential is never refused",
    )
    auth_failure_window_s: float = Field(
        default=300.0, gt=0, description="Seconds over which failed authentications count"
    )
    join_limit: int = Field(
        default=30,
        ge=1,
        description="New participants (and refused identity conflicts) one network may make "
        "through public links within the window, counted across every server process (a "
        "returning participant always gets back in); beyond it 429",
    )
    join_window_s: float = Field(
        default=600.0, gt=0, description="Seconds over which new enrolments per address count"
    )
    max_plays_per_participant: int = Field(
        default=5000, ge=1, description="Clip plays stored per participant (409 beyond)"
    )
    max_client_events_per_participant: int = Field(
        default=200, ge=1, description="Browser reports stored per participant (409 beyond)"
    )
    max_view_events_per_participant: int = Field(
        default=20_000,
        ge=1,
        description="Clip player events (play, pause, seek, ended) stored per participant "
        "(409 beyond)",
    )
    api_docs: ApiDocs | None = Field(
        default=None,
        description="Who may read /openapi.json and /docs: off, researcher (with the researcher "
        "token) or open; default: open in development mode, else off",
    )

    @field_validator("home")
    @classmethod
    def _expand_home(cls, value: Path) -> Path:
        return value.expanduser()

    @field_validator("public_url")
    @classmethod
    def _strip_slash(cls, value: str | None) -> str | None:
        return value.rstrip("/") if value else value

    @property
    def dev_token_file(self) -> Path:
        """Where ``preflab serve --dev`` keeps its generated researcher token."""
        return self.home / "dev-admin-token"

    @property
    def allowed_host_names(self) -> set[str]:
        return {h.strip().lower() for h in self.allowed_hosts.split(",") if h.strip()}

    @property
    def api_docs_mode(self) -> ApiDocs:
        if self.api_docs is not None:
            return self.api_docs
        return ApiDocs.open if self.dev else ApiDocs.off

    @property
    def is_sqlite(self) -> bool:
        return self.database_url.startswith("sqlite")
