"""How well 2-D points separate their categories, and where a new point lies among them. Pure.

Shapes: points ``(n_points, 2)``; labels ``(n_points,)`` of str. METHOD.md: the DB index as
scikit-learn defines it (spread = mean Euclidean distance to the centroid), on raw and on z-scored
axes; 1-NN leave-one-out accuracy in the same plane. A new point is placed by its nearest point and
by how that distance compares with the points' own leave-one-out nearest-neighbour distances.
For a live configuration's clouds (one ``(n_points_i, 2)`` array per clip): the same on each
clip's median cloud point, and the window-level 1-NN accuracy with each clip's own windows left
out.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from mocap_stream.archive.format import Archive, ArchiveClip
from mocap_stream.errors import ArchiveError
from mocap_stream.method.features import ClipPoint


@dataclass(frozen=True)
class Separation:
    """Scores of one labelled point set.

    Attributes
    ----------
    categories : tuple of str, (n_categories,)
        Sorted category names; the per-category arrays follow this order.
    db_index : float
        Davies-Bouldin index (lower is better).
    db_terms : ndarray, (n_categories,)
        Each category's worst (s_i + s_j) / d_ij; ``db_index`` is their mean.
    predicted : ndarray of str, (n_points,)
        Category of each point's nearest other point.
    accuracy : float
        Fraction of points whose nearest other point shares their category.
    category_accuracy : ndarray, (n_categories,)
    """

    categories: tuple[str, ...]
    db_index: float
    db_terms: np.ndarray
    predicted: np.ndarray
    accuracy: float
    category_accuracy: np.ndarray


def zscore(points: np.ndarray) -> np.ndarray:
    """Each axis to mean 0 and (population) standard deviation 1, shape (n_points, 2)."""
    spread = points.std(axis=0)
    return (points - points.mean(axis=0)) / np.where(spread > 0, spread, 1.0)


def davies_bouldin(points: np.ndarray, labels: np.ndarray) -> tuple[float, np.ndarray]:
    """DB index and its per-category terms (sorted category order), as scikit-learn computes it."""
    categories, codes = np.unique(labels, return_inverse=True)
    if categories.size < 2:
        raise ValueError(f"the DB index needs >= 2 categories, got {categories.size}")
    centroids = np.stack([points[codes == c].mean(axis=0) for c in range(categories.size)])
    spread = np.array(
        [
            np.linalg.norm(points[codes == c] - centroids[c], axis=1).mean()
            for c in range(categories.size)
        ]
    )
    gaps = np.linalg.norm(centroids[:, None] - centroids[None], axis=-1)
    if np.allclose(spread, 0) or np.allclose(gaps, 0):
        return 0.0, np.zeros(categories.size)
    gaps[gaps == 0] = np.inf  # the diagonal, and coinciding centroids, as scikit-learn does
    ratios = (spread[:, None] + spread[None]) / gaps
    terms = ratios.max(axis=1)
    return float(terms.mean()), terms


def nearest(points: np.ndarray, queries: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Index into ``points`` (n_points, 2) of each query's nearest point, and its distance.

    Returns arrays of shape (n_queries,).
    """
    # np.linalg.norm's sums, bit for bit, without its (n_queries, n_points, 2) temporaries
    dx = queries[:, :1] - points[:, 0]
    dy = queries[:, 1:] - points[:, 1]
    distances = np.sqrt(dx * dx + dy * dy)  # (n_queries, n_points)
    index = distances.argmin(axis=1)
    return index, distances[np.arange(queries.shape[0]), index]


