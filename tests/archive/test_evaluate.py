"""DB index, 1-NN accuracy and nearest-neighbour distances against scikit-learn and crafted
layouts; per-category figures and the placing of a new point."""

from __future__ import annotations

import numpy as np
import pytest
from mocap_stream.archive.evaluate import (
    davies_bouldin,
    leave_one_group_out,
    leave_one_out,
    nearest,
    neighbour_distances,
    percentile_rank,
    place,
    scores,
    separation,
    window_separation,
    zscore,
)
from sklearn.metrics import davies_bouldin_score
from sklearn.neighbors import KNeighborsClassifier, NearestNeighbors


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


def test_nearest_is_the_norms_argmin_bit_for_bit() -> None:
    # nearest() sums the squares as np.linalg.norm does: the same distances and the same ties
    rng = np.random.default_rng(8)
    points = rng.normal(size=(1000, 2))
    queries = np.vstack([points[:50], points[:200] + rng.normal(scale=0.01, size=(200, 2))])
    distances = np.linalg.norm(queries[:, None] - points[None], axis=-1)
    index, distance = nearest(points, queries)
    assert np.array_equal(index, distances.argmin(axis=1))
    assert np.array_equal(distance, distances.min(axis=1))


def test_db_index_needs_two_categories() -> None:
    with pytest.raises(ValueError, match="needs >= 2 categories, got 1"):
        davies_bouldin(np.zeros((3, 2)), np.array(["a", "a", "a"]))


def test_neighbour_distances_equal_scikit_learn() -> None:
    points = np.random.default_rng(3).normal(size=(50, 2))
    distances, _ = NearestNeighbors(n_neighbors=2).fit(points).kneighbors(points)
    np.testing.assert_allclose(neighbour_distances(points), distances[:, 1], rtol=1e-12)
    with pytest.raises(ValueError, match="need >= 2 points, got 1"):
        neighbour_distances(points[:1])


def test_percentile_rank_counts_the_sample_at_or_below() -> None:
    sample = np.array([1.0, 2.0, 2.0, 4.0])
    assert [percentile_rank(v, sample) for v in (0.5, 1.0, 2.0, 3.0, 4.0, 9.0)] == [
        0.0, 25.0, 75.0, 75.0, 100.0, 100.0,
    ]  # fmt: skip


def test_place_flags_far_points_and_odd_lengths() -> None:
    # Nearest-neighbour distances of the four corners of a unit square are all 1.
    points = np.array([[0, 0], [1, 0], [0, 1], [1, 1]], dtype=float)
    lengths = np.array([100, 200, 300, 400])
    nn = neighbour_distances(points)
    kwargs = {"points": points, "lengths": lengths, "nn_distances": nn}
    inside = place(np.array([0.9, 0.1]), 100, **kwargs)
    assert inside.index == 1 and inside.distance == pytest.approx(np.hypot(0.1, 0.1))
    assert inside.percentile == 0.0 and not inside.far and not inside.length_outside
    edge = place(np.array([2.0, 1.0]), 400, **kwargs)
    assert edge.index == 3 and edge.distance == 1.0 and edge.percentile == 100.0
    assert not edge.far and not edge.length_outside  # as far as the archive's own, no farther
    far = place(np.array([2.5, 1.0]), 401, **kwargs)
    assert far.distance == 1.5 and far.far and far.length_outside
    assert place(np.array([0.0, 0.0]), 99, **kwargs).length_outside


