"""The one build step pyproject.toml cannot declare: the shipped files into the wheel.

The repository keeps ``migrations/``, ``study_protocols/`` and ``frontend/dist/``
where the tests and the docs name them. A wheel carries copies of them as package
data, ``preflab/_data/<name>``, which ``preflab.resources.shipped`` finds. The copies
are made in the build tree only (build_py's ``build_lib``), never beside the sources:
an editable install (``pip install -e .``, as ``make`` does) copies nothing and reads
the repository's folders. ``make dist`` builds the front end and then the wheel.
"""

from __future__ import annotations

import runpy
import shutil
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py
from setuptools.errors import SetupError

ROOT = Path(__file__).resolve().parent
# name under preflab/_data -> folder in the repository, from the module that looks them
# up (it imports nothing but the standard library), so the two cannot disagree.
_RESOURCES = runpy.run_path(str(ROOT / "backend" / "preflab" / "resources.py"))
SHIPPED: dict[str, str] = _RESOURCES["SHIPPED"]
PACKAGE_DATA: str = _RESOURCES["PACKAGE_DATA"]


class BuildPyWithShippedFiles(build_py):
    """build_py, then the shipped folders copied into ``<build_lib>/preflab/_data``."""

    def run(self) -> None:
        super().run()
        if self.editable_mode:
            return
        index = ROOT / SHIPPED["frontend_dist"] / "index.html"
        if not index.is_file():
            raise SetupError(
                f"{index} is missing: a wheel serves the built front end, so build it first "
                "(`make dist` does: `make frontend`, then the wheel)"
            )
        target = Path(self.build_lib) / "preflab" / PACKAGE_DATA
        shutil.rmtree(target, ignore_errors=True)  # nothing left over from an earlier build
        for name, source in SHIPPED.items():
            shutil.copytree(
                ROOT / source,
                target / name,
                ignore=shutil.ignore_patterns("__pycache__", "*.py[co]", ".*"),
            )


setup(cmdclass={"build_py": BuildPyWithShippedFiles})
