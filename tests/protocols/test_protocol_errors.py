"""The mistakes a researcher makes writing a protocol, each answered with the file, the
line and column, and the likely fix."""

from __future__ import annotations

from typing import Any

import pytest
from factories import Researcher, app_client, make_settings

GOOD = """name: my-study
title: My study
consent: {title: Consent, text: Please agree.}
instructions: {title: Instructions, text: Rank the clips.}
optimizer:
  k: 4
trials:
  min_iterations: 4
  max_iterations: 6
blocks:
  - name: handover
    title: Handovers
    domain: synthetic-d4
    algorithms: [cmaes-ig, cmaes]
    variants: [marker, cup]
questionnaire:
  scale:
    min: 1
    max: 7
    labels: {1: Strongly disagree, 7: Strongly agree}
  items:
    - id: q1
      construct: BA
      text: It adapted.
"""


@pytest.fixture(scope="module")
def researcher(tmp_path_factory: pytest.TempPathFactory):
    work = tmp_path_factory.mktemp("errors")
    with app_client(make_settings(f"sqlite:///{work / 'db.sqlite'}", work)) as client:
        yield Researcher(client)


def validate(researcher: Researcher, text: str) -> dict[str, Any]:
    r = researcher.post(
        "/api/v1/protocols/validate", json={"protocol": text, "source_name": "my-study.yaml"}
    )
    assert r.status_code == 200, r.text
    return dict(r.json())


def only_problem(result: dict[str, Any]) -> dict[str, Any]:
    assert not result["ok"] and result["source"] == "my-study.yaml"
    (problem,) = result["problems"]
    return dict(problem)


def test_the_good_protocol_validates_with_its_design(researcher: Researcher) -> None:
    result = validate(researcher, GOOD)
    assert result["ok"] and result["design"][0].startswith("condition orders: 4")
    assert result["protocols_dir"].endswith("study_protocols")


@pytest.mark.parametrize(
    ("old", "new", "field", "line", "column", "fragments"),
    [
        (  # a typo'd algorithm
            "[cmaes-ig, cmaes]", "[cmaes-ig, cmae]", "blocks.0.algorithms.1", 14, 28,
            ["unknown algorithm 'cmae'", "did you mean 'cmaes'?"],
        ),
        (  # an unknown domain
            "domain: synthetic-d4", "domain: synthetc-d4", "blocks.0.domain", 13, 13,
            ["unknown domain 'synthetc-d4'", "did you mean 'synthetic-d4'", "synthetic-d6"],
        ),
        (  # k too large
            "  k: 4", "  k: 12", "optimizer.k", 6, 6, ["must be at most 8, got 12"],
        ),
        (  # min above max
            "  min_iterations: 4", "  min_iterations: 9", "trials", 8, 3,
            ["min_iterations (9) exceeds max_iterations (6)"],
        ),
        (  # a missing construct
            "      construct: BA\n", "", "questionnaire.items.0.construct", 22, 7,
            ["required field 'construct' is missing"],
        ),
        (  # a key typo
            "      construct: BA", "      constuct: BA", "questionnaire.items.0.constuct", 23, 7,
            ["unknown field 'constuct'", "did you mean 'construct'?"],
        ),
        (  # labels as a list
            "labels: {1: Strongly disagree, 7: Strongly agree}",
            "labels: [Strongly disagree, Strongly agree]",
            "questionnaire.scale.labels", 20, 13,
            ["labels map scale values to their words", "{1: Strongly disagree"],
        ),
        (  # a misspelt counterbalancing method
            "trials:", "counterbalancing: {method: balanced_latin_squares}\ntrials:",
            "counterbalancing.method", 7, 28,
            ["'balanced_latin_squares' is not one of", "did you mean 'balanced_latin_square'?"],
        ),
    ],
    ids=["algorithm", "domain", "k", "min-max", "construct-missing", "key-typo",
         "labels-list", "method"],
)  # fmt: skip
def test_each_mistake_names_the_file_line_and_fix(
    researcher: Researcher,
    old: str,
    new: str,
    field: str,
    line: int,
    column: int,
    fragments: list[str],
) -> None:
    assert old in GOOD
    problem = only_problem(validate(researcher, GOOD.replace(old, new, 1)))
    assert (problem["field"], problem["line"], problem["column"]) == (field, line, column)
    for fragment in fragments:
        assert fragment in problem["message"], problem["message"]
    for internal in ("instance of", "Input should be", "Value error", "pydantic"):
        assert internal not in problem["message"]


