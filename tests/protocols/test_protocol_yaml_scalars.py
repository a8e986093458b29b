"""Protocol YAML that PyYAML accepts but a protocol must not: very long integers, repeated keys.

A pasted protocol must be refused with a problem at its line (HTTP 422 when a
study is created, ``ok: false`` from the validator), never with a 500: an
integer of thousands of digits used to raise Python's int-to-text limit inside
PyYAML, and a key written twice used to be kept silently with its last value.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from factories import Researcher, app_client, make_settings, protocol_yaml

from preflab.errors import ProtocolError
from preflab.protocols import parse_protocol

BASE = protocol_yaml()
K_LINE = 1 + BASE.splitlines().index(
    next(line for line in BASE.splitlines() if line.startswith("optimizer:"))
)


def _problems(text: str) -> list[dict[str, object]]:
    with pytest.raises(ProtocolError) as info:
        parse_protocol(text, source="scalars.yaml")
    assert len(info.value.message) < 1000
    return info.value.problems


# ------------------------------------------------------------ long integers

LONG_INTEGERS = {
    "decimal": "1" + "0" * 4400,
    "decimal-5000": "9" * 5000,
    "hex": "0x" + "f" * 5000,
    "binary": "0b" + "1" * 20000,
    "octal": "0" + "7" * 6000,
    "signed-underscored": "-" + "1_000" * 1200,
    "explicit-tag": '!!int "' + "1" * 4500 + '"',
}


@pytest.mark.parametrize("literal", LONG_INTEGERS.values(), ids=LONG_INTEGERS.keys())
def test_a_very_long_integer_is_a_problem_on_its_line(literal: str) -> None:
    start = time.perf_counter()
    (problem,) = _problems(BASE.replace("k: 3", f"k: {literal}"))
    assert time.perf_counter() - start < 2
    assert problem["line"] == K_LINE
    assert "more than 100 digits" in str(problem["message"]), problem


def test_a_long_integer_as_a_key_or_in_a_text_field_is_refused_too() -> None:
    (problem,) = _problems(BASE.replace("title: Test protocol", "title: " + "1" * 4400))
    assert problem["line"] == 2 and "more than 100 digits" in str(problem["message"])
    (problem,) = _problems(BASE + "1" + "0" * 4400 + ": x\n")
    assert problem["line"] == len(BASE.splitlines()) + 1


def test_an_integer_of_100_digits_is_only_out_of_range() -> None:
    problems = _problems(BASE.replace("k: 3", "k: " + "9" * 100))
    assert [p["field"] for p in problems] == ["optimizer.k"], problems
    assert "more than 100 digits" not in str(problems[0]["message"])


@pytest.mark.parametrize(
    "literal", ["1" + "0" * 5000 + ".5", "0." + "0" * 5000 + "1", "1" * 400 + ".0e5"]
)
def test_a_very_long_float_becomes_a_number_the_range_checks_refuse_or_accept(
    literal: str,
) -> None:
    """Python reads any float literal (to inf or a number); the finiteness check already
    refuses inf, so long floats need no limit of their own."""
    text = BASE.replace("rationality: 10.0", f"rationality: {literal}")
    if float(literal) == 0 or float(literal) > 1e9:
        (problem,) = _problems(text)
        assert problem["field"] == "optimizer.rationality" and problem["line"] == K_LINE
    else:
        parse_protocol(text, source="float.yaml")


@pytest.mark.parametrize(
    ("value", "words"),
    [
        ("2020-13-45", "month must be in 1..12"),
        ("!!int abc", "abc"),
        ("!!float abc", "abc"),
    ],
)
def test_a_scalar_pyyaml_cannot_convert_is_a_problem_not_a_crash(value: str, words: str) -> None:
    (problem,) = _problems(BASE.replace("title: Test protocol", f"title: {value}"))
    assert problem["line"] == 2 and words in str(problem["message"]), problem


# ------------------------------------------------------------ repeated keys


def test_a_key_written_twice_is_refused_naming_both_lines() -> None:
    text = BASE.replace("title: Test protocol", "title: Test protocol\nname: other")
    (problem,) = _problems(text)
    assert problem["line"] == 3
    assert "key 'name' appears twice, on lines 1 and 3" in str(problem["message"]), problem


@pytest.mark.parametrize(
    ("old", "new", "key", "lines"),
    [
        # In a flow mapping.
        ("{k: 3,", "{k: 3, k: 4,", "k", (K_LINE, K_LINE)),
        # Two levels down, in a block mapping of a list item.
        ("    title: Block b1", "    title: Block b1\n    title: Again", "title", (10, 11)),
        # The same key value written two ways.
        ("{k: 3,", "{1: a, 0x1: b, k: 3,", 1, (K_LINE, K_LINE)),
    ],
)
def test_a_repeated_key_is_refused_at_any_depth(
    old: str, new: str, key: object, lines: tuple[int, int]
) -> None:
    assert old in BASE
    text = BASE.replace(old, new)
    (problem,) = _problems(text)
    where = (
        f" on line {lines[0]}" if lines[0] == lines[1] else f", on lines {lines[0]} and {lines[1]}"
    )
    assert f"key {key!r} appears twice{where}" in str(problem["message"]), problem
    assert problem["line"] == lines[1]


def test_keys_that_only_look_alike_are_not_repeats() -> None:
    # 'k' and 'K', '1' (text) and 1 (a number) are different keys: unknown fields, not repeats.
    problems = _problems(BASE.replace("{k: 3,", "{k: 3, K: 3, '1': a, 1: b,"))
    assert not any("appears twice" in str(p["message"]) for p in problems), problems


# ------------------------------------------------------------ over the API


@pytest.fixture
def researcher(tmp_path: Path) -> Iterator[Researcher]:
    with app_client(make_settings(f"sqlite:///{tmp_path / 'api.db'}", tmp_path)) as client:
        yield Researcher(client)


@pytest.mark.parametrize(
    ("old", "new", "words"),
    [
        ("k: 3", "k: 1" + "0" * 4400, "more than 100 digits"),
        ("k: 3", "k: 0x" + "f" * 5000, "more than 100 digits"),
        ("title: Test protocol", "title: Test protocol\ntitle: again", "appears twice"),
    ],
)
def test_the_api_answers_422_naming_the_line(
    researcher: Researcher, old: str, new: str, words: str
) -> None:
    text = BASE.replace(old, new)
    r = researcher.post("/api/v1/studies", json={"protocol": text})
    assert r.status_code == 422, r.text
    body = r.json()
    assert body["code"] == "invalid_protocol" and words in body["detail"]
    assert body["problems"][0]["line"] is not None
    assert researcher.get("/api/v1/studies").json() == []
    r = researcher.post("/api/v1/protocols/validate", json={"protocol": text})
    assert r.status_code == 200, r.text
    assert r.json()["ok"] is False and words in r.json()["problems"][0]["message"]
