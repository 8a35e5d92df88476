"""Xsens MVN: the decoder on datagrams built from the specification by a test-only sender (types
02, 01, 03, 12; split samples; fingers and props), every reason and lying header, fuzzing, and
shared clips sent by ``mocap-stream send --format mvn`` over real UDP through the engine."""

from __future__ import annotations

import asyncio
import struct
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mocap_stream.adapters import open_source
from mocap_stream.adapters.files.bvh import BvhReplay
from mocap_stream.adapters.osc.udp import OscUdpSource
from mocap_stream.adapters.send import send_bvh
from mocap_stream.adapters.suits.mvn import MAX_PARTS, MAX_SAMPLE_BYTES, MAX_STREAMS, MvnDecoder
from mocap_stream.live.frames import Event, Frame, Invalid, Reset
from mocap_stream.method.skeleton import ROLES
from mocap_stream.method.windows import stream_window_points
from scipy.spatial.transform import Rotation

from conftest import TIMEOUT_S, require_shared
from live_helpers import (
    CONFIG,
    assert_points_close,
    bound,
    clip_frames,
    engine_run,
    float32_pose_tolerance,
    receive_while,
    total_frames,
)
from suit_senders import MVN_ROLES, MVN_SEGMENTS, mvn_datagrams, mvn_meta, mvn_pose_items
from synthetic import bvh_text, with_reference_pose

SENDER = "10.0.0.5:49000"
RNG = np.random.default_rng(11)
Z_UP = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])  # MVN (x, y, z) -> (y, z, x)
ROLE_IDS = [MVN_SEGMENTS.index(name) + 1 for name in MVN_ROLES]
REASONS = {"unparseable", "payload size", "header", "message type", "pose type", "split",
           "incomplete sample", "segment count", "skeleton", "meta", "streams", "non-finite",
           "quaternion"}  # fmt: skip


def _f32(values: np.ndarray) -> np.ndarray:
    return values.astype(np.float32).astype(np.float64)


def _body() -> tuple[np.ndarray, np.ndarray]:
    """23 segments: positions (23, 3) metres z up, quaternions (23, 4) w x y z; float32-exact."""
    positions = _f32(RNG.normal(scale=0.5, size=(23, 3)) + [0.0, 0.0, 1.0])
    quaternions = _f32(Rotation.random(23, rng=RNG).as_quat()[:, [3, 0, 1, 2]])
    return positions, quaternions


def _frames(events: list[Event]) -> list[Frame]:
    return [e for e in events if isinstance(e, Frame)]


def _decode_all(decoder: MvnDecoder, datagrams: list[bytes]) -> list[Event]:
    return [event for datagram in datagrams for event in decoder.decode(datagram, 0.0, SENDER)]


def test_a_quaternion_sample_gives_the_role_segments_y_up_and_the_pelvis_rotation() -> None:
    positions, quaternions = _body()
    datagrams = mvn_datagrams("02", mvn_pose_items(positions, quaternions), sample=41,
                              time_ms=123_456)  # fmt: skip
    (frame,) = MvnDecoder().decode(datagrams[0], 2.0, SENDER)
    assert isinstance(frame, Frame)
    assert (frame.stream, frame.t_s, frame.arrival_s, frame.counter) == (
        f"{SENDER} character 0", 123.456, 2.0, 41,
    )  # fmt: skip
    np.testing.assert_array_equal(frame.positions, positions[np.array(ROLE_IDS) - 1] @ Z_UP.T)
    w, x, y, z = quaternions[0]
    pelvis = Z_UP @ Rotation.from_quat([x, y, z, w]).as_matrix() @ Z_UP.T
    assert frame.pelvis_rotation is not None
    np.testing.assert_allclose(frame.pelvis_rotation, pelvis, atol=1e-12)


