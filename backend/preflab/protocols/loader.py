"""Reading protocol files: YAML text -> validated :class:`Protocol`.

Every failure becomes one :class:`~preflab.errors.ProtocolError` whose message
names the file (by its name, never its place on the server), each offending
field by its dotted path (``blocks.0.domain``) with its line in the file, and
what is wrong with it.

Protocol text may be pasted by anyone holding a researcher token, so it is
parsed as untrusted input: anchors and aliases (``&a`` / ``*a``) are refused,
because a few kilobytes of nested aliases expand to gigabytes once validated
or printed; nesting is limited; integers are limited in length; a key written
twice in one mapping is refused (YAML would keep the last silently); and values
quoted in messages are shortened.
"""

from __future__ import annotations

import difflib
import re
import reprlib
import typing
from collections.abc import Iterable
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

# Most digits of an integer literal. No protocol field takes a number near this
# long (the largest, a seed, has 19 digits), and it is far below Python's limit
# on converting integers to and from text (4300 digits), past which PyYAML's
# int() -- or any later str() of the number, e.g. in an error message -- raises.
MAX_INT_DIGITS = 100
# An integer's sign and base prefix (YAML 1.1: 0x hex, 0b binary, 0 octal); the
# rest of its characters, but for '_' and ':' (60-base), are digits.
_INT_PREFIX = re.compile(r"^[-+]?(0[xXbB])?")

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
    """PyYAML's safe loader without anchors and aliases, with bounded nesting and integer
    length, and without repeated keys."""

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

    def construct_object(self, node: yaml.Node, deep: bool = False) -> Any:
        # PyYAML's scalar constructors raise a bare ValueError for text that looks like a
        # date but is none (2020-13-45) or a tagged scalar that is not one (!!int abc).
        try:
            return super().construct_object(node, deep=deep)
        except ValueError as exc:
            value = node.value if isinstance(node, yaml.ScalarNode) else "a value"
            raise _Refused(
                f"{_SHOWN.repr(value)} cannot be read as a {node.tag.rsplit(':', 1)[-1]} "
                f"({exc}); put quotes around it if it is meant as text",
                node.start_mark.line + 1,
            ) from None

    def construct_yaml_int(self, node: yaml.ScalarNode) -> int:
        # Counted on the text, before int() is called: converting thousands of digits
        # raises (and the time is quadratic in the length).
        text = str(self.construct_scalar(node))
        digits = sum(ch not in "_:" for ch in _INT_PREFIX.sub("", text, count=1))
        if digits > MAX_INT_DIGITS:
            raise _Refused(
                f"an integer has more than {MAX_INT_DIGITS} digits ({digits}); no protocol "
                "field takes a number that long",
                node.start_mark.line + 1,
            )
        return int(super().construct_yaml_int(node))

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        # PyYAML keeps the last of a repeated key without a word, so the researcher's
        # first value is dropped silently. Merged-in keys (<<: {...}) count as written.
        self.flatten_mapping(node)
        first_line: dict[Any, int] = {}
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            line = key_node.start_mark.line + 1
            try:
                first = first_line.get(key)
            except TypeError:
                continue  # an unhashable key: PyYAML's own error names it
            if first is not None:
                where = f" on line {line}" if first == line else f", on lines {first} and {line}"
                raise _Refused(
                    f"key {_SHOWN.repr(key)} appears twice{where}; keep one (otherwise the "
                    "second would silently replace the first)",
                    line,
                )
            first_line[key] = line
        return super().construct_mapping(node, deep=deep)


_ProtocolLoader.add_constructor("tag:yaml.org,2002:int", _ProtocolLoader.construct_yaml_int)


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
        raise _error(source, [Problem("", f"file is larger than {_MAX_BYTES // 1024} KiB")])
    try:
        data, root = _load(text)
    except _Refused as exc:
        raise _error(source, [Problem("", exc.problem, exc.line)]) from None
    except yaml.YAMLError as exc:
        raise _error(source, [yaml_problem(exc)]) from None
    if not isinstance(data, dict):
        raise _error(source, [Problem("", "the file must hold a mapping of protocol fields")])
    try:
        return Protocol.model_validate(data)
    except ValidationError as exc:
        found: list[tuple[tuple[Any, ...], str, Problem]] = []
        for err in exc.errors():
            loc = tuple(part for part in err["loc"] if not _is_internal(part))
            field = ".".join(str(part) for part in loc)
            line, column = _position(root, loc, key=err["type"] == "extra_forbidden")
            found.append((loc, err["type"], Problem(field, _message(err, loc), line, column)))
        raise _error(source, _tidy(found)) from None


