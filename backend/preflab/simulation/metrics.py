"""The paper's evaluation metrics (Section "Evaluation Metrics").

Where the paper's text and its reference code define a metric differently,
both are here and ``preflab simulate`` says which one a run used:

- alignment: the text's E_omega[cos(omega, omega*)] over the belief
  (:func:`expected_alignment`, after Sadigh et al. 2017) or the code's
  cos(E[omega], omega*) (:func:`alignment`);
- quality: the text's mean true reward of the query's items or the code's
  mean cosine between each item and omega* (:func:`quality`).
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from preflab.algorithms._validation import FloatArray

QualityKind = Literal["reward", "cosine"]


def _cos(a: FloatArray, b: FloatArray) -> FloatArray:
    na = np.linalg.norm(a, axis=-1)
    nb = np.linalg.norm(b, axis=-1)
    denom = np.where((na == 0) | (nb == 0), 1.0, na * nb)
    return np.asarray(np.sum(a * b, axis=-1) / denom, dtype=np.float64)


def alignment(estimate: FloatArray, omega_star: FloatArray) -> float:
    """cos(estimate, omega*), in [-1, 1] (0 for a zero estimate)."""
    return float(_cos(estimate, omega_star))


def expected_alignment(particles: FloatArray, weights: FloatArray, omega_star: FloatArray) -> float:
    """E_omega[cos(omega, omega*)] under a weighted particle belief (the paper's eq. 6)."""
    return float(weights @ _cos(particles, omega_star[None, :]))


def regret(estimate: FloatArray, omega_star: FloatArray, dataset: FloatArray) -> float:
    """omega*.x* - omega*.x', x* the true best item of the dataset, x' the estimate's best."""
    true_rewards = dataset @ omega_star
    chosen = int(np.argmax(dataset @ estimate))
    return float(true_rewards.max() - true_rewards[chosen])


def quality(query: FloatArray, omega_star: FloatArray, kind: QualityKind = "cosine") -> float:
    """Mean over the query's items of their true reward omega*.x, or of cos(x, omega*)."""
    if kind == "reward":
        return float(np.mean(query @ omega_star))
    if kind == "cosine":
        return float(np.mean(_cos(query, omega_star[None, :])))
    raise ValueError(f"quality kind must be 'reward' or 'cosine', got {kind!r}")


def auc(curve: FloatArray, n_iterations: int) -> float:
    """Composite trapezoid rule with dx = 1 / n_iterations (normalised by the interaction count)."""
    y = np.asarray(curve, dtype=np.float64)
    return float(np.sum((y[1:] + y[:-1]) / 2.0) / n_iterations)
