"""Sliding windows, the live variant of the method (METHOD.md "Sliding windows"). Pure numpy.

One rule makes every live point and every reference-cloud point, so that they compare:

frames (sender time) -> pelvis frame (source unit) -> linear interpolation onto the grid
t0 + j / grid_hz (never across a gap longer than ``max_gap_s``) -> every ``n_hop`` grid samples, the
last ``n_window`` of them / H -> Gaussian filter over the window -> v over its n_window - 1 steps
-> Hann, padding to ``n_fft`` >= 2048 -> (q_I, q_C). No lead-in removal or trimming in a window.

H is the body height over the stream's frames with t - t0 < ``height_s``; so that a live engine
knows H before it scores, a window gives a point only when it ends at or after t0 + ``height_s``.
Each frame is turned into the pelvis frame before the interpolation, so rotations are never
interpolated. The window is causal: it ends at its newest grid sample.

Shapes: times_s ``(n_frames,)`` seconds; positions ``(n_frames, n_roles, 3)`` in
:data:`~mocap_stream.method.skeleton.ROLES` order; pelvis_rotation ``(n_frames, 3, 3)``; grid
samples ``(n_grid, n_roles, 3)``; windows ``(n_windows, n_window, n_roles, 3)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from mocap_stream.errors import FeatureError
from mocap_stream.method import speed as sp
from mocap_stream.method.features import (
    FeatureParams,
    checked_rate,
    is_finite_number,
    normalised_without_lead_in,
)
from mocap_stream.method.skeleton import PRINCIPAL
from mocap_stream.method.spectrum import SpeedSpectrum, complexity, intensity

MAX_GAP_S = 0.25  # default: a longer silence between two frames is a gap, not motion


@dataclass(frozen=True)
class WindowConfig:
    """The live configuration; a live point compares only with points made under the same one.

    Attributes
    ----------
    window_s : float
        Window length, seconds; ``n_window = round(window_s * grid_hz)`` grid samples (>= 4).
    hop_s : float
        A window ends every ``n_hop = round(hop_s * grid_hz)`` grid samples (>= 1), seconds.
    grid_hz : float
        Grid rate, Hz: one rate for every stream and every reference clip (``fs_hz`` in an
        archive's ``live`` and a features stream's ``desc/window``).
    sigma_s, k1, k2 : float
        As in :class:`~mocap_stream.method.features.FeatureParams`.
    height_s : float
        The body height is measured over a stream's first ``height_s`` seconds of frames.
    max_gap_s : float
        Frames further apart than this, seconds, leave a gap no window spans; a live stream
        silent for longer goes stale. It changes no point, so configurations that differ only
        in it are equal (an archive's clouds serve any) and an archive does not record it.

    The defaults come from docs/window-study.md: 3 s windows keep a cloud for every category of
    the shared clips (4 s leaves none of the short dash clips); 60 Hz separates as well as 120 Hz
    at half the samples; a 0.5 s hop; 2 s of height (within 1 % of the whole-file height there)
    is below the window, so the first point is not delayed.
    """

    window_s: float = 3.0
    hop_s: float = 0.5
    grid_hz: float = 60.0
    sigma_s: float = FeatureParams.sigma_s
    k1: float = FeatureParams.k1
    k2: float = FeatureParams.k2
    height_s: float = 2.0
    max_gap_s: float = field(default=MAX_GAP_S, compare=False)

    def __post_init__(self) -> None:
        for name in ("window_s", "hop_s", "grid_hz", "height_s"):
            value = getattr(self, name)
            if not (is_finite_number(value) and value > 0):
                raise ValueError(f"{name}={value!r} must be a finite number > 0")
        if not (is_finite_number(self.max_gap_s) and self.max_gap_s > 0):
            raise ValueError(f"max_gap_s={self.max_gap_s!r} must be a finite number of seconds > 0")
        params = FeatureParams(k1=self.k1, k2=self.k2, sigma_s=self.sigma_s)
        object.__setattr__(self, "grid_hz", checked_rate("grid_hz", self.grid_hz))
        for name in ("window_s", "hop_s", "height_s", "max_gap_s"):
            object.__setattr__(self, name, float(getattr(self, name)))
        for name in ("k1", "k2", "sigma_s"):
            object.__setattr__(self, name, getattr(params, name))
        if self.n_window < 4:
            raise ValueError(
                f"window_s={self.window_s} at grid_hz={self.grid_hz} is {self.n_window} samples; "
                "a window needs at least 4"
            )
        if self.n_hop < 1:
            raise ValueError(
                f"hop_s={self.hop_s} at grid_hz={self.grid_hz} is less than one sample"
            )

    @property
    def n_window(self) -> int:
        """Grid samples per window."""
        return round(self.window_s * self.grid_hz)

    @property
    def n_hop(self) -> int:
        """Grid samples between the ends of two windows."""
        return round(self.hop_s * self.grid_hz)

    @property
    def dt_s(self) -> float:
        """Grid interval, seconds."""
        return 1.0 / self.grid_hz

    @cached_property
    def spectrum(self) -> SpeedSpectrum:
        """The one spectrum every window of this configuration goes through (n_window - 1)."""
        return SpeedSpectrum(self.n_window - 1, self.dt_s)


@dataclass(frozen=True)
class WindowPoints:
    """The points of a stream's windows.

    Attributes
    ----------
    t_s : ndarray, (n_points,)
        Each window's last grid time, seconds on the sender's clock.
    q : ndarray, (n_points, 2)
        (q_I, q_C) of each window.
    height : float
        The stream's body height H, in its length unit.
    """

    t_s: np.ndarray
    q: np.ndarray
    height: float


def grid_times(t0_s: float, grid_hz: float, j: np.ndarray) -> np.ndarray:
    """Grid times t0 + j / grid_hz, seconds, shape of ``j``; the live engine uses the same sums."""
    return t0_s + j / grid_hz


def grid_samples(
    times_s: np.ndarray, values: np.ndarray, config: WindowConfig
) -> tuple[np.ndarray, np.ndarray]:
    """Linear interpolation of ``values`` (n_frames, ...) onto ``config``'s grid from
    ``times_s[0]``.

    Grid sample j at g = t0 + j / grid_hz takes the two frames with t_i < g <= t_(i+1) (sample 0
    is the first frame itself). It is invalid when those frames lie more than ``max_gap_s`` apart.

    Returns
    -------
    samples : ndarray, (n_grid, ...)
        Every grid time up to the last frame's.
    valid : ndarray of bool, (n_grid,)
    """
    if times_s.ndim != 1 or times_s.size < 1 or not np.all(np.diff(times_s) > 0):
        raise FeatureError("frame times must be a non-empty, strictly increasing sequence")
    if times_s.size == 1:
        return values[:1].copy(), np.ones(1, dtype=bool)
    t0_s = float(times_s[0])
    span = int(np.floor((times_s[-1] - t0_s) * config.grid_hz)) + 2
    grid = grid_times(t0_s, config.grid_hz, np.arange(span))
    grid = grid[: np.searchsorted(grid, times_s[-1], side="right")]
    after = np.maximum(np.searchsorted(times_s, grid, side="left"), 1)  # frame i + 1
    before = after - 1
    step_s = times_s[after] - times_s[before]
    weight = (grid - times_s[before]) / step_s
    shape = (-1,) + (1,) * (values.ndim - 1)
    samples = values[before] + weight.reshape(shape) * (values[after] - values[before])
    valid = step_s <= config.max_gap_s
    valid[0] = True  # the first frame itself
    return samples, valid


def window_ends(valid: np.ndarray, config: WindowConfig, *, first: int = 0) -> np.ndarray:
    """Grid indices where a scored window ends, shape (n_points,).

    A window ends at j = n_window - 1 + m n_hop; it is scored when all its samples are valid and
    j >= ``first`` (the first grid index at or after t0 + height_s).
    """
    n_window, n_hop = config.n_window, config.n_hop
    ends = np.arange(n_window - 1, valid.size, n_hop)
    ends = ends[ends >= first]
    invalid = np.concatenate([[0], np.cumsum(~valid)])
    return ends[invalid[ends + 1] - invalid[ends + 1 - n_window] == 0]


def window_features(
    windows: np.ndarray, height: float | np.ndarray, config: WindowConfig
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(q_I, q_C) of each window, and its speed and PSD.

    Parameters
    ----------
    windows : ndarray, (n_windows, n_window, n_roles, 3)
        Pelvis-frame positions on the grid, in the source's length unit.
    height : float or ndarray (n_windows,)
        Body height H in that unit (one per window when they come from several streams).

    Returns
    -------
    q : ndarray, (n_windows, 2)
        NaN for a window in which nothing moves.
    speed : ndarray, (n_windows, n_window - 1)
        Body heights per second.
    psd : ndarray, (n_windows, n_bins)
        Zero for a window in which nothing moves.
    """
    scale = np.reshape(height, (-1, 1, 1, 1)) if np.ndim(height) else height
    # only the joints the speed sums are filtered (the filter works line by line: the same
    # values)
    filtered = sp.smooth(windows[:, :, PRINCIPAL] / scale, config.dt_s, sigma_s=config.sigma_s)
    v = window_speed(filtered, config)
    q, psd = speed_features(v, config)
    return q, v, psd


def window_speed(filtered: np.ndarray, config: WindowConfig) -> np.ndarray:
    """:func:`~mocap_stream.method.speed.speed`'s steps over filtered principal joints.

    ``filtered`` (..., n_window, n_principal, 3) in body heights; returns (..., n_window - 1) in
    body heights per second.
    """
    step = filtered[..., 1:, :, :] - filtered[..., :-1, :, :]  # np.diff's, without its checks
    return np.sqrt(np.add.reduce(step**2, axis=(-2, -1))) / config.dt_s


def speed_features(v: np.ndarray, config: WindowConfig) -> tuple[np.ndarray, np.ndarray]:
    """(q_I, q_C) of each window's speed ``v`` (n_windows, n_window - 1), and its PSD.

    Returns q (n_windows, 2), NaN for a window in which nothing moves, and the PSD (n_windows,
    n_bins), zero for such a window.
    """
    spectrum = config.spectrum
    q = np.full((v.shape[0], 2), np.nan)
    psd = spectrum.psd(v)
    moving = v.max(axis=-1) > 0
    if moving.all():  # the usual case, without copying the spectra
        q[:, 0] = intensity(psd, spectrum.freqs_hz, k1=config.k1)
        q[:, 1] = complexity(psd, spectrum.freqs_hz, k2=config.k2)
    elif moving.any():
        q[moving, 0] = intensity(psd[moving], spectrum.freqs_hz, k1=config.k1)
        q[moving, 1] = complexity(psd[moving], spectrum.freqs_hz, k2=config.k2)
    return q, psd


def first_scored_index(config: WindowConfig) -> int:
    """The smallest grid index j with j / grid_hz >= height_s: no window ends before it."""
    j = math.ceil(config.height_s * config.grid_hz)
    while j > 0 and (j - 1) / config.grid_hz >= config.height_s:
        j -= 1
    while j / config.grid_hz < config.height_s:
        j += 1
    return j


def stream_window_points(
    times_s: np.ndarray,
    positions: np.ndarray,
    config: WindowConfig,
    *,
    pelvis_rotation: np.ndarray | None = None,
    height: float | None = None,
) -> WindowPoints:
    """Every window point of a stream's frames, as the live engine computes them one by one.

    Parameters
    ----------
    times_s : ndarray, (n_frames,)
        Sender timestamps, strictly increasing, seconds.
    positions : ndarray, (n_frames, n_roles, 3)
    pelvis_rotation : ndarray (n_frames, 3, 3), optional
        Estimated from the positions when not given.
    height : float, optional
        H in the positions' unit; by default measured over the first ``config.height_s`` seconds.
    """
    if pelvis_rotation is None:
        pelvis_rotation = sp.estimate_pelvis_rotation(positions)
    if height is None:
        height = sp.body_height(positions[times_s - times_s[0] < config.height_s])
    samples, valid = grid_samples(times_s, sp.pelvis_frame(positions, pelvis_rotation), config)
    # The live engine only knows H once a frame at or after t0 + height_s has come.
    ends = window_ends(valid, config, first=first_scored_index(config))
    if ends.size == 0:
        return WindowPoints(np.empty(0), np.empty((0, 2)), height)
    windows = np.lib.stride_tricks.sliding_window_view(samples, config.n_window, axis=0)
    q, _, _ = window_features(
        np.moveaxis(windows[ends + 1 - config.n_window], -1, 1), height, config
    )
    keep = ~np.isnan(q[:, 0])
    t_s = grid_times(float(times_s[0]), config.grid_hz, ends)
    return WindowPoints(t_s[keep], q[keep], height)


def file_window_points(
    positions: np.ndarray,
    dt_s: float,
    config: WindowConfig,
    *,
    pelvis_rotation: np.ndarray | None = None,
) -> tuple[WindowPoints, int]:
    """A file's reference cloud: its lead-in dropped, then :func:`stream_window_points`.

    ``positions`` (n_frames, n_roles, 3) every ``dt_s`` seconds. Returns the points and the
    number of lead-in frames dropped; frame n is at n dt_s, so the times stay the file's own.
    """
    _, _, dropped = normalised_without_lead_in(positions, pelvis_rotation, dt_s)
    times_s = np.arange(positions.shape[0]) * dt_s
    rotation = None if pelvis_rotation is None else pelvis_rotation[dropped:]
    points = stream_window_points(
        times_s[dropped:], positions[dropped:], config, pelvis_rotation=rotation
    )
    return points, dropped
