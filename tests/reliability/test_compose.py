"""The deployment files, checked by structure (no Docker engine runs on these machines).

docker-compose.yml: PostgreSQL 16 with a named volume and a health check; the
app built from the Dockerfile, started only once the database is healthy,
running migrations then ``preflab serve`` with N workers, a volume for the
clip cache; every PREFLAB_* variable it sets is a real setting, secrets have
no defaults, and the variables, interpolated as Compose would, make Settings
that pass the server's own start-up checks. The Dockerfile is multi-stage
(front end built with Node, package installed) and renders nothing at build
time.
"""

from __future__ import annotations

import re
import shlex
from typing import Any

import pytest
import yaml
from factories import REPO

COMPOSE = REPO / "docker-compose.yml"
DOCKERFILE = REPO / "Dockerfile"
DOCKERIGNORE = REPO / ".dockerignore"
GUIDE = REPO / "docs" / "deployment.md"

_VAR = re.compile(r"\$\$|\$\{(?P<name>[A-Za-z_][A-Za-z0-9_]*)(?:(?P<op>:?[-?])(?P<arg>[^}]*))?\}")


class MissingVariable(Exception):
    pass


def interpolate(value: Any, env: dict[str, str]) -> Any:
    """Compose's variable interpolation: ${V}, ${V:-default}, ${V-default}, ${V:?err}, $$."""
    if isinstance(value, dict):
        return {k: interpolate(v, env) for k, v in value.items()}
    if isinstance(value, list):
        return [interpolate(v, env) for v in value]
    if not isinstance(value, str):
        return value

    def one(m: re.Match[str]) -> str:
        if m.group(0) == "$$":
            return "$"
        name, op, arg = m.group("name"), m.group("op"), m.group("arg")
        current = env.get(name)
        empty = current is None or (op is not None and op.startswith(":") and current == "")
        if op in (":-", "-") and empty:
            return str(arg)
        if op in (":?", "?") and empty:
            raise MissingVariable(f"{name}: {arg}")
        return current or ""

    return _VAR.sub(one, value)


@pytest.fixture(scope="module")
def compose() -> dict[str, Any]:
    return dict(yaml.safe_load(COMPOSE.read_text()))


def _env(service: dict[str, Any]) -> dict[str, Any]:
    env = service.get("environment", {})
    if isinstance(env, list):
        env = dict(item.split("=", 1) for item in env)
    return dict(env)


def _volume_targets(service: dict[str, Any]) -> dict[str, str]:
    """Mount target -> named volume."""
    out = {}
    for v in service.get("volumes", []):
        if isinstance(v, str):
            source, target = v.split(":")[:2]
        else:
            source, target = v["source"], v["target"]
        out[target] = source
    return out


def _healthcheck_text(service: dict[str, Any]) -> str:
    test = service["healthcheck"]["test"]
    return " ".join(test) if isinstance(test, list) else str(test)


def test_database_service_is_postgres_16_with_a_volume_and_a_health_check(compose) -> None:
    db = compose["services"]["db"]
    assert re.fullmatch(r"postgres:16(\.\d+)*(-[a-z0-9]+)?", db["image"]), db["image"]
    mounts = _volume_targets(db)
    assert mounts.get("/var/lib/postgresql/data") in compose["volumes"]
    check = _healthcheck_text(db)
    assert "pg_isready" in check
    assert db["healthcheck"]["retries"] >= 3
    env = _env(db)
    assert env["POSTGRES_PASSWORD"].startswith("${POSTGRES_PASSWORD:?")  # no default password


def test_app_waits_for_the_database_migrates_then_serves_with_workers(compose) -> None:
    app = compose["services"]["app"]
    build = app["build"]
    context = build if isinstance(build, str) else build.get("context", ".")
    assert (REPO / context / "Dockerfile").resolve() == DOCKERFILE
    assert app["depends_on"]["db"]["condition"] == "service_healthy"
    command = app["command"]
    script = command[-1] if isinstance(command, list) else command
    upgrade, serve = script.split("&&")
    assert shlex.split(upgrade) == ["preflab", "db", "upgrade"]
    words = shlex.split(serve)
    assert words[:3] == ["exec", "preflab", "serve"]
    assert words[words.index("--host") + 1] == "0.0.0.0"
    workers = interpolate(words[words.index("--workers") + 1], {"PREFLAB_WORKERS": "4"})
    assert workers == "4"
    assert interpolate(words[words.index("--workers") + 1], {}).isdigit()  # a default
    assert "/api/v1/health" in _healthcheck_text(app)
    for port in app.get("ports", []):
        assert str(port).startswith("127.0.0.1:"), "published on loopback only (the proxy's)"


