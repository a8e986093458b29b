"""Answers built from the models the services return, serialised once.

A route that returns a pydantic model has FastAPI validate it again against
its ``response_model`` (for a plain ``def`` route, in a second hop to the
thread pool) and then serialise it. The services already build exactly those
models, so on the participant API, where every request counts, routes return
:func:`answer` instead; ``response_model`` still documents the body.
"""

from __future__ import annotations

from collections.abc import Mapping

from fastapi import Response
from pydantic import BaseModel


def answer(
    model: BaseModel, *, status_code: int = 200, headers: Mapping[str, str] | None = None
) -> Response:
    """The model as JSON, with the field aliases and values FastAPI's own serialising uses."""
    return Response(
        content=model.model_dump_json(by_alias=True),
        status_code=status_code,
        headers=headers,
        media_type="application/json",
    )
