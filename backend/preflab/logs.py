"""Logging of the study server, with secrets taken out of every line.

A participant's link token is their whole credential, and it travels in the
path of their page (``/p/<token>``) and in the ``X-Participant-Token`` header;
researcher tokens travel in ``Authorization``. :class:`RedactSecrets` replaces
them (and the signature of clip links, and the panel's participant ids in a
public-link visit's query) with ``[redacted]`` in access and error log
records, tracebacks included, before any handler writes them.

A request line is written by the client, which may put a token anywhere
(``/P/<token>``, ``?token=<token>``, a path no route knows), so besides the
places PrefLab puts secrets, anything shaped like one is redacted wherever it
is: the value of a query parameter named like a credential, and in access
lines any run of 20 or more URL characters that is not words (see
:func:`redact_request_line`).
"""

from __future__ import annotations

import copy
import logging
import re
from typing import Any

from uvicorn.config import LOGGING_CONFIG

REDACTED = "[redacted]"

# A run of URL characters (percent escapes included) long enough to be a secret: participant
# tokens have 32, researcher tokens 43 after "pfl_", clip-link keys 43 and signatures 22,
# study keys 22. 20 leaves a margin and keeps short words, ids and asset hashes.
_LONG_RUN = re.compile(r"(?:[A-Za-z0-9_-]|%[0-9A-Fa-f]{2}){20,}")
# ... unless it is words: lower-case words, numbers and short mixed parts (d8, v1, b12)
# joined by '-' or '_', such as domain names and route names ("jaco-handover-pilot-2024",
# "questionnaire_answers"). A random token is mixed-case, or has a long mixed part.
_WORD = re.compile(r"[a-z]{1,15}|[0-9]+|[a-z0-9]{1,4}")


def _unless_words(match: re.Match[str]) -> str:
    run = match.group()
    # Part by part: one pattern for the whole run would backtrack exponentially on
    # "a-a-a-...-X", and a client chooses the request line.
    words = all(not part or _WORD.fullmatch(part) for part in re.split(r"[-_]", run))
    return run if words else REDACTED


_PATTERNS: list[tuple[re.Pattern[str], str]] = [
    # /p/<token> and /p/<token>/... (the participant page; /P/ too, which a client may send)
    (re.compile(r"(?i)(/p/)[^/\s?#\"']+"), rf"\g<1>{REDACTED}"),
    # the token header, as "name: value", "name=value" or a ('name', 'value') pair
    (
        re.compile(r"(?i)(x-participant-token['\"]?\s*[:=,]\s*(?:b(?=['\"]))?['\"]?)[^\s'\",)]+"),
        rf"\g<1>{REDACTED}",
    ),
    (
        re.compile(
            r"(?i)(authorization['\"]?\s*[:=,]\s*(?:b(?=['\"]))?['\"]?(?:bearer\s+)?)[^\s'\",)]+"
        ),
        rf"\g<1>{REDACTED}",
    ),
    # the signature of a clip link
    (re.compile(r"([?&]sig=)[^&\s\"']+"), rf"\g<1>{REDACTED}"),
    # the panel's parameters of a public-link visit (participant ids such as PROLIFIC_PID)
    (re.compile(r"(/join/[^/?\s\"']+\?)[^\s\"']+"), rf"\g<1>{REDACTED}"),
    # the value of any query parameter named like a credential (?token=, ?api_key=, ...)
    (
        re.compile(
            r"(?i)([?&][^=&#\s\"']{0,64}(?:token|key|secret|sig|password|passwd|auth)"
            r"[^=&#\s\"']{0,64}=)"
            r"[^&#\s\"']+"
        ),
        rf"\g<1>{REDACTED}",
    ),
    # researcher tokens made by `preflab admin create-token`
    (re.compile(r"\bpfl_[A-Za-z0-9_-]{8,}"), f"pfl_{REDACTED}"),
]


def redact(text: str) -> str:
    """``text`` with every participant token, researcher token and link signature replaced
    where PrefLab puts them (paths, headers, the query of clip links and public links)."""
    for pattern, replacement in _PATTERNS:
        text = pattern.sub(replacement, text)
    return text


def redact_request_line(line: str) -> str:
    """A request line (or its target) as :func:`redact` leaves it, and with anything else
    shaped like a secret replaced wherever the client put it.

    Only for request lines: applied to messages and tracebacks, the run rule would take
    out class names such as ``RequestValidationError``.

    >>> redact_request_line("GET /P/q3Zk9_x-LmN0pQr7StUvWx2YzAb1CdE HTTP/1.1")
    'GET /P/[redacted] HTTP/1.1'
    >>> redact_request_line("GET /api/v1/session?token=abc&lang=en HTTP/1.1")
    'GET /api/v1/session?token=[redacted]&lang=en HTTP/1.1'
    >>> redact_request_line("GET /x/k9ZpX2vB7nR1tY5wE0Aq/jaco-handover-pilot-2024/1.mp4")
    'GET /x/[redacted]/jaco-handover-pilot-2024/1.mp4'
    """
    return _LONG_RUN.sub(_unless_words, redact(line))


class RedactSecrets(logging.Filter):
    """Rewrites a record's message (and traceback) so that no secret reaches a handler."""

    _formatter = logging.Formatter()

    def filter(self, record: logging.LogRecord) -> bool:
        args = record.args
        if record.name == "uvicorn.access" and isinstance(args, tuple) and len(args) == 5:
            # (client address, method, path with query, HTTP version, status): the
            # access formatter reads these fields, so the path is redacted in place.
            record.args = (args[0], args[1], redact_request_line(str(args[2])), args[3], args[4])
        else:
            message = record.getMessage()
            cleaned = redact(message)
            if cleaned != message:
                record.msg, record.args = cleaned, ()
        if record.exc_info and not record.exc_text:
            record.exc_text = redact(self._formatter.formatException(record.exc_info))
        return True


def log_config() -> dict[str, Any]:
    """uvicorn's logging configuration plus the filter on every handler and PrefLab's loggers."""
    config = copy.deepcopy(LOGGING_CONFIG)
    config["filters"] = {"redact": {"()": "preflab.logs.RedactSecrets"}}
    for handler in config["handlers"].values():
        handler["filters"] = ["redact"]
    config["loggers"]["preflab"] = {"handlers": ["default"], "level": "INFO", "propagate": False}
    config["loggers"]["preflab_robots"] = {
        "handlers": ["default"],
        "level": "INFO",
        "propagate": False,
    }
    return config
