"""VMC: the bundle scan against python-osc's parser, the decoder on bundles python-osc builds,
every reason, fuzzing, real UDP at real senders' rates, and shared clips through the engine."""

from __future__ import annotations

import asyncio
import gc
import math
import re
import struct
import sys
from collections.abc import Iterator

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mocap_stream.adapters import open_source
from mocap_stream.adapters.osc.humanoid import BONES, PARENT
from mocap_stream.adapters.osc.udp import OscUdpSource
from mocap_stream.adapters.osc.vmc import (
    BONE_ADDRESS,
    MAX_STREAMS,
    NTP_SECOND,
    ROOT_ADDRESS,
    TIME_ADDRESS,
    VmcDecoder,
    encode_bones,
    ntp_time_tag,
    scan_bundle,
)
from mocap_stream.adapters.osc.wire import OscMessage, iter_messages, parse_packet
from mocap_stream.errors import DecodeError
from mocap_stream.live.frames import Event, Frame, Invalid, Reset
from mocap_stream.method.skeleton import ROLES
from pythonosc.osc_bundle import OscBundle as PyOscBundle
from pythonosc.osc_bundle_builder import IMMEDIATELY as PY_IMMEDIATELY
from pythonosc.osc_bundle_builder import OscBundleBuilder
from pythonosc.osc_message import OscMessage as PyOscMessage
from pythonosc.osc_message_builder import OscMessageBuilder
from pythonosc.udp_client import UDPClient
from scipy.spatial.transform import Rotation
from vmcp.osc import OSC as VmcpOsc
from vmcp.osc.backend.osc4py3 import as_eventloop as vmcp_eventloop
from vmcp.osc.typing import Message as VmcpMessage
from vmcp.protocol import bone_transform, root_transform
from vmcp.protocol import time as vmc_time
from vmcp.typing import Bone as VmcpBone
from vmcp.typing import CoordinateVector, Quaternion
from vmcp.typing import Timestamp as VmcpTimestamp

from conftest import SHARED_MOCAP, TIMEOUT_S, require_shared
from live_helpers import (
    ClipFrames,
    assert_points_close,
    bound,
    clip_frames,
    engine_run,
    file_points,
    global_poses,
    receive_while,
    total_frames,
)

SENDER = "127.0.0.1:39540"
RNG = np.random.default_rng(3)
# The HumanBodyBones bone of each role, as the `unity` layout names them
ROLE_BONES = (
    "Hips LeftUpperLeg RightUpperLeg LeftUpperArm RightUpperArm LeftLowerArm RightLowerArm "
    "LeftHand RightHand LeftIndexProximal RightIndexProximal LeftLowerLeg RightLowerLeg "
    "LeftFoot RightFoot LeftToes RightToes Neck Head"
).split()


def _message(address: str, *args: object, tags: str | None = None) -> PyOscMessage:
    """A message built by python-osc (``f`` for floats unless ``tags`` says otherwise)."""
    builder = OscMessageBuilder(address)
    for k, arg in enumerate(args):
        tag = tags[k] if tags else ("f" if isinstance(arg, float) else None)
        builder.add_arg(arg, tag)
    return builder.build()


def _bundle(contents: list[PyOscMessage | PyOscBundle], timestamp: float = PY_IMMEDIATELY) -> bytes:
    builder = OscBundleBuilder(timestamp)
    for content in contents:
        builder.add_content(content)  # type: ignore[arg-type]
    return builder.build().dgram


def _bone(name: str, pose: np.ndarray) -> PyOscMessage:
    return _message(BONE_ADDRESS, name, *map(float, pose))


def _random_poses(n: int) -> np.ndarray:
    """(n, 7) local poses: positions of a few decimetres, unit quaternions; float32-exact."""
    poses = np.hstack([RNG.normal(scale=0.2, size=(n, 3)), Rotation.random(n, rng=RNG).as_quat()])
    return poses.astype(np.float32).astype(np.float64)


def _depth(bone: str) -> int:
    return 0 if PARENT[bone] is None else 1 + _depth(PARENT[bone])  # type: ignore[arg-type]


def _scipy_pose(poses: dict[str, np.ndarray], root: np.ndarray) -> dict[str, np.ndarray]:
    """Global positions of every bone of the full hierarchy, composed with scipy's Rotation."""
    turn: dict[str | None, Rotation] = {None: Rotation.from_quat(root[3:])}
    place: dict[str | None, np.ndarray] = {None: root[:3]}
    for bone in sorted(poses, key=_depth):
        parent = PARENT[bone]
        turn[bone] = turn[parent] * Rotation.from_quat(poses[bone][3:])
        place[bone] = place[parent] + turn[parent].apply(poses[bone][:3])
    return {bone: place[bone] for bone in poses} | {"rotation:Hips": turn["Hips"].as_matrix()}


def _only(events: list[Event]) -> Event:
    assert len(events) == 1, events
    return events[0]


def _full_bundle(timestamp: float = PY_IMMEDIATELY, t_s: float | None = None) -> tuple[bytes, dict]:
    poses = dict(zip(BONES, _random_poses(len(BONES)), strict=True))
    contents = [_message(ROOT_ADDRESS, "root", 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0)]
    contents += [_bone(name, pose) for name, pose in poses.items()]
    contents.append(_message("/VMC/Ext/OK", 1))
    if t_s is not None:
        contents.append(_message(TIME_ADDRESS, t_s))
    return _bundle(contents, timestamp), poses


# The scan of a bundle's fixed layout, against python-osc's parse of the same bytes.
_FLOAT = st.floats(width=32, allow_nan=False)
_NAME = st.one_of(st.sampled_from(BONES), st.text(max_size=12).filter(lambda s: "\x00" not in s))


