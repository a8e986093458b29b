"""Learned representation spaces of trajectory datasets.

The paper searches a low-dimensional latent space learned by an autoencoder
(4-D for the JACO, 6-D for Blossom). Here the autoencoder is scikit-learn's
:class:`~sklearn.neural_network.MLPRegressor` trained to reproduce its input
through a bottleneck layer of ``dim`` tanh units; the latent code of a
trajectory is that layer's activation. PCA is available as a linear
alternative. Inputs are the flattened trajectories with each joint
standardised over the whole dataset (so joints in radians and degrees, near
and far from their means, weigh alike).

Features are the latent codes scaled into the unit ball (the belief's prior
and the query generators live in that ball) by :func:`scale_into_ball`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

KINDS = ("autoencoder", "pca")

# How codes are put into the unit ball (see scale_into_ball).
SCALINGS = ("p99-clip", "max")
DEFAULT_SCALING = "p99-clip"
ROBUST_PERCENTILE = 99.0
OUTER_SHELL = 0.95  # "the outer 5 %" of the ball's radius, reported for every domain


@dataclass
class Representation:
    features: np.ndarray  # (n, dim), in the unit ball
    info: dict[str, Any]  # goes into the domain's metadata["representation"]


def scale_into_ball(
    codes: np.ndarray, *, scaling: str = DEFAULT_SCALING
) -> tuple[np.ndarray, dict[str, Any]]:
    """Centre ``codes`` (n, d) and scale them into the unit ball; returns features and a report.

    ``"p99-clip"`` (the default) centres on the per-dimension median and divides
    by the 99th percentile of the centred norms, so 99 % of the items keep their
    geometry exactly and the farthest 1 % are moved radially onto the unit
    sphere (their direction kept, their excess length dropped). ``"max"`` is the
    earlier rule: centre on the mean and divide by the single largest norm, which
    lets one outlying item shrink all others toward the centre.
    """
    if scaling not in SCALINGS:
        raise ValueError(f"scaling must be one of {SCALINGS}, not {scaling!r}")
    codes = np.asarray(codes, dtype=np.float64)
    if codes.ndim != 2 or len(codes) < 2:
        raise ValueError(f"codes must be (n >= 2, d), got shape {codes.shape}")
    if not np.all(np.isfinite(codes)):
        raise ValueError("codes hold NaN or infinite values")
    center = np.median(codes, axis=0) if scaling == "p99-clip" else codes.mean(axis=0)
    norms = np.linalg.norm(codes - center, axis=1)
    if scaling == "p99-clip":
        radius = float(np.percentile(norms, ROBUST_PERCENTILE))
    else:
        radius = float(norms.max())
    if radius <= 0:
        raise ValueError("all items map to one point; the dataset has no variety")
    features = (codes - center) / radius
    scaled_norms = norms / radius
    outside = scaled_norms > 1.0
    features[outside] /= scaled_norms[outside, None]
    info: dict[str, Any] = {
        "method": scaling,
        "center": [float(c) for c in center],
        "radius": radius,
        "n_clipped": int(outside.sum()),
        "largest_norm_before_clipping": float(scaled_norms.max()),
        **ball_figures(features),
    }
    if scaling == "p99-clip":
        info["percentile"] = ROBUST_PERCENTILE
    return features, info


def ball_figures(features: np.ndarray) -> dict[str, float]:
    """How a domain fills the unit ball: median item norm and the share in the outer 5 %."""
    norms = np.linalg.norm(np.asarray(features, dtype=np.float64), axis=1)
    return {
        "median_norm": float(np.median(norms)),
        "share_in_outer_5pct": float(np.mean(norms >= OUTER_SHELL)),
        "max_norm": float(norms.max()),
    }


def standardise(trajectories: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each joint (last axis) standardised over the dataset, flattened per trajectory."""
    mean = trajectories.mean(axis=(0, 1))
    std = trajectories.std(axis=(0, 1))
    std = np.where(std > 1e-12, std, 1.0)
    x = ((trajectories - mean) / std).reshape(len(trajectories), -1)
    return x, mean, std


