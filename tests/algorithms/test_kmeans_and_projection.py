"""k-means against scikit-learn's inertia; distinct nearest-neighbour projection."""

from __future__ import annotations

import numpy as np
import pytest
from sklearn.cluster import KMeans

from preflab.algorithms import kmeans, project_to_dataset


@pytest.mark.parametrize("dim", [4, 32])
def test_kmeans_inertia_is_as_good_as_sklearn(dim):
    rng = np.random.default_rng(dim)
    ours, theirs = [], []
    for trial in range(30):
        x = np.clip(rng.normal(0, 0.5, (200, dim)), -1, 1)
        ours.append(kmeans(x, 4, np.random.default_rng(trial)).inertia)
        theirs.append(KMeans(4, n_init="auto", random_state=trial).fit(x).inertia_)
    # Both are local optima from k-means++ starts: equal on average within 1%.
    assert np.mean(ours) <= 1.01 * np.mean(theirs)


def test_kmeans_is_deterministic_and_labels_match_nearest_centroid():
    x = np.random.default_rng(0).normal(size=(200, 5))
    a = kmeans(x, 4, np.random.default_rng(3))
    b = kmeans(x, 4, np.random.default_rng(3))
    np.testing.assert_array_equal(a.centroids, b.centroids)
    d = np.linalg.norm(x[:, None] - a.centroids[None], axis=-1)
    np.testing.assert_array_equal(a.labels, d.argmin(axis=1))
    assert len(np.unique(a.labels)) == 4


def test_kmeans_on_duplicate_points_still_returns_k_centroids():
    x = np.repeat(np.array([[0.0, 0.0], [1.0, 1.0]]), 50, axis=0)
    result = kmeans(x, 3, np.random.default_rng(0))
    assert result.centroids.shape == (3, 2)
    assert np.all(np.isfinite(result.centroids))


def test_projection_returns_distinct_nearest_items():
    rng = np.random.default_rng(0)
    features = rng.uniform(-1, 1, (1500, 6))
    for _ in range(200):
        q = rng.uniform(-1, 1, (4, 6))
        q[1] = q[0] + 1e-6  # two query points with the same nearest item
        idx = project_to_dataset(q, features)
        assert len(set(idx.tolist())) == 4
        nearest = np.linalg.norm(features - q[0], axis=1).argmin()
        assert nearest in idx.tolist()


def test_projection_is_the_plain_nearest_neighbour_when_there_is_no_clash():
    features = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
    idx = project_to_dataset([[0.9, 0.9], [0.1, 0.0], [0.0, 0.8]], features)
    assert idx.tolist() == [3, 0, 2]


def test_projection_errors_name_the_problem():
    features = np.zeros((3, 2))
    with pytest.raises(ValueError, match="fewer than the 4"):
        project_to_dataset(np.zeros((4, 2)), features)
    with pytest.raises(ValueError, match="shape"):
        project_to_dataset(np.zeros((2, 3)), features)
    with pytest.raises(ValueError, match="NaN"):
        project_to_dataset(np.array([[np.nan, 0.0], [0.0, 0.0]]), features)
    with pytest.raises(ValueError, match="NaN"):
        project_to_dataset(np.zeros((2, 2)), np.array([[np.nan, 0.0], [1, 1], [2, 2]]))


def test_projection_never_returns_a_set_it_is_told_to_avoid():
    rng = np.random.default_rng(3)
    features = rng.uniform(-1, 1, (300, 4))
    q = rng.uniform(-1, 1, (4, 4))
    nearest = project_to_dataset(q, features)
    shown = [nearest.tolist()]
    for _ in range(30):  # the same query again and again, as a collapsed search proposes it
        idx = project_to_dataset(q, features, avoid=shown)
        assert frozenset(idx.tolist()) not in {frozenset(s) for s in shown}
        assert len(set(idx.tolist())) == 4
        shown.append(idx.tolist())
    # The first substitute is the cheapest single change: three items stay.
    assert len(set(shown[1]) & set(shown[0])) == 3


def test_projection_substitutes_the_item_that_adds_the_least_distance():
    features = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.2, 0.0], [0.0, 3.0]])
    q = [[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]
    assert project_to_dataset(q, features).tolist() == [0, 1, 2]
    # Row 1 moving to item 3 adds 0.04; any other change adds at least 1.
    assert project_to_dataset(q, features, avoid=[[2, 1, 0]]).tolist() == [0, 3, 2]


def test_projection_without_a_new_set_within_reach_repeats_rather_than_fails():
    features = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    idx = project_to_dataset([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]], features, avoid=[[0, 1, 2]])
    assert sorted(idx.tolist()) == [0, 1, 2]
