"""PNG stills of robot-face items, drawn by PyLips' own canvas renderer in headless Chromium.

The page loads ``pylips/face/static/js/canvasFace.js`` from the installed
package, sets the face's parameters (the domain's ``fixed_parameters`` with
the item's four sampled values) and calls PyLips' ``draw_face`` with every
action unit at 0, so a still is exactly the face PyLips shows for the item.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from preflab_robots import domain as domain_file
from preflab_robots.rq2.base import MissingDependency
from preflab_robots.rq2.face import pylips_dir

WIDTH, HEIGHT = 1024, 600  # a landscape screen face, as PyLips draws it full-window
CHROMIUM_FLAGS = (
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
    "--disable-component-update", "--disable-sync", "--no-first-run",
    "--allow-file-access-from-files", "--hide-scrollbars",
)  # fmt: skip


def face_parameters(domain: domain_file.Domain, item: int) -> dict[str, Any]:
    """The complete PyLips parameter set of item ``item``."""
    meta = domain.metadata
    if domain.parameters is None:
        raise ValueError(f"{meta['name']} has no parameters; not a robot-face domain")
    face = dict(meta["stimulus"]["fixed_parameters"])
    face.update(
        zip(meta["parameter_names"], (float(v) for v in domain.parameters[item]), strict=True)
    )
    return face


def render(face: dict[str, Any], out: Path) -> Path:
    """Draw one face to ``out`` (PNG)."""
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        raise MissingDependency("face stills need Chromium: apt-get install chromium")
    script = pylips_dir() / "face" / "static" / "js" / "canvasFace.js"
    page = (
        '<!doctype html><html><body style="margin:0">'
        f'<canvas id="face" width="{WIDTH}" height="{HEIGHT}"></canvas>'
        f'<script src="{script.as_uri()}"></script>'
        f"<script>Object.assign(params, {json.dumps(face)});"
        'draw_face(params, faceState, document.getElementById("face"));</script>'
        "</body></html>"
    )
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        html = Path(tmp) / "face.html"
        html.write_text(page)
        subprocess.run(
            [chromium, *CHROMIUM_FLAGS, f"--user-data-dir={tmp}/profile",
             f"--window-size={WIDTH},{HEIGHT}", f"--screenshot={out}", html.as_uri()],
            check=True, capture_output=True, timeout=120,
        )  # fmt: skip
    if not out.is_file():
        raise RuntimeError(f"Chromium wrote no screenshot to {out}")
    return out


def write_stills(domain: domain_file.Domain, folder: Path) -> list[Path]:
    """Four stills: the items at each end of the first two feature axes."""
    f = domain.features
    picks = [
        ("axis0-low", int(np.argmin(f[:, 0]))),
        ("axis0-high", int(np.argmax(f[:, 0]))),
        ("axis1-low", int(np.argmin(f[:, 1]))),
        ("axis1-high", int(np.argmax(f[:, 1]))),
    ]
    return [
        render(face_parameters(domain, item), Path(folder) / f"robot-face-{label}-{item}.png")
        for label, item in picks
    ]