def test_scores_per_category() -> None:
    rng = np.random.default_rng(11)
    labels = np.array(["b"] * 7 + ["a"] * 5 + ["c"] * 6)
    points = rng.normal(size=(18, 2)) + (labels == "a")[:, None] * 2.0
    result = scores(points, labels)
    assert result.raw.db_index == pytest.approx(davies_bouldin_score(points, labels), rel=1e-12)
    assert result.zscored.db_index == separation(zscore(points), labels).db_index
    assert [s.category for s in result.per_category] == ["a", "b", "c"]
    for i, stats in enumerate(result.per_category):
        members = points[labels == stats.category]
        assert stats.n_clips == len(members)
        assert stats.q_I_mean == pytest.approx(np.mean(members[:, 0]))
        assert stats.q_I_sd == pytest.approx(np.std(members[:, 0]))
        assert stats.q_C_mean == pytest.approx(np.mean(members[:, 1]))
        assert stats.q_C_sd == pytest.approx(np.std(members[:, 1]))
        assert stats.db_term_raw == result.raw.db_terms[i]
        assert stats.db_term_zscored == result.zscored.db_terms[i]
        predicted = leave_one_out(points, labels)[labels == stats.category]
        assert stats.accuracy == pytest.approx(np.mean(predicted == stats.category))


def _clouds(seed: int) -> tuple[list[np.ndarray], np.ndarray]:
    """Random clouds of 0 to 9 points for 30 clips of 3 categories, each offset by its category."""
    rng = np.random.default_rng(seed)
    labels = rng.choice(["a", "b", "c"], size=30)
    shift = {"a": (0.0, 0.0), "b": (1.5, 0.0), "c": (0.0, 2.0)}
    clouds = [rng.normal(size=(rng.integers(0, 10), 2)) + shift[label] for label in labels]
    return clouds, labels


@pytest.mark.parametrize("seed", range(4))
def test_window_separation_equals_an_independent_computation(seed: int) -> None:
    clouds, labels = _clouds(seed)
    result = window_separation(clouds, labels)
    kept = [i for i, cloud in enumerate(clouds) if len(cloud)]
    medians = np.array([[np.median(clouds[i][:, 0]), np.median(clouds[i][:, 1])] for i in kept])
    scaled = (medians - medians.mean(axis=0)) / medians.std(axis=0)
    assert result.n_clips == len(kept) and result.n_clips_without_cloud == 30 - len(kept)
    assert result.n_clips_without_cloud > 0  # the seeds give some empty clouds
    assert result.n_windows == sum(len(cloud) for cloud in clouds)
    assert result.db_index_raw == pytest.approx(davies_bouldin_score(medians, labels[kept]))
    assert result.db_index_zscored == pytest.approx(davies_bouldin_score(scaled, labels[kept]))
    one_nn = [
        KNeighborsClassifier(n_neighbors=1)
        .fit(np.delete(medians, j, axis=0), np.delete(labels[kept], j))
        .predict(medians[j : j + 1])[0]
        == labels[i]
        for j, i in enumerate(kept)
    ]
    assert result.accuracy == pytest.approx(np.mean(one_nn))
    window_hits = []
    for i in kept:
        others = [j for j in kept if j != i]
        model = KNeighborsClassifier(n_neighbors=1).fit(
            np.concatenate([clouds[j] for j in others]),
            np.concatenate([[labels[j]] * len(clouds[j]) for j in others]),
        )
        window_hits += list(model.predict(clouds[i]) == labels[i])
    assert result.window_accuracy == pytest.approx(np.mean(window_hits))


def test_leave_one_group_out_never_matches_its_own_group() -> None:
    points = np.array([[0.0, 0.0], [0.1, 0.0], [5.0, 0.0], [0.2, 0.0]])
    labels = np.array(["a", "a", "b", "c"])
    groups = np.array([0, 0, 1, 2])
    # the two points of group 0 are nearest each other, but must go to group 2's point
    for chunk in (1, 3, 256):
        predicted = leave_one_group_out(points, labels, groups, chunk=chunk)
        assert predicted.tolist() == ["c", "c", "c", "a"]


def test_window_separation_needs_two_categories_with_points() -> None:
    clouds = [np.zeros((3, 2)), np.ones((2, 2)), np.empty((0, 2))]
    with pytest.raises(
        ValueError, match="from 2 clips of 1 category; the scores need at least 2 categories"
    ):
        window_separation(clouds, np.array(["a", "a", "b"]))
