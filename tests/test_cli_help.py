"""``preflab``'s help: every command, sub-command, argument and option says what it is.

The parser is walked the way ``preflab --help`` and ``preflab COMMAND --help`` show it:
a sub-command without a help line is a bare name in its group's list, an argument
without help text is a bare flag.
"""

from __future__ import annotations

import argparse
import re
from collections.abc import Iterator

import pytest

from preflab import __version__
from preflab.cli import build_parser, main


def parsers(
    parser: argparse.ArgumentParser, path: str | None = None
) -> Iterator[tuple[str, argparse.ArgumentParser]]:
    """``parser`` and every sub-command's parser below it, with its command line."""
    path = path or parser.prog
    yield path, parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from parsers(sub, f"{path} {name}")


def missing_help(parser: argparse.ArgumentParser) -> list[str]:
    """What has no help text: sub-commands, positional arguments and options."""
    missing = []
    for path, p in parsers(parser):
        for action in p._actions:
            if isinstance(action, argparse._SubParsersAction):
                helps = {choice.dest: choice.help for choice in action._choices_actions}
                missing += [f"{path} {name}" for name in action.choices if not helps.get(name)]
            elif not action.help and not isinstance(
                action, argparse._HelpAction | argparse._VersionAction
            ):
                missing.append(f"{path} {'/'.join(action.option_strings) or action.dest}")
    return missing


def test_every_command_argument_and_option_has_help() -> None:
    missing = missing_help(build_parser())
    assert not missing, f"{len(missing)} without help:\n" + "\n".join(missing)


def test_the_check_finds_what_lacks_help() -> None:
    parser = argparse.ArgumentParser(prog="demo")
    parser.add_argument("--said", help="has help")
    parser.add_argument("--bare")
    sub = parser.add_subparsers(dest="command")
    sub.add_parser("quiet").add_argument("thing")
    sub.add_parser("told", help="has help")
    assert missing_help(parser) == ["demo --bare", "demo quiet", "demo quiet thing"]


def test_every_help_page_renders() -> None:
    # A help text with a stray % (or a bad %(name)s) fails only when it is shown.
    for path, p in parsers(build_parser()):
        assert p.format_help(), path


def test_version(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_info:
        main(["--version"])
    assert exit_info.value.code == 0
    assert capsys.readouterr().out == f"preflab {__version__}\n"


def option_help(help_text: str, option: str) -> str:
    """The help of ``option`` (e.g. ``--port``) on a help page, on one line."""
    flat = " ".join(help_text.split())
    found = re.search(rf"(?:^| ){re.escape(option)} [A-Z_]+ (.*?)(?= -[-a-z]|$)", flat)
    assert found, f"{option} is not on the page:\n{help_text}"
    return found.group(1)


def test_serve_help_shows_the_host_and_port_defaults(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("COLUMNS", "100")
    serve = dict(parsers(build_parser()))["preflab serve"]
    defaults = {a.dest: a.default for a in serve._actions}
    assert (defaults["host"], defaults["port"]) == ("127.0.0.1", 8000)
    with pytest.raises(SystemExit) as exit_info:
        main(["serve", "--help"])
    assert exit_info.value.code == 0
    page = capsys.readouterr().out
    assert "127.0.0.1" in option_help(page, "--host")
    assert "8000" in option_help(page, "--port")
