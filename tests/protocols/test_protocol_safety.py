"""Protocols from untrusted text: no alias expansion, bounded errors, finite numbers, a dry run.

A protocol can be pasted into the dashboard, so its text is input like any
other: it must not be able to make the server spend seconds or hundreds of
megabytes before it is refused, its numbers must be ones the optimizer can run
with, and a study is accepted only once one simulated trial of each of its
block's algorithms has run.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import pytest
from factories import Researcher, app_client, make_settings, protocol_yaml, start_participant

from preflab.algorithms.base import QueryGenerator
from preflab.algorithms.options import Option
from preflab.algorithms.registry import GENERATORS
from preflab.errors import NotFound, ProtocolError
from preflab.protocols import load_protocol_file, parse_protocol, resolve_protocol

PROTOCOLS = Path(__file__).resolve().parents[2] / "study_protocols"
BASE = protocol_yaml()


def alias_bomb(depth: int) -> str:
    """The test protocol whose ``title`` is ``depth`` levels of lists of 9 aliases."""
    lines = ["x0: &a0 [lol, lol, lol, lol, lol, lol, lol, lol, lol]"]
    for level in range(1, depth + 1):
        lines.append(f"x{level}: &a{level} [{', '.join([f'*a{level - 1}'] * 9)}]")
    return "\n".join(lines) + "\n" + BASE.replace("title: Test protocol", f"title: *a{depth}")


def test_aliases_are_refused_before_anything_expands_them() -> None:
    text = alias_bomb(6)
    with pytest.raises(ProtocolError) as info:
        parse_protocol(text, source="bomb.yaml")
    message = info.value.message
    assert "alias" in message and "anchor" in message, message
    assert len(message) < 1000
    (problem,) = info.value.problems
    assert problem["line"] == 1  # the first anchor


def test_an_anchor_alone_is_refused_with_its_line() -> None:
    text = BASE.replace("title: Test protocol", "title: &t Test protocol")
    with pytest.raises(ProtocolError) as info:
        parse_protocol(text, source="anchor.yaml")
    (problem,) = info.value.problems
    assert "anchor" in problem["message"]
    assert problem["line"] == 1 + text.splitlines().index("title: &t Test protocol")


def test_deep_nesting_is_a_protocol_error_not_a_crash() -> None:
    text = BASE.replace("title: Test protocol", "title: " + "[" * 20000 + "]" * 20000)
    with pytest.raises(ProtocolError) as info:
        parse_protocol(text, source="deep.yaml")
    assert "nested" in info.value.message


def test_error_messages_show_bounded_values() -> None:
    huge = "[" + ", ".join(f"item{i}" for i in range(20000)) + "]"
    text = BASE.replace("title: Test protocol", f"title: {huge}")
    with pytest.raises(ProtocolError) as info:
        parse_protocol(text, source="long.yaml")
    assert len(info.value.message) < 1000, len(info.value.message)
    assert info.value.problems[0]["field"] == "title"


@pytest.mark.parametrize(
    ("old", "new", "field"),
    [
        ("rationality: 10.0", "rationality: .inf", "optimizer.rationality"),
        ("rationality: 10.0", "rationality: .nan", "optimizer.rationality"),
        ("rationality: 10.0", "rationality: 1e9", "optimizer.rationality"),
        ("rationality: 10.0", "rationality: 10.0, sigma: .inf", "optimizer.sigma"),
        ("rationality: 10.0", "rationality: 10.0, bounds: [-.inf, .inf]", "optimizer.bounds.0"),
        ("rationality: 10.0", "rationality: 10.0, bounds: [-1, 1e12]", "optimizer.bounds.1"),
        ("rationality: 10.0", "rationality: 10.0, n_samples: 2000000", "optimizer.n_samples"),
        ("n_particles: 2000", "n_particles: 100000000", "optimizer.n_particles"),
        ("name: test-protocol", "name: test-protocol\nseed: 12345678901234567890123", "seed"),
        ("name: test-protocol", f"name: test-protocol\nseed: {2**63}", "seed"),
        ("max_iterations: 3", "max_iterations: 1000000", "trials.max_iterations"),
        ("scale: {min: 0, max: 8", "scale: {min: -100000000000000000000000, max: 8", "min"),
    ],
)
def test_numbers_must_be_finite_and_within_their_documented_range(
    old: str, new: str, field: str
) -> None:
    assert old in BASE
    with pytest.raises(ProtocolError) as info:
        parse_protocol(BASE.replace(old, new), source="numbers.yaml")
    fields = [p["field"] for p in info.value.problems]
    assert any(f.endswith(field) for f in fields), (fields, info.value.message)


def test_the_largest_seed_allowed_is_stored(tmp_path: Path) -> None:
    settings = make_settings(f"sqlite:///{tmp_path / 'p.db'}", tmp_path)
    with app_client(settings) as client:
        researcher = Researcher(client)
        study = researcher.create_study(BASE.replace("name: test-protocol", "name: s\nseed: 0"))
        assert study["seed"] == 0
        text = BASE.replace("name: test-protocol", f"name: s\nseed: {2**63 - 1}")
        study = researcher.create_study(text)
        assert study["seed"] == 2**63 - 1
        (p,) = researcher.add_participants(study["id"], count=1)
        assert p["condition_key"]


def test_errors_name_files_without_server_paths(tmp_path: Path) -> None:
    path = tmp_path / "broken.yaml"
    path.write_text(BASE.replace("k: 3", "k: 1"))
    with pytest.raises(ProtocolError) as info:
        load_protocol_file(path)
    assert str(tmp_path) not in info.value.message and info.value.source == "broken.yaml"
    assert info.value.message.startswith("broken.yaml: invalid protocol")
    with pytest.raises(NotFound) as missing:
        resolve_protocol("missing", protocols_dir=tmp_path)
    assert str(tmp_path) not in missing.value.message and "broken.yaml" in missing.value.message


def test_the_protocol_list_shows_no_server_paths(tmp_path: Path) -> None:
    folder = tmp_path / "protocols"
    folder.mkdir()
    (folder / "broken.yaml").write_text(BASE.replace("k: 3", "k: 1"))
    settings = make_settings(f"sqlite:///{tmp_path / 'p.db'}", tmp_path, protocols_dir=folder)
    with app_client(settings) as client:
        listed = Researcher(client).get("/api/v1/protocols").json()
    (entry,) = listed
    assert entry["error"] and str(tmp_path) not in entry["error"]


# -------------------------------------------------------------- over the API


@pytest.fixture
def researcher(tmp_path: Path) -> Iterator[Researcher]:
    with app_client(make_settings(f"sqlite:///{tmp_path / 'api.db'}", tmp_path)) as client:
        yield Researcher(client)


@pytest.mark.parametrize(
    ("old", "new"),
    [
        ("rationality: 10.0", "rationality: .inf"),
        ("rationality: 10.0", "rationality: 10.0, sigma: .inf"),
        ("rationality: 10.0", "rationality: 10.0, bounds: [-.inf, .inf]"),
        ("name: test-protocol", "name: test-protocol\nseed: 12345678901234567890123"),
    ],
)
def test_unrunnable_numbers_are_refused_at_creation_not_at_the_first_trial(
    researcher: Researcher, old: str, new: str
) -> None:
    r = researcher.post("/api/v1/studies", json={"protocol": BASE.replace(old, new)})
    assert r.status_code == 422, r.text
    assert r.json()["code"] == "invalid_protocol"
    assert researcher.get("/api/v1/studies").json() == []


def test_a_pasted_alias_bomb_is_refused_quickly_over_the_api(researcher: Researcher) -> None:
    r = researcher.post("/api/v1/studies", json={"protocol": alias_bomb(8)})
    assert r.status_code == 422 and "alias" in r.json()["detail"]
    assert len(r.text) < 2000


class _BrokenGenerator(QueryGenerator):
    """A generator whose queries are not finite: what the dry run must catch."""

    name = "broken-for-test"
    options: ClassVar[tuple[Option, ...]] = ()

    def ask(self, belief: Any = None) -> np.ndarray:
        return np.full((self.k, self.dim), np.nan)


@pytest.fixture
def broken_generator() -> Iterator[str]:
    GENERATORS[_BrokenGenerator.name] = _BrokenGenerator
    try:
        yield _BrokenGenerator.name
    finally:
        GENERATORS.pop(_BrokenGenerator.name, None)


def test_a_study_is_accepted_only_after_a_dry_run_of_each_algorithm(
    researcher: Researcher, broken_generator: str
) -> None:
    text = BASE.replace("[cmaes-ig, cmaes]", f"[cmaes-ig, {broken_generator}]")
    r = researcher.post("/api/v1/studies", json={"protocol": text})
    assert r.status_code == 422, r.text
    body = r.json()
    assert body["code"] == "invalid_protocol" and "dry run" in body["detail"]
    assert broken_generator in body["detail"] and "b1" in body["detail"]
    assert researcher.get("/api/v1/studies").json() == []


SURVEY = """survey:
  items:
    - {id: lang, kind: single, text: Your language, options: [English, "Fran\\u00e7ais"]}
