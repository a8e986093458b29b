"""How export cells are written."""

from __future__ import annotations

from datetime import UTC, datetime, timedelta, timezone

import pytest

from preflab.services.export import TABLES, cell, neutralise


@pytest.mark.parametrize("text", ["=1+1", "+1", "-1", "@A1", "\tx", "\rx", "=HYPERLINK(x)"])
def test_formula_starts_are_neutralised(text: str) -> None:
    assert neutralise(text) == "'" + text
    assert cell(text) == "'" + text


@pytest.mark.parametrize("text", ["plain", "a=b", "1-2", "", "'quoted", " =1"])
def test_other_text_is_unchanged(text: str) -> None:
    assert cell(text) == text


def test_values_of_other_types() -> None:
    assert cell(None) == "" and cell(True) == "true" and cell(False) == "false"
    assert cell(-3) == -3 and cell(-0.25) == "-0.25" and cell(0.1) == "0.1"
    when = datetime(2025, 5, 4, 3, 2, 1, 987654, tzinfo=timezone(timedelta(hours=-5)))
    assert cell(when) == "2025-05-04T08:02:01.987Z"
    assert cell(datetime(2025, 1, 1, tzinfo=UTC)) == "2025-01-01T00:00:00.000Z"
    assert cell([-0.5, 1.0]) == "[-0.5,1.0]"
    assert cell({"a": 1}) == '{"a":1}'
    assert cell(["=x"]) == '["=x"]'  # a JSON cell starts with a bracket, never a formula


def test_every_table_explains_every_column() -> None:
    names = [t.name for t in TABLES]
    assert names == [
        "participants",
        "trials",
        "queries",
        "rankings",
        "plays",
        "favorites",
        "predicted_best",
        "client_events",
        "questionnaire",
        "block_rankings",
        "arrivals",
        "views",
        "device_checks",
        "comprehension",
        "survey",
        "quality_flags",
        "withdrawals",
    ]
    for table in TABLES:
        columns = table.column_names
        assert len(columns) == len(set(columns))
        assert all(c.meaning.strip() for c in table.columns)
