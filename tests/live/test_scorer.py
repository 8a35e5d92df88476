"""The synchronous scorer: its points are the engine's and the pure rule's, frame by frame."""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator

import numpy as np
import pytest
from mocap_stream.archive.format import load_archive
from mocap_stream.errors import ArchiveError
from mocap_stream.live.engine import Engine, archive_reference
from mocap_stream.live.frames import Event, Frame, Source
from mocap_stream.live.results import Result
from mocap_stream.live.scorer import LiveScorer
from mocap_stream.method.windows import WindowConfig, stream_window_points

from live_helpers import ListSink, role_clip

ARCHIVE = load_archive()  # the shipped one: 3 s windows every 0.5 s at 60 Hz, 2 s of height
CONFIG = ARCHIVE.live
assert CONFIG is not None


def push_all(scorer: LiveScorer, stream: str, times: np.ndarray, positions: np.ndarray,
             rotations: np.ndarray | None = None) -> list[Result]:  # fmt: skip
    results = []
    for k, t in enumerate(times):
        rotation = None if rotations is None else rotations[k]
        results += scorer.push(stream, float(t), positions[k], rotation, counter=k)
    return results


def assert_rule_points(results: list[Result], times: np.ndarray, positions: np.ndarray,
                       rotations: np.ndarray | None = None) -> None:  # fmt: skip
    assert CONFIG is not None
    expected = stream_window_points(times, positions, CONFIG, pelvis_rotation=rotations)
    assert len(results) == expected.t_s.size > 0
    np.testing.assert_array_equal([r.t_s for r in results], expected.t_s)
    got = np.array([[r.q_I, r.q_C] for r in results])
    np.testing.assert_allclose(got, expected.q, rtol=0, atol=1e-12)


class ListSource(Source):
    """Events from a list, handed over as fast as the engine takes them."""

    def __init__(self, events: list[Event]) -> None:
        self.name = "list"
        self._events = events

    async def start(self) -> None:
        pass

    async def events(self) -> AsyncIterator[Event]:
        for event in self._events:
            yield event
            await asyncio.sleep(0)

    async def close(self) -> None:
        pass


def test_its_points_equal_the_running_engines() -> None:
    a, b = role_clip(seed=0), role_clip(seed=1)
    times = np.arange(480) / 60.0
    pairs = zip(range(480), times, *a, *b, strict=True)
    events: list[Event] = [
        frame
        for k, t, pa, ra, pb, rb in pairs
        for frame in (Frame("a", t, 0.0, k, pa, ra), Frame("b", t + 7.0, 0.0, k, pb, rb))
    ]
    sink = ListSink()
    asyncio.run(Engine(archive_reference(ARCHIVE)).run([ListSource(events)], [sink]))
    expected = sink.results()
    scorer = LiveScorer()
    got: list[Result] = []
    for event in events:
        assert isinstance(event, Frame)
        got += scorer.push(
            event.stream, event.t_s, event.positions, event.pelvis_rotation, counter=event.counter
        )
    assert len(got) == len(expected) == 2 * 11  # windows ending at frames 179, 209, ..., 479
    for mine, theirs in zip(got, expected, strict=True):
        assert (mine.stream, mine.t_s, mine.nearest_category) == (
            theirs.stream, theirs.t_s, theirs.nearest_category,
        )  # fmt: skip
        np.testing.assert_allclose(
            [mine.q_I, mine.q_C, mine.distance], [theirs.q_I, theirs.q_C, theirs.distance],
            rtol=0, atol=1e-12,
        )  # fmt: skip
        np.testing.assert_allclose(mine.psd, theirs.psd, rtol=1e-12, atol=0)
        assert mine.latency_ms >= 0


def test_the_points_come_as_their_windows_complete() -> None:
    positions, rotations = role_clip()
    scorer = LiveScorer()
    completing = []
    for k in range(480):
        results = scorer.push("a", k / 60, positions[k], rotations[k])
        completing += [(k, r.t_s) for r in results]
    # a 180-sample window ends every 30 samples, and is due with the frame at its last sample
    assert completing == [(k, k / 60) for k in range(179, 480, 30)]