"""


@pytest.mark.parametrize(
    ("old", "new", "field", "character"),
    [
        ("title: Test protocol", 'title: "Test \\u202eprotocol"', "title", "U+202E RIGHT-TO-LEFT"),
        ("text: Please agree.", 'text: "Please\\u2066 agree."', "consent.text", "U+2066"),
        ("text: It adapted.", 'text: "It\\u200b adapted."', "questionnaire.items.0.text", "U+200B"),
        ("message: Done.", 'message: "Done.\\u202a"', "completion.message", "U+202A"),
        ("code: TEST-CODE", 'code: "TEST\\u00adCODE"', "completion.code", "U+00AD SOFT HYPHEN"),
        (
            "{0: disagree",
            '{0: "dis\\u2060agree"',
            "questionnaire.scale.labels.0.label",
            "U+2060 WORD JOINER",
        ),
        ("Fran\\u00e7ais", "Fran\\u00e7ais\\u202d", "survey.items.0.options", "U+202D"),
        ("title: Block b1", 'title: "Block\\x07 b1"', "blocks.0.title", "U+0007"),
    ],
)
def test_protocol_texts_refuse_invisible_and_direction_changing_characters(
    old: str, new: str, field: str, character: str
) -> None:
    text = BASE + SURVEY
    assert old in text
    with pytest.raises(ProtocolError) as info:
        parse_protocol(text.replace(old, new), source="hidden.yaml")
    (problem,) = info.value.problems
    assert problem["field"] == field, info.value.message
    assert character in problem["message"] and problem["line"], problem


def test_protocol_texts_keep_line_breaks_and_the_marks_of_right_to_left_writing() -> None:
    # Hebrew with a right-to-left mark, Persian with a zero-width non-joiner, Arabic with
    # an Arabic letter mark, an emoji sequence with a zero-width joiner, left-to-right
    # marks around a Latin name, and a paragraph of several lines.
    texts = [
        "\u05e9\u05dc\u05d5\u05dd\u200f!",
        "\u0645\u06cc\u200c\u062e\u0648\u0627\u0647\u0645",
        "\u061c\u0661\u0662",
        "\U0001f469\u200d\U0001f4bb",
        "\u200ePrefLab\u200e",
        "First line.\nSecond line.\tTabbed.",
    ]
    for value in texts:
        yaml_value = value.encode("unicode_escape").decode().replace('"', '\\"')
        text = BASE.replace("text: Please agree.", f'text: "{yaml_value}"')
        assert parse_protocol(text, source="rtl.yaml").consent.text == value


def test_a_protocol_text_with_a_direction_override_is_refused_over_the_api(
    researcher: Researcher,
) -> None:
    protocol = BASE.replace("title: Test protocol", 'title: "Test \\u202eprotocol"')
    r = researcher.post("/api/v1/studies", json={"protocol": protocol})
    assert r.status_code == 422 and r.json()["code"] == "invalid_protocol", r.text
    (problem,) = r.json()["problems"]
    assert problem["field"] == "title" and "U+202E RIGHT-TO-LEFT OVERRIDE" in problem["message"]
    assert researcher.get("/api/v1/studies").json() == []


def test_a_stored_protocol_from_before_the_text_rules_still_runs(researcher: Researcher) -> None:
    # A study created before these characters were refused keeps running: its protocol is
    # validated again by every server process, and must not stop its sessions.
    from sqlalchemy import update

    from preflab.db.models import Study

    study = researcher.create_study(BASE)
    ctx = researcher.client.app.state.context
    with ctx.db.write() as s:
        stored = dict(s.get(Study, study["id"]).protocol)
        s.execute(
            update(Study)
            .where(Study.id == study["id"])
            .values(protocol={**stored, "title": "Old \u202estudy"})
        )
    ctx._protocols.clear()
    ctx._studies.clear()
    (created,) = researcher.add_participants(study["id"], count=1)
    p = start_participant(researcher.client, created["token"])
    assert p.doc["study"]["title"] == "Old \u202estudy"
