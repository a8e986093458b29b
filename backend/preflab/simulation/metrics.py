"""The paper's evaluation metrics (Section "Evaluation Metrics")."""

from __future__ import annotations

import numpy as np

from preflab.algorithms._validation import FloatArray


def _cos(a: FloatArray, b: FloatArray) -> FloatArray:
    na = np.linalg.norm(a, axis=-1)
    nb = np.linalg.norm(b, axis=-1)
    denom = np.where((na == 0) | (nb == 0), 1.0, na * nb)
    return np.asarray(np.sum(a * b, axis=-1) / denom, dtype=np.float64)


def alignment(estimate: FloatArray, omega_star: FloatArray) -> float:
    """cos(estimate, omega*), in [-1, 1] (0 for a zero estimate)."""
    return float(_cos(estimate, omega_star))


def regret(estimate: FloatArray, omega_star: FloatArray, dataset: FloatArray) -> float:
    """omega*.x* - omega*.x', x* the true best item of the dataset, x' the estimate's best."""
    true_rewards = dataset @ omega_star
    chosen = int(np.argmax(dataset @ estimate))
    return float(true_rewards.max() - true_rewards[chosen])


def quality(query: FloatArray, omega_star: FloatArray) -> float:
    """Mean over the query's items of cos(item, omega*)."""
    return float(np.mean(_cos(query, omega_star[None, :])))


def auc(curve: FloatArray, n_iterations: int) -> float:
    """Composite trapezoid rule with dx = 1 / n_iterations (normalised by the interaction count)."""
    y = np.asarray(curve, dtype=np.float64)
    return float(np.sum((y[1:] + y[:-1]) / 2.0) / n_iterations)
