"""Where PrefLab finds the files it ships and keeps the files it makes.

**Shipped files**: the Alembic migrations, the study protocols and the built front end.
The repository keeps them in ``migrations/``, ``study_protocols/`` and
``frontend/dist/``, where the tests and the docs name them. A wheel carries copies
of them as package data, ``preflab/_data/<name>`` (``setup.py`` copies them into the
build tree only; the repository holds one copy). :func:`shipped` looks for them in
this order:

1. the package data, through :mod:`importlib.resources`: an installed wheel serves
   what it was built with, from whatever folder it is started in;
2. the repository's folder, when the package runs from a checkout (an editable
   install, ``pip install -e .``, as ``make`` does): its package holds no ``_data``,
   so the files are used where they are, and a rebuilt front end or a new migration
   counts without reinstalling.

**Made files**: the default SQLite database, the domain files, the clip cache and the
development token go under the data folder, :func:`data_home`: ``PREFLAB_HOME`` when
it is set; else ``var/`` in the working directory when running from a checkout (the
defaults ``make serve``, the tests and the docs use); else the user's data folder
(``platformdirs.user_data_dir("preflab")`` where platformdirs is installed, else
``$XDG_DATA_HOME/preflab``, by default ``~/.local/share/preflab``).

Nothing here runs at import time; every answer is computed when asked for.
"""

from __future__ import annotations

import os
from importlib import resources
from pathlib import Path

# The shipped folders: name under preflab/_data -> folder in the repository. setup.py
# reads this mapping too, so the build copies exactly what the lookup expects.
SHIPPED = {
    "migrations": "migrations",
    "study_protocols": "study_protocols",
    "frontend_dist": "frontend/dist",
}
PACKAGE_DATA = "_data"
# The data folder of a checkout, relative to the working directory (today's var/).
CHECKOUT_HOME = Path("var")


def checkout_root() -> Path | None:
    """The repository, when this package runs from a checkout (the repository's
    ``pyproject.toml`` next to ``backend/preflab``), else None (an installed wheel)."""
    package = Path(__file__).resolve().parent
    root = package.parents[1]
    if package.parent.name == "backend" and (root / "pyproject.toml").is_file():
        return root
    return None


def package_data_dir() -> Path | None:
    """``preflab/_data`` of the imported package, when it has one on the file system
    (a wheel's install; a checkout has none)."""
    folder = resources.files(__package__ or "preflab").joinpath(PACKAGE_DATA)
    # A real folder only: Alembic and the file responses need paths (not a zip's entries).
    if isinstance(folder, Path) and folder.is_dir():
        return folder
    return None


def shipped(name: str) -> Path:
    """The folder of the shipped files ``name`` (a key of :data:`SHIPPED`): the package
    data first, the checkout's folder second. When neither exists, the place it was
    expected at (the checkout's folder in a checkout), so an error can name it."""
    if name not in SHIPPED:
        raise KeyError(f"no shipped files named {name!r} (known: {', '.join(SHIPPED)})")
    candidates: list[Path] = []
    data = package_data_dir()
    if data is not None:
        candidates.append(data / name)
    root = checkout_root()
    if root is not None:
        candidates.append(root / SHIPPED[name])
    for candidate in candidates:
        if candidate.is_dir():
            return candidate
    if candidates:
        return candidates[-1]
    return Path(__file__).resolve().parent / PACKAGE_DATA / name


def data_home() -> Path:
    """The folder for what the server makes: ``PREFLAB_HOME``; else ``var/`` (relative
    to the working directory) in a checkout; else the user's data folder."""
    configured = os.environ.get("PREFLAB_HOME")
    if configured:
        return Path(configured).expanduser()
    if checkout_root() is not None:
        return CHECKOUT_HOME
    return user_data_home()


def user_data_home() -> Path:
    """The user's data folder for PrefLab, the default ``PREFLAB_HOME`` of an install."""
    try:
        import platformdirs
    except ImportError:
        base = os.environ.get("XDG_DATA_HOME", "")
        if not os.path.isabs(base):  # unset, or relative (which the XDG spec says to ignore)
            base = str(Path.home() / ".local" / "share")
        return Path(base) / "preflab"
    return Path(platformdirs.user_data_dir("preflab", appauthor=False))
