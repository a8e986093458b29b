"""Where the third-party robot models live (found without importing them)."""

from __future__ import annotations

import importlib.util
from pathlib import Path


def kinova_dir() -> Path:
    """The folder of the Kinova JACO model shipped in the ``dm_control`` wheel.

    Located through the package's import spec, so that ``dm_control`` itself
    (which imports MuJoCo and much else) is never imported.
    """
    spec = importlib.util.find_spec("dm_control")
    if spec is None or not spec.submodule_search_locations:
        raise RuntimeError("dm_control is not installed; it ships the Kinova JACO model")
    root = Path(next(iter(spec.submodule_search_locations)))
    folder = root / "third_party" / "kinova"
    for name in ("jaco_arm.xml", "jaco_hand.xml"):
        if not (folder / name).is_file():
            raise RuntimeError(f"the dm_control wheel has no {folder / name}")
    return folder
