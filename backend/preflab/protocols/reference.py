"""The protocol reference (``docs/protocol-reference.md``), written from the schema itself.

Every key of a protocol file with its type, default, meaning and an example:
the meaning is the field's description in ``schema.py`` / ``online.py``, the
example a value from the shipped protocols where one has the key. A test
regenerates it and fails when the committed file differs, so it cannot drift
from what the server accepts: ``preflab study reference --out
docs/protocol-reference.md`` rewrites it.
"""

from __future__ import annotations

import enum
import types
import typing
from pathlib import Path
from typing import Any

import yaml
from pydantic import BaseModel
from pydantic.fields import FieldInfo
from pydantic_core import PydanticUndefined

from preflab.protocols.schema import Protocol

HEADER = """# Protocol reference

Every key a study protocol file (`study_protocols/*.yaml`) may hold, generated
from the schema the server validates against (`preflab study reference --out
docs/protocol-reference.md` rewrites this file; a test fails when it is out of
date). Unknown keys are errors. `[]` in a path stands for any item of a list,
`{name}` for any key of a mapping. Examples come from the shipped protocols.
Check a file with `preflab study validate FILE`: it reports every problem with
its line, or the design's condition orders and what they balance.
"""


def reference_markdown(protocols_dir: Path | None = None) -> str:
    examples = _examples(protocols_dir)
    lines = [HEADER]
    top = [
        _row(field.alias or name, field, examples)
        for name, field in Protocol.model_fields.items()
        if _model_in(field.annotation) is None
    ]
    lines += ["## Top level", "", "| key | type | default | meaning | example |",
              "|---|---|---|---|---|", *top, ""]  # fmt: skip
    for name, field in Protocol.model_fields.items():
        if _model_in(field.annotation) is not None:
            lines += _section(field.alias or name, field, examples)
    return "\n".join(lines).rstrip() + "\n"


def _section(key: str, field: FieldInfo, examples: dict[str, Any]) -> list[str]:
    model = _model_in(field.annotation)
    rows = [_row(key, field, examples)]
    if model is not None:
        rows += _rows(model, key + ("[]" if _is_list(field.annotation) else ""), examples)
    return [
        f"## `{key}`",
        "",
        "| key | type | default | meaning | example |",
        "|---|---|---|---|---|",
        *rows,
        "",
    ]


def _rows(model: type[BaseModel], prefix: str, examples: dict[str, Any]) -> list[str]:
    out = []
    for name, field in model.model_fields.items():
        key = f"{prefix}.{field.alias or name}"
        out.append(_row(key, field, examples))
        inner = _model_in(field.annotation)
        if inner is not None:
            suffix = "[]" if _is_list(field.annotation) else ""
            if _is_dict(field.annotation):
                suffix = ".{name}"
            out += _rows(inner, key + suffix, examples)
    return out


def _row(key: str, field: FieldInfo, examples: dict[str, Any]) -> str:
    required = field.is_required()
    default = "required" if required else _shown(_default(field))
    meaning = (field.description or _doc(field.annotation) or "").replace("|", "\\|")
    example = examples.get(key)
    shown = "" if example is None else f"`{_shown(example)}`"
    return f"| `{key}` | {_type_name(field.annotation)} | {default} | {meaning} | {shown} |"


def _default(field: FieldInfo) -> Any:
    if field.default_factory is not None:
        return field.default_factory()  # type: ignore[call-arg]
    return None if field.default is PydanticUndefined else field.default


def _shown(value: Any) -> str:
    if isinstance(value, BaseModel):
        return "(its fields' defaults)"
    if isinstance(value, tuple):
        value = list(value)
    if isinstance(value, enum.Enum):
        value = value.value
    if isinstance(value, list):
        value = [v.value if isinstance(v, enum.Enum) else v for v in value]
    text = yaml.safe_dump(value, default_flow_style=True, width=10_000).strip()
    text = text.removesuffix("\n...").removesuffix("...").strip()
    if len(text) > 60:
        text = text[:57] + "..."
    return text.replace("|", "\\|")


def _type_name(annotation: Any) -> str:
    origin = typing.get_origin(annotation)
    args = typing.get_args(annotation)
    if origin is typing.Annotated:
        return _type_name(args[0])
    if origin in (types.UnionType, typing.Union):
        names = [_type_name(a) for a in args if a is not type(None)]
        optional = any(a is type(None) for a in args)
        return " or ".join(names) + (" or null" if optional else "")
    if origin is typing.Literal:
        return "one of " + ", ".join(f"`{a}`" for a in args)
    if origin is list:
        return f"list of {_type_name(args[0])}" if args else "list"
    if origin is tuple:
        return "[" + ", ".join(_type_name(a) for a in args) + "]"
    if origin is dict:
        return f"mapping of {_type_name(args[0])} to {_type_name(args[1])}"
    if isinstance(annotation, type) and issubclass(annotation, enum.Enum):
        return "one of " + ", ".join(f"`{m.value}`" for m in annotation)
    if isinstance(annotation, type):
        if issubclass(annotation, BaseModel):
            return "mapping (below)"
        return {str: "text", int: "integer", float: "number", bool: "true or false"}.get(
            annotation, annotation.__name__
        )
    return str(annotation)


def _doc(annotation: Any) -> str:
    model = _model_in(annotation)
    doc = (model.__doc__ or "") if model is not None else ""
    return " ".join(doc.split("\n\n")[0].split())


def _model_in(annotation: Any) -> type[BaseModel] | None:
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    for arg in typing.get_args(annotation):
        model = _model_in(arg)
        if model is not None:
            return model
    return None


def _is_list(annotation: Any) -> bool:
    if typing.get_origin(annotation) is list:
        return True
    return any(_is_list(a) for a in typing.get_args(annotation))


def _is_dict(annotation: Any) -> bool:
    if typing.get_origin(annotation) is dict:
        return True
    return any(_is_dict(a) for a in typing.get_args(annotation))


def _examples(protocols_dir: Path | None) -> dict[str, Any]:
    """Dotted path (with [] for list items) -> the first value a shipped protocol gives it."""
    found: dict[str, Any] = {}
    if protocols_dir is None or not protocols_dir.is_dir():
        return found
    for path in sorted(protocols_dir.glob("*.yaml")):
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
        _collect(data, "", found)
    return found


def _collect(value: Any, path: str, found: dict[str, Any]) -> None:
    if path and not isinstance(value, dict | list):
        found.setdefault(path, value)
    if isinstance(value, dict):
        if path and all(not isinstance(v, dict | list) for v in value.values()):
            found.setdefault(path, value)
        for k, v in value.items():
            _collect(v, f"{path}.{k}" if path else str(k), found)
    elif isinstance(value, list):
        if value and all(not isinstance(v, dict | list) for v in value):
            found.setdefault(path, value)
        for v in value:
            _collect(v, f"{path}[]", found)