@st.composite
def _elements(draw: st.DrawFn) -> tuple[list[PyOscMessage | PyOscBundle], list, list]:
    """Bundle contents, the top-level bone messages (name, 7 floats) and every other message
    (address, params), in order."""
    contents: list[PyOscMessage | PyOscBundle] = []
    bones: list[tuple[str, tuple[float, ...]]] = []
    others: list[tuple[str, list[object]]] = []
    for kind in draw(st.lists(st.sampled_from("bbbrtonx"), max_size=12)):
        if kind == "b":
            name, values = draw(_NAME), tuple(draw(st.lists(_FLOAT, min_size=7, max_size=7)))
            contents.append(_message(BONE_ADDRESS, name, *values))
            bones.append((name, values))
            continue
        if kind == "r":
            args: list[object] = ["root", *draw(st.lists(_FLOAT, min_size=7, max_size=14))]
            message = _message(ROOT_ADDRESS, *args)
        elif kind == "t":
            args = [draw(_FLOAT)]
            message = _message(TIME_ADDRESS, *args)
        elif kind == "o":
            args = [draw(st.integers(0, 1))]
            message = _message("/VMC/Ext/OK", *args)
        elif kind == "x":  # a bone message with a double where a float belongs
            args = [draw(_NAME), *draw(st.lists(_FLOAT, min_size=7, max_size=7))]
            message = _message(BONE_ADDRESS, *args, tags="sfffdfff")
        else:  # a nested bundle: its bones are read by the general parser
            name, values = draw(_NAME), draw(st.lists(_FLOAT, min_size=7, max_size=7))
            nested = PyOscBundle(_bundle([_message(BONE_ADDRESS, name, *values)]))
            contents.append(nested)
            others.append((BONE_ADDRESS, [name, *values]))
            continue
        contents.append(message)
        others.append((message.address, args))
    return contents, bones, others


@pytest.mark.slow
@settings(max_examples=300, deadline=None)
@given(_elements(), st.sampled_from([PY_IMMEDIATELY, 1_700_000_000.25]))
def test_the_scan_reads_what_python_osc_reads(elements: tuple, timestamp: float) -> None:
    contents, bones, others = elements
    data = _bundle(contents, timestamp)
    scanned = scan_bundle(data)
    assert scanned.bones == bones
    assert [(m.address, list(m.args)) for m in scanned.messages] == others
    python_osc = PyOscBundle(data)
    assert scanned.time_tag == struct.unpack(">Q", data[8:16])[0]
    if timestamp != PY_IMMEDIATELY:
        assert scanned.time_tag / NTP_SECOND == pytest.approx(timestamp + 2_208_988_800)
    assert len(list(_flatten(python_osc))) == len(bones) + len(others)


def _flatten(bundle: PyOscBundle) -> list[PyOscMessage]:
    found: list[PyOscMessage] = []
    for content in bundle:
        found += _flatten(content) if isinstance(content, PyOscBundle) else [content]
    return found


_VALID, _ = _full_bundle(1_700_000_000.0, t_s=12.5)


@pytest.mark.slow
@settings(max_examples=400, deadline=None)
@given(
    st.lists(st.tuples(st.integers(0, len(_VALID) - 1), st.integers(0, 255)), max_size=6),
    st.integers(0, len(_VALID)),
)
def test_the_scan_fails_where_the_general_parser_fails(flips: list, cut: int) -> None:
    data = bytearray(_VALID)
    for at, value in flips:
        data[at] = value
    damaged = bytes(data[:cut])
    failure = None
    try:
        general = list(iter_messages(parse_packet(damaged)))
    except DecodeError as exc:
        failure = str(exc)
    if failure is not None:
        with pytest.raises(DecodeError, match=f"^{re.escape(failure)}$"):
            scan_bundle(damaged)
        return
    scanned = scan_bundle(damaged)

    def is_bone(m: OscMessage) -> bool:
        return m.address == BONE_ADDRESS and m.type_tags == "sfffffff"

    # A bone whose padding bytes were damaged is still a bone to the general parser (it reads a
    # string up to its first NUL); the scan hands such an element to the general parser, so it
    # comes among the messages, where the decoder takes it as a bone all the same.
    displaced = [m for m in scanned.messages if is_bone(m)]
    taken = [(n, v) for n, v in scanned.bones] + [(m.args[0], m.args[1:]) for m in displaced]
    expected = [(m.args[0], m.args[1:]) for m in general if is_bone(m)]
    assert sorted(map(repr, taken)) == sorted(map(repr, expected))
    assert [m for m in scanned.messages if not is_bone(m)] == [m for m in general if not is_bone(m)]


# The decoder on bundles laid out as VMC senders lay them out, built by python-osc.
def _timed(contents: list[PyOscMessage | PyOscBundle], t_s: float = 0.0) -> bytes:
    """A bundle of ``contents`` with a ``/VMC/Ext/T`` last, which closes its frame at once."""
    return _bundle([*contents, _message(TIME_ADDRESS, t_s)])


def test_a_55_bone_bundle_is_posed_as_scipy_composes_it() -> None:
    data, poses = _full_bundle(t_s=7.0)
    frame = _only(VmcDecoder().decode(data, 7.0, SENDER))
    assert isinstance(frame, Frame)
    expected = _scipy_pose(poses, np.array([0, 0, 0, 0, 0, 0, 1.0]))
    role_positions = np.array([expected[bone] for bone in ROLE_BONES])
    assert frame.positions.shape == (len(ROLES), 3)
    np.testing.assert_allclose(frame.positions, role_positions, rtol=0, atol=1e-6)
    assert frame.pelvis_rotation is not None
    np.testing.assert_allclose(frame.pelvis_rotation, expected["rotation:Hips"], atol=1e-6)
    assert (frame.stream, frame.t_s, frame.arrival_s, frame.counter) == (SENDER, 7.0, 7.0, None)


