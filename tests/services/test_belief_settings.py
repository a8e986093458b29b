"""The study protocols' belief setting: plain importance weighting at the study's sizes.

The shipped protocols set ``ess_threshold: 0`` (never resample, as the paper's
study code did). This checks the claim their comment makes: at d = 4 and 6,
after 10 rankings of CMA-ES-IG queries on a 1500-item domain, the posterior
mean is as well aligned with the user's true weights as with the core's
resample-and-move default, although the weights concentrate on few particles.
"""

from __future__ import annotations

import numpy as np
import pytest

from preflab.algorithms import ParticleBelief, make_generator, project_to_dataset
from preflab.domains import synthetic_domain
from preflab.protocols import load_protocol_file
from preflab.protocols.schema import Optimizer

USERS = 8
RANKINGS = 10


def _alignment_and_ess(dim: int, ess_threshold: float) -> tuple[float, float]:
    features = synthetic_domain(dim).features
    alignments, ess = [], []
    for user in range(USERS):
        rng = np.random.default_rng(user)
        omega = rng.standard_normal(dim)
        omega /= np.linalg.norm(omega)
        belief = ParticleBelief(
            dim=dim, n_particles=10_000, rationality=10.0, seed=user, ess_threshold=ess_threshold
        )
        generator = make_generator("cmaes-ig", dim=dim, k=3, seed=user)
        for _ in range(RANKINGS):
            shown = features[project_to_dataset(generator.ask(belief), features)]
            ranking = [int(i) for i in np.argsort(-(shown @ omega))]  # noise-free user
            generator.tell(shown, ranking)
            belief.update(shown, ranking)
        mean = belief.mean()
        alignments.append(float(mean @ omega / np.linalg.norm(mean)))
        ess.append(belief.ess())
    return float(np.mean(alignments)), float(np.median(ess))


@pytest.mark.parametrize("dim", [4, 6])
def test_plain_importance_weighting_estimates_as_well_at_study_sizes(dim: int) -> None:
    plain_alignment, plain_ess = _alignment_and_ess(dim, 0.0)
    moved_alignment, moved_ess = _alignment_and_ess(dim, 0.5)
    assert plain_alignment > 0.9
    assert abs(plain_alignment - moved_alignment) < 0.02
    # The price: the weights sit on far fewer particles (but still dozens).
    assert 20 < plain_ess < moved_ess / 10


def test_the_shipped_study_protocols_use_it() -> None:
    from pathlib import Path

    folder = Path(__file__).resolve().parents[2] / "study_protocols"
    for name in (
        "dennler2025-handover-gesture.yaml",
        "dennler2025-handover-gesture-synthetic.yaml",
        "quick-pilot.yaml",
    ):
        optimizer: Optimizer = load_protocol_file(folder / name).protocol.optimizer
        assert optimizer.ess_threshold == 0.0, name
