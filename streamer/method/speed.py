"""Role-ordered joint positions -> whole-body speed v(n) (METHOD.md). Pure numpy/scipy.

Shapes
------
positions
    ``(n_frames, n_roles, 3)`` float64, columns in :data:`mocap_stream.method.skeleton.ROLES` order;
    in the source's length unit until :func:`normalise` divides them by the body height.
pelvis_rotation
    ``(n_frames, 3, 3)``, the pelvis joint's global rotation (columns are its axes in world).
speed
    ``(n_frames - 1,)`` in body heights per second.

:func:`smooth` and :func:`speed` also take a stack of sliding windows, ``(n_windows, n_samples,
n_roles, 3)``: time is always the third axis from the end.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from mocap_stream.errors import FeatureError
from mocap_stream.method.skeleton import ANKLES, HEAD, HIP_L, HIP_R, KNEES, NECK, PELVIS, PRINCIPAL
from scipy.interpolate import make_interp_spline
from scipy.ndimage import correlate1d, gaussian_filter1d

LEAD_IN_RATIO = 5.0  # a first raw speed sample above this x median is a reference-pose jump
LEAD_IN_MAX_FRAMES = 5
MAX_SIGMA_SAMPLES = 500.0  # a wider Gaussian (8 sigma = 4000 taps) is a mistake, and slow
MAX_RATE_HZ = 1e4  # frames or samples closer than 0.1 ms are damage, not motion capture
SIGMA_S = 0.025  # default standard deviation of the Gaussian jitter filter, seconds
TRUNCATE = 4.0  # the Gaussian's taps reach this many standard deviations either side
TRIM_RATIO = 0.75  # whole clips keep the speed between the first and last sample above this x mean


def frame_heights(positions: np.ndarray) -> np.ndarray:
    """Each frame's size: leg (ankle-knee-pelvis, mean of L/R) + trunk + head, shape (n_frames,).

    Parameters
    ----------
    positions : ndarray, (n_frames, n_roles, 3)
        In any frame (distances only), the positions' length unit.
    """

    def dist(a: int | tuple[int, ...], b: int | tuple[int, ...]) -> np.ndarray:
        return np.linalg.norm(positions[:, a] - positions[:, b], axis=-1)

    legs = dist(ANKLES, KNEES) + dist(KNEES, (PELVIS, PELVIS))  # (n_frames, 2)
    return legs.mean(axis=1) + dist(PELVIS, NECK) + dist(NECK, HEAD)


def checked_height(value: float) -> float:
    """``value`` as a body height, or FeatureError when it is not > 0 (length unit in, out)."""
    if not value > 0:
        raise FeatureError(f"body height is {value}: pelvis, knees, ankles, neck and head coincide")
    return float(value)


def body_height(positions: np.ndarray) -> float:
    """Size measure H: the mean over frames of :func:`frame_heights`, in the positions' unit.

    Parameters
    ----------
    positions : ndarray, (n_frames, n_roles, 3)
    """
    return checked_height(float(frame_heights(positions).mean()))


HIPS_COINCIDE = "cannot estimate the pelvis rotation: the hips coincide"
NECK_ON_HIP_LINE = "cannot estimate the pelvis rotation: the neck is on the hip line"


def estimate_pelvis_rotation(positions: np.ndarray) -> np.ndarray:
    """Pelvis rotation for sources that send positions only, shape (n_frames, 3, 3).

    Axes (columns): x from the right hip to the left hip; y the pelvis-to-neck direction made
    orthogonal to x; z = x cross y. It differs from a BVH pelvis rotation by a rest-pose rotation
    that is nearly constant (the spine bends), and a constant rotation leaves speeds unchanged.
    FeatureError when a frame's hips coincide or its neck is on the hip line.
    """
    rotation, fault = pelvis_rotation_faults(positions)
    for message in (HIPS_COINCIDE, NECK_ON_HIP_LINE):
        if np.any(fault == message):
            raise FeatureError(message)
    return rotation


def pelvis_rotation_faults(positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`estimate_pelvis_rotation` frame by frame, without raising: the rotations (n_frames,
    3, 3), NaN where a frame cannot give one, and each frame's fault, (n_frames,) str, "" for
    none (:data:`HIPS_COINCIDE`, :data:`NECK_ON_HIP_LINE`)."""
    with np.errstate(invalid="ignore", divide="ignore"):
        x = positions[:, HIP_L] - positions[:, HIP_R]
        x_norm = np.linalg.norm(x, axis=1, keepdims=True)
        x = x / x_norm
        up = positions[:, NECK] - positions[:, PELVIS]
        y = up - np.sum(up * x, axis=1, keepdims=True) * x
        y_norm = np.linalg.norm(y, axis=1, keepdims=True)
        y = y / y_norm
    fault = np.where(
        ~(x_norm[:, 0] > 0), HIPS_COINCIDE, np.where(~(y_norm[:, 0] > 0), NECK_ON_HIP_LINE, "")
    )
    return np.stack([x, y, np.cross(x, y)], axis=-1), fault


def pelvis_frame(positions: np.ndarray, pelvis_rotation: np.ndarray) -> np.ndarray:
    """Positions in the pelvis's own frame, R_pelvis^T (p - t_pelvis), same shape and unit."""
    relative = positions - positions[:, PELVIS : PELVIS + 1]
    return np.einsum("fki,fjk->fji", pelvis_rotation, relative)