def test_the_root_pose_moves_the_whole_body_rigidly() -> None:
    poses = dict(zip(BONES, _random_poses(len(BONES)), strict=True))
    root = _random_poses(1)[0]
    contents = [_message(ROOT_ADDRESS, "root", *map(float, root))]
    contents += [_bone(name, pose) for name, pose in poses.items()]
    frame = _only(VmcDecoder().decode(_timed(contents), 0.0, SENDER))
    assert isinstance(frame, Frame)
    expected = _scipy_pose(poses, root)
    np.testing.assert_allclose(
        frame.positions, [expected[bone] for bone in ROLE_BONES], rtol=0, atol=1e-6
    )


def test_optional_bones_absent_take_their_nearest_present_ancestor() -> None:
    present = [b for b in BONES if "Chest" not in b and "Shoulder" not in b and "Toes" not in b]
    poses = dict(zip(present, _random_poses(len(present)), strict=True))
    frame = _only(VmcDecoder().decode(_timed([_bone(n, p) for n, p in poses.items()]), 0, SENDER))
    assert isinstance(frame, Frame)
    # the arms and the neck hang from the Spine now; the toes are the feet
    hierarchy = {b: PARENT[b] for b in present}
    for bone in ("LeftUpperArm", "RightUpperArm", "Neck"):
        hierarchy[bone] = "Spine"
    turn, place = {}, {}
    for bone in sorted(present, key=_depth):
        parent = hierarchy[bone]
        parent_turn = turn[parent] if parent else Rotation.identity()
        turn[bone] = parent_turn * Rotation.from_quat(poses[bone][3:])
        place[bone] = (place[parent] if parent else 0) + parent_turn.apply(poses[bone][:3])
    expected = [place[bone if "Toes" not in bone else bone.replace("Toes", "Foot")]
                for bone in ROLE_BONES]  # fmt: skip
    np.testing.assert_allclose(frame.positions, expected, rtol=0, atol=1e-6)


def test_the_frame_time_is_t_else_the_time_tag_else_the_arrival() -> None:
    decoder = VmcDecoder()
    with_t, _ = _full_bundle(1_700_000_000.5, t_s=42.25)
    (frame,) = decoder.decode(with_t, 3.0, "10.0.0.1:1")
    assert isinstance(frame, Frame) and frame.t_s == 42.25
    # without T, the first frame closes as the second begins, the second at its own end
    tagged = [_full_bundle(1_700_000_000.5 + k)[0] for k in range(2)]
    frames = [e for d in tagged for e in decoder.decode(d, 3.0, "10.0.0.2:1")]
    ntp_s = 1_700_000_000.5 + 2_208_988_800  # NTP seconds since 1900, exactly
    assert [f.t_s for f in frames if isinstance(f, Frame)] == [ntp_s, ntp_s + 1]
    bare = [_full_bundle()[0] for _ in range(2)]
    frames = [e for k, d in enumerate(bare) for e in decoder.decode(d, 3.0 + k, "10.0.0.3:1")]
    assert [f.t_s for f in frames if isinstance(f, Frame)] == [3.0, 4.0]


def test_a_future_time_tag_is_processed_at_once() -> None:
    future, _ = _full_bundle(2_000_000_000.0)  # the year 2033
    decoder = VmcDecoder()
    events = decoder.decode(future, 0.0, SENDER) + decoder.decode(future, 0.0, SENDER)
    assert [type(e) for e in events] == [Frame, Frame]


def test_unbundled_bones_make_a_frame_at_t_or_when_a_bone_comes_again() -> None:
    decoder = VmcDecoder()
    poses = _random_poses(len(BONES))
    for name, pose in zip(BONES, poses, strict=True):
        assert decoder.decode(_bone(name, pose).dgram, 1.0, SENDER) == []
    frame = _only(decoder.decode(_message(TIME_ADDRESS, 5.5).dgram, 1.5, SENDER))
    assert isinstance(frame, Frame) and (frame.t_s, frame.arrival_s) == (5.5, 1.0)
    assert decoder.decode(_message(TIME_ADDRESS, 5.6).dgram, 1.6, SENDER) == []  # nothing new
    # a sender without T: the first frame closes at its first bone again, the next at its end
    other = "10.0.0.9:1"
    for name, pose in zip(BONES, poses, strict=True):
        assert decoder.decode(_bone(name, pose).dgram, 2.0, other) == []
    closed = _only(decoder.decode(_bone("Hips", poses[0]).dgram, 99.0, other))
    assert isinstance(closed, Frame) and closed.t_s == 2.0  # its last bone's arrival
    np.testing.assert_allclose(closed.positions, frame.positions)
    for name, pose in zip(BONES[1:-1], poses[1:-1], strict=True):
        assert decoder.decode(_bone(name, pose).dgram, 100.0, other) == []
    again = _only(decoder.decode(_bone(BONES[-1], poses[-1]).dgram, 101.0, other))
    assert isinstance(again, Frame) and again.t_s == 101.0


