"""Protocol files: the shipped ones encode the paper's study; bad ones are refused clearly."""

from __future__ import annotations

from pathlib import Path

import pytest

from preflab.errors import NotFound, ProtocolError
from preflab.protocols import load_protocol_file, parse_protocol, resolve_protocol

REPO = Path(__file__).resolve().parents[2]
PROTOCOLS = REPO / "study_protocols"

MINIMAL = """\
name: minimal
title: Minimal
consent: {title: C, text: Consent text.}
instructions: {title: I, text: Instruction text.}
blocks:
  - name: b
    title: B
    domain: synthetic-d4
    algorithms: [cmaes-ig, cmaes]
    variants: [x, y]
"""


@pytest.mark.parametrize(
    ("file", "domains"),
    [
        ("dennler2025-handover-gesture.yaml", ["jaco-handover", "blossom-gesture"]),
        ("dennler2025-handover-gesture-synthetic.yaml", ["synthetic-d4", "synthetic-d6"]),
        ("dennler2025-online.yaml", ["jaco-handover", "blossom-gesture"]),
    ],
)
def test_dennler2025_protocol_is_the_papers_study(file: str, domains: list[str]) -> None:
    p = load_protocol_file(PROTOCOLS / file).protocol
    assert [b.name for b in p.blocks] == ["physical", "social"]
    assert [b.domain for b in p.blocks] == domains
    for block, variants in zip(
        p.blocks, (["marker", "cup", "spoon"], ["happy", "sad", "angry"]), strict=True
    ):
        assert block.algorithms == ["cmaes-ig", "cmaes", "infogain"]
        assert [v.name for v in block.variants] == variants
        assert all(v.prompt for v in block.variants)
    assert (p.optimizer.k, p.optimizer.n_particles, p.optimizer.rationality) == (3, 2000, 10.0)
    assert (p.optimizer.ess_threshold, p.optimizer.mh_steps) == (0.5, 3)
    assert (p.trials.min_iterations, p.trials.max_iterations) == (6, 10)
    assert p.counterbalancing.method == "balanced_latin_square"
    q = p.questionnaire
    assert q is not None and (q.scale.min, q.scale.max) == (0, 8)
    constructs = [item.construct_name for item in q.items if item.attention_check is None]
    assert constructs.count("BA") == 4 and constructs.count("EOU") == 4
    texts = {item.text for item in q.items}
    assert "I find the robot easy to teach." in texts
    assert "The robot's behavior has changed over time because of my interaction with it." in texts
    assert p.block_ranking.enabled
    assert p.n_trials == 6


def test_the_online_protocol_is_ready_for_prolific() -> None:
    p = load_protocol_file(PROTOCOLS / "dennler2025-online.yaml").protocol
    assert p.entry.external_id == "PROLIFIC_PID" and p.entry.require_external_id
    assert (
        p.device_check is not None and p.comprehension is not None and p.viewing.require_full_view
    )
    assert [i.attention_check for i in p.questionnaire.items if i.attention_check] == [2]
    assert p.survey is not None and [i.id for i in p.survey.items][:3] == [
        "age",
        "gender",
        "ethnicity",
    ]
    for outcome in ("declined", "screened_out", "no_places"):
        page = getattr(p.outcomes, outcome)
        assert page.code and "prolific.com" in (page.redirect_url or "")
    assert p.completion.redirect_url and "{code}" in p.completion.redirect_url


def test_the_robot_demo_is_two_short_trials_with_clips() -> None:
    p = load_protocol_file(PROTOCOLS / "robot-demo.yaml").protocol
    assert [(b.domain, [v.name for v in b.variants]) for b in p.blocks] == [
        ("jaco-handover", ["cup"]),
        ("blossom-gesture", ["happy"]),
    ]
    assert p.n_trials == 2
    assert (p.trials.min_iterations, p.trials.max_iterations) == (2, 3)


