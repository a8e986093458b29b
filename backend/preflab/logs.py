"""Logging of the study server, with secrets taken out of every line.

A participant's link token is their whole credential, and it travels in the
path of their page (``/p/<token>``) and in the ``X-Participant-Token`` header;
researcher tokens travel in ``Authorization``. :class:`RedactSecrets` replaces
them (and the signature of clip links, and the panel's participant ids in a
public-link visit's query) with ``[redacted]`` in access and error log
records, tracebacks included, before any handler writes them.
"""

from __future__ import annotations

import copy
import logging
import re
from typing import Any

from uvicorn.config import LOGGING_CONFIG

REDACTED = "[redacted]"

_PATTERNS: list[tuple[re.Pattern[str], str]] = [
    # /p/<token> and /p/<token>/... (the participant page)
    (re.compile(r"(/p/)[^/\s?#\"']+"), rf"\g<1>{REDACTED}"),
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
    # researcher tokens made by `preflab admin create-token`
    (re.compile(r"\bpfl_[A-Za-z0-9_-]{8,}"), f"pfl_{REDACTED}"),
]


def redact(text: str) -> str:
    """``text`` with every participant token, researcher token and link signature replaced."""
    for pattern, replacement in _PATTERNS:
        text = pattern.sub(replacement, text)
    return text


class RedactSecrets(logging.Filter):
    """Rewrites a record's message (and traceback) so that no secret reaches a handler."""

    _formatter = logging.Formatter()

    def filter(self, record: logging.LogRecord) -> bool:
        args = record.args
        if record.name == "uvicorn.access" and isinstance(args, tuple) and len(args) == 5:
            # (client address, method, path with query, HTTP version, status): the
            # access formatter reads these fields, so the path is redacted in place.
            record.args = (args[0], args[1], redact(str(args[2])), args[3], args[4])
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
