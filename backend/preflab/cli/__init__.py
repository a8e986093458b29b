"""The ``preflab`` command line.

Each command group is a module of this package (the robots' commands live in
``preflab_robots.cli``) exposing ``register(subparsers)``; this module only
collects them, so that ``preflab --help`` stays cheap (heavy imports happen
inside the commands). What the modules share is in :mod:`preflab.cli.common`.
"""

from __future__ import annotations

import argparse
import importlib
from collections.abc import Sequence

from preflab import __version__

# Modules that contribute sub-commands, in the order ``--help`` lists them.
COMMAND_MODULES: tuple[str, ...] = (
    "preflab.cli.simulate",
    "preflab_robots.cli",
    "preflab.cli.serve",
    "preflab.cli.data",
    "preflab.cli.admin",
    "preflab.cli.study",
    "preflab.cli.domains",
    "preflab.cli.openapi",
    "preflab.cli.db",
    "preflab.cli.participants",
    "preflab.cli.pilot",
    "preflab.cli.analysis",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="preflab",
        description="Run human-in-the-loop preference-learning user studies.",
    )
    parser.add_argument("--version", action="version", version=f"preflab {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    from preflab._runtime import tune_process

    tune_process()
    parser = build_parser()
    args = parser.parse_args(argv)
    result = args.handler(args)
    return int(result or 0)