def test_bad_indentation_is_a_sentence_at_its_line(researcher: Researcher) -> None:
    broken = GOOD.replace("    title: Handovers\n", "    title: Handovers\n   domain: x\n", 1)
    problem = only_problem(validate(researcher, broken))
    assert problem["line"] == 13 and problem["column"] is not None
    assert problem["message"].startswith("not valid YAML: ")
    assert "indentation" in problem["message"]
    tabbed = GOOD.replace("  k: 4", "\tk: 4", 1)
    assert "indent with spaces only" in only_problem(validate(researcher, tabbed))["message"]


def test_a_list_of_the_same_mistake_is_said_once(researcher: Researcher) -> None:
    broken = GOOD.replace(
        "labels: {1: Strongly disagree, 7: Strongly agree}",
        "labels: [{value: one}, {value: two}, {value: three}]",
        1,
    )
    result = validate(researcher, broken)
    messages = [p["message"] for p in result["problems"]]
    assert messages == [
        "must be a whole number, got 'one' (also questionnaire.scale.labels.1.value, "
        "questionnaire.scale.labels.2.value)",
        "required field 'label' is missing (also questionnaire.scale.labels.1.label, "
        "questionnaire.scale.labels.2.label)",
    ]


def test_the_command_line_names_the_file_it_was_given(tmp_path: Any) -> None:
    import os
    import subprocess
    import sys

    path = tmp_path / "draft-protocol.yaml"
    path.write_text(GOOD.replace("[cmaes-ig, cmaes]", "[cmaes-ig, cmae]"))
    env = {**os.environ, "PREFLAB_DATABASE_URL": f"sqlite:///{tmp_path / 'db.sqlite'}"}
    done = subprocess.run(
        [sys.executable, "-m", "preflab.cli", "study", "validate", str(path)],
        capture_output=True, text=True, env=env, cwd=tmp_path, timeout=120,
    )  # fmt: skip
    assert done.returncode == 1
    assert "draft-protocol.yaml: 1 problem" in done.stderr
    assert "line 14, column 28: blocks.0.algorithms.1: unknown algorithm 'cmae'" in done.stderr
    good = tmp_path / "good.yaml"
    good.write_text(GOOD)
    ok = subprocess.run(
        [sys.executable, "-m", "preflab.cli", "study", "validate", str(good)],
        capture_output=True, text=True, env=env, cwd=tmp_path, timeout=120,
    )  # fmt: skip
    assert ok.returncode == 0 and "good.yaml: valid" in ok.stdout
    assert "condition orders: 4" in ok.stdout
    create = [sys.executable, "-m", "preflab.cli", "study", "create", str(good), "--name", "Mine"]
    first = subprocess.run(create, capture_output=True, text=True, env=env, cwd=tmp_path)
    assert first.returncode == 0, first.stderr
    second = subprocess.run(create, capture_output=True, text=True, env=env, cwd=tmp_path)
    assert second.returncode == 2 and "--allow-duplicate-name" in second.stderr
    third = subprocess.run(
        [*create, "--allow-duplicate-name"], capture_output=True, text=True, env=env, cwd=tmp_path
    )
    assert third.returncode == 0, third.stderr


def test_a_second_study_with_the_same_name_needs_confirming(researcher: Researcher) -> None:
    ask = {"protocol": GOOD, "name": "Twice", "refuse_duplicate_name": True}
    assert researcher.post("/api/v1/studies", json=ask).status_code == 201
    again = researcher.post("/api/v1/studies", json=ask)
    assert again.status_code == 409 and "already called 'Twice'" in again.json()["detail"]
    # Scripts (pilots, integrations) may give several studies one name.
    plain = researcher.post("/api/v1/studies", json={"protocol": GOOD, "name": "Twice"})
    assert plain.status_code == 201
