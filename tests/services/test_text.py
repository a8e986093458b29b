"""The rule for characters that hide text or change its direction (preflab.text)."""

from __future__ import annotations

import doctest

import pytest

import preflab.text
from preflab.text import FREE_TEXT, hidden_characters, neutralised


def test_the_examples_in_the_docstrings_hold() -> None:
    assert doctest.testmod(preflab.text).failed == 0


@pytest.mark.parametrize(
    "ch",
    [
        *"\u202a\u202b\u202c\u202d\u202e",  # bidi embeddings and overrides
        *"\u2066\u2067\u2068\u2069",  # bidi isolates
        "\u200b",  # zero width space
        "\u2060",  # word joiner
        "\ufeff",  # byte-order mark
        "\u00ad",  # soft hyphen
        "\U000e0041",  # a tag character
        "\u2028",  # line separator
        "\u2029",  # paragraph separator
        "\u3164",  # Hangul filler
        "\ud800",  # an unpaired surrogate (JSON can carry one)
        "\x00",
        "\x1b",
        "\r",
    ],
)
def test_refused_in_names_and_in_free_text(ch: str) -> None:
    for allow in (frozenset(), FREE_TEXT):
        problem = hidden_characters(f"a{ch}b", allow=allow)
        assert problem is not None and f"U+{ord(ch):04X}" in problem
        assert ch not in neutralised(f"a{ch}b", allow=allow)


@pytest.mark.parametrize(
    "ch",
    [
        "\u200c",  # zero width non-joiner: Persian
        "\u200d",  # zero width joiner: emoji sequences
        "\u200e",  # left-to-right mark
        "\u200f",  # right-to-left mark
        "\u061c",  # Arabic letter mark
        "\n",
        "\t",
    ],
)
def test_the_marks_of_ordinary_writing_are_free_text_but_not_names(ch: str) -> None:
    assert hidden_characters(f"a{ch}b", allow=FREE_TEXT) is None
    assert hidden_characters(f"a{ch}b") is not None


def test_visible_text_in_any_script_passes() -> None:
    for text in ["Zoë", "日本語", "\u0645\u0631\u062d\u0628\u0627", "👍🏽", "❤️", "a\u0301"]:
        assert hidden_characters(text) is None
        assert neutralised(text) == text


def test_neutralised_shows_what_was_hidden() -> None:
    assert neutralised("x\u202ey\U000e0041") == "x\\u202ey\\U000e0041"
    assert neutralised("\u05d0\u200f", allow=FREE_TEXT) == "\u05d0\u200f"
