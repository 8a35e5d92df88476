"""One performer's frames on the live grid: a preallocated ring and the stream's counts. Pure.

:class:`StreamBuffer` applies :mod:`mocap_stream.method.windows`' rule one frame at a time: each
frame is turned into the pelvis frame (by :func:`pose_frames`, for a whole batch of frames at
once, since that work needs the frame alone), grid samples t0 + j / grid_hz up to its time are
interpolated between it and the previous frame (the same sums as
:func:`~mocap_stream.method.windows.grid_samples`), and every window that becomes due is copied
out with its speed for the engine to score. The ring keeps the stream's filtered speed, each
step made once, so that a window filters only the samples near its ends and those new since the
last window (the speeds are the window rule's, bit for bit). Frames older than the newest are
late, repeats are duplicates (both counted and dropped), unless
:meth:`StreamBuffer.restart_reason` finds that the sender restarted (its clock went back more
than ``max_gap_s``, or its clock and frame counter both went back): the engine then starts the
stream again with a reset. A silence longer than ``max_gap_s`` invalidates the grid samples
inside it, so no window across it is scored. The ring holds ``n_window`` plus a margin of
samples, whatever the sender does.

Shapes: positions ``(n_roles, 3)``; the ring ``(capacity, n_roles, 3)``; a due window
``(n_window, n_roles, 3)``, pelvis-frame positions in the source's length unit.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from mocap_stream.errors import FeatureError
from mocap_stream.live.frames import Frame
from mocap_stream.method import speed as sp
from mocap_stream.method.skeleton import PRINCIPAL, ROLES
from mocap_stream.method.windows import WindowConfig, first_scored_index, window_speed


@dataclass
class StreamCounts:
    """What happened to a stream's input so far (frames counted, not bytes)."""

    frames: int = 0
    late: int = 0
    duplicate: int = 0
    dropped: int = 0  # missing from the sender's frame counter sequence
    invalid: dict[str, int] = field(default_factory=dict)  # by reason

    @property
    def n_invalid(self) -> int:
        return sum(self.invalid.values())


@dataclass(frozen=True, eq=False)
class DueWindow:
    """A window ready to score.

    Attributes
    ----------
    t_s : float
        Its last grid time, sender seconds.
    samples : ndarray, (n_window, n_roles, 3)
        A copy of the ring's samples, pelvis frame, source unit.
    speed : ndarray, (n_window - 1,)
        Its speed v, body heights per second: what
        :func:`~mocap_stream.method.windows.window_features` makes of ``samples``.
    height : float
        The stream's body height H.
    arrival_s : float
        Arrival (monotonic seconds) of the frame that completed it.
    """

    t_s: float
    samples: np.ndarray
    speed: np.ndarray
    height: float
    arrival_s: float


class Pose(NamedTuple):
    """What a frame's place on the grid needs of it alone, made for a batch at once by
    :func:`pose_frames`.

    Attributes
    ----------
    local : ndarray, (n_roles, 3)
        Its positions in the pelvis frame, source unit.
    height : float
        Its :func:`~mocap_stream.method.speed.frame_heights`, source unit.
    fault : str
        Why its pelvis rotation cannot be estimated, or "" (then ``local`` is usable).
    finite : bool
        Its time and positions hold no NaN or inf.
    """

    local: np.ndarray
    height: float
    fault: str
    finite: bool


def pose_frames(frames: Sequence[Frame]) -> list[Pose]:
    """Each frame's :class:`Pose`, vectorised over the batch (any streams, in any order): the
    pelvis rotation (given, or estimated from the hips and neck), the pelvis frame and the
    height sums. A frame's pose depends on that frame only."""
    if not frames:
        return []
    positions = np.stack([frame.positions for frame in frames])
    rotation = np.empty((len(frames), 3, 3))
    fault = np.full(len(frames), "", dtype=object)
    given = [k for k, frame in enumerate(frames) if frame.pelvis_rotation is not None]
    if given:
        rotation[given] = [f.pelvis_rotation for f in frames if f.pelvis_rotation is not None]
    if len(given) < len(frames):
        estimated = [k for k, frame in enumerate(frames) if frame.pelvis_rotation is None]
        rotation[estimated], fault[estimated] = sp.pelvis_rotation_faults(positions[estimated])
    local = sp.pelvis_frame(positions, rotation)  # NaN rows for a faulty frame, never used
    heights = sp.frame_heights(positions).tolist()
    times_s = np.array([frame.t_s for frame in frames])
    finite = (np.isfinite(times_s) & np.isfinite(positions).all(axis=(1, 2))).tolist()
    return [Pose(local[k], heights[k], fault[k], finite[k]) for k in range(len(frames))]


