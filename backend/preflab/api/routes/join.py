"""The public study link ``/join/<study_key>``: a visit resumes or enrols, then goes to
the participant page ``/p/<token>``; a study that takes nobody shows a page that says why.

This is the URL a researcher gives a panel (Prolific appends ``PROLIFIC_PID``,
``STUDY_ID`` and ``SESSION_ID``). A cookie scoped to this link (httpOnly,
SameSite=Lax) brings a reload or a second tab back to the same participant;
a visit with an enrolled panel id from elsewhere is refused with a page that
says so (services.enrolment).
"""

from __future__ import annotations

import html
from typing import Annotated

from fastapi import APIRouter, Cookie, Request
from fastapi.responses import HTMLResponse, RedirectResponse, Response
from sqlalchemy.orm import Session

from preflab.api.deps import ContextDep
from preflab.errors import (
    EnrolmentClosed,
    InvalidInput,
    NotFound,
    StudyArchived,
    StudyFull,
    TooManyEnrolments,
)
from preflab.protocols.online import OutcomePage
from preflab.services import enrolment
from preflab.services.limits import SharedLimit, network_of

router = APIRouter(include_in_schema=False)

COOKIE = "preflab_participant"
COOKIE_DAYS = 30
DEFAULT_NO_PLACES = (
    "This study is not taking new participants at the moment. Thank you for your interest."
)
DEFAULT_STARTED_ELSEWHERE = (
    "This study was already started with your panel id in another browser or on another "
    "device. To keep your answers safe it cannot be opened here. Please go back to the "
    "browser where you started it. If you did not start it, or cannot go back, message the "
    "researcher through your panel's messaging and quote the reference below."
)


@router.get("/join/{study_key}")
def join_study(
    study_key: str,
    request: Request,
    ctx: ContextDep,
    returning: Annotated[str | None, Cookie(alias=COOKIE)] = None,
) -> Response:
    """Resume or enrol the visitor, then redirect to their participant page."""
    limit: SharedLimit = request.app.state.join_limit
    network = network_of(request.client.host if request.client else "unknown")

    def may_enrol(s: Session) -> None:
        # An anonymous link invites floods of new "participants" holding places, and a
        # list of panel ids invites trying each: one network gets join_limit new
        # participants or refused conflicts per window (people behind one NAT included).
        wait = limit.retry_after(s, network)
        if wait:
            raise TooManyEnrolments(
                "too many new participants from this network just now; please try again in "
                f"{wait} seconds",
                retry_after=wait,
            )
        limit.count(s, network)

    try:
        enrolled = enrolment.join(
            ctx=ctx,
            study_key=study_key,
            query=dict(request.query_params),
            returning_token=returning,
            may_enrol=may_enrol,
        )
    except TooManyEnrolments as exc:
        wait = _page("Please wait a moment", exc.message, status=429)
        wait.headers["Retry-After"] = str(exc.extra["retry_after"])
        return wait
    except NotFound as exc:
        return _page("Study not found", exc.message, status=404)
    except InvalidInput as exc:
        return _page("This link is incomplete", exc.message, status=400)
    except (EnrolmentClosed, StudyFull, StudyArchived) as exc:
        page = enrolment.no_places_page(ctx=ctx, study_key=study_key)
        return _outcome_page("No places", page, DEFAULT_NO_PLACES, detail=exc.message)
    if isinstance(enrolled, enrolment.StartedElsewhere):
        return _outcome_page(
            "Already started elsewhere",
            enrolled.page,
            DEFAULT_STARTED_ELSEWHERE,
            reference=enrolled.reference,
        )
    response = RedirectResponse(f"/p/{enrolled.token}", status_code=303)
    response.set_cookie(
        COOKIE,
        enrolled.token,
        max_age=COOKIE_DAYS * 24 * 3600,
        path=f"/join/{study_key}",
        httponly=True,
        samesite="lax",
        secure=request.url.scheme == "https",
    )
    return response


def _outcome_page(
    title: str,
    page: OutcomePage,
    default_message: str,
    *,
    detail: str | None = None,
    reference: str | None = None,
) -> HTMLResponse:
    """A refused visit's page (409) as the protocol words it: its message, code, redirect."""
    redirect = page.redirect_url.replace("{code}", page.code or "") if page.redirect_url else None
    return _page(
        title,
        page.message or default_message,
        code=page.code,
        redirect=redirect,
        status=409,
        detail=detail,
        reference=reference,
    )


def _page(
    title: str,
    message: str,
    *,
    status: int,
    code: str | None = None,
    redirect: str | None = None,
    detail: str | None = None,
    reference: str | None = None,
) -> HTMLResponse:
    """A small self-contained page (no script) for the visitor."""
    parts = [
        "<!doctype html>",
        '<html lang="en"><head><meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>{html.escape(title)}</title>",
    ]
    if redirect:
        parts.append(f'<meta http-equiv="refresh" content="10;url={html.escape(redirect)}">')
    parts += [
        "<style>body{font-family:system-ui,sans-serif;max-width:38em;margin:3em auto;"
        "padding:0 1em;line-height:1.5}code{font-size:1.2em}</style></head><body>",
        f'<main data-page="join-{status}"><h1>{html.escape(title)}</h1>',
        f"<p>{html.escape(message)}</p>",
    ]
    if detail:
        parts.append(f"<p><small>{html.escape(detail[0].upper() + detail[1:])}.</small></p>")
    if reference:
        parts.append(
            f'<p>Reference: <code data-testid="conflict-reference">{html.escape(reference)}'
            "</code></p>"
        )
    if code:
        parts.append(
            f'<p>Your code: <code data-testid="outcome-code">{html.escape(code)}</code></p>'
        )
    if redirect:
        parts.append(
            f'<p>You will be taken back in 10 seconds, or <a href="{html.escape(redirect)}">'
            "continue now</a>.</p>"
        )
    parts.append("</main></body></html>")
    return HTMLResponse("".join(parts), status_code=status, headers={"Cache-Control": "no-store"})
