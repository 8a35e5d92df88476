"""The ring buffer's rules on crafted frame sequences, with grid values worked out by hand."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from mocap_stream.live.frames import Frame
from mocap_stream.live.ring import StreamBuffer
from mocap_stream.method.clips import read_role_positions
from mocap_stream.method.skeleton import ROLES
from mocap_stream.method.speed import frame_heights
from mocap_stream.method.windows import WindowConfig, stream_window_points, window_features

from conftest import require_shared, shared_clips

# 10 Hz grid, windows of 4 samples ending every sample, height over the first 0.1 s.
SMALL = WindowConfig(window_s=0.4, hop_s=0.1, grid_hz=10.0, sigma_s=0.0, height_s=0.1)
IDENTITY = np.eye(3)
# A standing skeleton (pelvis at the origin), so pelvis-frame positions are these plus the shift.
REST = np.random.default_rng(0).normal(size=(len(ROLES), 3))
REST[0] = 0.0


def frame(t_s: float, x: float, counter: int | None = None) -> Frame:
    """Every joint but the pelvis shifted by ``x`` along the pelvis's own x axis."""
    positions = REST.copy()
    positions[1:, 0] += x
    return Frame("s", t_s, 0.0, counter, positions, IDENTITY)


def shifts(buffer: StreamBuffer, frames: list[Frame]) -> list[tuple[float, np.ndarray]]:
    """(t_s, x shift of each sample) of every window the frames complete."""
    out = []
    for f in frames:
        due, _ = buffer.push(f)
        out += [(w.t_s, w.samples[:, 5, 0] - REST[5, 0]) for w in due]
    return out


def test_grid_values_by_linear_interpolation() -> None:
    buffer = StreamBuffer(SMALL)
    # frames at 0, 0.1, 0.25, 0.3, 0.42 s with x = 0, 1, 4, 5, 11
    got = shifts(buffer, [frame(0.0, 0.0), frame(0.1, 1.0), frame(0.25, 4.0), frame(0.3, 5.0)])
    # grid 0, 0.1, 0.2, 0.3: x = 0, 1, 1 + (0.1 / 0.15) * 3 = 3, 5
    assert [t for t, _ in got] == [pytest.approx(0.3)]
    np.testing.assert_allclose(got[0][1], [0.0, 1.0, 3.0, 5.0], atol=1e-12)
    got = shifts(buffer, [frame(0.42, 11.0)])
    # grid 0.4: x = 5 + (0.1 / 0.12) * 6 = 10
    np.testing.assert_allclose(got[0][1], [1.0, 3.0, 5.0, 10.0], atol=1e-12)
    assert buffer.counts.frames == 5


def test_late_and_duplicate_frames_are_counted_and_dropped() -> None:
    clean = [frame(i / 10, float(i * i), counter=i) for i in range(8)]
    messy = clean[:4] + [frame(0.25, 99.0, counter=9), frame(0.3, 98.0, counter=3)]
    messy += [frame(0.3, 97.0, counter=10)] + clean[4:]
    got_clean = shifts(StreamBuffer(SMALL), clean)
    buffer = StreamBuffer(SMALL)
    got = shifts(buffer, messy)
    # 0.25 s is older than the newest (0.3 s): late; counter 3 again, and 0.3 s again: duplicates
    assert (buffer.counts.late, buffer.counts.duplicate) == (1, 2)
    assert buffer.counts.frames == len(clean)
    assert len(got) == len(got_clean) == 5
    for (t, x), (t_clean, x_clean) in zip(got, got_clean, strict=True):
        assert t == t_clean
        np.testing.assert_array_equal(x, x_clean)


def test_counter_jumps_count_as_dropped() -> None:
    buffer = StreamBuffer(SMALL)
    shifts(buffer, [frame(0.0, 0, 7), frame(0.1, 0, 8), frame(0.2, 0, 12), frame(0.3, 0, 13)])
    assert buffer.counts.dropped == 3


def test_a_gap_gives_no_window_until_a_full_window_has_come_again() -> None:
    buffer = StreamBuffer(SMALL)
    before = [frame(0.1 * i, float(i)) for i in range(6)]  # 0 .. 0.5 s
    got = shifts(buffer, before)
    assert [round(t, 9) for t, _ in got] == [0.3, 0.4, 0.5]
    due, gap = buffer.push(frame(0.9, 9.0))  # 0.4 s of silence
    assert gap and due == []
    assert buffer.fill == 0.0  # grid 0.6 .. 0.9 lies in the gap
    after = [frame(0.9 + 0.1 * i, 9.0 + i) for i in range(1, 6)]  # 1.0 .. 1.4 s
    got = shifts(buffer, after)
    # the first window wholly after the gap holds 1.0 .. 1.3
    assert [round(t, 9) for t, _ in got] == [1.3, 1.4]
    np.testing.assert_allclose(got[0][1], [10.0, 11.0, 12.0, 13.0], atol=1e-12)
    assert buffer.fill == 1.0


def test_a_gap_of_exactly_max_gap_is_not_a_gap() -> None:
    buffer = StreamBuffer(SMALL)
    buffer.push(frame(0.0, 0.0))
    _, gap = buffer.push(frame(0.25, 1.0))
    assert not gap


