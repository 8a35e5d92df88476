"""`mocap-stream send FILE.mrec --format rokoko|mvn`: recordings of shared clips (with the pelvis
rotation, and of a positions-only source) sent over real UDP into the engine give the points
`--format native` gives; Axis is refused with the reason."""

from __future__ import annotations

import asyncio
import dataclasses
from collections.abc import AsyncIterator, Callable
from pathlib import Path

import numpy as np
import pytest
from mocap_stream.adapters import open_source
from mocap_stream.adapters.files.bvh import BvhReplay
from mocap_stream.adapters.osc.udp import OscUdpSource
from mocap_stream.adapters.send import send_file
from mocap_stream.cli.main import main
from mocap_stream.errors import SourceError
from mocap_stream.live.frames import Event, Frame
from mocap_stream.live.results import Result
from mocap_stream.method.windows import stream_window_points
from mocap_stream.recording.recorder import Recorder, RecordingSession

from conftest import require_shared
from live_helpers import (
    CONFIG,
    assert_points_close,
    bound,
    clip_frames,
    engine_run,
    float32_pose_tolerance,
    total_frames,
)
from recording_helpers import record_take
from synthetic import bvh_text

CLIPS = ["modern_dance/cmu_05_06.bvh", "bow/bandai1_bow_happy_001.bvh"]


class ChangedReplay(BvhReplay):
    """A BVH replay whose frames are changed by ``change`` (as another kind of source sends
    them)."""

    def __init__(self, path: Path, change: Callable[[Frame], Frame]) -> None:
        super().__init__(path, speed="max")
        self.change = change

    async def events(self) -> AsyncIterator[Event]:
        async for event in super().events():
            yield self.change(event) if isinstance(event, Frame) else event


def _record_changed(path: Path, out: Path, change: Callable[[Frame], Frame]) -> Path:
    async def session() -> None:
        recorder = Recorder(out)
        source = ChangedReplay(path, change)
        recorder.attach(source, f"bvh:{path}")
        await RecordingSession(recorder).run([source], [recorder])
        await recorder.close()

    asyncio.run(session())
    return out


def _positions_only(frame: Frame) -> Frame:
    return dataclasses.replace(frame, pelvis_rotation=None)


def _points(recording: Path, format_: str, n_frames: int, query: str = "") -> list[Result]:
    """The engine's points of ``recording`` sent in ``format_`` over real UDP."""
    scheme = "osc" if format_ == "native" else format_
    source = open_source(f"{scheme}://127.0.0.1:0")
    assert isinstance(source, OscUdpSource)

    async def feed() -> None:
        to = f"{scheme}://127.0.0.1:{source.port}{query}"
        summary = await send_file(recording, to, format=format_, speed=20.0)
        assert summary.n_frames == n_frames

    sink, engine = asyncio.run(
        engine_run(
            source, feed, lambda e: total_frames(e) == n_frames, started=lambda: bound(source)
        )
    )
    ((stream, counts),) = engine.summary().items()
    assert counts["invalid"] == {} and stream.endswith(recording.stem.partition("-")[0])
    return sink.results(stream)


def _recordings(tmp_path: Path, clip_name: str) -> tuple[Path, Path, Path]:
    """The clip, its recording with the pelvis rotation and one of its positions only."""
    path = require_shared() / clip_name
    stem = path.stem
    rotated = record_take(path, tmp_path / f"{stem}-rotated.mrec", {})
    positions_only = _record_changed(path, tmp_path / f"{stem}-positions.mrec", _positions_only)
    return path, rotated, positions_only


@pytest.mark.slow
@pytest.mark.parametrize("clip_name", CLIPS)
def test_recordings_sent_as_rokoko_give_the_native_points(tmp_path: Path, clip_name: str) -> None:
    path, rotated, positions_only = _recordings(tmp_path, clip_name)
    clip = clip_frames(path)
    n = clip.times_s.size
    # native sends float32 positions and the nearest float32 quaternion (1 step each); Studio's
    # shortest float32 text lies within one step of those values (2 steps from the truth)
    tolerance = float32_pose_tolerance(clip, 3, 3)
    for recording in (rotated, positions_only):
        native = _points(recording, "native", n)
        for query in ("", "?lz4=1"):
            rokoko = _points(recording, "rokoko", n, query)
            expected = np.array([[r.t_s, r.q_I, r.q_C] for r in native])
            assert len(rokoko) == len(native) > 0
            got = np.array([[r.t_s, r.q_I, r.q_C] for r in rokoko])
            np.testing.assert_array_equal(got[:, 0], expected[:, 0])  # float64 timestamps
            np.testing.assert_allclose(got[:, 1:], expected[:, 1:], rtol=0, atol=tolerance)


@pytest.mark.slow
@pytest.mark.parametrize("clip_name", CLIPS)
def test_recordings_sent_as_mvn_give_the_native_points_at_whole_ms(
    tmp_path: Path, clip_name: str
) -> None:
    """MVN's time code is whole milliseconds: native's points are computed at the frames' times,
    MVN's at those times rounded; each is checked against the pure rule on its own times, and
    both to the same tolerance."""
    path, rotated, positions_only = _recordings(tmp_path, clip_name)
    clip = clip_frames(path)
    n = clip.times_s.size
    ms_times = np.round(clip.times_s * 1000) / 1000
    # each wire rounds a position once to float32 (native in metres, 03 in centimetres) and the
    # pelvis quaternion once (native, 02); a rotation estimated from the positions moves with them
    tolerance = float32_pose_tolerance(clip, 1, 1)
    for recording, rotation in ((rotated, clip.pelvis_rotation), (positions_only, None)):
        native = _points(recording, "native", n)
        mvn = _points(recording, "mvn", n)
        at_times = stream_window_points(
            clip.times_s, clip.positions, CONFIG, pelvis_rotation=rotation
        )
        at_ms = stream_window_points(ms_times, clip.positions, CONFIG, pelvis_rotation=rotation)
        assert_points_close(native, at_times, atol_q=tolerance)
        assert_points_close(mvn, at_ms, atol_q=tolerance)


def test_a_recording_is_not_sent_as_axis_and_the_error_says_why(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "solo.bvh"
    path.write_text(bvh_text(n_frames=30))
    recording = record_take(path, tmp_path / "take.mrec", {})
    for format_ in ("axis", "axis-binary"):
        code = main(["send", str(recording), "--format", format_, "--to", "axis://127.0.0.1:9"])
        error = capsys.readouterr().err
        assert code == 1 and str(recording) in error
        assert "Axis sends joint rotations along a calibrated skeleton" in error
        assert "--format native, mvn or rokoko" in error


def test_a_time_beyond_mvns_time_code_is_refused_naming_the_stream(tmp_path: Path) -> None:
    """MVN's time code is a u32 of milliseconds (49.7 days): a stream timed by the epoch does not
    fit, and the send says so rather than wrapping."""
    path = tmp_path / "solo.bvh"
    path.write_text(bvh_text(n_frames=30))
    epoch = _record_changed(
        path, tmp_path / "epoch.mrec", lambda f: dataclasses.replace(f, t_s=f.t_s + 1.7e9)
    )
    with pytest.raises(SourceError, match=r"epoch\.mrec: stream 'solo' .*0 to 2\^32 - 1"):
        asyncio.run(send_file(epoch, "mvn://127.0.0.1:9", format="mvn", speed="max"))
