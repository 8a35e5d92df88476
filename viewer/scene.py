"""What the page draws from an archive: categories and their colours, clip points, window
clouds and regions, plus labelled points of the user's own clips. Pure: an archive object in,
the ``archive`` object of the ``hello`` message out.

A version-1 archive has no clouds: its clips' clouds are empty and the page shows whole clips.

Shapes: a cloud ``(n_windows, 2)`` (q_I, q_C) per window; a region ``(n_vertices, 2)``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from mocap_stream.archive.format import Archive, without_cloud_reason
from mocap_stream.archive.palette import category_styles
from mocap_stream.viewer.regions import category_regions


@dataclass(frozen=True)
class Mark:
    """A labelled point of the user's own clip (``mocap-stream view CLIP.bvh``).

    Attributes
    ----------
    label : str
    q_I, q_C : float
    kind : str
        ``"whole clip"`` or ``"window median"`` (the median of its window cloud).
    """

    label: str
    q_I: float  # noqa: N815 (the paper's symbols)
    q_C: float  # noqa: N815
    kind: str


def _rounded(points: np.ndarray) -> list[list[float]]:
    return [[float(f"{a:.5g}"), float(f"{b:.5g}")] for a, b in points.tolist()]


def archive_scene(archive: Archive, *, marks: tuple[Mark, ...] = ()) -> dict[str, Any]:
    """The ``archive`` object of the hello message (docs/viewer-protocol.md)."""
    clips = archive.clips
    labels = archive.labels
    points = archive.points
    clouds = [c.cloud_points for c in clips]
    cloud_labels = np.concatenate(
        [np.full(len(q), label) for q, label in zip(clouds, labels, strict=True)]
    )
    all_cloud = np.concatenate(clouds).reshape(-1, 2)
    styles = category_styles(labels.tolist())
    # greyed on the legend, with why: a category the live points are never placed in
    live = archive.live if all_cloud.size else None
    without = set() if live is None else set(archive.categories_without_cloud())
    reason = None if live is None else f"no cloud point: {without_cloud_reason(live)}"

    def regions(q: np.ndarray, of: np.ndarray) -> dict[str, list[list[float]]]:
        return {c: _rounded(r) for c, r in category_regions(q, of).items()}

    return {
        "path": str(archive.path),
        "dataset": archive.data.get("dataset", ""),
        "categories": [
            {
                "name": name,
                "colour": colour,
                "shape": shape,
                "n_clips": int(np.count_nonzero(labels == name)),
                "no_cloud": reason if name in without else None,
            }
            for name, (colour, shape) in styles.items()
        ],
        "clips": [
            {
                "id": c.id,
                "category": str(label),
                "q_I": float(q[0]),
                "q_C": float(q[1]),
                "cloud": _rounded(cloud),
            }
            for c, label, q, cloud in zip(clips, labels, points, clouds, strict=True)
        ],
        "has_clouds": bool(all_cloud.size),
        "regions": {
            "clips": regions(points, labels),
            "cloud": regions(all_cloud, cloud_labels) if all_cloud.size else None,
        },
        "marks": [{"label": m.label, "q_I": m.q_I, "q_C": m.q_C, "kind": m.kind} for m in marks],
    }