def test_meta_names_a_character_before_its_first_pose_only() -> None:
    decoder = MvnDecoder()
    positions, quaternions = _body()
    items = mvn_pose_items(positions, quaternions)
    assert decoder.decode(mvn_meta(2, "xmid:0A1B\ncolor:FF0000\nname:Ana\n"), 0.0, SENDER) == []
    events = _decode_all(decoder, mvn_datagrams("02", items, character=2)
                         + [mvn_meta(2, "name:Other\n")]
                         + mvn_datagrams("02", items, character=2, sample=1))  # fmt: skip
    assert [f.stream for f in _frames(events)] == [f"{SENDER} Ana"] * 2
    skeleton = decoder.skeleton(f"{SENDER} Ana")
    assert skeleton is not None and skeleton.joint_names[0] == "Pelvis"


def test_with_finger_tracking_the_finger_is_the_index_proximal_phalanx() -> None:
    positions, quaternions = _body()
    items = mvn_pose_items(positions, quaternions)
    props = [(24 + k, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0) for k in range(2)]
    fingers = [(26 + k, *map(float, RNG.normal(size=3)), 1.0, 0.0, 0.0, 0.0) for k in range(40)]
    decoder = MvnDecoder()
    plain = _frames(decoder.decode(mvn_datagrams("02", items)[0], 0.0, SENDER))[0]
    events = decoder.decode(
        mvn_datagrams("02", items + props + fingers, props=2, fingers=40, sample=1)[0], 0.0, SENDER
    )
    assert isinstance(events[0], Reset) and events[0].reason == "segments changed"
    frame = _frames(events)[0]
    left, right = fingers[5], fingers[25]  # carpus + 5 of each hand: SecondPP
    finger_l, finger_r = ROLES.index("finger_l"), ROLES.index("finger_r")
    np.testing.assert_allclose(frame.positions[finger_l], Z_UP @ np.float32(left[1:4]))
    np.testing.assert_allclose(frame.positions[finger_r], Z_UP @ np.float32(right[1:4]))
    np.testing.assert_array_equal(
        plain.positions[finger_l], plain.positions[ROLES.index("wrist_l")]
    )
    others = [k for k in range(len(ROLES)) if k not in (finger_l, finger_r)]
    np.testing.assert_array_equal(frame.positions[others], plain.positions[others])


def test_euler_and_point_samples_give_centimetres_as_metres_and_no_pelvis_rotation() -> None:
    positions_cm = _f32(RNG.normal(scale=50.0, size=(23, 3)))
    euler = [(k + 1, *positions_cm[k], 10.0, 20.0, 30.0) for k in range(23)]
    (frame,) = MvnDecoder().decode(mvn_datagrams("01", euler)[0], 0.0, SENDER)
    assert isinstance(frame, Frame) and frame.pelvis_rotation is None
    np.testing.assert_allclose(frame.positions, positions_cm[np.array(ROLE_IDS) - 1] / 100)
    # type 03: markers 256 x segment + local id; each role takes its segment's lowest local id
    points = [(256 * (k + 1) + local, *(positions_cm[k] + local)) for k in range(23)
              for local in (7, 3, 12)]  # fmt: skip
    RNG.shuffle(points)
    (frame,) = MvnDecoder().decode(mvn_datagrams("03", points)[0], 0.0, SENDER)
    assert isinstance(frame, Frame) and frame.pelvis_rotation is None
    np.testing.assert_allclose(frame.positions, (positions_cm[np.array(ROLE_IDS) - 1] + 3) / 100)


