"""How well 2-D points separate their categories: Davies-Bouldin index and 1-NN accuracy. Pure.

Shapes: points ``(n_points, 2)``; labels ``(n_points,)`` of str. METHOD.md: the DB index as
scikit-learn defines it (spread = mean Euclidean distance to the centroid), on raw and on z-scored
axes; 1-NN leave-one-out accuracy in the same plane.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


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
    distances = np.linalg.norm(queries[:, None] - points[None], axis=-1)
    index = distances.argmin(axis=1)
    return index, distances[np.arange(queries.shape[0]), index]


def leave_one_out(points: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """Label of each point's nearest other point, shape (n_points,)."""
    distances = np.linalg.norm(points[:, None] - points[None], axis=-1)
    np.fill_diagonal(distances, np.inf)
    return labels[distances.argmin(axis=1)]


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