class StreamBuffer:
    """The grid, height and counts of one stream.

    Parameters
    ----------
    config : WindowConfig
        Its ``max_gap_s``: a longer silence between two frames (sender time) is a gap.
    height : float, optional
        The body height, if the user gives it; else measured over the first ``height_s``.
    """

    def __init__(self, config: WindowConfig, *, height: float | None = None) -> None:
        self.config = config
        # a frame after a silence of at most max_gap_s adds at most this many samples
        margin = math.ceil(config.max_gap_s * config.grid_hz) + 2
        self.capacity = config.n_window + margin
        self._grid_hz, self._n_window, self._n_hop = config.grid_hz, config.n_window, config.n_hop
        self._ring = np.zeros((self.capacity, len(ROLES), 3))
        # the stream's own speed (filtered principal joints / H), each step made once: inside a
        # window, away from its ends, the window's filter gives the same values
        self._radius = sp.smooth_radius(config.dt_s, sigma_s=config.sigma_s)
        self._speed = np.zeros(self.capacity)  # step k (grid k to k + 1) at slot k % capacity
        self._speed_to = 0  # the first step not yet made
        self._frames_in = np.zeros(self.capacity, dtype=np.int64)  # frames per grid sample
        self._first_scored = first_scored_index(config)
        self.counts = StreamCounts()
        self.height = height
        self._height_sum, self._height_n = 0.0, 0
        self.t0_s: float | None = None
        self.last_t_s = -math.inf
        self._last_counter: int | None = None
        self._last = np.zeros((len(ROLES), 3))
        self._next_j = 0  # next grid index to fill
        self._last_invalid_j = -1  # newest grid index inside a gap

    @property
    def n_filled(self) -> int:
        """Grid samples filled so far."""
        return self._next_j

    @property
    def fill(self) -> float:
        """Fraction of the newest window's samples that are filled and outside any gap, 0 to 1."""
        n_window = self.config.n_window
        covered = min(self._next_j - 1 - self._last_invalid_j, self._next_j, n_window)
        return max(covered, 0) / n_window

    @property
    def input_hz(self) -> float:
        """Frames per second of sender time over the newest window's samples."""
        n = min(self._next_j, self.config.n_window)
        if n < 2:
            return 0.0
        slots = np.arange(self._next_j - n, self._next_j) % self.capacity
        return float(self._frames_in[slots].sum()) / (n / self.config.grid_hz)

    def restart_reason(self, frame: Frame) -> str | None:
        """Why ``frame`` starts its stream again, or None: its time is more than ``max_gap_s``
        before the newest frame's (the sender's clock restarted), or both its time and its frame
        counter went back (the sender restarted). A frame only a little older is late."""
        back_s = self.last_t_s - frame.t_s
        if back_s > self.config.max_gap_s:
            return f"the sender's clock went back {back_s:.3f} s (more than max_gap_s)"
        if (
            back_s > 0
            and frame.counter is not None
            and self._last_counter is not None
            and frame.counter < self._last_counter
        ):
            return (
                f"the sender's frame counter went back from {self._last_counter} to {frame.counter}"
            )
        return None

    def push(self, frame: Frame, pose: Pose | None = None) -> tuple[list[DueWindow], bool]:
        """Place ``frame`` on the grid; ``pose`` is its row of :func:`pose_frames` over its batch
        (made here for the frame alone when not given).

        Raises FeatureError for a pose the pelvis frame or the height cannot use (the hips
        coincide); the frame is then not taken.

        Returns
        -------
        due : list of DueWindow
            Windows completed by this frame, oldest first.
        gap : bool
            True when the frame ends a silence longer than ``max_gap_s``.
        """
        t_s, counts = frame.t_s, self.counts
        if t_s == self.last_t_s or (
            frame.counter is not None and frame.counter == self._last_counter
        ):
            counts.duplicate += 1
            return [], False
        if t_s < self.last_t_s:
            counts.late += 1
            return [], False
        local, frame_height, fault, _ = pose or pose_frames([frame])[0]
        if fault:  # a degenerate pose, refused before anything counts
            raise FeatureError(fault)
        self._measure_height(frame.t_s, frame_height)
        if self._last_counter is not None and frame.counter is not None:
            counts.dropped += max(frame.counter - self._last_counter - 1, 0)
        counts.frames += 1
        self._last_counter = frame.counter
        if self.t0_s is None:
            self.t0_s, self.last_t_s = t_s, t_s
            self._ring[0], self._last, self._next_j = local, local, 1
            self._frames_in[0] = 1
            return [], False
        gap = t_s - self.last_t_s > self.config.max_gap_s
        first_new, grid_hz, capacity = self._next_j, self._grid_hz, self.capacity
        # the newest grid index j with t0 + j / grid_hz <= t_s (computed as the grid computes it)
        last_new = math.floor((t_s - self.t0_s) * grid_hz) + 1
        while self.t0_s + last_new / grid_hz > t_s:
            last_new -= 1
        if last_new >= first_new:
            # one sample or a few per frame: Python floats, the same sums as an array of them
            step = local - self._last
            for j in range(max(first_new, last_new - capacity + 1), last_new + 1):
                if gap:
                    self._last_invalid_j = last_new
                else:
                    weight = (self.t0_s + j / grid_hz - self.last_t_s) / (t_s - self.last_t_s)
                    self._ring[j % capacity] = self._last + weight * step
                self._frames_in[j % capacity] = 0
            self._next_j = last_new + 1
        self._frames_in[(self._next_j - 1) % capacity] += 1
        self.last_t_s, self._last = t_s, local
        return self._due(first_new, frame.arrival_s), gap

    def _measure_height(self, t_s: float, frame_height: float) -> None:
        if self.height is not None:
            return
        assert self.config.height_s > 0
        if self.t0_s is None or t_s - self.t0_s < self.config.height_s:
            self._height_sum += frame_height
            self._height_n += 1
        else:
            self.height = sp.checked_height(self._height_sum / self._height_n)

    def _due(self, first_new: int, arrival_s: float) -> list[DueWindow]:
        n_window, n_hop = self._n_window, self._n_hop
        # a window must lie wholly after the newest gap sample (this also skips a jump's span)
        start = max(first_new, self._first_scored, self._last_invalid_j + n_window)
        offset = (start - (n_window - 1)) % n_hop
        ends = range(start + (n_hop - offset) % n_hop, self._next_j, n_hop)
        due = []
        for j in ends:
            if self.height is None:
                continue
            slots = np.arange(j - n_window + 1, j + 1) % self.capacity
            assert self.t0_s is not None
            t_s = self.t0_s + j / self.config.grid_hz
            samples = self._ring[slots]
            speed = self._window_speed(j, samples)
            due.append(DueWindow(t_s, samples, speed, self.height, arrival_s))
        return due

    def _window_speed(self, j: int, samples: np.ndarray) -> np.ndarray:
        """The speed of the window ending at grid index ``j`` (its ``samples`` (n_window, n_roles,
        3)), as :func:`~mocap_stream.method.windows.window_features` computes it, to the bit.

        A filtered sample at least ``radius`` from both ends of the window depends on the samples
        around it only, so the speed between two such samples is the stream's own: each is made
        once, from the grid samples that came since the last window, and kept. The window's
        first ``radius`` steps and its last are made from its own ends (mode "nearest"). One
        filter runs over its first ``2 radius + 1`` samples followed by the new samples (which
        end at the window's end); the steps across the seam are not used. Every step is made from
        samples of a window, so none spans a gap; after a gap or a long jump the first window
        makes all its steps.
        """
        assert self.height is not None
        config, radius, n_window = self.config, self._radius, self._n_window
        start = j - n_window + 1
        if n_window <= 2 * radius:  # every sample is near an end: the window's own filter
            filtered = sp.smooth(
                samples[:, PRINCIPAL] / self.height, config.dt_s, sigma_s=config.sigma_s
            )
            return window_speed(filtered, config)
        first_new = max(self._speed_to, start + radius)  # the first stream step not yet made
        head = samples[: 2 * radius + 1, PRINCIPAL]
        new = samples[first_new - radius - start :, PRINCIPAL]
        filtered = sp.smooth(
            np.concatenate([head, new]) / self.height, config.dt_s, sigma_s=config.sigma_s
        )
        steps = window_speed(filtered, config)
        # past the head's 2 radius + 1 samples and the radius before first_new: steps[3 radius + 1
        # + k] is the step from grid index first_new + k
        new_steps = steps[3 * radius + 1 :]
        made = j - radius - first_new  # stream steps first_new .. j - radius - 1; then the tail's
        self._speed[np.arange(first_new, j - radius) % self.capacity] = new_steps[:made]
        self._speed_to = j - radius
        kept = self._speed[np.arange(start + radius, j - radius) % self.capacity]
        return np.concatenate([steps[:radius], kept, new_steps[made:]])
