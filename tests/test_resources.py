"""Where PrefLab finds its shipped files and keeps its data (preflab.resources).

In this checkout the shipped files are the repository's folders and the data folder
is var/ (today's defaults); from a wheel's package data (monkeypatched here: the
real wheel is tests/reliability/test_wheel.py) they are preflab/_data/<name>, found
first, and the data folder is PREFLAB_HOME or the user's data folder.
"""

from __future__ import annotations

import os
import shutil
import sys
from pathlib import Path

import pytest
from factories import REPO

from preflab import resources
from preflab.db import migrate
from preflab.settings import Settings, default_database_url


@pytest.fixture(autouse=True)
def no_preflab_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    for name in list(os.environ):
        if name.startswith("PREFLAB_"):
            monkeypatch.delenv(name)


def package_data(root: Path, *, names: tuple[str, ...] = tuple(resources.SHIPPED)) -> Path:
    """A stand-in for a wheel's preflab/_data, with copies of the shipped folders."""
    data = root / "_data"
    for name in names:
        shutil.copytree(REPO / resources.SHIPPED[name], data / name)
    return data


def test_a_checkout_uses_the_repository_folders_and_var() -> None:
    assert resources.checkout_root() == REPO
    assert resources.package_data_dir() is None  # the build copies into its tree only
    assert resources.shipped("migrations") == REPO / "migrations"
    assert resources.shipped("study_protocols") == REPO / "study_protocols"
    assert resources.shipped("frontend_dist") == REPO / "frontend" / "dist"
    assert migrate.migrations_dir() == REPO / "migrations"
    assert migrate.head_revision()
    settings = Settings()
    # Today's defaults, exactly: relative to the working directory.
    assert settings.home == Path("var")
    assert settings.database_url == "sqlite:///var/preflab.db"
    assert settings.domains_dir == Path("var/domains")
    assert settings.clip_cache_dir == Path("var/clips")
    assert settings.dev_token_file == Path("var/dev-admin-token")
    assert settings.protocols_dir == REPO / "study_protocols"
    assert settings.frontend_dist == REPO / "frontend" / "dist"


def test_the_robot_commands_default_to_the_servers_folders() -> None:
    from preflab_robots.cli import default_clips_dir, default_domains_dir

    assert default_domains_dir() == Path("var/domains")
    assert default_clips_dir() == Path("var/clips")


def test_an_install_finds_its_package_data_and_keeps_data_in_the_users_folder(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    data = package_data(tmp_path)
    monkeypatch.setattr(resources, "package_data_dir", lambda: data)
    monkeypatch.setattr(resources, "checkout_root", lambda: None)
    monkeypatch.setenv("HOME", str(tmp_path / "user"))
    monkeypatch.delenv("XDG_DATA_HOME", raising=False)
    for name in resources.SHIPPED:
        assert resources.shipped(name) == data / name
    assert migrate.migrations_dir() == data / "migrations"
    assert migrate.head_revision() == _head_in(REPO / "migrations")
    settings = Settings()
    assert settings.protocols_dir == data / "study_protocols"
    assert (settings.protocols_dir / "quick-pilot.yaml").is_file()
    assert settings.frontend_dist == data / "frontend_dist"
    home = tmp_path / "user" / ".local" / "share" / "preflab"
    assert settings.home == home
    assert settings.database_url == f"sqlite:///{home / 'preflab.db'}"
    assert settings.domains_dir == home / "domains"
    assert settings.clip_cache_dir == home / "clips"
    assert settings.dev_token_file == home / "dev-admin-token"


def test_the_users_folder_without_platformdirs_follows_xdg(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(sys.modules, "platformdirs", None)  # import fails
    monkeypatch.setenv("HOME", str(tmp_path / "user"))
    monkeypatch.delenv("XDG_DATA_HOME", raising=False)
    assert resources.user_data_home() == tmp_path / "user" / ".local" / "share" / "preflab"
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "xdg"))
    assert resources.user_data_home() == tmp_path / "xdg" / "preflab"
    monkeypatch.setenv("XDG_DATA_HOME", "relative/ignored")
    assert resources.user_data_home() == tmp_path / "user" / ".local" / "share" / "preflab"


def test_package_data_comes_first_and_a_missing_part_falls_back_to_the_checkout(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    data = package_data(tmp_path, names=("study_protocols",))
    monkeypatch.setattr(resources, "package_data_dir", lambda: data)
    assert resources.shipped("study_protocols") == data / "study_protocols"
    assert resources.shipped("migrations") == REPO / "migrations"
    # Neither: the place it was expected at, so that an error can name it.
    monkeypatch.setattr(resources, "checkout_root", lambda: None)
    assert resources.shipped("migrations") == data / "migrations"
    with pytest.raises(KeyError):
        resources.shipped("nothing")


def test_the_package_data_folder_is_read_through_importlib_resources(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    (tmp_path / "_data").mkdir()
    monkeypatch.setattr(resources.resources, "files", lambda package: tmp_path)
    assert resources.package_data_dir() == tmp_path / "_data"
    # Not a folder on the file system (a zip's entry, say): not used.
    monkeypatch.setattr(resources.resources, "files", lambda package: _NotAPath(tmp_path))
    assert resources.package_data_dir() is None


def test_explicit_settings_win(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("PREFLAB_HOME", str(tmp_path / "home"))
    monkeypatch.setenv("PREFLAB_PROTOCOLS_DIR", str(tmp_path / "protocols"))
    settings = Settings(frontend_dist=tmp_path / "dist", clip_cache_dir=tmp_path / "clips")
    assert settings.home == tmp_path / "home"  # also in a checkout, when set
    assert settings.database_url == default_database_url(tmp_path / "home")
    assert settings.domains_dir == tmp_path / "home" / "domains"
    assert settings.protocols_dir == tmp_path / "protocols"
    assert settings.frontend_dist == tmp_path / "dist"
    assert settings.clip_cache_dir == tmp_path / "clips"
    named = Settings(home="~/lab", database_url="sqlite:///x.db")
    assert named.home == Path.home() / "lab" and named.database_url == "sqlite:///x.db"
    assert named.domains_dir == Path.home() / "lab" / "domains"


class _NotAPath:
    def __init__(self, folder: Path) -> None:
        self.folder = folder

    def joinpath(self, *parts: str) -> _NotAPath:
        return _NotAPath(self.folder.joinpath(*parts))

    def is_dir(self) -> bool:
        return True


def _head_in(folder: Path) -> str:
    from alembic.config import Config
    from alembic.script import ScriptDirectory

    config = Config()
    config.set_main_option("script_location", str(folder))
    (head,) = ScriptDirectory.from_config(config).get_heads()
    return str(head)