def test_the_rq2_online_protocol_runs_the_four_rq2_domains() -> None:
    p = load_protocol_file(PROTOCOLS / "rq2-online.yaml").protocol
    assert [b.domain for b in p.blocks] == ["lunar-lander", "driving", "robot-face", "robot-voice"]
    assert all(b.algorithms == ["cmaes-ig", "cmaes", "infogain"] for b in p.blocks)
    assert p.n_trials == 12 and p.device_check is not None and p.device_check.test_clip


def test_quick_pilot_protocol() -> None:
    p = load_protocol_file(PROTOCOLS / "quick-pilot.yaml").protocol
    assert len(p.blocks) == 1 and p.blocks[0].n_trials == 2
    assert p.blocks[0].domain == "synthetic-d6"
    assert (p.trials.min_iterations, p.trials.max_iterations) == (2, 3)


def test_a_minimal_protocol_takes_the_papers_defaults() -> None:
    p = parse_protocol(MINIMAL, source="minimal")
    assert (p.optimizer.k, p.optimizer.n_particles, p.optimizer.sigma) == (3, 10_000, 0.5)
    assert (p.optimizer.n_samples, p.optimizer.bounds) == (200, (-1.0, 1.0))
    assert (p.trials.min_iterations, p.trials.max_iterations) == (6, 10)
    assert p.questionnaire is None and p.completion.redirect_url is None
    # The analysis defaults: the paper's tests, Holm-corrected, real completers only.
    assert (p.analysis.alpha, p.analysis.correction, p.analysis.zero_method) == (
        0.05,
        "holm",
        "wilcox",
    )
    assert p.analysis.exclude.simulated and p.analysis.exclude.incomplete
    assert p.analysis.exclude.flags == []


def test_items_can_be_reverse_keyed_and_analysis_settings_changed() -> None:
    text = MINIMAL + (
        "questionnaire:\n"
        "  scale: {min: 1, max: 7}\n"
        "  items:\n"
        "    - {id: e1, construct: EOU, text: Easy.}\n"
        "    - {id: e2, construct: EOU, text: Tiring., reverse: true}\n"
        "analysis: {correction: none, exclude: {simulated: false, flags: [fast_rankings]}}\n"
    )
    p = parse_protocol(text, source="reverse")
    assert p.questionnaire is not None
    assert [item.reverse for item in p.questionnaire.items] == [False, True]
    assert p.analysis.correction == "none" and not p.analysis.exclude.simulated
    assert p.analysis.exclude.incomplete and p.analysis.exclude.flags == ["fast_rankings"]
    with pytest.raises(ProtocolError, match="correction"):
        parse_protocol(MINIMAL + "analysis: {correction: tukey}\n", source="bad")


@pytest.mark.parametrize(
    ("edit", "field", "fragment"),
    [
        (
            ("algorithms: [cmaes-ig, cmaes]", "algorithms: [cmaes-ig, cmaes-xl]"),
            "blocks.0.algorithms.1",
            "'cmaes-ig', 'cmaes', 'infogain' or 'random'",
        ),
        (
            ("algorithms: [cmaes-ig, cmaes]", "algorithms: [cmaes, cmaes]"),
            "blocks.0",
            "once per block",
        ),
        (("variants: [x, y]", "variants: [x]"), "blocks.0", "as many variants as algorithms"),
        (("variants: [x, y]", "variants: [x, x]"), "blocks.0", "distinct"),
        (("title: Minimal", "title: Minimal\ncolour: blue"), "colour", "unknown field"),
        (("consent: {title: C, text: Consent text.}\n", ""), "consent", "required field"),
        (("name: minimal", "name: Has Spaces"), "name", "is not a valid name"),
        (
            ("name: minimal", "name: minimal\ntrials: {min_iterations: 4, max_iterations: 2}"),
            "trials",
            "exceeds max_iterations",
        ),
        (
            ("name: minimal", "name: minimal\noptimizer: {k: 1}"),
            "optimizer.k",
            "must be at least 2, got 1",
        ),
        (
            ("name: minimal", "name: minimal\noptimizer: {bounds: [1, -1]}"),
            "optimizer",
            "must be below",
        ),
        (
            ("name: minimal", "name: minimal\ncompletion: {redirect_url: ftp://x}"),
            "completion.redirect_url",
            "https://",
        ),
        (
            (
                "name: minimal",
                "name: minimal\nquestionnaire: {scale: {min: 0, max: 8, labels: "
                "{0: no}}, items: [{id: a, construct: A, text: t}]}",
            ),
            "questionnaire.scale.labels.0.label",
            "must be text",
        ),
        (
            (
                "name: minimal",
                "name: minimal\nquestionnaire: {scale: {min: 1, max: 7, labels: "
                "{9: high}}, items: [{id: a, construct: A, text: t}]}",
            ),
            "questionnaire.scale",
            "outside 1..7",
        ),
        (
            (
                "name: minimal",
                "name: minimal\nquestionnaire: {scale: {min: 1, max: 7}, items: "
                "[{id: a, construct: A, text: t}, {id: a, construct: B, text: u}]}",
            ),
            "questionnaire",
            "duplicate item ids",
        ),
    ],
)
def test_invalid_protocols_name_the_field(tmp_path: Path, edit, field, fragment) -> None:
    old, new = edit
    assert old in MINIMAL
    path = tmp_path / "broken.yaml"
    path.write_text(MINIMAL.replace(old, new))
    with pytest.raises(ProtocolError) as info:
        load_protocol_file(path)
    message = info.value.message
    assert message.startswith(f"{path.name}: invalid protocol")
    assert any(pr["field"] == field for pr in info.value.problems), info.value.problems
    assert fragment in message, message


