"""`mocap-stream send`: a BVH file played out over real UDP into a real OSC source."""

from __future__ import annotations

import asyncio
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from mocap_stream.adapters.files.bvh import BvhReplay
from mocap_stream.adapters.osc.native import SKELETON_ADDRESS, NativeDecoder
from mocap_stream.adapters.osc.udp import OscUdpSource
from mocap_stream.adapters.osc.wire import OscMessage, parse_packet
from mocap_stream.adapters.send import SKELETON_EVERY_S, SendSummary, role_joints, send_bvh
from mocap_stream.cli.main import main
from mocap_stream.live.frames import Event, Frame
from mocap_stream.method.skeleton import LAYOUTS, ROLES, map_roles

from conftest import TIMEOUT_S, require_shared
from live_helpers import receive_while, until
from synthetic import bvh_text, with_reference_pose


def _replayed(path: Path) -> list[Frame]:
    async def run() -> list[Frame]:
        replay = BvhReplay(path, speed="max")
        await replay.start()
        return [e async for e in replay.events() if isinstance(e, Frame)]

    return asyncio.run(run())


def _check_received(received: list[Event], path: Path, stream: str) -> None:
    """Every frame arrived once, in order, with its counter and time, positions in float32."""
    expected = _replayed(path)
    assert all(isinstance(e, Frame) for e in received), [
        e for e in received if not isinstance(e, Frame)
    ]
    frames = [e for e in received if isinstance(e, Frame)]
    assert len(frames) == len(expected)
    assert [(f.stream, f.counter, f.t_s) for f in frames] == [
        (stream, e.counter, e.t_s) for e in expected
    ]
    sent = np.array([e.positions for e in expected])
    assert np.array_equal(
        np.array([f.positions for f in frames]), sent.astype(np.float32).astype(np.float64)
    )
    rotations = np.array([f.pelvis_rotation for f in frames])
    np.testing.assert_allclose(
        rotations, np.array([e.pelvis_rotation for e in expected]), atol=1e-6
    )


@pytest.fixture
def lead_in_file(tmp_path: Path) -> Path:
    path = tmp_path / "solo.bvh"
    path.write_text(with_reference_pose(bvh_text(n_frames=150, frame_time_s=1 / 60)))
    return path


def test_send_delivers_every_frame(lead_in_file: Path) -> None:
    n_frames = len(_replayed(lead_in_file))

    async def run() -> tuple[list[Event], SendSummary]:
        source = OscUdpSource("127.0.0.1", 0, NativeDecoder())
        await source.start()
        to = f"osc://127.0.0.1:{source.port}"
        sending = asyncio.ensure_future(send_bvh(lead_in_file, to, speed=40.0))
        events = await receive_while(sending, source, at_least=n_frames)
        return events, sending.result()

    events, summary = asyncio.run(asyncio.wait_for(run(), TIMEOUT_S))
    _check_received(events, lead_in_file, "solo")
    assert summary.n_frames == len(events) == 149


def test_the_skeleton_goes_first_and_then_every_second(lead_in_file: Path) -> None:
    """At speed=max, a skeleton every SKELETON_EVERY_S of frame time (raw datagrams read)."""
    datagrams: list[bytes] = []

    class Collect(asyncio.DatagramProtocol):
        def datagram_received(self, data: bytes, addr: tuple[str | int, ...]) -> None:
            datagrams.append(data)

    async def run() -> SendSummary:
        loop = asyncio.get_running_loop()
        transport, _ = await loop.create_datagram_endpoint(Collect, local_addr=("127.0.0.1", 0))
        port = transport.get_extra_info("sockname")[1]
        summary = await send_bvh(lead_in_file, f"osc://127.0.0.1:{port}", speed="max", stream="p")
        n_sent = summary.n_frames + summary.n_skeletons
        await until(lambda: len(datagrams) >= n_sent, what=f"{n_sent} datagrams")
        transport.close()
        return summary

    summary = asyncio.run(asyncio.wait_for(run(), TIMEOUT_S))
    messages = [parse_packet(d) for d in datagrams]
    assert all(isinstance(m, OscMessage) for m in messages)
    addresses = [m.address for m in messages if isinstance(m, OscMessage)]
    assert addresses[0] == SKELETON_ADDRESS
    frames = _replayed(lead_in_file)
    expected_at = []  # frame times at which a skeleton is due
    for frame in frames:
        if not expected_at or frame.t_s - expected_at[-1] >= SKELETON_EVERY_S:
            expected_at.append(frame.t_s)
    assert len(expected_at) == math.ceil(len(frames) / 60) == 3
    skeleton_at, n_frames_before = [], 0  # the frame each skeleton message precedes
    for address in addresses:
        if address == SKELETON_ADDRESS:
            skeleton_at.append(n_frames_before)
        else:
            n_frames_before += 1
    assert [frames[i].t_s for i in skeleton_at] == expected_at
    assert summary.n_skeletons == 3 and summary.n_frames == len(frames)
    skeleton = messages[0]
    assert isinstance(skeleton, OscMessage) and skeleton.args[0] == "p"
    assert skeleton.args[1:] == map_roles(skeleton.args[1:]).names  # type: ignore[arg-type]


