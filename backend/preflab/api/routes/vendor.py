"""Browser code of installed packages the front end uses, served from the package itself.

``/vendor/pylips/canvasFace.js`` is PyLips' face drawing (the ``pylips``
package, MIT; its licence at ``/vendor/pylips/LICENSE``), which the
``pylips-face`` live renderer runs in a frame (``frontend/public/pylips-face.html``).
It is read from the installed package, never copied into PrefLab, so the face
a participant sees is the one the installed PyLips draws. Only the named files
are served.
"""

from __future__ import annotations

import importlib.metadata
import importlib.util
from pathlib import Path

from fastapi import APIRouter, FastAPI
from fastapi.responses import FileResponse, Response

from preflab.errors import NotFound

# file name -> (path inside the package, media type)
PYLIPS_FILES = {"canvasFace.js": ("face/static/js/canvasFace.js", "text/javascript")}


def pylips_package() -> Path | None:
    """The installed pylips folder (found without importing it: its __init__ imports its
    speech stack), or None."""
    spec = importlib.util.find_spec("pylips")
    if spec is None or not spec.submodule_search_locations:
        return None
    return Path(next(iter(spec.submodule_search_locations)))


def pylips_license() -> Path | None:
    try:
        files = importlib.metadata.files("pylips") or []
    except importlib.metadata.PackageNotFoundError:
        return None
    for f in files:
        if f.name == "LICENSE":
            return Path(str(f.locate()))
    return None


def mount_vendor(app: FastAPI) -> None:
    router = APIRouter(include_in_schema=False)

    @router.get("/vendor/pylips/{name}")
    def pylips_file(name: str) -> Response:
        package = pylips_package()
        if name == "LICENSE":
            path = pylips_license()
            media_type = "text/plain"
        elif name in PYLIPS_FILES and package is not None:
            inside, media_type = PYLIPS_FILES[name]
            path = package / inside
        else:
            path = None
            media_type = ""
        if package is None:
            raise NotFound(
                "the pylips package is not installed on this server, so its robot faces "
                "cannot be drawn (pip install pylips==0.0.17)"
            )
        if path is None or not path.is_file():
            raise NotFound(f"no PyLips file {name!r} here")
        return FileResponse(
            path, media_type=media_type, headers={"Cache-Control": "public, max-age=3600"}
        )

    app.include_router(router)
