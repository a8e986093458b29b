"""``preflab plan``: the response model keeps its promises, and power behaves like power."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
from factories import PROTOCOLS_DIR

from preflab.analysis import paper
from preflab.analysis.analyze import POOLED, RANK, Design, Options, analyse, collect_scores
from preflab.analysis.effects import EffectModel, expected_ranks, paper_effects, solve_utilities
from preflab.analysis.plan import run_plan, simulate_study
from preflab.analysis.stats import hedges_g_paired
from preflab.cli import main
from preflab.protocols import Protocol, load_protocol_file, parse_protocol

PAPER = load_protocol_file(PROTOCOLS_DIR / "dennler2025-handover-gesture-synthetic.yaml").protocol

TWO_SCALES = """\
name: plan-test
title: Plan test
consent: {title: Consent, text: Agree.}
instructions: {title: Instructions, text: Rank.}
blocks:
  - {name: one, title: One, domain: synthetic-d4, algorithms: [cmaes-ig, cmaes, infogain],
     variants: [a, b, c]}
  - {name: two, title: Two, domain: synthetic-d6, algorithms: [cmaes-ig, cmaes, infogain],
     variants: [d, e, f]}
questionnaire:
  scale: {min: 0, max: 8}
  items:
    - {id: q1, construct: S, text: One.}
    - {id: q2, construct: S, text: Two.}
    - {id: q3, construct: S, text: Three (reversed)., reverse: true}
    - {id: q4, construct: S, text: Four.}
