"""The one place where errors become HTTP responses."""

from __future__ import annotations

from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.concurrency import run_in_threadpool
from starlette.exceptions import HTTPException as StarletteHTTPException

from preflab.errors import ClipNotReady, PrefLabError, TooManyFailures, Unauthorized
from preflab.services.limits import SharedLimit, network_of

_HTTP_CODES = {
    400: "bad_request",
    401: "unauthorized",
    404: "not_found",
    405: "method_not_allowed",
    413: "payload_too_large",
    415: "unsupported_media_type",
    416: "range_not_satisfiable",
}


def _location(loc: tuple[Any, ...]) -> str:
    return ".".join(str(part) for part in loc)


def _count_guess(request: Request) -> int:
    """Count an unknown or forged credential against the client's network; the seconds it
    must wait when it already had its share (then this one is not counted: the wait does
    not grow while it lasts).

    Only failures are counted and answered 429, so a valid credential from the same
    network (a participant behind one NAT with a guesser) always gets in. That leaves a
    guesser an answer during the wait, which is harmless: participant tokens carry 256
    random bits and researcher tokens at least 128 (services.auth).
    """
    limit: SharedLimit = request.app.state.guess_limit
    network = network_of(request.client.host if request.client else "unknown")
    with request.app.state.context.db.write() as s:
        wait = limit.retry_after(s, network)
        if not wait:
            limit.count(s, network)
        return wait


def install_error_handlers(app: FastAPI) -> None:
    @app.exception_handler(PrefLabError)
    async def _preflab_error(request: Request, exc: PrefLabError) -> JSONResponse:
        if exc.counts_as_guess:
            wait = await run_in_threadpool(_count_guess, request)
            if wait:
                exc = TooManyFailures(
                    "too many unknown or forged credentials from this network; try again in "
                    f"{wait} s",
                    retry_after=wait,
                )
        headers = None
        if isinstance(exc, Unauthorized):
            headers = {"WWW-Authenticate": "Bearer"}
        elif isinstance(exc, ClipNotReady | TooManyFailures):
            headers = {"Retry-After": str(exc.retry_after)}
        return JSONResponse(exc.body(), status_code=exc.status_code, headers=headers)

    @app.exception_handler(StarletteHTTPException)
    async def _http_error(request: Request, exc: StarletteHTTPException) -> JSONResponse:
        # Errors raised by the framework itself (unknown route, wrong method, a
        # body that cannot be parsed, the size limit), in the same shape as ours.
        detail = str(exc.detail)
        if detail == "There was an error parsing the body":
            detail = (
                "the request body could not be parsed as JSON "
                "(malformed, not UTF-8 or nested too deeply)"
            )
        return JSONResponse(
            {"detail": detail, "code": _HTTP_CODES.get(exc.status_code, f"http_{exc.status_code}")},
            status_code=exc.status_code,
            headers=getattr(exc, "headers", None),
        )

    @app.exception_handler(RequestValidationError)
    async def _invalid_request(request: Request, exc: RequestValidationError) -> JSONResponse:
        errors = [
            {"field": _location(err["loc"]), "message": err["msg"], "type": err["type"]}
            for err in exc.errors()
        ]
        summary = "; ".join(f"{e['field']}: {e['message']}" for e in errors)
        return JSONResponse(
            {"detail": f"invalid request: {summary}", "code": "invalid_request", "errors": errors},
            status_code=422,
        )
