"""The study protocols' belief: 2,000 particles, resampled and moved, at the study's sizes.

The shipped protocols set ``n_particles: 2000, ess_threshold: 0.5, mh_steps: 3``
(resample and move the particles when the effective sample size halves)
instead of the paper's study code's 10,000 particles under plain importance
weighting, whose weights concentrate on a few dozen particles. This checks the
claim their comment makes at the study's size (10 rankings of CMA-ES-IG
queries on a 1500-item domain, d = 4 and 6): the posterior mean is as well
aligned with the user's true weights as under 10,000 importance weights, and
the weights stay spread over far more particles. The full comparison (100
users, 30 rankings, every algorithm) is ``benchmarks/belief_compare.py``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from preflab.algorithms import ParticleBelief, make_generator, project_to_dataset
from preflab.domains import synthetic_domain
from preflab.protocols import load_protocol_file
from preflab.protocols.schema import Optimizer

USERS = 8
RANKINGS = 10
SHIPPED = {"n_particles": 2000, "ess_threshold": 0.5, "mh_steps": 3}
PAPER = {"n_particles": 10_000, "ess_threshold": 0.0}


def _alignment_and_ess(dim: int, belief_settings: dict[str, float]) -> tuple[float, float]:
    features = synthetic_domain(dim).features
    alignments, ess = [], []
    for user in range(USERS):
        rng = np.random.default_rng(user)
        omega = rng.standard_normal(dim)
        omega /= np.linalg.norm(omega)
        belief = ParticleBelief(dim=dim, rationality=10.0, seed=user, **belief_settings)
        generator = make_generator("cmaes-ig", dim=dim, k=3, seed=user)
        for _ in range(RANKINGS):
            shown = features[project_to_dataset(generator.ask(belief), features)]
            ranking = [int(i) for i in np.argsort(-(shown @ omega))]  # noise-free user
            generator.tell(shown, ranking)
            belief.update(shown, ranking)
        mean = belief.mean()
        alignments.append(float(mean @ omega / np.linalg.norm(mean)))
        ess.append(belief.ess() / belief.n_particles)
    return float(np.mean(alignments)), float(np.median(ess))


@pytest.mark.parametrize("dim", [4, 6])
def test_the_shipped_belief_estimates_as_well_as_ten_thousand_importance_weights(dim: int) -> None:
    paper_alignment, paper_ess = _alignment_and_ess(dim, PAPER)
    shipped_alignment, shipped_ess = _alignment_and_ess(dim, SHIPPED)
    assert paper_alignment > 0.9
    assert shipped_alignment > paper_alignment - 0.02
    # What the moves buy: the weights are spread over a far larger share of the particles.
    assert shipped_ess > 10 * paper_ess


def test_the_shipped_study_protocols_use_it() -> None:
    folder = Path(__file__).resolve().parents[2] / "study_protocols"
    for name in (
        "dennler2025-handover-gesture.yaml",
        "dennler2025-handover-gesture-synthetic.yaml",
        "dennler2025-online.yaml",
        "quick-pilot.yaml",
        "rq2-online.yaml",
    ):
        optimizer: Optimizer = load_protocol_file(folder / name).protocol.optimizer
        settings = {key: getattr(optimizer, key) for key in SHIPPED}
        assert settings == SHIPPED, name