def _tidy(found: list[tuple[tuple[Any, ...], str, Problem]]) -> list[Problem]:
    """The problems as a researcher should read them.

    A misspelt field also leaves the right one missing: the misspelling says it
    all. The same mistake in several items of one list is said once, with the
    other items named.
    """
    misspelt = {
        (loc[:-1], close)
        for loc, kind, problem in found
        if kind == "extra_forbidden"
        for close in difflib.get_close_matches(str(loc[-1]), fields_at(loc[:-1]), n=1, cutoff=0.6)
    }
    kept = [
        (loc, problem)
        for loc, kind, problem in found
        if not (kind == "missing" and loc and (loc[:-1], str(loc[-1])) in misspelt)
    ]
    groups: dict[tuple[Any, ...], list[tuple[tuple[Any, ...], Problem]]] = {}
    for loc, problem in kept:
        shape = (tuple("#" if isinstance(p, int) else p for p in loc), problem.message)
        if problem.message.startswith(("must be a whole number, got", "must be a number, got")):
            shape = (shape[0], problem.message.split(", got")[0])
        groups.setdefault(shape, []).append((loc, problem))
    tidy = []
    for members in groups.values():
        first = members[0][1]
        if len(members) > 1:
            others = ", ".join(m[1].field for m in members[1:3])
            more = f" and {len(members) - 3} more" if len(members) > 3 else ""
            first = Problem(
                first.field, f"{first.message} (also {others}{more})", first.line, first.column
            )
        tidy.append(first)
    return tidy


def load_protocol_file(path: Path) -> LoadedProtocol:
    """A protocol file; errors name it by its file name (the folder is the server's business)."""
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise NotFound(f"protocol file {path.name} does not exist") from None
    except UnicodeDecodeError:
        raise _error(path.name, [Problem("", "file is not UTF-8 text")]) from None
    return LoadedProtocol(
        protocol=parse_protocol(text, source=path.name), text=text, source=path.name
    )


