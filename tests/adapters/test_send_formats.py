"""`mocap-stream send --format vmc|osceleton` and `--to serial:`: a BVH file played out as each
sender would, received by the real sources."""

from __future__ import annotations

import asyncio
import contextlib
import os
import select
import subprocess
import sys
import threading
import tty
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from mocap_stream.adapters import open_source
from mocap_stream.adapters.files.bvh import BvhReplay
from mocap_stream.adapters.osc.udp import OscUdpSource
from mocap_stream.adapters.send import SendSummary, send_bvh
from mocap_stream.cli.main import main
from mocap_stream.live.frames import Event, Frame
from mocap_stream.method.skeleton import ROLES

from conftest import TIMEOUT_S
from live_helpers import receive_while
from synthetic import bvh_text, with_reference_pose

MIRROR = np.diag([-1.0, 1.0, 1.0])  # Unity's x against the file's
STAND_INS = {"finger_l": "wrist_l", "finger_r": "wrist_r", "toe_l": "ankle_l", "toe_r": "ankle_r"}


@pytest.fixture
def clip(tmp_path: Path) -> Path:
    path = tmp_path / "solo.bvh"
    path.write_text(with_reference_pose(bvh_text(n_frames=150, frame_time_s=1 / 60)))
    return path


def _replayed(path: Path) -> list[Frame]:
    async def run() -> list[Frame]:
        replay = BvhReplay(path, speed="max")
        await replay.start()
        return [e async for e in replay.events() if isinstance(e, Frame)]

    return asyncio.run(run())


def _udp_run(path: Path, url: str, format_: str, n: int) -> tuple[list[Event], SendSummary]:
    async def run() -> tuple[list[Event], SendSummary]:
        source = open_source(url)
        assert isinstance(source, OscUdpSource)
        await source.start()
        to = f"osc://127.0.0.1:{source.port}"
        sending = asyncio.create_task(send_bvh(path, to, format=format_, speed=40.0))
        return await receive_while(sending, source, at_least=n), sending.result()

    return asyncio.run(asyncio.wait_for(run(), TIMEOUT_S))


def test_vmc_bones_pose_back_to_the_files_joints(clip: Path) -> None:
    expected = _replayed(clip)
    events, summary = _udp_run(clip, "osc://127.0.0.1:0?format=vmc", "vmc", len(expected))
    frames = [e for e in events if isinstance(e, Frame)]
    assert len(frames) == len(events) == summary.n_frames == len(expected)
    assert len({f.stream for f in frames}) == 1  # the sender's address
    np.testing.assert_allclose([f.t_s for f in frames], [e.t_s for e in expected], atol=2.0**-31)
    scale = float(np.abs(expected[0].positions).max())
    for got, want in zip(frames, expected, strict=True):
        # float32 local poses chained over up to 5 bones: a few float32 steps of the body size
        np.testing.assert_allclose(got.positions @ MIRROR, want.positions, atol=1e-6 * scale)
        assert got.pelvis_rotation is not None and want.pelvis_rotation is not None
        np.testing.assert_allclose(
            got.pelvis_rotation, MIRROR @ want.pelvis_rotation @ MIRROR, atol=1e-6
        )


def test_osceleton_joints_are_the_files_with_hands_and_feet_standing_in(clip: Path) -> None:
    expected = _replayed(clip)
    events, _ = _udp_run(clip, "osc://127.0.0.1:0?format=osceleton", "osceleton", len(expected))
    frames = [e for e in events if isinstance(e, Frame)]
    assert len(frames) == len(expected) and frames[0].stream.endswith(" user 1")
    np.testing.assert_allclose([f.t_s for f in frames], [e.t_s for e in expected], atol=2.0**-31)
    for got, want in zip(frames, expected, strict=True):
        reduced = want.positions.copy()
        for role, source in STAND_INS.items():
            reduced[ROLES.index(role)] = reduced[ROLES.index(source)]
        # OSCeleton's [0, 1] scaling as float32: steps of 2560 x 2^-24 file units
        np.testing.assert_allclose(got.positions, reduced, rtol=0, atol=2560 * 2.0**-24)
        assert got.pelvis_rotation is None