def test_each_sender_is_its_own_stream_and_a_new_bone_set_resets_it() -> None:
    decoder = VmcDecoder()
    data, _ = _full_bundle(t_s=1.0)
    a, b = (_only(decoder.decode(data, 0.0, s)) for s in ("10.0.0.1:1", "10.0.0.2:1"))
    assert (
        isinstance(a, Frame)
        and isinstance(b, Frame)
        and (a.stream, b.stream)
        == (
            "10.0.0.1:1",
            "10.0.0.2:1",
        )
    )
    fewer = [_bone(n, p) for n, p in zip(BONES[:21], _random_poses(21), strict=True)]
    events = decoder.decode(_timed(fewer, 2.0), 0.0, "10.0.0.1:1")  # no fingers, no UpperChest
    assert events[0] == Reset("10.0.0.1:1", "bones changed") and isinstance(events[1], Frame)
    same = decoder.decode(_timed(fewer, 3.0), 0.0, "10.0.0.1:1")
    assert [type(e) for e in same] == [Frame]  # same set: no reset


def test_the_rest_of_the_protocol_is_ignored_without_a_count() -> None:
    contents = [
        _message("/VMC/Ext/Blend/Val", "Joy", 0.5),
        _message("/VMC/Ext/Blend/Apply"),
        _message("/VMC/Ext/Cam", "Camera", *[0.0] * 7, 60.0),
        _message("/VMC/Ext/Tra/Pos", "Head", *[0.0] * 6, 1.0),
        _message("/VMC/Ext/OK", 1, 3, 0, 1),
        _message("/VMC/Ext/LastBone"),
    ]
    assert VmcDecoder().decode(_bundle(contents), 0.0, SENDER) == []


# A frame assembled across datagrams, as real senders lay it out (module docstring's rule).
def _frames_of(decoder: VmcDecoder, datagrams: list[bytes], sender: str = SENDER) -> list[Event]:
    return [e for k, d in enumerate(datagrams) for e in decoder.decode(d, float(k), sender)]


def _poses_and_bundles(n: int) -> tuple[list[dict[str, np.ndarray]], list[bytes]]:
    """``n`` random frames of the 55 bones, and each as one bundle with its T last."""
    frames = [dict(zip(BONES, _random_poses(len(BONES)), strict=True)) for _ in range(n)]
    bundles = [
        _timed([_bone(name, pose) for name, pose in poses.items()], 0.5 + k / 60)
        for k, poses in enumerate(frames)
    ]
    return frames, bundles


def _same_frames(got: list[Event], expected: list[Event]) -> None:
    assert [type(e) for e in got] == [type(e) for e in expected] and expected, got
    for a, b in zip(got, expected, strict=True):
        assert isinstance(a, Frame) and isinstance(b, Frame)
        assert a.t_s == b.t_s and np.array_equal(a.positions, b.positions)


def test_virtual_motion_capture_bundles_of_13_then_the_root_and_t() -> None:
    """Bones go out 13 to a bundle as each fills; the root bundle holds the root (v2.1, 14
    arguments), the last bones nested, the OK and T last."""
    frames, bundles = _poses_and_bundles(4)
    datagrams = []
    for k, poses in enumerate(frames):
        bones = [_bone(name, pose) for name, pose in poses.items()]
        datagrams += [_bundle(bones[i : i + 13]) for i in range(0, 52, 13)]
        root = _message(ROOT_ADDRESS, "root", *[0.0] * 6, 1.0, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0)
        nested = PyOscBundle(_bundle(bones[52:]))
        ok, t = _message("/VMC/Ext/OK", 1, 3, 0, 1), _message(TIME_ADDRESS, 0.5 + k / 60)
        datagrams.append(_bundle([root, nested, ok, t]))
    _same_frames(_frames_of(VmcDecoder(), datagrams), _frames_of(VmcDecoder(), bundles))


def test_a_loose_t_after_the_bone_bundle_belongs_to_the_frame_it_follows() -> None:
    frames, bundles = _poses_and_bundles(4)
    datagrams = []
    for k, poses in enumerate(frames):
        datagrams.append(_bundle([_bone(name, pose) for name, pose in poses.items()]))
        datagrams.append(_message(TIME_ADDRESS, 0.5 + k / 60).dgram)  # not in a bundle
    decoder = VmcDecoder()
    assert decoder.decode(datagrams[0], 0.0, SENDER) == []  # the T may still come
    got = decoder.decode(datagrams[1], 1.0, SENDER) + _frames_of(decoder, datagrams[2:])
    _same_frames(got, _frames_of(VmcDecoder(), bundles))


def test_slimevr_sends_t_first_in_each_bundle() -> None:
    """T, OK, root, bones in one bundle: T times the bones after it; the first frame closes as
    the second begins, each later one at its own bundle's end."""
    frames, bundles = _poses_and_bundles(4)
    datagrams = [
        _bundle([_message(TIME_ADDRESS, 0.5 + k / 60), _message("/VMC/Ext/OK", 1),
                 _message(ROOT_ADDRESS, "root", *[0.0] * 6, 1.0),
                 *[_bone(name, pose) for name, pose in poses.items()]])
        for k, poses in enumerate(frames)
    ]  # fmt: skip
    decoder = VmcDecoder()
    assert decoder.decode(datagrams[0], 0.0, SENDER) == []
    first = decoder.decode(datagrams[1], 1.0, SENDER)  # the first frame, and its own
    later = [decoder.decode(d, 2.0, SENDER) for d in datagrams[2:]]
    assert len(first) == 2 and [len(events) for events in later] == [1, 1]
    _same_frames(first + sum(later, []), _frames_of(VmcDecoder(), bundles))