def test_memory_is_bounded_whatever_the_sender_does() -> None:
    buffer = StreamBuffer(SMALL)
    size = buffer._ring.nbytes + buffer._frames_in.nbytes
    shifts(buffer, [frame(0.0, 0.0), frame(0.1, 1.0)])
    shifts(buffer, [frame(1e9, 2.0), frame(1e9 + 0.1, 3.0)])  # a clock 30 years ahead
    shifts(buffer, [frame(1e9 + 0.1 + 1e-7 * i, float(i)) for i in range(1, 2000)])  # 10 MHz
    assert buffer._ring.nbytes + buffer._frames_in.nbytes == size
    assert buffer.capacity == SMALL.n_window + 5  # ceil(0.25 s x 10 Hz) + 2


def test_height_is_measured_over_the_first_height_s_and_then_fixed() -> None:
    config = WindowConfig(window_s=0.4, hop_s=0.1, grid_hz=10.0, height_s=0.25)
    buffer = StreamBuffer(config)
    grown = [frame(0.1 * i, 0.0) for i in range(6)]
    for i, f in enumerate(grown):
        f.positions[1:] *= 1.0 + i  # the skeleton grows: only frames before 0.25 s count
        buffer.push(f)
    expected = stream_window_points(
        np.array([f.t_s for f in grown]),
        np.stack([f.positions for f in grown]),
        config,
        pelvis_rotation=np.stack([IDENTITY] * 6),
    ).height
    rest_height = float(frame_heights(REST[None])[0])
    # frames at 0, 0.1 and 0.2 s, of scale 1, 2 and 3: the mean is twice the rest height
    assert buffer.height == pytest.approx(2 * rest_height, rel=1e-12)
    assert expected == pytest.approx(2 * rest_height, rel=1e-12)


def test_input_rate_is_frames_per_second_of_sender_time() -> None:
    config = WindowConfig(window_s=1.0, hop_s=0.5, grid_hz=60.0, sigma_s=0.0, height_s=0.1)
    buffer = StreamBuffer(config)
    for i in range(120):
        buffer.push(frame(i / 30, float(np.sin(i / 5))))
    assert buffer.input_hz == pytest.approx(30.0, rel=0.03)


def test_a_clock_that_goes_back_beyond_max_gap_or_with_its_counter_is_a_restart() -> None:
    buffer = StreamBuffer(dataclasses.replace(SMALL, max_gap_s=0.5))
    shifts(buffer, [frame(10.0, 0, 100), frame(10.1, 0, 101)])
    assert buffer.restart_reason(frame(10.05, 0, 102)) is None  # a little late: late, no restart
    assert buffer.restart_reason(frame(9.7, 0, 102)) is None  # back 0.4 s, within max_gap_s
    assert buffer.restart_reason(frame(9.5, 0, 102)) is not None  # back 0.6 s
    assert "clock went back" in (buffer.restart_reason(frame(0.0, 0, 0)) or "")
    assert "counter went back from 101 to 0" in (buffer.restart_reason(frame(10.05, 0, 0)) or "")
    assert buffer.restart_reason(frame(10.2, 0, 0)) is None  # counter reset, clock goes on


# the shipped configuration; a window every grid sample; another grid rate and width; no
# filter; a filter so wide that every sample is near a window's end; one whose ends meet
SPEED_CONFIGS = [
    WindowConfig(),
    WindowConfig(hop_s=1 / 60),
    WindowConfig(window_s=2.0, grid_hz=120.0, sigma_s=0.05),
    WindowConfig(sigma_s=0.0),
    WindowConfig(sigma_s=0.5),  # radius 120 samples, the window 180
    WindowConfig(sigma_s=0.37),  # radius 89: the window's two ends' filters meet
]


@pytest.mark.slow
def test_a_due_windows_speed_is_the_window_rule_bit_for_bit_across_gaps() -> None:
    # The ring keeps the stream's own filtered speed and refilters only a window's ends: each
    # window's speed must be window_features' on its samples exactly, after gaps too.
    require_shared()
    rng = np.random.default_rng(5)
    n_windows = 0
    for path in shared_clips()[::12]:
        clip = read_role_positions(path)
        n = clip.positions.shape[0]
        t_s = np.arange(n) * clip.dt_s + rng.uniform(0, 0.3 * clip.dt_s, n)  # jittered
        kept = np.ones(n, dtype=bool)
        kept[n // 2 : n // 2 + int(0.4 / clip.dt_s)] = False  # a gap of 0.4 s
        for config in SPEED_CONFIGS:
            buffer = StreamBuffer(config)
            for i in np.flatnonzero(kept):
                f = Frame("s", t_s[i], 0.0, None, clip.positions[i], clip.pelvis_rotation[i])
                for window in buffer.push(f)[0]:
                    _, v, _ = window_features(window.samples[None], window.height, config)
                    assert np.array_equal(window.speed, v[0]), (path.name, config, window.t_s)
                    n_windows += 1
    assert n_windows > 1000