def _nearest_other(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Index of each point's nearest other point and its distance, shapes (n_points,)."""
    distances = np.linalg.norm(points[:, None] - points[None], axis=-1)
    np.fill_diagonal(distances, np.inf)
    index = distances.argmin(axis=1)
    return index, distances[np.arange(points.shape[0]), index]


def leave_one_out(points: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """Label of each point's nearest other point, shape (n_points,)."""
    return labels[_nearest_other(points)[0]]


def neighbour_distances(points: np.ndarray) -> np.ndarray:
    """Distance from each point (n_points >= 2, 2) to its nearest other point, shape (n_points,)."""
    if points.shape[0] < 2:
        raise ValueError(f"nearest-neighbour distances need >= 2 points, got {points.shape[0]}")
    return _nearest_other(points)[1]


def percentile_rank(value: float, sample: np.ndarray) -> float:
    """Percentage of ``sample`` (n,) at or below ``value``: 0 below all of it, 100 at its top."""
    return float(100.0 * np.count_nonzero(sample <= value) / sample.size)


def separation(points: np.ndarray, labels: np.ndarray) -> Separation:
    """DB index and 1-NN leave-one-out accuracy of ``points`` (n_points, 2) by ``labels``."""
    labels = np.asarray(labels)
    categories = np.unique(labels)
    db_index, db_terms = davies_bouldin(points, labels)
    predicted = leave_one_out(points, labels)
    hits = predicted == labels
    return Separation(
        categories=tuple(str(c) for c in categories),
        db_index=db_index,
        db_terms=db_terms,
        predicted=predicted,
        accuracy=float(hits.mean()),
        category_accuracy=np.array([hits[labels == c].mean() for c in categories]),
    )


@dataclass(frozen=True)
class CategoryStats:
    """One category's share of :func:`scores`; sd is the population standard deviation.

    Attributes
    ----------
    category : str
    n_clips : int
    q_I_mean, q_I_sd, q_C_mean, q_C_sd : float
    db_term_raw, db_term_zscored : float
        The category's worst (s_i + s_j) / d_ij on raw and on z-scored axes.
    accuracy : float
        Fraction of its points whose nearest other point shares their category.
    """

    category: str
    n_clips: int
    q_I_mean: float  # noqa: N815 (the paper's symbols)
    q_I_sd: float  # noqa: N815
    q_C_mean: float  # noqa: N815
    q_C_sd: float  # noqa: N815
    db_term_raw: float
    db_term_zscored: float
    accuracy: float


@dataclass(frozen=True)
class Scores:
    """Separation of a labelled point set on raw and z-scored axes, overall and per category."""

    raw: Separation
    zscored: Separation
    per_category: tuple[CategoryStats, ...]


def scores(points: np.ndarray, labels: np.ndarray) -> Scores:
    """DB index, 1-NN accuracy and per-category figures of (q_I, q_C) ``points`` (n_points, 2)."""
    labels = np.asarray(labels)
    raw, scaled = separation(points, labels), separation(zscore(points), labels)
    per_category = []
    for i, category in enumerate(raw.categories):
        members = points[labels == category]
        mean, sd = members.mean(axis=0), members.std(axis=0)
        per_category.append(
            CategoryStats(
                category=category,
                n_clips=len(members),
                q_I_mean=float(mean[0]),
                q_I_sd=float(sd[0]),
                q_C_mean=float(mean[1]),
                q_C_sd=float(sd[1]),
                db_term_raw=float(raw.db_terms[i]),
                db_term_zscored=float(scaled.db_terms[i]),
                accuracy=float(raw.category_accuracy[i]),
            )
        )
    return Scores(raw, scaled, tuple(per_category))


@dataclass(frozen=True)
class Placement:
    """Where a new point lies among labelled points.

    Attributes
    ----------
    index : int
        Its nearest point.
    distance : float
        The distance to it, in (q_I, q_C) units.
    percentile : float
        :func:`percentile_rank` of ``distance`` among the points' own nearest-neighbour distances:
        50 means half the points have their nearest other point at least this close.
    far : bool
        ``distance`` beyond the largest of those distances: the new point is farther from every
        category than any point is from its own nearest neighbour.
    length_outside : bool
        Its record length lies outside the points' range (q_C grows with record length).
    """

    index: int
    distance: float
    percentile: float
    far: bool
    length_outside: bool


def place(
    point: np.ndarray,
    n_samples: int,
    *,
    points: np.ndarray,
    lengths: np.ndarray,
    nn_distances: np.ndarray,
) -> Placement:
    """Place ``point`` (2,) of ``n_samples`` speed samples among ``points`` (n_points, 2).

    ``lengths`` (n_points,) are their speed-sample counts; ``nn_distances`` (n_points,) their
    :func:`neighbour_distances`, computed once for many new points.
    """
    index, distance = nearest(points, point.reshape(1, 2))
    d = float(distance[0])
    return Placement(
        index=int(index[0]),
        distance=d,
        percentile=percentile_rank(d, nn_distances),
        far=bool(d > nn_distances.max()),
        length_outside=not int(lengths.min()) <= n_samples <= int(lengths.max()),
    )


def classify(archive: Archive, point: ClipPoint) -> tuple[ArchiveClip, Placement]:
    """Place a whole-clip ``point`` among ``archive``'s whole-clip points (as ``archive classify``
    does): the nearest archive clip, whose ``category`` is the point's, and the
    :class:`Placement`. The point must be computed with ``archive.params``.

    Raises
    ------
    ArchiveError
        For an archive of one clip: the percentile compares with the clips' distances to each
        other.
    """
    if len(archive.clips) < 2:
        raise ArchiveError(
            f"{archive.path}: field 'clips' holds {len(archive.clips)} clip; placing a point "
            "compares its distance with the archive clips' distances to each other, so it needs "
            "at least 2"
        )
    points = archive.points
    where = place(
        np.array([point.q_I, point.q_C]), point.n_samples, points=points,
        lengths=np.array([clip.n_samples for clip in archive.clips]),
        nn_distances=neighbour_distances(points),
    )  # fmt: skip
    return archive.clips[where.index], where


def median_points(clouds: Sequence[np.ndarray]) -> np.ndarray:
    """Each cloud's median point (the median of each axis), shape (n_clouds, 2).

    ``clouds``: one (n_points_i, 2) array per clip, each with at least one point.
    """
    return np.array([np.median(cloud, axis=0) for cloud in clouds]).reshape(-1, 2)


def leave_one_group_out(
    points: np.ndarray, labels: np.ndarray, groups: np.ndarray, *, chunk: int = 256
) -> np.ndarray:
    """Label of each point's nearest point of another group, shape (n_points,).

    ``points`` (n_points, 2), ``labels`` and ``groups`` (n_points,): a group is one clip's windows,
    so no window is matched with its own clip. Rows go ``chunk`` at a time to bound the memory.
    """
    predicted = np.empty(points.shape[0], dtype=labels.dtype)
    for start in range(0, points.shape[0], chunk):
        rows = slice(start, start + chunk)
        distances = np.linalg.norm(points[rows, None] - points[None], axis=-1)
        distances[groups[rows, None] == groups[None]] = np.inf
        predicted[rows] = labels[distances.argmin(axis=1)]
    return predicted


@dataclass(frozen=True)
class WindowSeparation:
    """Scores of a live configuration's clouds (METHOD.md "Sliding windows").

    Attributes
    ----------
    n_clips : int
        Clips with at least one cloud point; the figures are over these.
    n_clips_without_cloud : int
        Clips left out: shorter than one window.
    n_windows : int
        Cloud points of those clips.
    db_index_raw, db_index_zscored : float
        DB index of the clips' median cloud points, raw and z-scored axes.
    accuracy : float
        1-NN leave-one-out accuracy of the median cloud points.
    window_accuracy : float
        Fraction of windows whose nearest window of another clip shares their category.
    """

    n_clips: int
    n_clips_without_cloud: int
    n_windows: int
    db_index_raw: float
    db_index_zscored: float
    accuracy: float
    window_accuracy: float

    def as_dict(self) -> dict[str, float | int | dict[str, float]]:
        return {
            "n_clips": self.n_clips,
            "n_clips_without_cloud": self.n_clips_without_cloud,
            "n_windows": self.n_windows,
            "db_index": {"raw": self.db_index_raw, "zscored": self.db_index_zscored},
            "accuracy": self.accuracy,
            "window_accuracy": self.window_accuracy,
        }


def window_separation(clouds: Sequence[np.ndarray], labels: np.ndarray) -> WindowSeparation:
    """Separability of clips' clouds: ``clouds`` one (n_points_i, 2) array per clip (possibly
    empty), ``labels`` (n_clips,) their categories. Clips without a point are left out and
    counted; the rest must span at least 2 categories."""
    labels = np.asarray(labels)
    sizes = np.array([cloud.shape[0] for cloud in clouds], dtype=int)
    kept = np.flatnonzero(sizes > 0)
    n_categories = np.unique(labels[kept]).size
    if n_categories < 2:
        raise ValueError(
            f"the cloud points come from {kept.size} clips of {n_categories} "
            f"categor{'y' if n_categories == 1 else 'ies'}; the scores need at least 2 categories"
        )
    with_points = [cloud for cloud in clouds if cloud.shape[0] > 0]
    medians = median_points(with_points)
    raw, scaled = separation(medians, labels[kept]), separation(zscore(medians), labels[kept])
    points = np.concatenate(with_points)
    window_labels = np.repeat(labels[kept], sizes[kept])
    groups = np.repeat(kept, sizes[kept])
    hits = leave_one_group_out(points, window_labels, groups) == window_labels
    return WindowSeparation(
        n_clips=int(kept.size),
        n_clips_without_cloud=int(sizes.size - kept.size),
        n_windows=int(points.shape[0]),
        db_index_raw=raw.db_index,
        db_index_zscored=scaled.db_index,
        accuracy=raw.accuracy,
        window_accuracy=float(hits.mean()),
    )