def test_a_frame_of_a_sender_of_t_without_its_t_is_counted_not_timed_otherwise() -> None:
    frames, bundles = _poses_and_bundles(3)
    decoder = VmcDecoder()
    assert isinstance(_only(decoder.decode(bundles[0], 0.0, SENDER)), Frame)
    lost_t = _bundle([_bone(name, pose) for name, pose in frames[1].items()])
    assert decoder.decode(lost_t, 1.0, SENDER) == []
    events = decoder.decode(bundles[2], 2.0, SENDER)  # its Hips closes the frame before it
    invalid = _invalid(events, "no time")
    assert invalid.detail == f"{SENDER} {BONE_ADDRESS}: a frame closed without its {TIME_ADDRESS}"
    assert [type(e) for e in events] == [Invalid, Frame]


@pytest.mark.parametrize("time_tag", [PY_IMMEDIATELY, 1_700_000_000.0])
def test_a_t_that_does_not_advance_is_said_once_then_the_tag_or_arrival_times(
    time_tag: float,
) -> None:
    epoch_s = float(np.float32(1_797_866_055.54))  # what a float32 keeps of epoch seconds
    decoder = VmcDecoder()
    events = []
    for k in range(6):
        poses = dict(zip(BONES, _random_poses(len(BONES)), strict=True))
        stamp = time_tag if time_tag == PY_IMMEDIATELY else time_tag + k / 60
        contents = [_bone(name, pose) for name, pose in poses.items()]
        events += decoder.decode(_bundle([*contents, _message(TIME_ADDRESS, epoch_s)], stamp),
                                 100.0 + k, SENDER)  # fmt: skip
    frozen = _invalid(events, "frozen time")
    assert "three frames running" in frozen.detail and TIME_ADDRESS in frozen.detail
    resets = [e.reason for e in events if isinstance(e, Reset)]
    assert resets == [f"frozen time: {TIME_ADDRESS} does not advance; timed by tag or arrival"]
    times = [e.t_s for e in events if isinstance(e, Frame)]
    if time_tag == PY_IMMEDIATELY:
        assert times == [epoch_s, epoch_s, 102.0, 103.0, 104.0, 105.0]
    else:
        ntp_s = time_tag + 2_208_988_800
        assert times[:2] == [epoch_s, epoch_s]
        np.testing.assert_allclose(times[2:], ntp_s + np.arange(2, 6) / 60, rtol=0, atol=1e-6)


# Each reason.
def _invalid(events: list[Event], reason: str) -> Invalid:
    found = [e for e in events if isinstance(e, Invalid) and e.reason == reason]
    assert len(found) == 1, events
    return found[0]


def test_unparseable() -> None:
    event = _only(VmcDecoder(source="osc://test").decode(b"#bundle\x00\x00\x01", 0.0, SENDER))
    assert event == Invalid(
        "osc://test",
        "unparseable",
        f"{SENDER}: datagram of 10 bytes: byte 8: bundle ends before its 8-byte time tag",
    )


def test_unparseable_from_a_known_sender_counts_on_its_stream() -> None:
    decoder = VmcDecoder(source="osc://test")
    decoder.decode(_full_bundle(t_s=1.0)[0], 0.0, SENDER)
    assert _only(decoder.decode(b"garbage", 0.0, SENDER)).stream == SENDER


def test_unknown_addresses_in_one_bundle_are_one_event() -> None:
    data, _ = _full_bundle(t_s=1.0)
    extra = [_message("/avatar/parameters/x", 1.0), _message("/other", 1), _message("/x", 2)]
    events = VmcDecoder().decode(_bundle([PyOscBundle(data), *extra]), 0.0, SENDER)
    assert isinstance(events[0], Frame)
    invalid = _invalid(events, "unknown address")
    assert invalid.detail == f"{SENDER} /avatar/parameters/x: not a VMC address (and 2 more)"


@pytest.mark.parametrize(
    ("message", "reason", "detail"),
    [
        (_message(BONE_ADDRESS, "Hips", 0.0, 0.0), "arguments", "expected ',sfffffff'"),
        (
            _message(BONE_ADDRESS, "Hips", *[0.0] * 6, 1, tags="sffffffi"),
            "arguments",
            "',sffffffi'",
        ),
        (_message(ROOT_ADDRESS, 1, *[0.0] * 7), "arguments", "type tags ',ifffffff'"),
        (_message(TIME_ADDRESS, "now"), "arguments", "expected ',f' (time)"),
        (_message(BONE_ADDRESS, "Hips", *[0.0] * 8), "extra arguments", "read ',sfffffff'"),
        (_message(TIME_ADDRESS, 1.0, 2.0), "extra arguments", "read ',f'"),
        (_message(BONE_ADDRESS, "LeftWing", *[0.0] * 6, 1.0), "unknown bone", "'LeftWing'"),
    ],
)
def test_arguments_and_names(message: PyOscMessage, reason: str, detail: str) -> None:
    invalid = _invalid(VmcDecoder().decode(message.dgram, 0.0, SENDER), reason)
    assert invalid.stream == SENDER and detail in invalid.detail


def test_extra_root_arguments_of_v2_1_are_documented_not_extra() -> None:
    data, _ = _full_bundle(t_s=1.0)
    root = _message(ROOT_ADDRESS, "root", *[0.0] * 6, 1.0, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0)
    events = VmcDecoder().decode(_bundle([root, PyOscBundle(data)]), 0.0, SENDER)
    assert [type(e) for e in events] == [Frame]


def test_skeleton() -> None:
    poses = _random_poses(len(BONES))
    no_neck = _timed([_bone(n, p) for n, p in zip(BONES, poses, strict=True) if n != "Neck"])
    invalid = _invalid(VmcDecoder().decode(no_neck, 0.0, SENDER), "skeleton")
    assert invalid.detail.startswith(f"{SENDER} /VMC/Ext/Bone/Pos: VMC bones: unknown skeleton")


