"""Reading protocol files: YAML text -> validated :class:`Protocol`.

Every failure becomes one :class:`~preflab.errors.ProtocolError` whose message
names the file (by its name, never its place on the server), each offending
field by its dotted path (``blocks.0.domain``) with its line in the file, and
what is wrong with it.

Protocol text may be pasted by anyone holding a researcher token, so it is
parsed as untrusted input: anchors and aliases (``&a`` / ``*a``) are refused,
because a few kilobytes of nested aliases expand to gigabytes once validated
or printed; nesting is limited; and values quoted in messages are shortened.
"""

from __future__ import annotations

import reprlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from pydantic import ValidationError

from preflab.errors import NotFound, ProtocolError
from preflab.protocols.schema import Protocol

# A protocol file name is a bare file name inside the protocols folder; this
# keeps a request from reading arbitrary files through `../`.
_MAX_BYTES = 512 * 1024
# Far deeper than any protocol (the deepest field, a questionnaire label, is at
# depth 5), far shallower than the parser's recursion would survive.
MAX_DEPTH = 32

# Longest message of one problem (a message may quote the input, e.g. an unknown name).
MAX_MESSAGE = 300


def _shown_repr() -> reprlib.Repr:
    """How values are quoted in error messages: a few items and characters of each."""
    shown = reprlib.Repr()
    shown.maxlevel, shown.maxlist, shown.maxdict, shown.maxtuple = 2, 4, 4, 4
    shown.maxstring = shown.maxother = shown.maxlong = 40
    return shown


_SHOWN = _shown_repr()


class _Refused(yaml.YAMLError):
    """A construct protocol files may not use; ``line`` is 1-based."""

    def __init__(self, problem: str, line: int) -> None:
        super().__init__(problem)
        self.problem = problem
        self.line = line


class _ProtocolLoader(yaml.SafeLoader):
    """PyYAML's safe loader without anchors and aliases, and with bounded nesting."""

    def __init__(self, stream: str) -> None:
        super().__init__(stream)
        self._depth = 0

    def compose_node(self, parent: yaml.Node | None, index: Any) -> yaml.Node | None:
        event = self.peek_event()  # type: ignore[no-untyped-call]
        line = event.start_mark.line + 1
        if isinstance(event, yaml.AliasEvent):
            raise _Refused(
                f"alias *{event.anchor} is not allowed: protocol files may not use anchors "
                "or aliases (&name, *name); write the value out",
                line,
            )
        anchor = getattr(event, "anchor", None)
        if anchor is not None:
            raise _Refused(
                f"anchor &{anchor} is not allowed: protocol files may not use anchors or "
                "aliases (&name, *name); write the value out",
                line,
            )
        self._depth += 1
        try:
            if self._depth > MAX_DEPTH:
                raise _Refused(f"values are nested more than {MAX_DEPTH} levels deep", line)
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1


def _load(text: str) -> tuple[Any, yaml.Node | None]:
    """The data of ``text`` and its node tree (for line numbers), in one parse."""
    loader = _ProtocolLoader(text)
    try:
        root = loader.get_single_node()
        data = loader.construct_document(root) if root is not None else None
    finally:
        loader.dispose()
    return data, root


@dataclass(frozen=True)
class LoadedProtocol:
    protocol: Protocol
    text: str  # the YAML exactly as read, stored with the study and exported
    source: str  # the file name, or "<inline>" for YAML text sent in a request


def parse_protocol(text: str, *, source: str) -> Protocol:
    """Validate protocol YAML ``text``; ``source`` names it in error messages."""
    if len(text.encode("utf-8")) > _MAX_BYTES:
        raise _error(source, [("", f"file is larger than {_MAX_BYTES // 1024} KiB", None)])
    try:
        data, root = _load(text)
    except _Refused as exc:
        raise _error(source, [("", exc.problem, exc.line)]) from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = mark.line + 1 if mark is not None else None
        column = f", column {mark.column + 1}" if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc)
        raise _error(source, [("", f"not valid YAML{column}: {problem}", line)]) from None
    if not isinstance(data, dict):
        raise _error(source, [("", "the file must hold a mapping of protocol fields", None)])
    try:
        return Protocol.model_validate(data)
    except ValidationError as exc:
        problems = []
        for err in exc.errors():
            loc = tuple(part for part in err["loc"] if not _is_internal(part))
            problems.append(
                (".".join(str(part) for part in loc), _message(err), _line_of(root, loc))
            )
        raise _error(source, problems) from None


