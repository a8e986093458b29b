"""Robust scaling into the unit ball: what it keeps, what it clips, and the earlier rule."""

from __future__ import annotations

import numpy as np
import pytest

from preflab_robots.representation import ball_figures, scale_into_ball


def heavy_tailed(n: int = 2000, d: int = 4, seed: int = 0) -> np.ndarray:
    # Student-t codes: a few far outliers, as autoencoder latents often have.
    return np.random.default_rng(seed).standard_t(df=2, size=(n, d)) + 5.0


def test_p99_clip_keeps_99_percent_exact_and_moves_the_rest_onto_the_sphere() -> None:
    codes = heavy_tailed()
    features, info = scale_into_ball(codes, scaling="p99-clip")
    norms = np.linalg.norm(features, axis=1)
    assert np.all(norms <= 1 + 1e-12)
    center = np.median(codes, axis=0)
    radius = np.percentile(np.linalg.norm(codes - center, axis=1), 99)
    raw = (codes - center) / radius
    inside = np.linalg.norm(raw, axis=1) <= 1
    assert inside.mean() == pytest.approx(0.99, abs=0.001)
    assert np.array_equal(features[inside], raw[inside])  # untouched geometry
    # Clipped items keep their direction and land exactly on the sphere.
    clipped = ~inside
    assert info["n_clipped"] == clipped.sum() == 20
    assert np.allclose(norms[clipped], 1.0)
    cosines = np.sum(features[clipped] * raw[clipped], axis=1) / np.linalg.norm(
        raw[clipped], axis=1
    )
    assert np.allclose(cosines, 1.0)
    assert info["largest_norm_before_clipping"] > 1.5
    assert info["method"] == "p99-clip" and info["percentile"] == 99.0


def test_max_scaling_is_the_earlier_rule_and_leaves_the_ball_emptier() -> None:
    codes = heavy_tailed()
    features, info = scale_into_ball(codes, scaling="max")
    norms = np.linalg.norm(features, axis=1)
    assert norms.max() == pytest.approx(1.0)
    assert np.allclose(features.mean(axis=0), 0.0, atol=1e-12)
    assert info["n_clipped"] == 0
    _, robust_info = scale_into_ball(codes, scaling="p99-clip")
    # One far outlier shrinks everything under max scaling.
    assert info["median_norm"] < robust_info["median_norm"] / 5
    assert info["share_in_outer_5pct"] < robust_info["share_in_outer_5pct"]


def test_ball_figures_count_the_outer_shell() -> None:
    features = np.array([[0.0, 0.0], [0.5, 0.0], [0.96, 0.0], [0.0, -1.0]])
    figures = ball_figures(features)
    assert figures["median_norm"] == pytest.approx(0.73)
    assert figures["share_in_outer_5pct"] == 0.5
    assert figures["max_norm"] == 1.0


def test_scaling_refuses_bad_codes() -> None:
    with pytest.raises(ValueError, match="scaling must be one of"):
        scale_into_ball(np.eye(3), scaling="minmax")
    with pytest.raises(ValueError, match="no variety"):
        scale_into_ball(np.ones((10, 4)))
    with pytest.raises(ValueError, match="NaN"):
        scale_into_ball(np.array([[0.0, np.nan], [1.0, 2.0]]))
    with pytest.raises(ValueError, match="shape"):
        scale_into_ball(np.zeros(5))
