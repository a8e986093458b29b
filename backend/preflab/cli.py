"""The ``preflab`` command line.

Each command group lives beside the code it drives and exposes
``register(subparsers)``; this module only collects them, so that
``preflab --help`` stays cheap (heavy imports happen inside the commands).
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

# Modules that contribute sub-commands, in the order ``--help`` lists them.
COMMAND_MODULES: tuple[str, ...] = (
    "preflab.simulation.cli",
    "preflab_robots.cli",
    "preflab.server_cli",
    "preflab.participant_cli",
    "preflab.pilot.cli",
    "preflab.analysis.cli",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="preflab",
        description="Run human-in-the-loop preference-learning user studies.",
    )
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


if __name__ == "__main__":
    sys.exit(main())