def normalise(positions: np.ndarray, pelvis_rotation: np.ndarray, height: float) -> np.ndarray:
    """Pelvis-frame positions in body heights: R_pelvis^T (p - t_pelvis) / H, same shape."""
    return pelvis_frame(positions, pelvis_rotation) / height


def speed(positions: np.ndarray, dt_s: float | np.ndarray) -> np.ndarray:
    """v(n) = |p(n+1) - p(n)| over the 16 principal joints and x, y, z, divided by dt.

    Parameters
    ----------
    positions : ndarray, (..., n_frames, n_roles, 3)
    dt_s : float or ndarray (n_frames - 1,)
        Frame interval(s) in seconds.

    Returns
    -------
    ndarray, (..., n_frames - 1)
    """
    step = np.diff(positions[..., PRINCIPAL, :], axis=-3)
    return np.sqrt(np.sum(step**2, axis=(-2, -1))) / dt_s


def lead_in_frames(
    positions: np.ndarray,
    dt_s: float | np.ndarray,
    *,
    ratio: float = LEAD_IN_RATIO,
    max_frames: int = LEAD_IN_MAX_FRAMES,
) -> int:
    """Frames of reference pose to drop: while the first raw speed sample exceeds ``ratio`` x the
    median raw speed (of what remains), drop the first frame, at most ``max_frames`` times.

    Parameters
    ----------
    positions : ndarray, (n_frames, n_roles, 3)
        Normalised pelvis-frame positions, before any filtering.
    dt_s : float or ndarray (n_frames - 1,)
    """
    raw = speed(positions, dt_s)
    dropped = 0
    while dropped < max_frames and raw.size - dropped > 1:
        rest = raw[dropped:]
        if not rest[0] > ratio * np.median(rest):
            break
        dropped += 1
    return dropped


def resample(positions: np.ndarray, times_s: np.ndarray, rate_hz: float) -> np.ndarray:
    """Cubic-spline resampling onto a uniform grid t0 + k / rate_hz within the recorded span.

    Parameters
    ----------
    positions : ndarray, (n_frames, n_roles, 3)
    times_s : ndarray, (n_frames,)
        Strictly increasing timestamps in seconds.
    rate_hz : float
        Output rate in Hz.

    Returns
    -------
    ndarray, (n_out, n_roles, 3)
    """
    if not (np.isfinite(rate_hz) and rate_hz > 0):
        raise ValueError(f"{rate_hz=} must be a finite rate in Hz > 0")
    if not np.all(np.diff(times_s) > 0):
        raise FeatureError("timestamps must increase strictly to resample")
    n_out = int(np.floor((times_s[-1] - times_s[0]) * rate_hz * (1 + 1e-12))) + 1
    grid = times_s[0] + np.arange(n_out) / rate_hz
    spline = make_interp_spline(times_s, positions, k=min(3, len(times_s) - 1), axis=0)
    return np.asarray(spline(grid))


def smooth(positions: np.ndarray, dt_s: float, *, sigma_s: float) -> np.ndarray:
    """Gaussian jitter filter along time (axis -3 of (..., n_frames, n_roles, 3)), ``sigma_s``
    seconds; 0 leaves the input unchanged."""
    if not (np.isfinite(sigma_s) and sigma_s >= 0):
        raise ValueError(f"{sigma_s=} must be a finite number of seconds >= 0")
    if sigma_s == 0:
        return positions
    if sigma_s / dt_s > MAX_SIGMA_SAMPLES:
        raise FeatureError(
            f"{sigma_s=} at {1 / dt_s:g} Hz is {sigma_s / dt_s:g} samples; at most "
            f"{MAX_SIGMA_SAMPLES:g} (lower sigma_s or the rate)"
        )
    # scipy's gaussian_filter1d(..., mode="nearest", truncate=TRUNCATE), without making its taps
    # again on every call
    return np.asarray(
        correlate1d(positions, gaussian_taps(sigma_s / dt_s), axis=-3, mode="nearest")
    )


@lru_cache(maxsize=16)
def gaussian_taps(sigma_samples: float) -> np.ndarray:
    """The taps scipy's ``gaussian_filter1d`` correlates with, ``sigma_samples`` wide (its
    response to a unit impulse, exact: every other term is a zero), shape (2 radius + 1,)."""
    radius = int(TRUNCATE * sigma_samples + 0.5)
    impulse = np.zeros(2 * radius + 1)
    impulse[radius] = 1.0
    taps = gaussian_filter1d(impulse, sigma_samples, mode="constant", truncate=TRUNCATE)
    taps.flags.writeable = False
    return taps


def smooth_radius(dt_s: float, *, sigma_s: float) -> int:
    """Samples either side that :func:`smooth` reads for one output sample (scipy's radius);
    0 for ``sigma_s`` 0. An output sample at least this far from both ends of the array depends
    on the samples around it only, not on the array's ends."""
    return int(TRUNCATE * (sigma_s / dt_s) + 0.5)  # as scipy rounds it


def trim_bounds(v: np.ndarray, *, ratio: float = TRIM_RATIO) -> tuple[int, int]:
    """0-based inclusive (n1, n2): first and last sample with v > ratio x mean(v), shape (n,) in."""
    above = np.flatnonzero(v > ratio * v.mean())
    if above.size == 0:
        raise FeatureError("no speed sample exceeds the trimming threshold (the motion is still)")
    return int(above[0]), int(above[-1])