class NullModem:
    """Two pseudo-terminals joined by a thread copying one's device side to the other's, as a
    null-modem cable joins two serial ports: the sender writes ``a``, the source reads ``b``."""

    def __init__(self) -> None:
        (self._master_a, self._a), (self._master_b, self._b) = os.openpty(), os.openpty()
        for fd in (self._a, self._b, self._master_a, self._master_b):
            tty.setraw(fd)
        self.a, self.b = os.ttyname(self._a), os.ttyname(self._b)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._copy, daemon=True)
        self._thread.start()

    def _copy(self) -> None:
        while not self._stop.is_set():
            ready, _, _ = select.select([self._master_a], [], [], 0.05)
            if ready:
                try:
                    data = os.read(self._master_a, 65536)
                except OSError:
                    return
                view = memoryview(data)
                while view:
                    view = view[os.write(self._master_b, view) :]

    def close(self) -> None:
        self._stop.set()
        self._thread.join()
        for fd in (self._a, self._b, self._master_a, self._master_b):
            with contextlib.suppress(OSError):
                os.close(fd)


@pytest.fixture
def cable() -> Iterator[NullModem]:
    made = NullModem()
    yield made
    made.close()


@pytest.mark.parametrize(
    ("framing", "format_"), [("slip", "native"), ("slip", "vmc"), ("text", "native")]
)
def test_send_to_a_serial_line(clip: Path, cable: NullModem, framing: str, format_: str) -> None:
    expected = _replayed(clip)
    options = f"format={framing}" + (f"&osc={format_}" if framing == "slip" else "")

    async def run() -> tuple[list[Event], SendSummary]:
        source = open_source(f"serial:{cable.b}?{options}")
        await source.start()
        to = f"serial:{cable.a}?format={framing}"
        sending = asyncio.create_task(
            send_bvh(clip, to, format=format_, speed=40.0, stream="board")
        )
        return await receive_while(sending, source, at_least=len(expected)), sending.result()

    events, summary = asyncio.run(asyncio.wait_for(run(), TIMEOUT_S))
    frames = [e for e in events if isinstance(e, Frame)]
    assert len(frames) == len(events) == summary.n_frames == len(expected)
    assert summary.to == f"serial:{cable.a}"
    if format_ == "native":
        assert {f.stream for f in frames} == {"board"}
        assert summary.n_skeletons == 1  # and one more every second of wall time (2.5 s at 40x)
    else:
        assert {f.stream for f in frames} == {cable.b}  # a VMC stream is its sender: the port
    turned = MIRROR if format_ == "vmc" else np.eye(3)
    positions = np.array([f.positions for f in frames]) @ turned
    scale = float(np.abs(expected[0].positions).max())
    np.testing.assert_allclose(positions, [e.positions for e in expected], atol=1e-6 * scale)


def test_send_mistakes(clip: Path, capsys: pytest.CaptureFixture[str]) -> None:
    for to, message in (
        ("osc://127.0.0.1:9?format=vmc", "the format of a send is --format's, not format="),
        ("serial:/dev/null?osc=vmc", "the OSC format of a send is --format's, not osc="),
    ):
        with pytest.raises(SystemExit) as exited:
            main(["send", str(clip), "--to", to, "--format", "vmc"])
        assert exited.value.code == 2 and message in capsys.readouterr().err
    assert main(["send", str(clip), "--to", "serial:/dev/null?format=text", "--format", "vmc"]) == 2
    assert "text lines carry positions only; give --format native" in capsys.readouterr().err
    assert main(["send", str(clip), "--to", "serial:/nonexistent/tty"]) == 1
    assert "serial:/nonexistent/tty: cannot open the device" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exited:
        main(["send", str(clip), "--to", "osc://127.0.0.1:9", "--format", "bvh"])
    assert exited.value.code == 2


@pytest.mark.slow
def test_the_command_line_sends_vmc_in_a_real_process(clip: Path) -> None:
    expected = len(_replayed(clip))

    async def run() -> tuple[list[Event], int | None, str, str]:
        source = open_source("osc://127.0.0.1:0?format=vmc")
        assert isinstance(source, OscUdpSource)
        await source.start()
        to = f"osc://127.0.0.1:{source.port}"
        process = await asyncio.create_subprocess_exec(
            *(sys.executable, "-m", "mocap_stream", "send", str(clip), "--format", "vmc"),
            *("--to", to, "--speed", "30"),
            stdout=subprocess.PIPE,
        )
        communicating = asyncio.ensure_future(process.communicate())
        events = await receive_while(communicating, source, at_least=expected)
        return events, process.returncode, communicating.result()[0].decode(), to

    events, status, stdout, to = asyncio.run(asyncio.wait_for(run(), TIMEOUT_S))
    assert status == 0 and stdout == f"{clip}: {expected} frames sent to {to}\n"
    assert len(events) == expected and all(isinstance(e, Frame) for e in events)
