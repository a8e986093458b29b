"""Characters that hide text or change its direction, in what people and browsers send.

A name or a sentence can carry characters that show nothing: U+202E RIGHT-TO-LEFT
OVERRIDE makes ``Ann<U+202E>gpj.exe`` display as ``Annexe.jpg``, a zero-width space
makes two labels that look the same differ, and either travels on into the
dashboard, the exports and the spreadsheets they are opened in. One rule, two
strengths:

- Participant labels and ids (:func:`hidden_characters` as it is): no control
  character, no format character at all. (A study's name, which defaults to the
  protocol's title, takes ``allow=WRITING_MARKS``: the marks below, no line break.)
- Free text (``allow=FREE_TEXT``: a protocol's pages, questions and options, but
  not its codes and links; a participant's typed answer; a browser's report, whose
  hidden characters are escaped by :func:`neutralised` rather than refused): line
  breaks and tabs, and the marks that ordinary writing needs and that cannot
  reorder anything are allowed:
  U+200C ZERO WIDTH NON-JOINER (Persian, Indic scripts), U+200D ZERO WIDTH JOINER
  (emoji sequences, Indic scripts), U+200E LEFT-TO-RIGHT MARK, U+200F RIGHT-TO-LEFT
  MARK and U+061C ARABIC LETTER MARK (a Latin name or a number within Hebrew or
  Arabic). A mark acts like one strong letter of its direction; the embedding,
  override and isolate controls (U+202A-U+202E, U+2066-U+2069) take over the order
  of everything after them, and stay refused, as do all other format characters
  (zero-width space, word joiner, soft hyphen, byte-order mark, tags, ...).

Refused in both: control characters (category Cc, but the line breaks and tabs
of free text), format characters (Cf, but the marks above in free text),
unpaired surrogates (Cs; not text, and not storable as UTF-8), the line and
paragraph separators U+2028 and U+2029 (line breaks only some programs honour)
and the Hangul fillers, letters drawn as nothing.
"""

from __future__ import annotations

import unicodedata
from collections.abc import Collection

# Invisible, but needed to write some languages (and emoji) correctly; see the docstring.
WRITING_MARKS = frozenset({"\u200c", "\u200d", "\u200e", "\u200f", "\u061c"})
# What free text may hold besides visible characters.
FREE_TEXT = WRITING_MARKS | {"\n", "\t"}

_REFUSED_CATEGORIES = {
    "Cc": "a control",
    "Cf": "an invisible or direction-changing",
    "Cs": "an unpaired surrogate",
    "Zl": "a line-separator",
    "Zp": "a paragraph-separator",
}
_BLANK_LETTERS = frozenset({"\u115f", "\u1160", "\u3164", "\uffa0"})  # the Hangul fillers


def _hidden(ch: str, allow: Collection[str]) -> str | None:
    """What kind of hidden character ``ch`` is ("a control", ...), or None if it may be shown."""
    if ch in allow:
        return None
    if ch in _BLANK_LETTERS:
        return "an invisible"
    return _REFUSED_CATEGORIES.get(unicodedata.category(ch))


def describe(ch: str) -> str:
    """A character as people can look it up: ``U+202E RIGHT-TO-LEFT OVERRIDE``."""
    # Surrogates and some controls have no name in the Unicode database.
    return f"U+{ord(ch):04X} {unicodedata.name(ch, 'unnamed')}"


def hidden_characters(text: str, *, allow: Collection[str] = frozenset()) -> str | None:
    """What is wrong with ``text`` as text shown to people, or None.

    Names the first hidden character (see the module docstring for the rule); ``allow``
    lists characters accepted anyway (``FREE_TEXT`` for free text).

    >>> hidden_characters("Ann\\u202egpj.exe")
    'contains an invisible or direction-changing character (U+202E RIGHT-TO-LEFT OVERRIDE)'
    >>> hidden_characters("\\u05e9\\u05dc\\u05d5\\u05dd\\u200f!", allow=FREE_TEXT) is None
    True
    >>> hidden_characters("\\u05e9\\u05dc\\u05d5\\u05dd\\u200f!")
    'contains an invisible or direction-changing character (U+200F RIGHT-TO-LEFT MARK)'
    """
    for ch in text:
        kind = _hidden(ch, allow)
        if kind is not None:
            return f"contains {kind} character ({describe(ch)})"
    return None


def neutralised(text: str, *, allow: Collection[str] = frozenset()) -> str:
    """``text`` with each hidden character replaced by its visible escape (``\\u202e``).

    For text kept as evidence rather than refused (a browser's report of what went wrong).

    >>> neutralised("HTTP 503 \\u202egpj.exe")
    'HTTP 503 \\\\u202egpj.exe'
    """
    return "".join(ch if _hidden(ch, allow) is None else _escape(ch) for ch in text)


def _escape(ch: str) -> str:
    return f"\\u{ord(ch):04x}" if ord(ch) <= 0xFFFF else f"\\U{ord(ch):08x}"
