"""The code's layers, read from the source with ``ast`` (nothing is imported).

* The command modules (``preflab/cli/``) share what they share through
  ``preflab.cli.common`` under public names: none imports another project
  module's private (``_``) names.
* The services and the analysis never reach up into the HTTP layer or the
  command line, and the analysis (which the services use) not into the services;
  the robots package stays below the web layers too.
* No Python file under backend/ is over 600 lines.
"""

from __future__ import annotations

import ast
from collections.abc import Iterator
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
BACKEND = REPO / "backend"
PREFLAB = BACKEND / "preflab"
ROBOTS = REPO / "robots" / "preflab_robots"
PROJECT = ("preflab", "preflab_robots")
# What the services and the analysis must not import: the HTTP layer and the command line.
ABOVE_THE_SERVICES = ("preflab.api", "preflab.cli")
# The robots package serves the server (clips, plug-ins) and the commands; it imports none of
# their layers.
WEB_LAYERS = (
    "preflab.api",
    "preflab.app",
    "preflab.cli",
    "preflab.http_server",
    "preflab.services",
)
MAX_LINES = 600


def python_files(root: Path) -> list[Path]:
    return sorted(p for p in root.rglob("*.py") if "__pycache__" not in p.parts)


def module_name(path: Path) -> str:
    """``backend/preflab/cli/serve.py`` -> ``preflab.cli.serve`` (packages: their name)."""
    base = BACKEND if path.is_relative_to(BACKEND) else ROBOTS.parent
    parts = list(path.relative_to(base).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def is_package(path: Path) -> bool:
    return path.name == "__init__.py"


def imports(path: Path) -> Iterator[tuple[str, list[str], int]]:
    """Every import of a file, at any depth (lazy imports in functions included), as
    (absolute module, imported names, line); ``import a.b`` gives (``a.b``, [], line)."""
    here = module_name(path).split(".")
    package = here if is_package(path) else here[:-1]
    yield from imports_in(path.read_text(encoding="utf-8"), package)


def imports_in(source: str, package: list[str]) -> Iterator[tuple[str, list[str], int]]:
    """The imports of ``source``, a module of ``package`` (which relative imports start from)."""
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name, [], node.lineno
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - (node.level - 1)]
                module = ".".join([*base, node.module] if node.module else base)
            else:
                module = node.module or ""
            yield module, [alias.name for alias in node.names], node.lineno


def in_project(module: str) -> bool:
    return module.split(".")[0] in PROJECT


def reaches(module: str, names: list[str], forbidden: tuple[str, ...]) -> bool:
    """Whether ``from module import names`` (or ``import module``) reaches a forbidden module,
    also as ``from preflab import api``."""
    targets = [module, *(f"{module}.{n}" for n in names)]
    return any(t == f or t.startswith(f + ".") for t in targets for f in forbidden)


def relative(path: Path) -> str:
    return path.relative_to(REPO).as_posix()


def test_the_command_modules_import_no_private_names_of_other_modules() -> None:
    files = python_files(PREFLAB / "cli")
    assert len(files) > 3, "preflab/cli/ is expected to be a package of command modules"
    bad = []
    for path in files:
        me = module_name(path)
        for module, names, line in imports(path):
            if not in_project(module) or module == me:
                continue
            private = [n for n in names if n.startswith("_") and not n.startswith("__")]
            if private:
                bad.append(f"{relative(path)}:{line}: from {module} import {', '.join(private)}")
    assert not bad, "private names imported across modules:\n" + "\n".join(bad)


@pytest.mark.parametrize(
    ("layer", "forbidden"),
    [
        (PREFLAB / "services", ABOVE_THE_SERVICES),
        # The services use the analysis (services/analysis.py): the reverse would be a cycle.
        (PREFLAB / "analysis", (*ABOVE_THE_SERVICES, "preflab.services")),
        (ROBOTS, WEB_LAYERS),
        # The wire models sit below the services that build them and the API that sends them.
        (PREFLAB / "schemas", (*ABOVE_THE_SERVICES, "preflab.services", "preflab.db")),
    ],
    ids=["services", "analysis", "robots", "schemas"],
)
def test_lower_layers_do_not_import_the_upper_ones(layer: Path, forbidden: tuple[str, ...]) -> None:
    bad = [
        f"{relative(path)}:{line}: {module} {', '.join(names)}".rstrip()
        for path in python_files(layer)
        for module, names, line in imports(path)
        if reaches(module, names, forbidden)
    ]
    assert not bad, f"{relative(layer)} imports {', '.join(forbidden)}:\n" + "\n".join(bad)


def test_no_python_file_under_backend_is_over_600_lines() -> None:
    lengths = {
        path.relative_to(BACKEND).as_posix(): len(path.read_text(encoding="utf-8").splitlines())
        for path in python_files(BACKEND)
    }
    over = {name: n for name, n in lengths.items() if n > MAX_LINES}
    assert not over, f"files over {MAX_LINES} lines (split them): {over}"


def test_the_checks_see_what_they_check() -> None:
    """The import reader resolves relative imports and finds lazy ones."""
    serve = PREFLAB / "cli" / "serve.py"
    found = {(module, tuple(names)) for module, names, _ in imports(serve)}
    assert ("preflab.cli", ("common",)) in found
    assert ("preflab.services", ("participants", "studies")) in found  # inside a function
    source = "from . import x\nfrom ..api import y\ndef f():\n    import preflab.cli\n"
    found = {(module, tuple(names)) for module, names, _ in imports_in(source, ["preflab", "s"])}
    assert found == {("preflab.s", ("x",)), ("preflab.api", ("y",)), ("preflab.cli", ())}
    assert reaches("preflab", ["api"], ("preflab.api",))
    assert not reaches("preflab.apiary", [], ("preflab.api",))
    assert module_name(PREFLAB / "cli" / "__init__.py") == "preflab.cli"
