"""Robot face design: PyLips faces varying in four randomly chosen appearance parameters.

The paper's domain: the faces of the PyLips package (Dennler et al.; MIT);
"our experiments randomly sampled four appearance features from PyLips and
generated faces that varied within the valid bounds of those features", and
the features are those parameters. PrefLab reads both the appearance
parameters and their valid bounds from the installed ``pylips`` package
itself: the bounds are the slider ranges of PyLips' face-design interface
(``pylips/face/static/js/facecontrol.js``), the other parameters stay at
PyLips' ``default`` face (``pylips/face/FacePresets.py``). Colours and the
eye-shine switch are not numeric and are never sampled.

Per build: four of the numeric parameters are drawn without replacement from
the seed (leaving out those that draw nothing on the default face: its nose
has zero width and height, so a nose parameter varied alone changes no
pixel), then every face draws each of the four uniformly within its bounds.
The representation is the four values mapped linearly onto [-1, 1] (lower
bound -1, upper +1) and then scaled into the unit ball like every domain.
"""

from __future__ import annotations

import importlib.metadata
import importlib.util
import re
import runpy
import time
from pathlib import Path
from typing import Any

import numpy as np

from preflab_robots.rq2.base import DIM, Generated, MissingDependency, Progress, require_modules

_SLIDER = re.compile(
    r"\.add\(\s*facegui_params\s*,\s*'(\w+)'\s*,\s*(-?[\d.]+)\s*,\s*(-?[\d.]+)\s*\)"
)


def pylips_dir() -> Path:
    """The installed ``pylips`` package folder (found without importing it: its __init__
    imports its speech stack)."""
    require_modules("robot-face", "pylips")
    spec = importlib.util.find_spec("pylips")
    assert spec is not None and spec.submodule_search_locations
    return Path(next(iter(spec.submodule_search_locations)))


def appearance_bounds(package: Path | None = None) -> dict[str, tuple[float, float]]:
    """PyLips' numeric appearance parameters and their valid bounds, in interface order."""
    package = pylips_dir() if package is None else package
    source = package / "face" / "static" / "js" / "facecontrol.js"
    if not source.is_file():
        raise MissingDependency(f"this pylips has no {source}; robot-face needs pylips 0.0.17")
    bounds = {name: (float(lo), float(hi)) for name, lo, hi in _SLIDER.findall(source.read_text())}
    if len(bounds) < DIM:
        raise MissingDependency(f"found only {len(bounds)} appearance sliders in {source}")
    return bounds


def default_face(package: Path | None = None) -> dict[str, Any]:
    """PyLips' ``default`` face preset (a plain dict in FacePresets.py)."""
    package = pylips_dir() if package is None else package
    presets = runpy.run_path(str(package / "face" / "FacePresets.py"))
    return dict(presets["default"])


def invisible_parameters(defaults: dict[str, Any]) -> dict[str, str]:
    """Parameters that change nothing drawn on the default face, with the reason.

    PyLips draws the nose as a triangle nose_width wide and nose_height tall at
    nose_vertical_position; its default face has both sizes 0, so any one nose
    parameter varied alone draws nothing, and sampling it would give the domain
    an invisible axis.
    """
    if defaults.get("nose_width") and defaults.get("nose_height"):
        return {}
    reason = "no visible effect alone: the default face's nose has zero width or height"
    return {name: reason for name in ("nose_vertical_position", "nose_width", "nose_height")}


def generate(n_items: int, *, seed: int, jobs: int = 1, progress: Progress) -> Generated:
    del jobs  # sampling takes milliseconds
    started = time.perf_counter()
    package = pylips_dir()
    bounds = appearance_bounds(package)
    defaults = default_face(package)
    rng = np.random.default_rng([seed, 0xFACE])
    excluded = invisible_parameters(defaults)
    names_all = [name for name in bounds if name not in excluded]
    chosen = sorted(rng.choice(len(names_all), size=DIM, replace=False))
    names = [names_all[i] for i in chosen]
    lo = np.array([bounds[n][0] for n in names])
    hi = np.array([bounds[n][1] for n in names])
    progress.stage("robot-face: sampling faces", n_items)
    values = lo + rng.random((n_items, DIM)) * (hi - lo)
    progress.advance(n_items)
    codes = 2 * (values - lo) / (hi - lo) - 1
    version = importlib.metadata.version("pylips")
    metadata: dict[str, Any] = {
        "robot": f"screen-based robot face (PyLips {version})",
        "description": (
            "A PyLips robot face with a neutral expression; faces differ in "
            f"{', '.join(n.replace('_', ' ') for n in names)}."
        ),
        "representation": {
            "kind": "pylips-appearance-parameters",
            "input": "the four sampled parameters, each mapped linearly from its bounds to [-1, 1]",
            "reconstruction_error": None,
        },
        "generation": {
            "appearance_parameters": list(bounds),
            "excluded_parameters": excluded,
            "sampled_parameters": names,
            "sampling": "uniform within the bounds, independently per parameter",
        },
        "parameter_names": names,
        "parameter_ranges": {n: list(bounds[n]) for n in names},
        # Drawn live in the browser by PyLips' own face code (the pylips-face renderer).
        "stimulus_kind": "live",
        "live_renderer": "pylips-face",
        "live": {"parameter_names": names, "options": {"fixed_parameters": defaults}},
        "stimulus": {
            "kind": "live",
            "renderer": "pylips",
            "pylips_version": version,
            "fixed_parameters": defaults,
            "source": (
                "face i = fixed_parameters with parameter_names set to parameters[i]; "
                "drawn by pylips/face/static/js/canvasFace.js (all action units 0)"
            ),
        },
    }
    seconds = {"generate_s": time.perf_counter() - started}
    return Generated(codes=codes, metadata=metadata, parameters=values, seconds=seconds)