def resolve_protocol(
    spec: str, *, protocols_dir: Path, source_name: str | None = None
) -> LoadedProtocol:
    """``spec`` is a file name in ``protocols_dir`` (``quick-pilot`` or ``quick-pilot.yaml``)
    or the YAML text of a protocol, which ``source_name`` names in messages (the file it
    came from; default ``<inline>``)."""
    stripped = spec.strip()
    if "\n" in stripped or ":" in stripped:
        source = Path(source_name).name if source_name else "<inline>"
        return LoadedProtocol(
            protocol=parse_protocol(spec, source=source), text=spec, source=source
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


@dataclass(frozen=True)
class Problem:
    """One thing wrong with a protocol: the field (dotted path, '' for the file), what is
    wrong, and where in the file (1-based line and column, when known)."""

    field: str
    message: str
    line: int | None = None
    column: int | None = None

    def where(self) -> str:
        place = f"line {self.line}" if self.line else ""
        if self.line and self.column:
            place += f", column {self.column}"
        if self.field:
            place = f"{place}: {self.field}" if place else self.field
        return place


def _error(source: str, problems: list[Problem]) -> ProtocolError:
    """One error for all problems, each on a line of its own."""
    problems = [
        Problem(p.field[:MAX_MESSAGE], _clip(p.message), p.line, p.column) for p in problems
    ]
    lines = [f"  {p.where()}: {p.message}" if p.where() else f"  {p.message}" for p in problems]
    count = f"{len(problems)} problem" + ("s" if len(problems) != 1 else "")
    return ProtocolError(
        f"{source}: invalid protocol ({count}):\n" + "\n".join(lines),
        source=source,
        problems=[
            {"field": p.field, "line": p.line, "column": p.column, "message": p.message}
            for p in problems
        ],
    )


def protocol_error(source: str, text: str, problems: list[tuple[str, str]]) -> ProtocolError:
    """An error for problems found after validation (e.g. against the registered domains),
    each (dotted field, message), placed at its line and column in ``text``."""
    try:
        _, root = _load(text)
    except yaml.YAMLError:
        root = None
    placed = []
    for field, message in problems:
        loc = tuple(int(p) if p.isdigit() else p for p in field.split(".")) if field else ()
        line, column = _position(root, loc)
        placed.append(Problem(field, message, line, column))
    return _error(source, placed)


def _clip(message: str) -> str:
    return message if len(message) <= MAX_MESSAGE else message[: MAX_MESSAGE - 3] + "..."


def _is_internal(part: Any) -> bool:
    # pydantic inserts the tag of a union member or a validator name into `loc`.
    return isinstance(part, str) and ("[" in part or part.startswith("function-"))


def suggestion(word: str, choices: Iterable[str]) -> str:
    """' (did you mean 'x'?)' for the closest of ``choices`` to a mistyped ``word``, or ''."""
    close = difflib.get_close_matches(word, list(choices), n=1, cutoff=0.6)
    return f"; did you mean {close[0]!r}?" if close else ""


def _message(err: Any, loc: tuple[Any, ...]) -> str:
    """The researcher's sentence for one validation error (no pydantic wording)."""
    kind = err["type"]
    msg = str(err["msg"])
    if msg.startswith("Value error, "):
        msg = msg[len("Value error, ") :]
    got = _SHOWN.repr(err.get("input"))
    if kind == "extra_forbidden":
        name = str(loc[-1]) if loc else ""
        return (
            f"unknown field {name!r}{suggestion(name, fields_at(loc[:-1]))} "
            "(docs/protocol-reference.md lists every field)"
        )
    if kind == "missing":
        name = str(loc[-1]) if loc else "a field"
        return f"required field {name!r} is missing"
    if kind == "literal_error":
        choices = re.findall(r"'([^']*)'", str(err.get("ctx", {}).get("expected", "")))
        value = err.get("input")
        hint = suggestion(str(value), choices) if isinstance(value, str) else ""
        return f"{got} is not one of {', '.join(repr(c) for c in choices)}{hint}"
    if kind in ("model_type", "model_attributes_type", "dict_type"):
        return f"must be a mapping of fields (name: value), got {_kind_of(err.get('input'))}"
    if kind in ("list_type", "tuple_type"):
        return f"must be a list (- item, or [a, b]), got {_kind_of(err.get('input'))}"
    bound = err.get("ctx", {})
    if kind == "less_than_equal":
        return f"must be at most {bound.get('le')}, got {got}"
    if kind == "greater_than_equal":
        return f"must be at least {bound.get('ge')}, got {got}"
    if kind == "greater_than":
        return f"must be above {bound.get('gt')}, got {got}"
    if kind == "less_than":
        return f"must be below {bound.get('lt')}, got {got}"
    if kind in ("int_parsing", "int_type", "int_from_float"):
        return f"must be a whole number, got {got}"
    if kind in ("float_parsing", "float_type"):
        return f"must be a number, got {got}"
    if kind in ("bool_parsing", "bool_type"):
        return f"must be true or false, got {got}"
    if kind in ("string_type",):
        return f"must be text, got {_kind_of(err.get('input'))}"
    if kind == "string_too_short":
        return "must not be empty"
    if kind == "too_short":
        return f"needs at least {bound.get('min_length')} entries, got {got}"
    if kind == "too_long":
        return f"may have at most {bound.get('max_length')} entries"
    if kind == "string_pattern_mismatch":
        return (
            f"{got} is not a valid name: lower-case letters, digits, '-', '_' and '.', "
            "starting with a letter or digit"
        )
    if "input" in err and kind not in {"value_error", "assertion_error"}:
        return f"{msg} (got {got})"
    return msg


def _kind_of(value: Any) -> str:
    names = {
        list: "a list",
        dict: "a mapping",
        str: "text",
        bool: "true/false",
        type(None): "nothing",
    }
    return names.get(type(value), "a number" if isinstance(value, int | float) else "a value")


def fields_at(loc: tuple[Any, ...]) -> list[str]:
    """The field names (as written in a file) of the protocol model at ``loc``."""
    model: Any = Protocol
    for part in loc:
        if isinstance(part, int):
            continue
        field = _model_fields(model).get(str(part))
        if field is None:
            return []
        model = _inner_model(field.annotation)
        if model is None:
            return []
    return list(_model_fields(model))


def _model_fields(model: Any) -> dict[str, Any]:
    fields = getattr(model, "model_fields", None)
    if not fields:
        return {}
    return {f.alias or name: f for name, f in fields.items()}


def _inner_model(annotation: Any) -> Any:
    """The pydantic model inside an annotation like ``list[Block] | None``."""
    if isinstance(annotation, type) and hasattr(annotation, "model_fields"):
        return annotation
    for arg in typing.get_args(annotation):
        inner = _inner_model(arg)
        if inner is not None:
            return inner
    return None


def _position(
    node: yaml.Node | None, loc: tuple[Any, ...], *, key: bool = False
) -> tuple[int | None, int | None]:
    """1-based (line, column) of the YAML node at ``loc`` (or of its nearest existing parent);
    with ``key``, of the mapping key itself (where an unknown field is written)."""
    mark = None
    for n, part in enumerate(loc):
        if node is None:
            break
        mark = node.start_mark
        child = None
        if isinstance(node, yaml.MappingNode):
            for k, value in node.value:
                if k.value == str(part):
                    child = value
                    mark = k.start_mark
                    if key and n == len(loc) - 1:
                        return mark.line + 1, mark.column + 1
                    break
        elif (
            isinstance(node, yaml.SequenceNode)
            and isinstance(part, int)
            and 0 <= part < len(node.value)
        ):
            child = node.value[part]
        node = child
    if node is not None:
        mark = node.start_mark
    return (mark.line + 1, mark.column + 1) if mark is not None else (None, None)


# What PyYAML's problems mean, in a researcher's words.
_YAML_PROBLEMS = (
    ("mapping values are not allowed", "a 'name: value' pair where none can start: check "
     "this line's indentation against the line above, or put quotes around a value that "
     "contains ': '"),
    ("could not find expected ':'", "a line without 'name: value' inside a mapping: check "
     "the indentation, or a missing ':'"),
    ("found character '\\t' that cannot start any token", "a tab: indent with spaces only"),
    ("found character '\t' that cannot start any token", "a tab: indent with spaces only"),
    ("expected <block end>", "the indentation does not line up with the lines above: items "
     "of one list or mapping must start in the same column"),
    ("did not find expected key", "the indentation does not line up with the lines above"),
    ("did not find expected '-' indicator", "a list item that is not indented like the "
     "others ('- ' in the same column)"),
    ("found unexpected end of stream", "the file ends inside a quoted text or a bracket: a "
     "quote or a closing bracket is missing"),
    ("expected ',' or '}'", "inside {...} a value holds a ':', '?', '#' or ',': put quotes "
     "around it, or write the mapping one field per line"),
    ("expected ',' or ']'", "inside [...] a value holds a ':' or ',': put quotes around it"),
    ("found duplicate anchor", "anchors (&name) are not allowed"),
)  # fmt: skip


def yaml_problem(exc: yaml.YAMLError) -> Problem:
    """A PyYAML error as a sentence at its line and column."""
    mark = getattr(exc, "problem_mark", None)
    raw = str(getattr(exc, "problem", None) or exc).strip()
    sentence = next((s for needle, s in _YAML_PROBLEMS if needle in raw), None)
    message = f"not valid YAML: {sentence}" if sentence else f"not valid YAML ({raw})"
    if mark is None:
        return Problem("", message)
    return Problem("", message, mark.line + 1, mark.column + 1)
