"""The Lab Streaming Layer for real, on loopback: outlets and inlets in separate processes (the
configuration of lsl_helpers: this machine only, one session id).

A shared clip published by ``mocap-stream send --to lsl:NAME`` and read back by ``lsl:NAME``
gives exactly the pure rule's points on the frames that came, at the file's own intervals on
this machine's LSL clock, and the points of ``bvh:`` within float32 precision: the tolerance the
OSC path derives (live_helpers.float32_tolerance, 4 * 2^-24 |p|_max / median per-joint step), as
positions and the pelvis quaternion travel as float32 here too.
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import json
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pylsl
import pytest
from mocap_stream.adapters import open_source
from mocap_stream.adapters.files.bvh import load_replay
from mocap_stream.adapters.lsl.channels import (
    FEATURES_TYPE,
    channels_from_xml,
    feature_channels,
    features_layout,
)
from mocap_stream.adapters.lsl.source import LslSource
from mocap_stream.adapters.send import role_joints
from mocap_stream.errors import SourceError
from mocap_stream.live.engine import Engine, Reference
from mocap_stream.live.results import Result
from mocap_stream.method.windows import WindowConfig, stream_window_points

from conftest import REPO, TIMEOUT_S, require_shared
from live_helpers import clip_frames, float32_tolerance
from lsl_helpers import Collect, Taped, unique

CONFIG = WindowConfig()  # the shipped archive's
CLIPS = ["salsa/cmu_60_01.bvh", "walk/bandai1_walk_active_001.bvh", "basketball/cmu_06_02.bvh"]
OUTLET = [sys.executable, str(REPO / "tests" / "lsl_helpers.py")]
MOCAP = [sys.executable, "-m", "mocap_stream"]


def reference(config: WindowConfig = CONFIG) -> Reference:
    return Reference(np.array([[0.0, 0.0], [5.0, 5.0]]), np.array(["a", "b"]), config)


def clip_path(name: str) -> Path:
    path = require_shared() / name
    if not path.is_file():
        pytest.fail(f"{path}: a clip this test needs is not in the shared set")
    return path


def pure_points(frames: list[Any], config: WindowConfig = CONFIG) -> tuple[np.ndarray, np.ndarray]:
    rotations = np.stack([f.pelvis_rotation for f in frames])
    points = stream_window_points(
        np.array([f.t_s for f in frames]), np.stack([f.positions for f in frames]), config,
        pelvis_rotation=rotations,
    )  # fmt: skip
    return points.t_s, points.q


def assert_same(results: list[Result], t_s: np.ndarray, q: np.ndarray) -> None:
    assert len(results) == t_s.size > 0
    np.testing.assert_array_equal([r.t_s for r in results], t_s)
    np.testing.assert_allclose([[r.q_I, r.q_C] for r in results], q, rtol=1e-9, atol=0)


def tolerance(path: Path) -> float:
    return float32_tolerance(clip_frames(path))


async def until(condition: Callable[[], bool], what: str, timeout_s: float = TIMEOUT_S) -> None:
    """Wait for ``condition``; fail saying ``what`` did not happen."""
    try:
        async with asyncio.timeout(timeout_s):
            while not condition():
                await asyncio.sleep(0.02)
    except TimeoutError:
        pytest.fail(f"within {timeout_s:g} s: {what}")


async def spawn(*args: str, stdout: int = subprocess.DEVNULL) -> asyncio.subprocess.Process:
    return await asyncio.create_subprocess_exec(*args, stdout=stdout)


async def stopped(task: asyncio.Task[None]) -> None:
    task.cancel()
    with contextlib.suppress(asyncio.CancelledError):
        await task


@pytest.mark.slow
@pytest.mark.parametrize("name", CLIPS)
def test_a_clip_sent_over_lsl_gives_its_bvh_points_within_float32(name: str) -> None:
    path = clip_path(name)
    played = load_replay(path)
    n_played = played.positions.shape[0]
    stream = unique("clip")

    async def run() -> tuple[list[Result], list[Result], Taped, float]:
        from_file = Collect()
        await Engine(reference()).run([open_source(f"bvh:{path}?speed=max")], [from_file])
        before_s = pylsl.local_clock()
        sender = await spawn(*MOCAP, "send", str(path), "--to", f"lsl:{stream}", "--speed", "20")
        source = Taped(open_source(f"lsl:{stream}?resolve_s={TIMEOUT_S:g}"))
        sink = Collect()
        task = asyncio.create_task(Engine(reference()).run([source], [sink]))
        async with asyncio.timeout(TIMEOUT_S):
            assert await sender.wait() == 0
        await until(lambda: len(source.frames) >= n_played, "every frame of the file came")
        await asyncio.sleep(0.1)  # nothing more comes
        await stopped(task)
        return from_file.results, sink.results, source, before_s

    from_file, results, source, before_s = asyncio.run(run())
    frames = source.frames
    assert len(frames) == n_played  # TCP: none lost, none repeated
    lsl = source.source
    assert isinstance(lsl, LslSource) and lsl.layout is not None
    assert lsl.layout.joint_names == role_joints(played.roles)[0]  # the sender's role joints
    assert lsl.layout.quaternion_columns is not None  # and the pelvis rotation
    # stamped on this machine's LSL clock when the sender began, at the file's own intervals
    t_s = np.array([f.t_s for f in frames])
    assert before_s < t_s[0] < pylsl.local_clock()
    np.testing.assert_allclose(t_s - t_s[0], np.arange(n_played) * played.dt_s, rtol=0, atol=1e-9)
    assert_same(results, *pure_points(frames))  # the engine: exactly the rule on what came
    # the points of bvh:, at the same times after the first frame, within float32 precision
    first_file_s = played.lead_in_frames * played.dt_s
    assert len(results) == len(from_file)
    np.testing.assert_allclose(
        [r.t_s - t_s[0] for r in results], [r.t_s - first_file_s for r in from_file], atol=1e-9
    )
    error = np.abs(
        [[a.q_I - b.q_I, a.q_C - b.q_C] for a, b in zip(results, from_file, strict=True)]
    ).max()
    assert 0 < error < tolerance(path)


def _points(stdout: bytes) -> list[dict[str, Any]]:
    lines = [json.loads(line) for line in stdout.decode().splitlines()]
    return [line for line in lines if line["type"] == "point"]


async def _features_inlet(name: str) -> Any:
    """An open inlet on the features outlet ``name``, as soon as it appears."""
    resolver = pylsl.ContinuousResolver(prop="name", value=name)
    await until(lambda: bool(resolver.results()), f"the features outlet {name!r} appeared")
    inlet = pylsl.StreamInlet(resolver.results()[0])
    await asyncio.to_thread(inlet.open_stream, TIMEOUT_S)
    return inlet


def _pull(inlet: Any, into: list[tuple[float, tuple[float, ...]]]) -> None:
    samples, stamps = inlet.pull_chunk(timeout=0.0)
    into += [(stamp, tuple(sample)) for sample, stamp in zip(samples, stamps, strict=True)]


@pytest.mark.slow
def test_the_features_outlet_carries_labels_timestamps_and_values() -> None:
    path = clip_path("basketball/cmu_06_02.bvh")
    motion, prefix = unique("dancer"), unique("features")

    async def run() -> tuple[Any, list[tuple[float, tuple[float, ...]]], bytes]:
        sender = await spawn(
            *MOCAP, "send", str(path), "--to", f"lsl:{motion}", "--speed", f"{60.0 / TIMEOUT_S:g}"
        )
        watch = await spawn(
            *MOCAP, "watch", "--source", f"lsl:{motion}?resolve_s={TIMEOUT_S:g}",
            "--send", f"lsl:{prefix}", "--json", stdout=subprocess.PIPE,
        )  # fmt: skip
        inlet = await _features_inlet(f"{prefix}:{motion}")
        info = inlet.info(timeout=TIMEOUT_S)
        received: list[tuple[float, tuple[float, ...]]] = []
        while sender.returncode is None:
            _pull(inlet, received)
            await asyncio.sleep(0.02)
        await asyncio.sleep(1.0)  # the watch's last points
        _pull(inlet, received)
        watch.send_signal(signal.SIGINT)
        out, _ = await watch.communicate()
        assert watch.returncode == 130
        return info, received, out

    info, received, out = asyncio.run(run())
    assert (info.name(), info.type(), info.source_id()) == (
        f"{prefix}:{motion}",
        FEATURES_TYPE,
        motion,
    )
    assert info.nominal_srate() == 1 / CONFIG.hop_s and info.channel_format() == pylsl.cf_double64
    assert channels_from_xml(info.as_xml(), source="f") == feature_channels(CONFIG)
    assert features_layout(info.as_xml(), source="f")[1] == CONFIG
    points = _points(out)
    assert len(points) >= 5
    # every point, stamped with the LSL time of its window's last frame (the lsl: stream's)
    assert received == [(p["t_s"], (p["q_I"], p["q_C"], p["distance"])) for p in points]


@pytest.mark.slow
def test_features_of_another_source_are_stamped_when_their_frames_arrived() -> None:
    path = clip_path("basketball/cmu_06_02.bvh")
    # a recorder needs a moment to find a new outlet: the first point comes 3 s of stream later
    prefix, speed = unique("features"), 60.0 / TIMEOUT_S

    async def run() -> tuple[float, list[tuple[float, tuple[float, ...]]], bytes, float]:
        before_s = pylsl.local_clock()
        watch = await spawn(
            *MOCAP, "watch", "--source", f"bvh:{path}?speed={speed:g}&stream=ball",
            "--send", f"lsl:{prefix}", "--json", stdout=subprocess.PIPE,
        )  # fmt: skip
        inlet = await _features_inlet(f"{prefix}:ball")
        received: list[tuple[float, tuple[float, ...]]] = []
        reading = asyncio.create_task(watch.communicate())
        while not reading.done():
            _pull(inlet, received)
            await asyncio.sleep(0.02)
        _pull(inlet, received)
        return before_s, received, (await reading)[0], pylsl.local_clock()

    before_s, received, out, after_s = asyncio.run(run())
    points = _points(out)
    assert [values for _, values in received] == [
        (p["q_I"], p["q_C"], p["distance"]) for p in points
    ]
    stamps = np.array([stamp for stamp, _ in received])
    assert before_s < stamps[0] and stamps[-1] < after_s
    # a hop of the file's time apart, at the replay's pace
    np.testing.assert_allclose(np.diff(stamps), CONFIG.hop_s / speed, atol=0.05)


@pytest.mark.slow
@pytest.mark.parametrize("source_id", ["demo-1", ""], ids=["recovered by LSL", "resolved again"])
def test_an_outlet_that_goes_and_returns_makes_the_stream_stale_then_live(source_id: str) -> None:
    config = WindowConfig(window_s=1.0, hop_s=0.25, height_s=0.5)  # a quick first point
    name = unique("performer")
    outlet = [*OUTLET, name, "--source-id", source_id, "--rate-hz", "60"]

    async def run() -> tuple[Collect, Taped, float]:
        first = await spawn(*outlet)
        sink = Collect()
        source = Taped(open_source(f"lsl:{name}?resolve_s={TIMEOUT_S:g}"))
        task = asyncio.create_task(Engine(reference(config)).run([source], [sink]))
        await until(lambda: sink.states() == ["new", "live"], "the stream was live")
        first.terminate()
        await first.wait()
        await until(lambda: sink.states()[-1:] == ["stale"], "the stream went stale")
        n_before = len(sink.results)
        restart_s = pylsl.local_clock()  # the second outlet's frames are stamped after this
        again = await spawn(*outlet)
        await until(lambda: sink.states()[-1:] == ["live"], "the stream was live again")
        await until(lambda: len(sink.results) > n_before + 2, "points came again")
        await stopped(task)
        again.terminate()
        await again.wait()
        return sink, source, restart_s

    # the first outlet's last frames may still be on their way when the stream goes stale on a
    # busy machine, so the two outlets' frames are told apart by their LSL time stamps
    sink, source, restart_s = asyncio.run(run())
    assert sink.states() == ["new", "live", "stale", "live"]
    assert sink.statuses[2].reason.startswith("no frame for ")
    gone_s = max(f.t_s for f in source.frames if f.t_s < restart_s)
    after = [f for f in source.frames if f.t_s > restart_s]
    assert after and after[0].t_s - gone_s > 0.25  # the silence is a gap, never bridged
    windows_after = [r for r in sink.results if r.t_s > restart_s]
    assert windows_after and windows_after[0].t_s - after[0].t_s >= config.window_s - 1e-9
    lost = [e for e in source.events_seen if getattr(e, "reason", None) == "lost"]
    assert len(lost) == (0 if source_id else 1)  # only a stream without a source_id is resolved


@pytest.mark.slow
def test_a_missing_or_ambiguous_stream_is_named_with_what_was_seen() -> None:
    name = unique("twin")

    async def run() -> None:
        twins = [await spawn(*OUTLET, name, "--source-id", f"{name}-{k}") for k in (1, 2)]
        try:
            resolver = pylsl.ContinuousResolver(prop="name", value=name)
            await until(lambda: len(resolver.results()) == 2, "both outlets appeared")
            with pytest.raises(SourceError, match=rf"lsl:missing-x: no LSL stream 'missing-x' "
                               rf"\(type MoCap\) appeared within 1 s; streams seen: .*'{name}' "
                               rf"\(MoCap, source_id '{name}-1'"):  # fmt: skip
                await open_source("lsl:missing-x?type=MoCap&resolve_s=1").start()
            with pytest.raises(SourceError, match=rf"lsl:{name}: 2 LSL streams match: .*; name "
                               r"one with \?source_id=ID"):  # fmt: skip
                await open_source(f"lsl:{name}").start()
            chosen = open_source(f"lsl:{name}?source_id={name}-2")
            await chosen.start()
            await chosen.close()
        finally:
            for twin in twins:
                twin.terminate()
                await twin.wait()

    asyncio.run(run())


async def _record(name: str) -> tuple[str, np.ndarray, np.ndarray, list[tuple[float, float]]]:
    """What LabRecorder keeps of the stream ``name``: its full description, every sample and
    stamp, and clock offsets (this machine's time of each measurement, the offset)."""
    resolver = pylsl.ContinuousResolver(prop="name", value=name)
    await until(lambda: bool(resolver.results()), f"the stream {name!r} appeared")
    inlet = pylsl.StreamInlet(resolver.results()[0], max_buflen=360)
    header = inlet.info(timeout=TIMEOUT_S).as_xml()
    await asyncio.to_thread(inlet.open_stream, TIMEOUT_S)
    offsets = [(pylsl.local_clock(), inlet.time_correction(timeout=TIMEOUT_S))]
    samples, stamps = [], []
    quiet_s = 0.0
    while quiet_s < 1.0:  # until the sender has been silent for a second
        chunk, times = inlet.pull_chunk(timeout=0.0, max_samples=4096)
        samples += chunk
        stamps += times
        quiet_s = 0.0 if times else quiet_s + 0.02
        if times and len(offsets) == 1:
            offsets.append((pylsl.local_clock(), inlet.time_correction(timeout=TIMEOUT_S)))
        await asyncio.sleep(0.02)
    inlet.close_stream()
    return header, np.array(samples, dtype=np.float32), np.array(stamps), offsets


@pytest.mark.slow
def test_an_xdf_file_of_the_stream_replays_to_the_streams_points(tmp_path: Path) -> None:
    from lsl_helpers import XdfStream, write_xdf

    path = clip_path("basketball/cmu_06_02.bvh")
    name = unique("recorded")

    async def record() -> tuple[str, np.ndarray, np.ndarray, list[tuple[float, float]]]:
        sender = await spawn(*MOCAP, "send", str(path), "--to", f"lsl:{name}", "--speed", "20")
        recorded = await _record(name)
        assert await sender.wait() == 0
        return recorded

    header, samples, stamps, offsets = asyncio.run(record())
    assert len(stamps) == load_replay(path).positions.shape[0]
    markers = (
        '<?xml version="1.0"?><info><name>events</name><type>Markers</type><channel_count>1'
        "</channel_count><nominal_srate>0</nominal_srate><channel_format>string</channel_format>"
        "</info>"
    )
    copy = header.replace(f"<name>{name}</name>", "<name>copy</name>")
    xdf = tmp_path / "session.xdf"
    write_xdf(xdf, [
        XdfStream(markers, [["start"], ["end"]], stamps[[0, -1]]),
        XdfStream(header, samples, stamps, [(t - o, o) for t, o in offsets]),
        XdfStream(copy, samples[:10], stamps[:10]),
    ])  # fmt: skip

    def replay(url: str) -> tuple[list[Result], Taped]:
        sink, source = Collect(), Taped(open_source(url))
        asyncio.run(Engine(reference()).run([source], [sink]))
        return sink.results, source

    with pytest.raises(SourceError, match=r"stream 'events' holds strings, not positions"):
        replay(f"xdf:{xdf}?stream=events")
    results, source = replay(f"xdf:{xdf}?stream={name}&speed=max")
    frames = source.frames
    assert len(frames) == len(stamps) and {f.stream for f in frames} == {name}
    layout = source.source.frames.layout  # type: ignore[attr-defined]
    np.testing.assert_array_equal(
        [f.positions for f in frames], samples[:, layout.position_columns]
    )
    assert_same(results, *pure_points(frames))  # the engine: exactly the rule on what it read
    # the recorded times, moved onto the recorder's clock by the offsets, intervals kept
    t_s = np.array([f.t_s for f in frames])
    np.testing.assert_allclose(t_s, stamps + offsets[0][1], rtol=0, atol=1e-6)
    np.testing.assert_allclose(np.diff(t_s), np.diff(stamps), rtol=0, atol=1e-9)
    # the stream's own points: the rule on the samples as they came, stamps + the first offset.
    # pyxdf fits a line to the offsets; its slope s scales every interval, so q_I and q_C move
    # by about 2 s (twice, as above): 4 s bounds it, 1e-9 for the rounding
    live = [
        dataclasses.replace(f, t_s=float(t))
        for f, t in zip(frames, stamps + offsets[0][1], strict=True)
    ]
    slope = abs(offsets[1][1] - offsets[0][1]) / max(offsets[1][0] - offsets[0][0], 1e-3)
    _, q_live = pure_points(live)
    np.testing.assert_allclose([[r.q_I, r.q_C] for r in results], q_live, rtol=4 * slope + 1e-9)
    # and the file's points within float32 precision, as over the stream
    from_file = Collect()
    asyncio.run(Engine(reference()).run([open_source(f"bvh:{path}?speed=max")], [from_file]))
    error = np.abs(np.array([[r.q_I, r.q_C] for r in results]) - [
        [r.q_I, r.q_C] for r in from_file.results
    ]).max()  # fmt: skip
    assert 0 < error < tolerance(path)


@pytest.mark.slow
def test_an_xdf_replay_picks_its_stream_paces_and_loops(tmp_path: Path) -> None:
    from lsl_helpers import XdfStream, write_xdf

    name = unique("demo")
    rate_hz = 60.0

    async def record() -> tuple[str, np.ndarray, np.ndarray, list[tuple[float, float]]]:
        outlet = await spawn(
            *OUTLET, name, "--source-id", name, "--rate-hz", f"{rate_hz:g}", "--seconds", "2",
            "--max",
        )  # fmt: skip
        recorded = await _record(name)
        assert await outlet.wait() == 0
        return recorded

    header, samples, stamps, _ = asyncio.run(record())
    assert len(stamps) == 120
    xdf = tmp_path / "two.xdf"
    copy = header.replace(f"<name>{name}</name>", "<name>copy</name>")
    write_xdf(xdf, [XdfStream(header, samples, stamps), XdfStream(copy, samples, stamps)])

    def frames_of(url: str, limit: int) -> tuple[list[Any], float]:
        async def run() -> tuple[list[Any], float]:
            source = open_source(url)
            await source.start()
            start_s = time.monotonic()
            frames = []
            async for event in source.events():
                frames.append(event)
                if len(frames) == limit:
                    await source.close()
            return frames, start_s

        return asyncio.run(asyncio.wait_for(run(), TIMEOUT_S))

    with pytest.raises(SourceError, match=rf"xdf:{xdf}: 2 streams of type MoCap \(name one "
                       rf"with \?stream=NAME\); the file holds: '{name}' \(MoCap, 61 channels\); "
                       r"'copy' \(MoCap, 61 channels\)"):  # fmt: skip
        frames_of(f"xdf:{xdf}", 1)
    with pytest.raises(SourceError, match=r"0 streams named 'nobody'"):
        frames_of(f"xdf:{xdf}?stream=nobody", 1)
    looped, _ = frames_of(f"xdf:{xdf}?stream=copy&speed=max&loop=1", 2 * 120 + 5)
    period_s = stamps[-1] - stamps[0] + 1 / rate_hz
    assert {f.stream for f in looped} == {"copy"}
    t_s = np.array([f.t_s for f in looped])
    np.testing.assert_allclose(t_s[120:240] - t_s[:120], period_s, rtol=0, atol=1e-9)
    assert np.all(np.diff(t_s) > 0)
    speed = 4.0
    paced, start_s = frames_of(f"xdf:{xdf}?stream=copy&speed={speed:g}", 120)
    for frame in paced:  # never early ...
        assert frame.arrival_s - start_s >= (frame.t_s - paced[0].t_s) / speed - 2e-3
    # ... and the whole not late by more than a scheduling hiccup
    assert paced[-1].arrival_s - start_s == pytest.approx(119 / rate_hz / speed, abs=0.1)


@pytest.mark.slow
def test_the_features_of_an_engine_elsewhere_reach_this_machines_sinks() -> None:
    from mocap_stream.adapters.lsl.feed import LslFeatureFeed
    from mocap_stream.archive.format import default_archive_path, load_archive

    archive = load_archive(default_archive_path())
    shipped = Reference(*archive.live_reference(CONFIG), CONFIG)
    path = clip_path("basketball/cmu_06_02.bvh")
    prefix = unique("remote")

    async def run() -> tuple[Collect, bytes, float]:
        feed, sink = LslFeatureFeed(shipped), Collect()
        feeding = asyncio.create_task(feed.run([sink]))
        await asyncio.sleep(1.0)  # the feed has looked once: it finds the outlet when it comes
        before_s = pylsl.local_clock()
        # in real time: the first point comes a window after the outlet opens, time for LSL
        # (some 2 s at worst) to show the outlet to the feed
        watch = await spawn(
            *MOCAP, "watch", "--source", f"bvh:{path}?stream=ball",
            "--send", f"lsl:{prefix}", "--json", stdout=subprocess.PIPE,
        )  # fmt: skip
        out, _ = await watch.communicate()
        await until(lambda: sink.states()[-1:] == ["stale"], "the remote stream went stale")
        await stopped(feeding)
        return sink, out, before_s

    sink, out, before_s = asyncio.run(run())
    points = _points(out)
    assert len(points) >= 5 and sink.states() == ["new", "live", "stale"]
    assert {r.stream for r in sink.results} == {f"ball@{socket.gethostname()}"}  # id@host
    assert [(r.q_I, r.q_C, r.nearest_category, r.distance) for r in sink.results] == [
        (p["q_I"], p["q_C"], p["nearest_category"], p["distance"]) for p in points
    ]
    t_s = np.array([r.t_s for r in sink.results])
    assert before_s < t_s[0] and np.all(np.diff(t_s) > 0)  # this machine's LSL clock
    assert all(0 < r.latency_ms < 1e3 * TIMEOUT_S for r in sink.results)


@pytest.mark.slow
def test_a_remote_engine_of_another_configuration_is_left_out(
    capfd: pytest.CaptureFixture[str],
) -> None:
    from mocap_stream.adapters.lsl.feed import LslFeatureFeed
    from mocap_stream.adapters.lsl.outlet import LslFeatureSink

    other = WindowConfig(window_s=2.0)
    stream = unique("elsewhere")

    async def run() -> tuple[LslFeatureFeed, Collect]:
        outlet = LslFeatureSink(other, prefix="cfg", lsl_clock=[stream])  # opens at once
        feed, sink = LslFeatureFeed(reference()), Collect()
        feeding = asyncio.create_task(feed.run([sink]))
        await until(lambda: bool(feed.refused), "the feed looked at the outlet")
        await stopped(feeding)
        await outlet.close()
        return feed, sink

    feed, sink = asyncio.run(run())
    assert feed.remotes == {} and sink.statuses == [] and sink.results == []
    err = capfd.readouterr().err
    assert f"--features-from lsl: 'cfg:{stream}' on " in err
    assert "left out: made under WindowConfig(window_s=2.0" in err