def test_streams_are_kept_apart() -> None:
    a, b = role_clip(seed=0), role_clip(seed=1, n_frames=420)
    times_a = np.arange(480) / 60.0
    times_b = 50.0 + np.arange(420) / 50.0  # another clock, another rate
    scorer = LiveScorer()
    results: list[Result] = []
    for k in range(480):
        results += scorer.push("a", times_a[k], a[0][k], a[1][k])
        if k < 420:
            results += scorer.push("b", times_b[k], b[0][k])  # b's pelvis frame is estimated
    assert_rule_points([r for r in results if r.stream == "a"], times_a, *a)
    assert_rule_points([r for r in results if r.stream == "b"], times_b, b[0])
    summary = scorer.summary()
    assert (summary["a"]["frames"], summary["b"]["frames"]) == (480, 420)
    assert summary["a"]["points"] == sum(r.stream == "a" for r in results)


def test_a_gap_makes_no_window_across_it() -> None:
    positions, rotations = role_clip(n_frames=600)
    times = np.arange(600) / 60.0
    keep = (times < 4.0) | (times > 4.5)  # half a second missing; max_gap_s is 0.25
    results = push_all(LiveScorer(), "a", times[keep], positions[keep], rotations[keep])
    assert_rule_points(results, times[keep], positions[keep], rotations[keep])
    ends = np.array([r.t_s for r in results])
    assert not np.any((ends > 4.0) & (ends - CONFIG.window_s < 4.5))  # no window holds the gap
    assert ends.min() < 4.0 and ends.max() > 4.5 + CONFIG.window_s  # points before and after


def test_late_and_repeated_frames_are_counted_and_change_no_point() -> None:
    positions, rotations = role_clip()
    times = np.arange(480) / 60.0
    scorer = LiveScorer()
    results = push_all(scorer, "a", times[:300], positions[:300], rotations[:300])
    assert scorer.push("a", times[299] - 0.1, positions[0], rotations[0]) == []  # late
    assert scorer.push("a", times[299], positions[299], rotations[299]) == []  # duplicate
    results += push_all(scorer, "a", times[300:], positions[300:], rotations[300:])
    assert_rule_points(results, times, positions, rotations)
    summary = scorer.summary()["a"]
    assert (summary["late"], summary["duplicate"], summary["frames"]) == (1, 1, 480)
    assert results[-1].late == 1 and results[-1].duplicate == 1


def test_bad_frames_are_counted_and_bad_shapes_refused() -> None:
    positions, rotations = role_clip()
    scorer = LiveScorer()
    scorer.push("a", 0.0, np.full((19, 3), np.nan))
    assert scorer.summary()["a"]["invalid"] == {"non-finite": 1}
    with pytest.raises(ValueError, match=r"a: positions of shape \(19,\); need \(19, 3\)"):
        scorer.push("a", 0.1, positions[0, :, 0])
    with pytest.raises(ValueError, match=r"a: pelvis_rotation of shape \(3,\); need \(3, 3\)"):
        scorer.push("a", 0.1, positions[0], rotations[0, 0])
    assert scorer.summary()["a"]["frames"] == 0


def test_a_reset_starts_the_stream_again() -> None:
    positions, rotations = role_clip()
    times = np.arange(480) / 60.0
    scorer = LiveScorer()
    push_all(scorer, "a", times[:240], positions[:240], rotations[:240])
    scorer.reset("a")
    results = push_all(scorer, "a", times[240:], positions[240:], rotations[240:])
    assert_rule_points(results, times[240:], positions[240:], rotations[240:])
    assert scorer.summary()["a"]["frames"] == 480  # the counts go on across the reset


def test_another_window_needs_an_archive_built_with_it() -> None:
    assert LiveScorer(window_s=3.0).config == CONFIG
    # the shipped archive has 2 s windows too, with their own 1.5 s of height
    assert LiveScorer(window_s=2.0).config == WindowConfig(window_s=2.0, height_s=1.5)
    with pytest.raises(ArchiveError, match=r"none of them window_s=5 .*archive build"):
        LiveScorer(window_s=5.0)
