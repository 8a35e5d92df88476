"""The engine: its points equal the pure rule's, whatever the arrival order and timing."""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator

import numpy as np
import pytest
from mocap_stream.live.engine import Engine, Reference
from mocap_stream.live.frames import Event, Frame, Invalid, Reset, Source
from mocap_stream.live.results import Result, State, StreamStatus
from mocap_stream.live.sinks import Sink, result_line
from mocap_stream.method.skeleton import HIP_L, HIP_R, NECK, PELVIS
from mocap_stream.method.windows import WindowConfig, stream_window_points

from live_helpers import ListSink, role_clip

CONFIG = WindowConfig(window_s=2.0, hop_s=0.5, grid_hz=60.0, height_s=1.0)


class ListSource(Source):
    """Events from a list, handed over as fast as the engine takes them."""

    def __init__(self, events: list[Event]) -> None:
        self.name = "list"
        self._events = events
        self.closed = False

    async def start(self) -> None:
        pass

    async def events(self) -> AsyncIterator[Event]:
        for event in self._events:
            yield event
            await asyncio.sleep(0)

    async def close(self) -> None:
        self.closed = True


def no_wall_time() -> float:
    """The engine's clock in these tests: the frames' arrival times are made up, so the stale
    watchdog must not judge them against the wall clock of a loaded machine."""
    return 0.0


REFERENCE = Reference(np.array([[0.0, 0.0], [3.0, 4.0]]), np.array(["calm", "wild"]), CONFIG)


def frames(stream: str, times: np.ndarray, positions: np.ndarray, rotations: np.ndarray,
           arrivals: np.ndarray | None = None) -> list[Event]:  # fmt: skip
    arrivals = np.zeros_like(times) if arrivals is None else arrivals
    return [
        Frame(stream, float(t), float(a), i, p, r)
        for i, (t, a, p, r) in enumerate(zip(times, arrivals, positions, rotations, strict=True))
    ]


def run(events: list[Event]) -> tuple[ListSink, Engine]:
    sink = ListSink()
    engine = Engine(REFERENCE, clock=no_wall_time)
    asyncio.run(engine.run([ListSource(events)], [sink]))
    return sink, engine


def assert_points_equal(results: list[Result], times: np.ndarray, positions: np.ndarray,
                        rotations: np.ndarray) -> None:  # fmt: skip
    expected = stream_window_points(times, positions, CONFIG, pelvis_rotation=rotations)
    assert len(results) == expected.t_s.size > 0
    np.testing.assert_array_equal([r.t_s for r in results], expected.t_s)
    got = np.array([[r.q_I, r.q_C] for r in results])
    np.testing.assert_allclose(got, expected.q, rtol=1e-9, atol=0)