def test_point_samples_with_finger_tracking_take_the_index_proximal_phalanx_points() -> None:
    """Type 03 of a sample with finger segments: the finger roles are the SecondPP's points (one
    prop shifts the finger segment ids by one), the hands stay the hands."""
    positions_cm = _f32(RNG.normal(scale=50.0, size=(23 + 1 + 40, 3)))
    points = [(256 * (k + 1) + 2, *positions_cm[k]) for k in range(len(positions_cm))]
    (frame,) = MvnDecoder().decode(mvn_datagrams("03", points, props=1, fingers=40)[0], 0.0, SENDER)
    assert isinstance(frame, Frame) and frame.pelvis_rotation is None
    finger_l, finger_r = ROLES.index("finger_l"), ROLES.index("finger_r")
    left, right = 24 + 1 + 5, 44 + 1 + 5  # carpus + 5 after the prop: segment ids
    np.testing.assert_allclose(frame.positions[finger_l], positions_cm[left - 1] / 100)
    np.testing.assert_allclose(frame.positions[finger_r], positions_cm[right - 1] / 100)
    wrist_l = ROLES.index("wrist_l")
    np.testing.assert_allclose(frame.positions[wrist_l], positions_cm[ROLE_IDS[wrist_l] - 1] / 100)


def test_split_samples_are_joined_in_any_order_and_an_incomplete_one_is_counted() -> None:
    positions, quaternions = _body()
    items = mvn_pose_items(positions, quaternions)
    decoder = MvnDecoder()
    whole = _frames(decoder.decode(mvn_datagrams("02", items)[0], 0.0, SENDER))[0]
    parts = mvn_datagrams("02", items, sample=1, per_datagram=8)
    assert [p[10] for p in parts] == [0x00, 0x01, 0x82]
    events = _decode_all(decoder, [parts[2], parts[0], parts[1]])
    assert len(events) == 1 and isinstance(events[0], Frame) and events[0].counter == 1
    np.testing.assert_array_equal(events[0].positions, whole.positions)
    lost = mvn_datagrams("02", items, sample=2, per_datagram=8)
    events = _decode_all(decoder, [lost[0], lost[2], *mvn_datagrams("02", items, sample=3)])
    assert isinstance(events[0], Invalid) and events[0].reason == "incomplete sample"
    assert isinstance(events[1], Frame) and events[1].counter == 3


def _lying(offset: int, value: bytes, datagram: bytes | None = None) -> bytes:
    data = bytearray(datagram or _VALID)
    data[offset : offset + len(value)] = value
    return bytes(data)


_POSE = _body()
_VALID = mvn_datagrams("02", mvn_pose_items(*_POSE))[0]
_ITEMS = mvn_pose_items(*_POSE)


@pytest.mark.parametrize(
    ("data", "reason", "detail"),
    [
        (b"MXTP02" + bytes(10), "unparseable", "no MXTP header"),
        (b"MVTP02" + _VALID[6:], "unparseable", "no MXTP header"),
        (_VALID[:-4], "payload size", "payload size 736 but 732 bytes came"),
        (_VALID + b"\x00", "payload size", "but 737 bytes came"),
        (_lying(11, b"\x16"), "payload size", "22 items of 32 bytes but a payload of 736"),
        (_lying(18, b"\x05"), "header", "5 props, 0 finger segments"),
        (_lying(19, b"\x07"), "header", "0 props, 7 finger segments"),
        (b"MXTP05" + _VALID[6:], "message type", "MXTP05 sample 0: message type not read"),
        (b"MXTP99" + _VALID[6:], "message type", "not read (send 02"),
        (_lying(10, bytes([MAX_PARTS])), "split", f"more than {MAX_PARTS} parts"),
        (mvn_datagrams("02", _ITEMS + [(k, *[0.0] * 3, 1.0, 0, 0, 0) for k in range(24, 31)])[0],
         "segment count", "30 items; the header counts 23 segments, 0 props"),
        (mvn_datagrams("02", _ITEMS[:22] + [_ITEMS[0]])[0], "segment count", "comes twice"),
        (mvn_datagrams("02", _ITEMS[:21] + _ITEMS[22:])[0], "skeleton", "no LeftFoot segment"),
        (mvn_datagrams("02", [(1, float("nan"), 0, 0, 1, 0, 0, 0), *_ITEMS[1:]])[0],
         "non-finite", "a NaN or infinite position"),
        (mvn_datagrams("02", [(1, 0, 0, 0, 2, 0, 0, 0), *_ITEMS[1:]])[0], "quaternion",
         "Pelvis quaternion of norm 2"),
        (_lying(24, struct.pack(">i", 99), mvn_meta(0, "name:x\n")), "meta",
         "a string of 99 bytes in a payload of 11"),
        (_lying(28, b"\xff", mvn_meta(0, "name:x\n")), "meta", "can't decode byte 0xff"),
    ],
)  # fmt: skip
def test_what_cannot_be_read_is_counted(data: bytes, reason: str, detail: str) -> None:
    events = MvnDecoder().decode(data, 0.0, SENDER)
    assert len(events) == 1 and isinstance(events[0], Invalid), events
    assert events[0].reason == reason and detail in events[0].detail, events[0]