def test_streams() -> None:
    decoder = VmcDecoder(source="osc://test")
    data, _ = _full_bundle(t_s=1.0)
    for i in range(MAX_STREAMS):
        assert isinstance(_only(decoder.decode(data, 0.0, f"10.0.0.1:{i}")), Frame)
    invalid = _only(decoder.decode(data, 0.0, "10.0.0.2:1"))
    assert isinstance(invalid, Invalid) and (invalid.stream, invalid.reason) == (
        "osc://test",
        "streams",
    )


@pytest.mark.parametrize(("bone", "value"), [("LeftHand", math.nan), ("Hips", math.inf)])
def test_non_finite_in_a_posed_bone(bone: str, value: float) -> None:
    poses = _random_poses(len(BONES))
    poses[BONES.index(bone), 1] = value
    data = _timed([_bone(n, p) for n, p in zip(BONES, poses, strict=True)])
    assert _invalid(VmcDecoder().decode(data, 0.0, SENDER), "non-finite").stream == SENDER


def test_non_finite_in_a_bone_not_posed_is_harmless() -> None:
    poses = _random_poses(len(BONES))
    poses[BONES.index("LeftLittleDistal"), 1] = math.nan
    data = _timed([_bone(n, p) for n, p in zip(BONES, poses, strict=True)])
    assert isinstance(_only(VmcDecoder().decode(data, 0.0, SENDER)), Frame)


@pytest.mark.parametrize("scale", [0.0, 0.5, 1.02])
def test_quaternion(scale: float) -> None:
    poses = _random_poses(len(BONES))
    poses[BONES.index("LeftLowerArm"), 3:] *= scale
    data = _timed([_bone(n, p) for n, p in zip(BONES, poses, strict=True)])
    invalid = _invalid(VmcDecoder().decode(data, 0.0, SENDER), "quaternion")
    assert "LeftLowerArm quaternion of norm" in invalid.detail


# Fuzzing: any bytes give events, never an exception; garbage never costs a good frame.
@settings(max_examples=400, deadline=None)
@given(st.binary(max_size=600))
def test_any_bytes_decode_to_events_never_an_exception(data: bytes) -> None:
    for datagram in (data, b"#bundle\x00" + data):
        events = VmcDecoder().decode(datagram, 0.0, SENDER)
        assert all(isinstance(e, Frame | Invalid | Reset) for e in events)


@settings(max_examples=300, deadline=None)
@given(
    st.lists(st.tuples(st.integers(0, len(_VALID) - 1), st.integers(0, 255)), max_size=6),
    st.integers(0, len(_VALID)),
)
def test_damaged_bundles_never_raise(flips: list, cut: int) -> None:
    data = bytearray(_VALID)
    for at, value in flips:
        data[at] = value
    for event in VmcDecoder().decode(bytes(data[:cut]), 0.0, SENDER):
        assert isinstance(event, Frame | Invalid | Reset)
        if isinstance(event, Frame):
            assert event.positions.shape == (len(ROLES), 3) and np.isfinite(event.positions).all()