@pytest.mark.slow
def test_the_command_line_sends_in_a_real_process(lead_in_file: Path) -> None:
    n_frames = len(_replayed(lead_in_file))

    async def run() -> tuple[list[Event], int | None, bytes, str]:
        source = OscUdpSource("127.0.0.1", 0, NativeDecoder())
        await source.start()
        to = f"osc://127.0.0.1:{source.port}"
        process = await asyncio.create_subprocess_exec(
            *(sys.executable, "-m", "mocap_stream", "send", str(lead_in_file), "--to", to),
            *("--speed", "15", "--stream-id", "performer"),
            stdout=subprocess.PIPE,
        )
        communicating = asyncio.ensure_future(process.communicate())
        events = await receive_while(communicating, source, at_least=n_frames)
        return events, process.returncode, communicating.result()[0], to

    events, status, stdout, to = asyncio.run(asyncio.wait_for(run(), TIMEOUT_S))
    assert status == 0 and stdout.decode() == f"{lead_in_file}: 149 frames sent to {to}\n"
    _check_received(events, lead_in_file, "performer")


@pytest.mark.slow
@pytest.mark.parametrize("clip", ["cmu_60_01.bvh", "cmu_07_03.bvh"])
def test_shared_clips_over_the_wire(clip: str) -> None:
    path = next(require_shared().glob(f"*/{clip}"))
    n_frames = len(_replayed(path))

    async def run() -> list[Event]:
        source = OscUdpSource("127.0.0.1", 0, NativeDecoder())
        await source.start()
        to = f"osc://127.0.0.1:{source.port}"
        # a finite speed: at max the loop reads one datagram a turn while the sender writes 16,
        # and a loaded machine's socket buffer then overflows
        sending = asyncio.ensure_future(send_bvh(path, to, speed=20.0))
        return await receive_while(sending, source, at_least=n_frames)

    _check_received(asyncio.run(asyncio.wait_for(run(), TIMEOUT_S)), path, path.stem)


@pytest.mark.parametrize("layout", sorted(LAYOUTS))
@pytest.mark.parametrize("which", [0, -1])
def test_each_layout_maps_back_from_the_joints_sent(layout: str, which: int) -> None:
    """The receiver fills each role from the joint the sender took it from (first or last
    candidates, so fallbacks such as a hand standing in for the fingers are covered)."""
    names = list(dict.fromkeys(LAYOUTS[layout][role][which] for role in ROLES))
    roles = map_roles(names)
    sent, columns = role_joints(roles)
    assert len(set(sent)) == len(sent)
    received = map_roles(sent)
    assert received.names == roles.names
    assert np.array_equal(columns[received.indices], [roles.names.index(n) for n in roles.names])


def test_send_mistakes(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    missing = tmp_path / "missing.bvh"
    assert main(["send", str(missing), "--to", "osc://127.0.0.1:9"]) == 1
    assert f"bvh:{missing}: {missing}: cannot read" in capsys.readouterr().err
    path = tmp_path / "ok.bvh"
    path.write_text(bvh_text(n_frames=10))
    with pytest.raises(SystemExit) as exited:
        main(["send", str(path), "--to", "udp://127.0.0.1:9"])
    assert exited.value.code == 2
    assert (
        "udp://127.0.0.1:9: an OSC destination is written osc://HOST:PORT"
        in capsys.readouterr().err
    )
    assert main(["send", str(path), "--to", "osc://no-such-host.invalid:9"]) == 1
    assert "osc://no-such-host.invalid:9: cannot send there" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exited:
        main(["send", str(path), "--to", "osc://127.0.0.1:9", "--speed", "-2"])
    assert exited.value.code == 2
    assert "--speed: '-2': speed must be a number > 0 or 'max'" in capsys.readouterr().err


def test_a_rotation_that_came_over_osc_goes_out_as_a_quaternion_that_decodes_to_it() -> None:
    from mocap_stream.adapters.osc.native import quaternion_to_matrix
    from mocap_stream.adapters.send import wire_quaternion
    from scipy.spatial.transform import Rotation

    received = Rotation.random(500, random_state=5).as_quat().astype(np.float32)
    for quaternion in received:
        rotation = quaternion_to_matrix(quaternion.astype(np.float64))
        sent, exact = wire_quaternion(rotation)
        assert exact and sent.dtype == np.float32
        assert np.array_equal(quaternion_to_matrix(sent.astype(np.float64)), rotation)
    bvh_rotation = Rotation.random(random_state=6).as_matrix()  # no float32 quaternion's
    sent, exact = wire_quaternion(bvh_rotation)
    assert not exact
    np.testing.assert_allclose(
        quaternion_to_matrix(sent.astype(np.float64)), bvh_rotation, atol=1e-6
    )