def test_a_second_pose_type_and_oversized_samples_are_counted() -> None:
    decoder = MvnDecoder()
    assert isinstance(decoder.decode(_VALID, 0.0, SENDER)[0], Frame)
    euler = mvn_datagrams("01", [(k + 1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0) for k in range(23)])
    (invalid,) = decoder.decode(euler[0], 0.0, SENDER)
    assert isinstance(invalid, Invalid) and invalid.reason == "pose type"
    big = [(k % 23 + 1, *[0.0] * 3, 1.0, 0.0, 0.0, 0.0) for k in range(255)]  # 8160 bytes a part
    parts = mvn_datagrams("02", big * 3, sample=5)  # the third part passes the limit
    assert 2 * 8160 <= MAX_SAMPLE_BYTES < 3 * 8160
    events = _decode_all(decoder, parts)
    assert [e.reason for e in events if isinstance(e, Invalid)] == ["split"]


def test_ignored_types_give_nothing_and_characters_beyond_the_limit_are_counted() -> None:
    decoder = MvnDecoder()
    time_code = b"MXTP25" + _VALID[6:22] + struct.pack(">H", 16) + struct.pack(">i", 12)
    assert decoder.decode(time_code + b"12:00:01.250", 0.0, SENDER) == []
    events = [
        e for c in range(MAX_STREAMS + 2)
        for e in decoder.decode(mvn_datagrams("02", _ITEMS, character=c)[0], 0.0, SENDER)
    ]  # fmt: skip
    assert len(_frames(events)) == MAX_STREAMS
    assert [e.reason for e in events if isinstance(e, Invalid)] == ["streams"] * 2


@settings(max_examples=400, deadline=None)
@given(st.binary(max_size=300))
def test_any_bytes_decode_to_counted_events_never_an_exception(data: bytes) -> None:
    for datagram in (data, b"MXTP02" + data, b"MXTP12" + data, _VALID[:22] + data):
        for event in MvnDecoder().decode(datagram, 0.0, SENDER):
            assert isinstance(event, Frame) or event.reason in REASONS, event


@settings(max_examples=300, deadline=None)
@given(st.lists(st.tuples(st.integers(0, len(_VALID) - 1), st.integers(0, 255)), max_size=6))
def test_damaged_headers_and_items_never_raise(flips: list[tuple[int, int]]) -> None:
    data = bytearray(_VALID)
    for at, value in flips:
        data[at] = value
    for event in MvnDecoder().decode(bytes(data), 0.0, SENDER):
        assert isinstance(event, Frame | Reset) or event.reason in REASONS, event
        if isinstance(event, Frame):
            assert event.positions.shape == (len(ROLES), 3) and np.isfinite(event.positions).all()