def test_points_equal_the_pure_rule_and_ignore_arrival_times() -> None:
    positions, rotations = role_clip()
    times = np.arange(480) / 60.0 + 100.0
    jitter = np.random.default_rng(0).uniform(0, 0.05, 480)
    sink, engine = run(frames("a", times, positions, rotations, arrivals=times + jitter))
    assert_points_equal(sink.results(), times, positions, rotations)
    result = sink.results()[-1]
    assert result.nearest_category in ("calm", "wild") and result.distance > 0
    assert result.fill == 1.0 and result.input_hz == pytest.approx(60.0)
    assert result.speed.shape == (CONFIG.n_window - 1,)
    assert result.psd.shape == (CONFIG.spectrum.n_fft // 2 + 1,)
    assert engine.summary()["a"]["frames"] == 480


def test_nearest_category_is_the_nearest_reference_point() -> None:
    positions, rotations = role_clip()
    sink, _ = run(frames("a", np.arange(480) / 60.0, positions, rotations))
    for r in sink.results():
        d = np.linalg.norm(REFERENCE.points - [r.q_I, r.q_C], axis=1)
        assert r.nearest_category == REFERENCE.labels[d.argmin()]
        assert r.distance == pytest.approx(d.min(), rel=1e-12)


def test_a_late_frame_is_counted_and_the_points_equal_those_without_it() -> None:
    positions, rotations = role_clip()
    times = np.arange(480) / 60.0
    events = frames("a", times, positions, rotations)
    late = Frame("a", float(times[200] - 0.004), 0.0, None, positions[200] * 2, rotations[200])
    events.insert(201, late)  # arrives after frame 200 but is older
    sink, engine = run(events)
    assert_points_equal(sink.results(), times, positions, rotations)
    assert engine.summary()["a"]["late"] == 1
    assert sink.results()[-1].late == 1


def test_a_gap_gives_no_point_across_it_and_is_reported() -> None:
    positions, rotations = role_clip(n_frames=600)
    times = np.arange(600) / 60.0
    keep = (times < 3.0) | (times > 3.5)  # half a second missing
    sink, _ = run(frames("a", times[keep], positions[keep], rotations[keep]))
    results = sink.results()
    assert_points_equal(results, times[keep], positions[keep], rotations[keep])
    ends = np.array([r.t_s for r in results])
    assert not np.any((ends > 3.0) & (ends - CONFIG.window_s < 3.5))  # no window holds the gap
    states = [(i.state, i.reason) for i in sink.items if isinstance(i, StreamStatus)]
    assert ("stale", "a gap in the sender's timestamps") in states
    assert [s for s, _ in states] == ["new", "live", "stale", "live"]


def test_streams_are_independent_and_interleaved() -> None:
    a, b = role_clip(seed=0), role_clip(seed=1)
    times_a = np.arange(480) / 60.0
    times_b = 50.0 + np.arange(480) / 60.0 * 1.0001  # another clock, another rate
    events = [
        e
        for pair in zip(frames("a", times_a, *a), frames("b", times_b, *b), strict=True)
        for e in pair
    ]
    sink, _ = run(events)
    assert_points_equal(sink.results("a"), times_a, *a)
    assert_points_equal(sink.results("b"), times_b, *b)


def test_invalid_input_is_counted_per_stream_and_reason_and_a_reset_restarts() -> None:
    positions, rotations = role_clip()
    times = np.arange(480) / 60.0
    events = frames("a", times[:240], positions[:240], rotations[:240])
    events += [Invalid("a", "blob length", "/mocap/frame from 127.0.0.1:5000: 12 bytes")]
    broken = positions[240].copy()
    broken[3, 0] = np.nan
    events += [Frame("a", float(times[240]), 0.0, 240, broken, rotations[240])]
    events += [Reset("a", "skeleton changed")]
    events += frames("a", times[241:] + 10.0, positions[241:], rotations[241:])
    sink, engine = run(events)
    summary = engine.summary()["a"]
    assert summary["invalid"] == {"blob length": 1, "non-finite": 1}
    states = [(i.state, i.reason) for i in sink.items if isinstance(i, StreamStatus)]
    assert ("reset", "skeleton changed") in states
    after = [r for r in sink.results() if r.t_s > 10.0]
    assert_points_equal(after, times[241:] + 10.0, positions[241:], rotations[241:])
    assert after[-1].invalid == 2


def test_a_failing_sink_is_removed_and_the_others_go_on() -> None:
    class Broken(Sink):
        def put(self, item: Result | StreamStatus) -> None:
            raise OSError("disk full")

        async def close(self) -> None:
            pass

    positions, rotations = role_clip()
    good = ListSink()
    source = ListSource(frames("a", np.arange(480) / 60.0, positions, rotations))
    asyncio.run(Engine(REFERENCE, clock=no_wall_time).run([source], [Broken(), good]))
    assert len(good.results()) > 0 and source.closed


def test_a_sender_that_restarts_its_clock_and_counter_restarts_the_stream() -> None:
    positions, rotations = role_clip()
    times = np.arange(480) / 60.0
    # 240 frames from t = 0, then the sender restarts: counter and clock from 0 again
    events = frames("a", times[:240] + 0.0, positions[:240], rotations[:240])
    events += frames("a", times[:240], positions[240:], rotations[240:])
    sink, engine = run(events)
    states = [(i.state, i.reason) for i in sink.items if isinstance(i, StreamStatus)]
    assert [s for s, _ in states] == ["new", "live", "reset", "new", "live"]
    assert "clock went back" in states[2][1]
    n_first = stream_window_points(times[:240], positions[:240], CONFIG).t_s.size
    assert_points_equal(sink.results()[n_first:], times[:240], positions[240:], rotations[240:])
    assert engine.summary()["a"]["late"] == 0
    assert engine.summary()["a"]["frames"] == 480


@pytest.mark.slow
def test_a_clock_that_jumps_forwards_makes_a_gap_and_the_stream_goes_on() -> None:
    positions, rotations = role_clip()
    times = np.arange(480) / 60.0
    times[240:] += 3600.0  # the sender's clock jumps an hour ahead
    sink, engine = run(frames("a", times, positions, rotations))
    assert_points_equal(sink.results(), times, positions, rotations)
    states = [s.state for s in sink.items if isinstance(s, StreamStatus)]
    assert states == ["new", "live", "stale", "live"]
    assert engine.summary()["a"]["late"] == 0


class BurstSource(ListSource):
    """The same events handed over without a pause, so the engine takes them in large rounds."""

    async def events(self) -> AsyncIterator[Event]:
        for event in self._events:
            yield event


def test_a_result_does_not_depend_on_how_events_are_batched() -> None:
    """Fill, rate and counts are those of the moment the window came due (a replay at full
    speed hands the engine thousands of events a round; a live sender one at a time)."""
    positions, rotations = role_clip()
    times = np.arange(480) / 60.0
    events = frames("a", times, positions, rotations)
    # a late frame (a little older than the newest: not a restarted sender)
    events.insert(301, Frame("a", float(times[298]), 0.0, None, positions[298], rotations[298]))
    del events[150:153]  # three frames lost: the counters say so
    one_by_one, burst = ListSink(), ListSink()
    asyncio.run(Engine(REFERENCE, clock=no_wall_time).run([ListSource(events)], [one_by_one]))
    asyncio.run(Engine(REFERENCE, clock=no_wall_time).run([BurstSource(events)], [burst]))

    def fields(sink: ListSink) -> list[dict[str, object]]:
        return [{k: v for k, v in r.as_dict().items() if k != "latency_ms"} for r in sink.results()]

    assert fields(burst) == fields(one_by_one)
    last = fields(burst)[-1]
    assert (last["late"], last["dropped"]) == (1, 3)


def test_a_state_prints_and_serialises_as_its_word() -> None:
    status = StreamStatus("a", State.STALE, "no frame for 0.61 s")
    assert result_line(status, as_json=False) == "a: stale (no frame for 0.61 s)"
    assert result_line(status, as_json=True) == (
        '{"type": "stream", "v": 1, "stream": "a", "state": "stale", "reason": '
        '"no frame for 0.61 s"}'
    )
    assert [str(state) for state in State] == ["new", "live", "stale", "reset", "busy"]


def test_a_mixed_round_gives_exactly_what_one_event_a_round_gives() -> None:
    """Frames of several streams posed together (positions only and with rotations), with
    frames the pose or the check refuses on their turn, a reset and bad input among them."""
    positions, rotations = role_clip(n_frames=360)
    times = np.arange(360) / 60.0
    a = frames("a", times, positions, rotations)
    b = frames("b", times, positions[::-1].copy(), [None] * 360)  # pelvis estimated
    hips = positions[100].copy()
    hips[HIP_L] = hips[HIP_R]  # the hips coincide: refused as "pose"
    neck = positions[101].copy()
    neck[[PELVIS, HIP_L, HIP_R, NECK]] = [[0, 0, 0], [1, 0, 0], [-1, 0, 0], [2, 0, 0]]
    # the neck on the hip line: refused as "pose"
    b[100] = Frame("b", float(times[100]), 0.0, 100, hips)
    b[101] = Frame("b", float(times[101]), 0.0, 101, neck)
    b[102] = Frame("b", float(times[102]), 0.0, 102, np.full_like(positions[0], np.nan))
    events: list[Event] = [e for pair in zip(a, b, strict=True) for e in pair]
    events.insert(400, Reset("a", "skeleton changed"))
    events.insert(401, Invalid("b", "arguments", "b: a made-up fault", count=2))
    one, batch = Engine(REFERENCE, clock=no_wall_time), Engine(REFERENCE, clock=no_wall_time)
    one_sink, batch_sink = ListSink(), ListSink()
    one._sinks, batch._sinks = [one_sink], [batch_sink]
    for event in events:
        one.handle(event)
        one.score()
    for start in range(0, len(events), 97):  # rounds that cut the streams anywhere
        batch.handle_round(events[start : start + 97])
        batch.score()
    assert batch.summary() == one.summary()
    assert batch.summary()["b"]["invalid"] == {"pose": 2, "non-finite": 1, "arguments": 2}
    assert batch.streams["b"].invalid_detail["pose"].endswith("the neck is on the hip line")
    assert [r.as_dict() for r in batch_sink.results()] == [r.as_dict() for r in one_sink.results()]
    assert len(one_sink.results()) > 0
    statuses = [i for i in batch_sink.items if isinstance(i, StreamStatus)]
    assert statuses == [i for i in one_sink.items if isinstance(i, StreamStatus)]
