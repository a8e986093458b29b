"""``preflab openapi``: the server's OpenAPI document, built without serving."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from preflab.cli import common


def register(subparsers: common.Subparsers) -> None:
    openapi = subparsers.add_parser(
        "openapi",
        help="print the server's OpenAPI document as JSON (built without serving; "
        "the front end's API types are generated from it)",
    )
    openapi.add_argument("--out", type=Path, help="write to this file instead of stdout")
    openapi.set_defaults(handler=_openapi)


def _openapi(args: argparse.Namespace) -> int:
    from preflab.app import openapi_document

    text = json.dumps(openapi_document(), indent=2) + "\n"
    if args.out is None:
        sys.stdout.write(text)
    else:
        args.out.write_text(text)
    return 0