def _encode(mlp: Any, x: np.ndarray, bottleneck_layer: int) -> np.ndarray:
    """Activations of hidden layer ``bottleneck_layer`` (tanh, as trained)."""
    h = x
    for layer in range(bottleneck_layer + 1):
        h = np.tanh(h @ mlp.coefs_[layer] + mlp.intercepts_[layer])
    return h


def learn(
    trajectories: np.ndarray,
    *,
    dim: int,
    kind: str = "autoencoder",
    seed: int = 0,
    hidden: int = 128,
    max_iter: int = 400,
    scaling: str = DEFAULT_SCALING,
) -> Representation:
    """Learn a ``dim``-dimensional representation of ``trajectories`` (n, T, J)."""
    if kind not in KINDS:
        raise ValueError(f"representation must be one of {KINDS}, not {kind!r}")
    if scaling not in SCALINGS:
        raise ValueError(f"scaling must be one of {SCALINGS}, not {scaling!r}")
    trajectories = np.asarray(trajectories, dtype=np.float64)
    if trajectories.ndim != 3:
        raise ValueError(f"trajectories must be (n, T, J), got shape {trajectories.shape}")
    n = len(trajectories)
    if not 1 <= dim < min(n, trajectories[0].size):
        raise ValueError(f"dim={dim} must be at least 1 and below both n={n} and T*J")
    from threadpoolctl import threadpool_limits

    x, mean, std = standardise(trajectories)
    if not np.any(x):
        raise ValueError("all trajectories are identical; the dataset has no variety to learn")
    info: dict[str, Any] = {"kind": kind, "dim": dim, "input": "per-joint standardised, flattened"}
    # One BLAS thread: the same seed then gives the same bytes on any core count.
    with threadpool_limits(limits=1):
        if kind == "pca":
            from sklearn.decomposition import PCA

            pca = PCA(n_components=dim, svd_solver="full", random_state=seed).fit(x)
            codes = pca.transform(x)
            reconstruction = pca.inverse_transform(codes)
            info["explained_variance_ratio"] = [float(v) for v in pca.explained_variance_ratio_]
        else:
            import warnings

            from sklearn.exceptions import ConvergenceWarning
            from sklearn.neural_network import MLPRegressor

            mlp = MLPRegressor(
                hidden_layer_sizes=(hidden, dim, hidden),
                activation="tanh",
                solver="adam",
                alpha=1e-4,
                batch_size=min(64, n),
                learning_rate_init=1e-3,
                max_iter=max_iter,
                tol=1e-6,
                n_iter_no_change=25,
                random_state=seed,
                shuffle=True,
            )
            with warnings.catch_warnings():
                # Stopping at max_iter is our budget, not an error; the error is reported.
                warnings.simplefilter("ignore", ConvergenceWarning)
                mlp.fit(x, x)
            codes = _encode(mlp, x, bottleneck_layer=1)
            reconstruction = mlp.predict(x)
            info.update(
                hidden_layers=[hidden, dim, hidden],
                activation="tanh",
                iterations=int(mlp.n_iter_),
                final_loss=float(mlp.loss_),
            )
    residual = (reconstruction - x).reshape(trajectories.shape)
    # Normalised MSE: 0 is perfect, 1 is no better than predicting the mean trajectory.
    info["reconstruction_error"] = float(np.mean(residual**2) / np.mean(x**2))
    # The same residual in each joint's own units (radians or degrees).
    info["reconstruction_rmse_per_joint"] = [
        float(v) for v in np.sqrt(np.mean((residual * std) ** 2, axis=(0, 1)))
    ]
    features, info["scaling"] = scale_into_ball(codes, scaling=scaling)
    info["normalisation"] = {"mean": [float(v) for v in mean], "std": [float(v) for v in std]}
    return Representation(features=features.astype(np.float64), info=info)
