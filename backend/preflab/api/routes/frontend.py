"""The built front end: the participant app at ``/p/<token>``, the dashboard at ``/admin``.

Both are the same single-page app (``frontend/dist/index.html``); its assets
live under ``/assets``. Without a build the pages say so instead of failing.
"""

from __future__ import annotations

import os
from pathlib import Path

from fastapi import APIRouter, FastAPI
from fastapi.responses import FileResponse, HTMLResponse, RedirectResponse, Response
from fastapi.staticfiles import StaticFiles

NOT_BUILT = """<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>PrefLab: front end not built</title></head>
<body style="font-family: sans-serif; max-width: 40em; margin: 3em auto">
<h1>The PrefLab front end has not been built</h1>
<p>The study server is running, but <code>{dist}</code> holds no
<code>index.html</code>. Build it with <code>make serve</code> (which builds the front end
before starting the server) or <code>cd frontend &amp;&amp; npm ci &amp;&amp; npm run build</code>,
then reload this page.</p>
<p>The API is available meanwhile (<code>preflab openapi</code> prints its schema).</p>
</body></html>
"""


def mount_frontend(app: FastAPI, dist: Path, *, dev: bool = False) -> None:
    """The pages and assets of ``dist``. Source maps (``*.map``) are served only in dev mode:
    they hold the whole source of the front end, which participants have no use for."""
    router = APIRouter(include_in_schema=False)

    def index() -> Response:
        page = dist / "index.html"
        if not page.is_file():
            return HTMLResponse(NOT_BUILT.format(dist=dist), status_code=503)
        # The page names hashed asset files: it must be revalidated, they need not be.
        return FileResponse(page, media_type="text/html", headers={"Cache-Control": "no-cache"})

    @router.get("/")
    def root() -> Response:
        return RedirectResponse("/admin")

    @router.get("/p/{token}")
    def participant_page(token: str) -> Response:
        return index()

    @router.get("/p/{token}/{rest:path}")
    def participant_subpage(token: str, rest: str) -> Response:
        return index()

    @router.get("/admin")
    def admin_page() -> Response:
        return index()

    @router.get("/admin/{rest:path}")
    def admin_subpage(rest: str) -> Response:
        return index()

    @router.get("/{name}")
    def root_file(name: str) -> Response:
        # Files Vite copies from public/ to the root of dist (favicon, robots.txt): regular
        # files only, never a symbolic link (which could point anywhere on the server).
        path = dist / name
        if (
            name == "index.html"
            or name.startswith(".")
            or (name.endswith(".map") and not dev)
            or path.is_symlink()
            or not path.is_file()
        ):
            return HTMLResponse("Not Found", status_code=404)
        return FileResponse(path)

    app.include_router(router)
    assets = _Assets(directory=dist / "assets", check_dir=False)
    assets.serve_source_maps = dev
    app.mount("/assets", assets, name="assets")


class _Assets(StaticFiles):
    """Static assets with content hashes in their names: cacheable for a year."""

    serve_source_maps = False

    async def check_config(self) -> None:
        # Without a build there is nothing to serve: answer 404, not a server error.
        if self.directory is not None and not os.path.isdir(self.directory):
            return
        await super().check_config()

    async def get_response(self, path: str, scope):  # type: ignore[no-untyped-def]
        if path.endswith(".map") and not self.serve_source_maps:
            return HTMLResponse("Not Found", status_code=404)
        response = await super().get_response(path, scope)
        if response.status_code == 200:
            response.headers["Cache-Control"] = "public, max-age=31536000, immutable"
        return response
