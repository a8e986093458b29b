"""The API's schema (``/openapi.json``) and its interactive docs (``/docs``).

Off outside development mode unless ``PREFLAB_API_DOCS`` says otherwise: the
schema lists every endpoint of a server that faces the internet. With
``researcher``, the schema needs the researcher token (the docs page asks for
it, or takes the one the dashboard keeps for the tab); with ``open`` (the
default in ``--dev``) anyone may read it. The docs page is Swagger UI from the
swagger-ui-dist package, copied into the front-end build (``dist/api-docs``)
and served from this origin under the app's Content-Security-Policy: no
inline script and nothing loaded from elsewhere.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

from fastapi import APIRouter, FastAPI, Header
from fastapi.responses import FileResponse, HTMLResponse, JSONResponse, Response

from preflab.api.deps import ContextDep, bearer_token
from preflab.enums import ApiDocs
from preflab.errors import NotFound
from preflab.services.auth import verify_researcher

ASSETS = {
    "swagger-ui-bundle.js": "text/javascript",
    "swagger-ui.css": "text/css",
    "init.js": "text/javascript",
    "LICENSE": "text/plain",
}

PAGE = """<!doctype html>
<html lang="en"><head><meta charset="utf-8">
<title>PrefLab study server: API</title>
<link rel="stylesheet" href="/docs/swagger-ui.css">
</head>
<body data-schema="{mode}">
<div id="swagger-ui">Loading the API description...</div>
<script src="/docs/swagger-ui-bundle.js"></script>
<script src="/docs/init.js"></script>
</body></html>
"""

NOT_BUILT = """<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>PrefLab: API docs not built</title></head>
<body><h1>The API docs have not been built</h1>
<p>They are part of the front-end build (<code>make frontend</code>), which writes
<code>{folder}</code>. The schema itself is at <code>/openapi.json</code>, and
<code>preflab openapi</code> prints it.</p></body></html>
"""


def mount_api_docs(app: FastAPI, *, mode: ApiDocs, dist: Path) -> None:
    if mode == ApiDocs.off:
        return
    router = APIRouter(include_in_schema=False)
    folder = dist / "api-docs"

    @router.get("/openapi.json")
    def schema(
        ctx: ContextDep, authorization: Annotated[str | None, Header()] = None
    ) -> JSONResponse:
        if mode == ApiDocs.researcher:
            verify_researcher(db=ctx.db, settings=ctx.settings, token=bearer_token(authorization))
        document: dict[str, Any] = app.openapi()
        return JSONResponse(document)

    @router.get("/docs")
    def page() -> Response:
        if not (folder / "swagger-ui-bundle.js").is_file():
            return HTMLResponse(NOT_BUILT.format(folder=folder.name), status_code=503)
        return HTMLResponse(PAGE.format(mode=mode.value), headers={"Cache-Control": "no-cache"})

    @router.get("/docs/{name}")
    def asset(name: str) -> Response:
        media_type = ASSETS.get(name)
        path = folder / name
        if media_type is None or not path.is_file():
            raise NotFound(f"no API docs file {name!r}")
        return FileResponse(path, media_type=media_type, headers={"Cache-Control": "no-cache"})

    app.include_router(router)