def test_a_stream_interleaved_with_garbage_loses_no_frame() -> None:
    decoder = MvnDecoder()
    n_frames = 0
    for k in range(200):
        parts = mvn_datagrams(
            "02", _ITEMS, sample=k, time_ms=k * 8, per_datagram=12 if k % 2 else 255
        )
        for part in parts:
            n_frames += len(_frames(decoder.decode(part, 0.0, SENDER)))
            cut = int(RNG.integers(0, len(part)))
            for garbage in (RNG.bytes(int(RNG.integers(0, 300))), part[:cut], b"MXTP03" + part[6:]):
                assert all(isinstance(e, Invalid) for e in decoder.decode(garbage, 0.0, SENDER))
    assert n_frames == 200


# Shared clips: `send --format mvn` over real UDP into the engine gives the file's points.
MVN_CLIPS = [
    "modern_dance/cmu_05_06.bvh",
    "basketball/cmu_06_02.bvh",
    "bow/bandai1_bow_happy_001.bvh",
]


@pytest.mark.slow
@pytest.mark.parametrize("clip_name", MVN_CLIPS)
def test_shared_clips_sent_as_mvn_give_the_files_points(clip_name: str) -> None:
    path = require_shared() / clip_name
    clip = clip_frames(path)
    source = open_source("mvn://127.0.0.1:0")
    assert isinstance(source, OscUdpSource)

    async def feed() -> None:
        summary = await send_bvh(path, f"mvn://127.0.0.1:{source.port}", format="mvn", speed=20.0)
        assert summary.n_frames == clip.times_s.size and summary.n_skeletons >= 1

    sink, engine = asyncio.run(
        engine_run(
            source, feed, lambda e: total_frames(e) == clip.times_s.size,
            started=lambda: bound(source),
        )
    )  # fmt: skip
    ((stream, counts),) = engine.summary().items()
    assert stream.endswith(f" {path.stem}") and counts["invalid"] == {}
    times_s = np.round(clip.times_s * 1000) / 1000  # the time code's milliseconds
    expected = stream_window_points(times_s, clip.positions, CONFIG,
                                    pelvis_rotation=clip.pelvis_rotation)  # fmt: skip
    # float32 positions and quaternion components, rounded once (1 step each); the time code's
    # whole milliseconds are the wire's own precision, so the expected points are at those times
    tolerance = float32_pose_tolerance(clip, 1, 1)
    assert_points_close(sink.results(stream), expected, atol_q=tolerance)


def test_send_gives_the_replays_frames_within_float32(tmp_path: Path) -> None:
    path = tmp_path / "solo.bvh"
    path.write_text(with_reference_pose(bvh_text(n_frames=120, frame_time_s=1 / 60)))

    async def run() -> tuple[list[Event], list[Frame]]:
        replay = BvhReplay(path, speed="max")
        await replay.start()
        expected = [e async for e in replay.events() if isinstance(e, Frame)]
        source = open_source("mvn://127.0.0.1:0")
        assert isinstance(source, OscUdpSource)
        await source.start()
        to = f"mvn://127.0.0.1:{source.port}"
        sending = asyncio.ensure_future(send_bvh(path, to, format="mvn", speed=40.0, stream="Solo"))
        events = await receive_while(sending, source, at_least=len(expected))
        summary = sending.result()
        assert summary.n_frames == len(expected) and summary.n_skeletons >= 1
        return events, expected

    events, expected = asyncio.run(asyncio.wait_for(run(), TIMEOUT_S))
    assert all(isinstance(e, Frame) for e in events) and len(events) == len(expected)
    assert {e.stream for e in events} == {events[0].stream} and events[0].stream.endswith(" Solo")
    scale = float(np.abs(expected[0].positions).max())
    for got, want in zip(_frames(events), expected, strict=True):
        assert got.t_s == round(want.t_s * 1000) / 1000 and got.counter == want.counter
        np.testing.assert_allclose(got.positions, want.positions, rtol=0, atol=2.0**-24 * scale)
        assert got.pelvis_rotation is not None and want.pelvis_rotation is not None
        np.testing.assert_allclose(got.pelvis_rotation, want.pelvis_rotation, atol=4 * 2.0**-24)