completion: {message: Done.}
"""


def _model(
    means: dict[str, float],
    *,
    sd: float = 1.4,
    rho: float = 0.5,
    alpha: float = 0.9,
    ranks: dict[str, float] | None = None,
    rank_rho: float = 0.3,
) -> EffectModel:
    doc = {
        "scales": {"S": {"means": means, "sd": sd, "rho": rho, "alpha": alpha}},
        "block_rank": {"mean_ranks": ranks or {"cmaes-ig": 1.0, "cmaes": 1.0, "infogain": 1.0},
                       "rho": rank_rho},
    }  # fmt: skip
    return EffectModel.from_dict(doc, source="test")


def _big_study(protocol: Protocol, model: EffectModel, n: int, seed: int = 0):  # type: ignore[no-untyped-def]
    design = Design.of(protocol)
    data = simulate_study(protocol, design, model, n, np.random.default_rng(seed))
    return design, data


def test_the_response_model_has_the_moments_it_promises() -> None:
    protocol = parse_protocol(TWO_SCALES, source="plan-test")
    means = {"cmaes-ig": 5.0, "cmaes": 4.2, "infogain": 3.6}
    model = _model(means, sd=1.4, rho=0.5, alpha=0.9,
                   ranks={"cmaes-ig": 1.5, "cmaes": 0.9, "infogain": 0.6})  # fmt: skip
    design, data = _big_study(protocol, model, 3000)
    scores = collect_scores(data, design, {p.id for p in data.participants})
    one = {a: np.array(list(scores[("S", "one", a)].values())) for a in means}
    two = {a: np.array(list(scores[("S", "two", a)].values())) for a in means}
    for a, mu in means.items():
        # The person effect u (SD 1.4 sqrt(0.5)) is shared by all trials: SE of a mean 0.02.
        assert one[a].mean() == pytest.approx(mu, abs=0.08)
        # Rounding each item to the scale adds about 1/12 / k to the variance.
        assert one[a].std() == pytest.approx(math.sqrt(1.4**2 + 1 / 48), abs=0.06)
    # Two trials of one person correlate by rho (same or different algorithm, other block).
    assert np.corrcoef(one["cmaes-ig"], two["cmaes"])[0, 1] == pytest.approx(0.5, abs=0.05)
    analysis = analyse(data, Options(include_simulated=True))
    # Reverse-keyed answers are mirrored by the person and recoded by the analysis.
    assert analysis["scales"]["S"]["cronbach_alpha"] == pytest.approx(0.9, abs=0.02)
    answers = data.answers[next(iter(data.trials))]
    assert set(answers) == {"q1", "q2", "q3", "q4"}
    raw = np.array([[a["q1"], a["q3"]] for a in data.answers.values()])
    assert np.corrcoef(raw.T)[0, 1] < -0.5
    block = analysis["block_rank"]["per_block_means"]["one"]
    for a, target in {"cmaes-ig": 1.5, "cmaes": 0.9, "infogain": 0.6}.items():
        assert block[a] == pytest.approx(target, abs=0.04)


def test_rank_utilities_reproduce_the_mean_ranks() -> None:
    target = {"a": 1.48, "b": 0.89, "c": 0.63}
    nu = solve_utilities(target)
    assert nu["a"] == 0.0
    got = expected_ranks(np.array(list(nu.values())))
    assert got == pytest.approx([1.48, 0.89, 0.63], abs=1e-6)


def test_the_paper_preset_reproduces_the_papers_means_and_effect_sizes() -> None:
    model = paper_effects()
    assert model.source == "paper"
    assert {a: model.scales["BA"].means[a] for a in paper.MEANS["BA"]} == paper.MEANS["BA"]
    assert model.scales["BA"].alpha == 0.97 and model.scales["EOU"].alpha == 0.89
    design, data = _big_study(PAPER, model, 4000, seed=1)
    scores = collect_scores(data, design, {p.id for p in data.participants})
    for measure in ("BA", "EOU", RANK):
        pooled = {a: scores[(measure, POOLED, a)] for a in design.algorithms}
        for a, mu in paper.MEANS[measure].items():
            # Clipping at the scale's top pulls the scale means down a little.
            assert np.mean(list(pooled[a].values())) == pytest.approx(mu, abs=0.07), (measure, a)
        if measure == RANK:
            continue
        fitted = model.derivation[measure]["g_fitted"]
        for (a, b, _w, _p, g), g_fit in zip(paper.COMPARISONS[measure], fitted, strict=True):
            pids = sorted(pooled[a])
            ours = hedges_g_paired(
                np.array([pooled[a][p] for p in pids]), np.array([pooled[b][p] for p in pids])
            )
            # The simulated g is the model's least-squares fit to the paper's three g, which
            # cannot match all three: the paper's means and g do not share one SD (BA: a mean
            # difference of .21 with g = .04 beside .49 with g = .38).
            assert ours == pytest.approx(g_fit, abs=0.05), (measure, a, b)
            assert ours == pytest.approx(g, abs=0.12), (measure, a, b)


def test_no_effect_gives_false_positives_at_most_alpha_and_power_grows_with_n() -> None:
    protocol = parse_protocol(TWO_SCALES, source="plan-test")
    null = run_plan(protocol, _model({"cmaes-ig": 4.0, "cmaes": 4.0, "infogain": 4.0}),
                    sizes=[16], sims=300, seed=3)  # fmt: skip
    for row in null.rows:
        # Holm-corrected pairwise tests and Friedman: at most alpha plus 3 Monte Carlo SE.
        assert row["power"][16] <= 0.05 + 3 * math.sqrt(0.05 * 0.95 / 300), row
    effect = _model({"cmaes-ig": 5.0, "cmaes": 4.4, "infogain": 4.0},
                    ranks={"cmaes-ig": 1.4, "cmaes": 0.9, "infogain": 0.7})  # fmt: skip
    res = run_plan(protocol, effect, sizes=[8, 24], sims=120, seed=4)
    main_test = next(r for r in res.rows if (r["measure"], r["block"], r["a"], r["b"]) ==
                     ("S", POOLED, "cmaes-ig", "infogain"))  # fmt: skip
    assert main_test["power"][24] > main_test["power"][8] + 0.2
    assert main_test["power"][24] > 0.8


def test_the_result_does_not_depend_on_the_number_of_workers() -> None:
    protocol = parse_protocol(TWO_SCALES, source="plan-test")
    model = _model({"cmaes-ig": 5.0, "cmaes": 4.5, "infogain": 4.0})
    one = run_plan(protocol, model, sizes=[6, 10], sims=12, seed=9, jobs=1)
    two = run_plan(protocol, model, sizes=[6, 10], sims=12, seed=9, jobs=2)
    assert one.rows == two.rows


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda d: d["scales"].pop("S"), "no entry for the protocol's scale 'S'"),
        (lambda d: d["scales"]["S"].update(rho=0.95), "cannot exceed the reliability"),
        (lambda d: d["scales"]["S"]["means"].pop("cmaes"), "lacks algorithms ['cmaes']"),
        (lambda d: d["block_rank"]["mean_ranks"].update(cmaes=2.0), "sum to 3"),
        (lambda d: d["scales"]["S"].pop("sd"), "needs means (algorithm: mean), sd, rho and alpha"),
    ],
)
def test_effect_files_with_mistakes_are_refused_clearly(edit, message: str) -> None:  # type: ignore[no-untyped-def]
    doc = {
        "scales": {"S": {"means": {"cmaes-ig": 5, "cmaes": 4, "infogain": 4}, "sd": 1.0,
                         "rho": 0.5, "alpha": 0.9}},
        "block_rank": {"mean_ranks": {"cmaes-ig": 1.0, "cmaes": 1.0, "infogain": 1.0}, "rho": 0.2},
    }  # fmt: skip
    edit(doc)
    protocol = parse_protocol(TWO_SCALES, source="plan-test")
    with pytest.raises(ValueError, match=re.escape(message)):
        run_plan(protocol, EffectModel.from_dict(doc, source="f.yaml"), sizes=[6], sims=1)


def test_plan_command_writes_the_table_curve_and_effect_file(tmp_path: Path) -> None:
    out = tmp_path / "plan"
    args = ["plan", "quick-pilot", "--participants", "12,6", "--effect", "paper", "--sims", "10"]
    assert main([*args, "--out", str(out)]) == 0
    table = (out / "power.md").read_text()
    assert "| measure | block | comparison | n = 6 | n = 12 | n for 80% |" in table
    assert "| BA | pooled | CMA-ES-IG vs CMA-ES |" in table
    power = json.loads((out / "power.json").read_text())
    assert power["sizes"] == [6, 12] and power["sims"] == 10 and power["effect_source"] == "paper"
    assert (out / "power_curve.png").stat().st_size > 0 and (out / "power_curve.svg").exists()
    # The effect model written out is accepted back as a researcher's file.
    again = tmp_path / "again"
    args = ["plan", str(PROTOCOLS_DIR / "quick-pilot.yaml"), "--participants", "6", "--sims", "5"]
    assert main([*args, "--effect", str(out / "effect.yaml"), "--out", str(again)]) == 0
    assert f"Effect model: {out / 'effect.yaml'}." in (again / "power.md").read_text()
    reloaded = json.loads((again / "power.json").read_text())
    assert reloaded["effect_model"]["scales"] == power["effect_model"]["scales"]


def test_plan_refuses_bad_sizes(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    args = ["plan", "quick-pilot", "--effect", "paper", "--out", str(tmp_path)]
    assert main([*args, "--participants", "1,5"]) == 2
    assert "each size must be at least 2" in capsys.readouterr().err
    assert main([*args, "--participants", "5", "--effect", str(tmp_path / "none.yaml")]) == 2
    assert "does not exist" in capsys.readouterr().err
