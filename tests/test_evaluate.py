"""DB index and 1-NN accuracy against scikit-learn and crafted layouts."""

from __future__ import annotations

import numpy as np
import pytest
from mocap_stream.evaluate import davies_bouldin, leave_one_out, nearest, separation, zscore
from sklearn.metrics import davies_bouldin_score
from sklearn.neighbors import KNeighborsClassifier


@pytest.mark.parametrize("seed", range(5))
def test_db_index_equals_scikit_learn(seed: int) -> None:
    rng = np.random.default_rng(seed)
    labels = rng.choice(["a", "b", "c", "d"], size=60)
    points = rng.normal(size=(60, 2)) + (labels == "a")[:, None] * 3.0
    db, terms = davies_bouldin(points, labels)
    assert db == pytest.approx(davies_bouldin_score(points, labels), rel=1e-12)
    assert db == pytest.approx(terms.mean())


def test_one_nn_leave_one_out_equals_scikit_learn() -> None:
    rng = np.random.default_rng(7)
    labels = rng.choice(["x", "y", "z"], size=40)
    points = rng.normal(size=(40, 2)) + np.where(labels == "x", 2.0, 0.0)[:, None]
    ours = leave_one_out(points, labels)
    for i in range(40):
        rest = np.arange(40) != i
        model = KNeighborsClassifier(n_neighbors=1).fit(points[rest], labels[rest])
        assert ours[i] == model.predict(points[i : i + 1])[0]


def test_separated_clusters_score_perfectly() -> None:
    points = np.array([[0, 0], [0, 0.1], [10, 0], [10, 0.1], [0, 10], [0.1, 10]], dtype=float)
    labels = np.array(["a", "a", "b", "b", "c", "c"])
    result = separation(points, labels)
    assert result.accuracy == 1.0 and result.categories == ("a", "b", "c")
    np.testing.assert_array_equal(result.category_accuracy, [1, 1, 1])
    # spreads 0.05 each; a and c are nearest to each other, b to a (centroid gap 10)
    gap_ac = np.hypot(0.05, 9.95)
    assert result.db_index == pytest.approx((0.1 / gap_ac + 0.1 / 10 + 0.1 / gap_ac) / 3, rel=1e-12)


def test_interleaved_clusters_score_zero() -> None:
    points = np.array([[0, 0], [1, 0], [2, 0], [3, 0]], dtype=float)
    labels = np.array(["a", "b", "a", "b"])
    result = separation(points, labels)
    assert result.accuracy == 0.0


def test_zscore_and_nearest() -> None:
    points = np.array([[1.0, 10.0], [3.0, 30.0]])
    np.testing.assert_allclose(zscore(points), [[-1, -1], [1, 1]])
    index, distance = nearest(points, np.array([[2.9, 29.0], [0.0, 10.0]]))
    assert index.tolist() == [1, 0]
    np.testing.assert_allclose(distance, [np.hypot(0.1, 1.0), 1.0])


def test_db_index_needs_two_categories() -> None:
    with pytest.raises(ValueError, match="needs >= 2 categories, got 1"):
        davies_bouldin(np.zeros((3, 2)), np.array(["a", "a", "a"]))