def test_problems_carry_their_line_in_the_file(tmp_path: Path) -> None:
    text = MINIMAL.replace("algorithms: [cmaes-ig, cmaes]", "algorithms: [cmaes-ig, nope]")
    with pytest.raises(ProtocolError) as info:
        parse_protocol(text, source="x.yaml")
    (problem,) = info.value.problems
    assert problem["line"] == 1 + text.splitlines().index("    algorithms: [cmaes-ig, nope]")
    assert f"line {problem['line']}, column {problem['column']}: " in info.value.message


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        ("name: [unclosed", "not valid YAML"),
        ("- just\n- a list\n", "mapping of protocol fields"),
        ("", "mapping of protocol fields"),
        ("a: 1\n  b: 2\n", "not valid YAML"),
    ],
)
def test_unparseable_files(text: str, fragment: str) -> None:
    with pytest.raises(ProtocolError) as info:
        parse_protocol(text, source="bad.yaml")
    assert info.value.message.startswith("bad.yaml: ") and fragment in info.value.message


def test_resolve_by_name_or_text_and_never_outside_the_folder(tmp_path: Path) -> None:
    assert resolve_protocol("quick-pilot", protocols_dir=PROTOCOLS).source == "quick-pilot.yaml"
    assert resolve_protocol("quick-pilot.yaml", protocols_dir=PROTOCOLS).protocol.name == (
        "quick-pilot"
    )
    inline = resolve_protocol(MINIMAL, protocols_dir=PROTOCOLS)
    assert inline.source == "<inline>" and inline.text == MINIMAL
    (tmp_path / "secret.yaml").write_text(MINIMAL)
    for spec in ["../secret", "../secret.yaml", "/etc/passwd", ".hidden", "missing"]:
        with pytest.raises((NotFound, ProtocolError)):
            resolve_protocol(spec, protocols_dir=PROTOCOLS)


def test_the_protocol_reference_is_generated_from_the_schema() -> None:
    """docs/protocol-reference.md is what the schema gives now (regenerate it with
    `preflab study reference --out docs/protocol-reference.md`)."""
    from preflab.protocols.reference import reference_markdown

    committed = (PROTOCOLS.parent / "docs" / "protocol-reference.md").read_text()
    assert committed == reference_markdown(PROTOCOLS), (
        "docs/protocol-reference.md is out of date: run "
        "`preflab study reference --out docs/protocol-reference.md`"
    )
    for key in (
        "`optimizer.k`",
        "`blocks[].pairing`",
        "`entry.external_id`",
        "`survey.items[].kind`",
    ):
        assert key in committed