def test_app_environment_names_real_settings_and_volumes_hold_its_data(compose) -> None:
    from preflab.settings import Settings

    app = compose["services"]["app"]
    env = _env(app)
    known = {f"PREFLAB_{name.upper()}" for name in Settings.model_fields}
    preflab_vars = {k for k in env if k.startswith("PREFLAB_")}
    assert preflab_vars - known == set(), "compose sets variables the server does not read"
    for required in ("PREFLAB_DATABASE_URL", "PREFLAB_ADMIN_TOKEN", "PREFLAB_CLIP_CACHE_DIR"):
        assert required in env
    assert ":?" in env["PREFLAB_ADMIN_TOKEN"]  # no default secret
    mounts = _volume_targets(app)
    for variable in ("PREFLAB_CLIP_CACHE_DIR", "PREFLAB_DOMAINS_DIR"):
        assert env[variable] in mounts, f"{variable} must live on a volume"
        assert mounts[env[variable]] in compose["volumes"]
    used = {
        source
        for service in compose["services"].values()
        for source in _volume_targets(service).values()
    }
    assert used <= set(compose["volumes"])


def test_interpolated_environment_makes_settings_that_pass_start_up_checks(compose) -> None:
    from sqlalchemy.engine import make_url

    from preflab.services.auth import check_admin_token
    from preflab.settings import Settings

    app = compose["services"]["app"]
    dotenv = {
        "POSTGRES_PASSWORD": "s3cret-db-password-for-tests",
        "PREFLAB_ADMIN_TOKEN": "pfl_4jvI3kq7TQ2m0cZc1ZrA9w8xV5bN6uYh",
        "PREFLAB_PUBLIC_URL": "https://study.example.org",
    }
    env = interpolate(_env(app), dotenv)
    url = make_url(env["PREFLAB_DATABASE_URL"])
    assert url.drivername == "postgresql+psycopg"
    assert url.host == "db" and url.password == dotenv["POSTGRES_PASSWORD"]
    assert url.database == _env(compose["services"]["db"])["POSTGRES_DB"]
    assert url.username == _env(compose["services"]["db"])["POSTGRES_USER"]
    settings = Settings(**{k.removeprefix("PREFLAB_").lower(): v for k, v in env.items()
                           if k.startswith("PREFLAB_")})  # fmt: skip
    # The server's own start-up check (a ConfigurationError on a default or missing token).
    check_admin_token(settings, stored_tokens=0)
    assert settings.public_url == "https://study.example.org"
    for missing in ("POSTGRES_PASSWORD", "PREFLAB_ADMIN_TOKEN"):
        partial = {k: v for k, v in dotenv.items() if k != missing}
        with pytest.raises(MissingVariable):
            interpolate(_env(app), partial)


def test_dockerfile_is_multi_stage_and_renders_nothing_at_build_time() -> None:
    text = DOCKERFILE.read_text()
    lines = [ln.strip() for ln in text.replace("\\\n", " ").splitlines() if ln.strip()]
    stages = [ln for ln in lines if ln.upper().startswith("FROM ")]
    assert len(stages) >= 2
    assert re.match(r"FROM node:20\S* AS frontend", stages[0], re.IGNORECASE)
    assert re.match(r"FROM python:3\.11\S* AS \w+", stages[-1], re.IGNORECASE)
    runs = [ln for ln in lines if ln.upper().startswith("RUN ")]
    assert any("npm ci" in r for r in runs) and any("npm run build" in r for r in runs)
    # the image installs the locked versions, as the Makefile does
    assert any(re.search(r"pip install -c requirements/constraints\.txt (-e )?\.", r) for r in runs)
    for r in runs:  # rendering happens in the running container, never in the image
        assert not re.search(r"\bpreflab\s+(robots|clips|serve|pilot|study|db)\b", r), r
    copies = [ln for ln in lines if ln.upper().startswith("COPY --FROM=FRONTEND")]
    assert copies and copies[0].split()[-1] == "frontend/dist"
    user = [ln for ln in lines if ln.upper().startswith("USER ")]
    assert user and user[-1].split()[1] not in ("root", "0")
    for needed in ("migrations/", "study_protocols/", "backend/", "robots/", "requirements/"):
        assert any(ln.startswith("COPY") and needed in ln for ln in lines), needed
    ignored = DOCKERIGNORE.read_text().split()
    for entry in (".venv", "var", "frontend/node_modules", ".git"):
        assert entry in ignored


def test_the_guide_says_plainly_that_compose_was_not_run_here(compose) -> None:
    guide = GUIDE.read_text()
    assert "has not been run" in guide
    for variable in _env(compose["services"]["app"]):
        assert variable in guide, f"{variable} is not documented in docs/deployment.md"
