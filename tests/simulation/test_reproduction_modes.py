"""The switches between PrefLab's choices and the reference code's, and --paper."""

from __future__ import annotations

import json

import numpy as np
import pytest

from preflab.algorithms.belief import TopChoiceBelief
from preflab.cli import main
from preflab.simulation import ExperimentConfig, run_user
from preflab.simulation.experiment import PAPER, paper_config
from preflab.simulation.metrics import expected_alignment, quality

TINY = {"dims": (3,), "users": 1, "iterations": 4, "particles": 300, "regret_points": 200}


def test_metric_definitions_differ_as_documented():
    omega = np.array([1.0, 0.0])
    # A belief split between two directions: the mean points at omega* but the
    # expected cosine counts each particle's own direction.
    particles = np.array([[1.0, 1.0], [1.0, -1.0]])
    assert expected_alignment(particles, np.array([0.5, 0.5]), omega) == pytest.approx(np.sqrt(0.5))
    q = np.array([[0.1, 0.0], [0.0, 2.0]])
    assert quality(q, omega, "cosine") == pytest.approx(0.5)
    assert quality(q, omega, "reward") == pytest.approx(0.05)
    with pytest.raises(ValueError, match="quality kind"):
        quality(q, omega, "gain")  # type: ignore[arg-type]


def test_the_config_picks_the_summarised_curves():
    config = ExperimentConfig(**TINY, algorithms=("cmaes-ig",))
    run = run_user(config, "cmaes-ig", 3, 0)
    paper = paper_config(**TINY, algorithms=("cmaes-ig",))
    assert config.curve(run, "alignment") is run.curves["alignment_expected_cosine"]
    assert paper.curve(run, "alignment") is run.curves["alignment_mean_cosine"]
    assert config.curve(run, "quality") is run.curves["quality_reward"]
    assert paper.curve(run, "quality") is run.curves["quality_cosine"]
    # With the prior's point the regret curve has T + 1 entries, without it T.
    assert len(config.curve(run, "regret")) == 5
    np.testing.assert_array_equal(paper.curve(run, "regret"), run.curves["regret"][1:])
    with pytest.raises(ValueError, match="unknown metric"):
        config.curve(run, "speed")


def test_paper_preset_runs_the_reference_belief_and_infogain_search(monkeypatch):
    config = paper_config(**TINY, algorithms=("infogain",))
    assert config.belief_update == "top-choice" and config.ess_threshold == 0.0
    assert config.generator_options["infogain"]["search"] == "reference"
    made = []
    original = TopChoiceBelief.__init__

    def spy(self, *args, **kwargs):
        made.append(kwargs)
        original(self, *args, **kwargs)

    monkeypatch.setattr(TopChoiceBelief, "__init__", spy)
    run_user(config, "infogain", 3, 0)
    assert made and made[0]["ess_threshold"] == 0.0


def test_bad_switch_values_are_refused_with_the_choices():
    with pytest.raises(ValueError, match="alignment must be one of expected-cosine, mean-cosine"):
        ExperimentConfig(alignment="cosine")  # type: ignore[arg-type]


def test_cli_paper_records_every_choice_and_single_switches_override(tmp_path):
    common = ["simulate", "--dims", "2", "--users", "2", "--iterations", "3",
              "--particles", "200", "--regret-points", "100", "--algorithms", "cmaes-ig",
              "--jobs", "1"]  # fmt: skip
    assert main([*common, "--paper", "--out", str(tmp_path / "p")]) == 0
    paper = json.loads((tmp_path / "p" / "config.json").read_text())
    for key, value in PAPER.items():
        assert paper[key] == value
    text = (tmp_path / "p" / "table1.md").read_text()
    assert "Preset **paper**" in text and "within 2 standard errors" in text
    assert main([*common, "--paper", "--alignment", "expected-cosine", "--out",
                 str(tmp_path / "q")]) == 0  # fmt: skip
    mixed = json.loads((tmp_path / "q" / "config.json").read_text())
    assert mixed["alignment"] == "expected-cosine" and mixed["belief_update"] == "top-choice"
    assert main([*common, "--out", str(tmp_path / "d")]) == 0
    default = json.loads((tmp_path / "d" / "config.json").read_text())
    assert default["preset"] == "preflab"
    assert (default["alignment"], default["quality"], default["regret_from_prior"]) == (
        "expected-cosine", "reward", True,
    )  # fmt: skip
    assert "orientation only" in (tmp_path / "d" / "table1.md").read_text()