def load_protocol_file(path: Path) -> LoadedProtocol:
    """A protocol file; errors name it by its file name (the folder is the server's business)."""
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise NotFound(f"protocol file {path.name} does not exist") from None
    except UnicodeDecodeError:
        raise _error(path.name, [("", "file is not UTF-8 text", None)]) from None
    return LoadedProtocol(
        protocol=parse_protocol(text, source=path.name), text=text, source=path.name
    )


def resolve_protocol(spec: str, *, protocols_dir: Path) -> LoadedProtocol:
    """``spec`` is a file name in ``protocols_dir`` (``quick-pilot`` or ``quick-pilot.yaml``)
    or the YAML text of a protocol."""
    stripped = spec.strip()
    if "\n" in stripped or ":" in stripped:
        return LoadedProtocol(
            protocol=parse_protocol(spec, source="<inline>"), text=spec, source="<inline>"
        )
    name = stripped if stripped.endswith((".yaml", ".yml")) else f"{stripped}.yaml"
    if "/" in name or "\\" in name or name.startswith("."):
        raise NotFound(f"protocol {_SHOWN.repr(spec)} is not a file name in the protocols folder")
    path = protocols_dir / name
    if not path.is_file():
        available = ", ".join(p.name for p in list_protocol_files(protocols_dir)) or "none"
        raise NotFound(
            f"no protocol file {_SHOWN.repr(name)} in the protocols folder (available: {available})"
        )
    return load_protocol_file(path)


def list_protocol_files(protocols_dir: Path) -> list[Path]:
    if not protocols_dir.is_dir():
        return []
    return sorted(p for p in protocols_dir.iterdir() if p.suffix in {".yaml", ".yml"})


def _error(source: str, problems: list[tuple[str, str, int | None]]) -> ProtocolError:
    """One error for all problems; each is (dotted field path, message, line or None)."""
    lines = []
    problems = [(field[:MAX_MESSAGE], _clip(msg), line) for field, msg, line in problems]
    for field, msg, line in problems:
        where = (
            f"{field} (line {line})"
            if field and line
            else field or (f"line {line}" if line else "")
        )
        lines.append(f"  {where}: {msg}" if where else f"  {msg}")
    count = f"{len(problems)} problem" + ("s" if len(problems) != 1 else "")
    return ProtocolError(
        f"{source}: invalid protocol ({count}):\n" + "\n".join(lines),
        source=source,
        problems=[{"field": field, "line": line, "message": msg} for field, msg, line in problems],
    )


def _clip(message: str) -> str:
    return message if len(message) <= MAX_MESSAGE else message[: MAX_MESSAGE - 3] + "..."


def _is_internal(part: Any) -> bool:
    # pydantic inserts the tag of a union member or a validator name into `loc`.
    return isinstance(part, str) and ("[" in part or part.startswith("function-"))


def _message(err: Any) -> str:
    msg = str(err["msg"])
    if msg.startswith("Value error, "):
        msg = msg[len("Value error, ") :]
    if err["type"] == "extra_forbidden":
        msg = "unknown field (check the spelling; see study_protocols/README.md)"
    elif err["type"] == "missing":
        msg = "required field is missing"
    elif "input" in err and err["type"] not in {"model_type", "dict_type"}:
        msg = f"{msg} (got {_SHOWN.repr(err['input'])})"
    return msg


def _line_of(node: yaml.Node | None, loc: tuple[Any, ...]) -> int | None:
    """The 1-based line of the YAML node at ``loc``, or of its nearest existing parent."""
    line = None
    for part in loc:
        if node is None:
            break
        line = node.start_mark.line + 1
        child = None
        if isinstance(node, yaml.MappingNode):
            for key, value in node.value:
                if key.value == str(part):
                    child = value
                    line = key.start_mark.line + 1
                    break
        elif (
            isinstance(node, yaml.SequenceNode)
            and isinstance(part, int)
            and 0 <= part < len(node.value)
        ):
            child = node.value[part]
        node = child
    if node is not None:
        line = node.start_mark.line + 1
    return line
