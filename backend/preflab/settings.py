"""Server settings, read from ``PREFLAB_*`` environment variables.

A :class:`Settings` object is built explicitly (by ``preflab serve`` or a test)
and handed to :func:`preflab.app.create_app`; nothing reads the environment at
import time. The defaults run on a laptop: SQLite under ``var/``, protocols in
``study_protocols/``, the front end from ``frontend/dist``. Relative paths are
taken relative to the working directory the server starts in.
"""

from __future__ import annotations

from pathlib import Path

from pydantic import Field, SecretStr, field_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

DEFAULT_DATABASE_URL = "sqlite:///var/preflab.db"


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="PREFLAB_", extra="ignore")

    database_url: str = Field(
        default=DEFAULT_DATABASE_URL,
        description="SQLAlchemy URL: sqlite:///path.db or postgresql+psycopg://user@host/db",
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
    protocols_dir: Path = Field(default=Path("study_protocols"), description="Protocol YAML files")
    domains_dir: Path = Field(
        default=Path("var/domains"), description="Domain .npz files to register"
    )
    frontend_dist: Path = Field(default=Path("frontend/dist"), description="The built front end")
    clips_enabled: bool = Field(
        default=True, description="Serve robot clips when the renderer is present"
    )
    clip_cache_dir: Path = Field(default=Path("var/clips"), description="Rendered clip cache")
    clip_jobs: int = Field(default=2, ge=1, description="Clip rendering worker processes")
    clip_wait_s: float = Field(
        default=20.0,
        gt=0,
        description="Seconds a clip request waits for its render before a 503 with Retry-After",
    )
    public_url: str | None = Field(
        default=None, description="Base URL put in participant links (default: the request's own)"
    )
    optimizer_cache_size: int = Field(
        default=64, ge=0, description="Live optimizer states kept in memory per process (0 = none)"
    )
    max_body_bytes: int = Field(
        default=1024 * 1024, ge=1024, description="Request body limit in bytes (413 above it)"
    )
    submit_retries: int = Field(
        default=8, ge=1, description="Attempts for a participant write that races another process"
    )

    @field_validator("public_url")
    @classmethod
    def _strip_slash(cls, value: str | None) -> str | None:
        return value.rstrip("/") if value else value

    @property
    def is_sqlite(self) -> bool:
        return self.database_url.startswith("sqlite")