def test_a_stream_interleaved_with_garbage_loses_no_frame() -> None:
    rng = np.random.default_rng(4)
    decoder, clean = VmcDecoder(), VmcDecoder()
    n_garbage = 0
    for k in range(200):
        data, _ = _full_bundle(1_700_000_000 + k / 60, t_s=k / 60)
        frame, expected = (
            _only(decoder.decode(data, 0.0, SENDER)),
            _only(clean.decode(data, 0, SENDER)),
        )
        assert isinstance(frame, Frame) and isinstance(expected, Frame)
        assert frame.t_s == expected.t_s and np.array_equal(frame.positions, expected.positions)
        for _ in range(int(rng.integers(0, 3))):
            cut = int(rng.integers(1, len(data) // 4)) * 4 + int(rng.integers(1, 4))  # mid-element
            for garbage in (
                rng.bytes(int(rng.integers(0, 300))),
                data[:cut],
                b"/VMC" + data[8:cut],
            ):
                events = decoder.decode(garbage, 0.0, SENDER)
                assert all(isinstance(e, Invalid) for e in events), events
                n_garbage += 1
    assert n_garbage > 300


@pytest.mark.parametrize("seed", range(3))
def test_frames_split_over_datagrams_interleaved_with_garbage_lose_nothing(seed: int) -> None:
    """Garbage between the datagrams of a frame (VirtualMotionCapture's layout) is counted and
    changes nothing: a datagram that cannot be read is dropped whole, before it is used."""
    rng = np.random.default_rng(seed)
    frames, bundles = _poses_and_bundles(30)
    datagrams = []
    for k, poses in enumerate(frames):
        bones = [_bone(name, pose) for name, pose in poses.items()]
        datagrams += [_bundle(bones[i : i + 13]) for i in range(0, 52, 13)]
        datagrams.append(_bundle([*bones[52:], _message(TIME_ADDRESS, 0.5 + k / 60)]))
    decoder, events, n_garbage = VmcDecoder(), [], 0
    for k, datagram in enumerate(datagrams):
        events += decoder.decode(datagram, float(k), SENDER)
        for _ in range(int(rng.integers(0, 3))):
            cut = int(rng.integers(1, len(datagram) // 4)) * 4 + int(rng.integers(1, 4))
            garbage = (rng.bytes(int(rng.integers(0, 200))), datagram[:cut])[int(rng.integers(2))]
            assert all(isinstance(e, Invalid) for e in decoder.decode(garbage, 0.0, SENDER))
            n_garbage += 1
    _same_frames([e for e in events if not isinstance(e, Invalid)],
                 _frames_of(VmcDecoder(), bundles))  # fmt: skip
    assert n_garbage > 30


# Real UDP: python-osc's client sends bundles at the rates real senders use.
@pytest.mark.parametrize("rate_hz", [30, 60, 120])
def test_real_udp_at_a_senders_rate(rate_hz: int) -> None:
    n_frames = rate_hz // 2  # half a second of frames, paced
    bundles = [_full_bundle(1_700_000_000 + k / rate_hz)[0] for k in range(n_frames)]

    async def run() -> list[Event]:
        source = open_source("osc://127.0.0.1:0?format=vmc")
        assert isinstance(source, OscUdpSource)
        await source.start()

        async def send() -> None:
            start = asyncio.get_running_loop().time()
            with UDPClient("127.0.0.1", source.port) as client:
                for k, data in enumerate(bundles):
                    now = asyncio.get_running_loop().time()
                    await asyncio.sleep(max(0.0, start + k / rate_hz - now))
                    client.send(PyOscBundle(data))

        return await receive_while(send(), source, at_least=n_frames)

    events = asyncio.run(asyncio.wait_for(run(), TIMEOUT_S))
    assert all(isinstance(e, Frame) for e in events) and len(events) == n_frames
    assert len({e.stream for e in events}) == 1 and events[0].stream.startswith("127.0.0.1:")
    times = np.array([e.t_s for e in events if isinstance(e, Frame)])
    np.testing.assert_allclose(
        times - 2_208_988_800 - 1_700_000_000, np.arange(n_frames) / rate_hz, atol=1e-6
    )


# vmcp (python-vmcp, AGPL-3.0-or-later, a test-only dependency): each send() is one bundle.
def _vmcp_messages(poses: dict[str, np.ndarray], t_s: float) -> list[VmcpMessage]:
    root = root_transform(CoordinateVector(0.0, 0.0, 0.0), Quaternion.identity())
    messages = [VmcpMessage(*root)]
    for name, pose in poses.items():
        position, turn = CoordinateVector(*map(float, pose[:3])), Quaternion(*map(float, pose[3:]))
        messages.append(VmcpMessage(*bone_transform(VmcpBone(name), position, turn)))
    return [*messages, VmcpMessage(*vmc_time(t_s))]


def _vmcp_sends(messages: list[VmcpMessage], mode: str) -> list[list[VmcpMessage]]:
    """The send() calls of one frame: one per message, the bones over bundles of 13 (the root
    and T alone), or all in one."""
    if mode == "per message":
        return [[m] for m in messages]
    if mode == "split":
        bones = messages[1:-1]
        return [messages[:1], *(bones[i : i + 13] for i in range(0, len(bones), 13)),
                messages[-1:]]  # fmt: skip
    return [messages]


@pytest.fixture(scope="module")
def vmcp_osc() -> Iterator[VmcpOsc]:
    """vmcp's OSC system, once: its backend (osc4py3) keeps global state that cannot start
    twice in a process."""
    with VmcpOsc(vmcp_eventloop).open() as osc:
        yield osc
    # osc4py3 drops its sockets unclosed as it terminates: collect them here, quietly, and only
    # them (any other unraisable exception goes on to pytest)
    previous = sys.unraisablehook

    def quiet(unraisable: sys.UnraisableHookArgs) -> None:
        value = unraisable.exc_value
        if not (isinstance(value, ResourceWarning) and "unclosed <socket" in str(value)):
            previous(unraisable)

    sys.unraisablehook = quiet
    try:
        gc.collect()
    finally:
        sys.unraisablehook = previous


def _vmcp_over_udp(
    osc: VmcpOsc, sends: list[list[list[VmcpMessage]]], n_events: int
) -> list[Event]:
    """Each frame's send() calls through vmcp to a real UDP source, 60 frames a second."""

    async def run() -> list[Event]:
        source = open_source("osc://127.0.0.1:0?format=vmc")
        assert isinstance(source, OscUdpSource)
        await source.start()
        sender = osc.create_sender("127.0.0.1", source.port, f"to {source.port}").open()

        async def send() -> None:
            for frame in sends:
                for packet in frame:
                    sender.send(tuple(packet))
                    osc.run()  # this backend sends one datagram per run
                await asyncio.sleep(1 / 60)

        events = await receive_while(send(), source, at_least=n_events)
        leaked = osc.backend.get_channel(sender.name).udpsock
        sender.close()
        leaked.close()  # osc4py3's channel forgets its socket without closing it
        return events

    return asyncio.run(asyncio.wait_for(run(), TIMEOUT_S))


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["per message", "split", "one bundle"])
def test_vmcp_in_each_sending_mode_gives_the_bundled_frames(vmcp_osc: VmcpOsc, mode: str) -> None:
    frames, bundles = _poses_and_bundles(12)
    sends = [_vmcp_sends(_vmcp_messages(poses, 0.5 + k / 60), mode)
             for k, poses in enumerate(frames)]  # fmt: skip
    if mode == "per message":
        assert len(sends[0]) == 2 + len(BONES)
    events = _vmcp_over_udp(vmcp_osc, sends, len(frames))
    expected = _frames_of(VmcDecoder(), bundles, "127.0.0.1:1")
    _same_frames(events, expected)
    assert all(e.stream.startswith("127.0.0.1:") for e in events)


@pytest.mark.slow
def test_vmcp_sending_epoch_seconds_is_said_once_and_timed_by_arrival(vmcp_osc: VmcpOsc) -> None:
    """vmcp's own example sends ``time(Timestamp())``: epoch seconds, which float32 rounds to
    128 s steps."""
    frames, _ = _poses_and_bundles(8)
    sends = [_vmcp_sends(_vmcp_messages(poses, VmcpTimestamp()), "one bundle") for poses in frames]
    events = _vmcp_over_udp(vmcp_osc, sends, len(frames) + 2)
    assert [e.reason for e in events if isinstance(e, Invalid)] == ["frozen time"]
    assert sum(isinstance(e, Reset) for e in events) == 1
    times = [e.t_s for e in events if isinstance(e, Frame)]
    assert len(times) == len(frames) and times[0] == times[1] > 1e9  # before it was seen
    assert all(t < 1e9 for t in times[2:]) and np.all(np.diff(times[2:]) > 0)  # arrival times


# Shared clips, converted to Unity's frame and local quaternions here, through the engine.
def vmc_frames(clip: ClipFrames) -> tuple[list[str], np.ndarray, np.ndarray]:
    """The clip's role joints (and the joints of its spine just above the hips and just below
    the neck, as Spine and Chest) as HumanBodyBones bones: names, local positions
    (n_frames, n_bones, 3) and local quaternions (n_frames, n_bones, 4) in Unity's frame."""
    from mocap_stream.method.bvh import read_bvh

    bvh = read_bvh(clip.bvh_path)
    joint_of = dict(zip(ROLE_BONES, clip.joint_names, strict=True))
    index = {name: i for i, name in enumerate(bvh.joint_names)}
    spine, j = [], int(bvh.parents[index[joint_of["Neck"]]])
    while j >= 0 and bvh.joint_names[j] != joint_of["Hips"]:
        spine.append(bvh.joint_names[j])
        j = int(bvh.parents[j])
    if spine:
        joint_of["Spine"] = spine[-1]
    if len(spine) > 1:
        joint_of["Chest"] = spine[0]
    # one bone per joint: a joint standing in for two roles (a hand for the fingers) is sent once
    bones = [b for b in joint_of if b not in ROLE_BONES or list(joint_of.values()).index(
        joint_of[b]) == list(joint_of).index(b)]  # fmt: skip
    positions, rotations = global_poses(clip, [joint_of[b] for b in bones])
    mirror = np.diag([-1.0, 1.0, 1.0])  # right-handed BVH -> left-handed Unity: x flips
    positions, rotations = positions @ mirror, mirror @ rotations @ mirror
    n_frames = positions.shape[0]
    local_positions = np.empty_like(positions)
    local_quaternions = np.empty((n_frames, len(bones), 4))
    for k, bone in enumerate(bones):
        parent = PARENT[bone]
        while parent is not None and parent not in bones:
            parent = PARENT[parent]
        turn = Rotation.from_matrix(rotations[:, k])
        if parent is None:
            local_positions[:, k], local_quaternions[:, k] = positions[:, k], turn.as_quat()
            continue
        p = bones.index(parent)
        parent_turn = Rotation.from_matrix(rotations[:, p])
        local_positions[:, k] = parent_turn.inv().apply(positions[:, k] - positions[:, p])
        local_quaternions[:, k] = (parent_turn.inv() * turn).as_quat()
    return bones, local_positions, local_quaternions


# Real senders stamp bundles with NTP time (seconds since 1900, about 3.9e9 now).
NTP_NOW_S = 3_900_000_000.0
# Tolerance in q, derived: float64 seconds near 3.9e9 resolve 2^-22 s = 2.4e-7 s, so each frame's
# time, and so each grid sample's interpolation weight, is off by up to 2.4e-7 s / dt (3e-5 of a
# frame step at 120 Hz); speeds then change by up to about 2 x 2.4e-7 s x 120 Hz = 6e-5 of their
# size, and q, the log of a power (quadratic in speed), by twice that: 1.2e-4. float32 positions
# and quaternions add 6e-8 relative per value, about 1e-7 of the body height after nine chained
# bones, which moves q by about 1e-6. Measured: at most 1.4e-5.
Q_TOLERANCE = 1.2e-4
VMC_CLIPS = [
    "modern_dance/cmu_05_06.bvh",
    "basketball/cmu_06_02.bvh",
    "bow/bandai1_bow_happy_001.bvh",
]


@pytest.mark.parametrize("clip_name", VMC_CLIPS)
def test_shared_clips_sent_as_vmc_give_the_files_points(clip_name: str) -> None:
    clip = clip_frames(require_shared() / clip_name)
    bones, local_positions, local_quaternions = vmc_frames(clip)
    assert set(ROLE_BONES) - set(bones) <= {"LeftIndexProximal", "RightIndexProximal",
                                            "LeftToes", "RightToes"}  # fmt: skip
    source = open_source("osc://127.0.0.1:0?format=vmc")
    assert isinstance(source, OscUdpSource)

    async def feed() -> None:
        with UDPClient("127.0.0.1", source.port) as client:
            for k, t_s in enumerate(clip.times_s):
                data = encode_bones(
                    bones, local_positions[k], local_quaternions[k],
                    time_tag=ntp_time_tag(NTP_NOW_S + t_s),
                )  # fmt: skip
                client.send(PyOscBundle(data))
                await asyncio.sleep(0)  # one datagram per turn of the loop: the reader keeps up

    sink, engine = asyncio.run(
        engine_run(
            source, feed, lambda e: total_frames(e) == clip.times_s.size,
            started=lambda: bound(source),
        )
    )  # fmt: skip
    ((stream, counts),) = engine.summary().items()  # the sender's address
    assert stream.startswith("127.0.0.1:") and counts["invalid"] == {}
    assert_points_close(
        sink.results(stream), file_points(clip), atol_q=Q_TOLERANCE, t_offset_s=NTP_NOW_S
    )


def test_vmc_clips_exist() -> None:
    if SHARED_MOCAP.is_dir():
        assert all((SHARED_MOCAP / name).is_file() for name in VMC_CLIPS)
