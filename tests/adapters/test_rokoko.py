"""Rokoko Studio Live: the decoder on datagrams built from Rokoko's schema by a test-only sender
(JSON v3 plain and LZ4, v2), every reason and hostile input, fuzzing, and shared clips sent by
``mocap-stream send --format rokoko`` over real UDP through the engine."""

from __future__ import annotations

import asyncio
import json
import math
import re
import tracemalloc
from pathlib import Path
from typing import Any

import lz4.frame
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mocap_stream.adapters import open_source
from mocap_stream.adapters.files.bvh import BvhReplay
from mocap_stream.adapters.osc.udp import OscUdpSource
from mocap_stream.adapters.send import send_bvh
from mocap_stream.adapters.suits.rokoko import (
    MAX_DATAGRAM_BYTES,
    MAX_DEPTH,
    MAX_JSON_BYTES,
    MAX_STREAMS,
    RokokoDecoder,
)
from mocap_stream.errors import SourceError
from mocap_stream.live.frames import Event, Frame, Invalid, Reset
from mocap_stream.method.skeleton import ROLES
from scipy.spatial.transform import Rotation

from conftest import TIMEOUT_S, require_shared
from live_helpers import (
    assert_points_close,
    bound,
    clip_frames,
    engine_run,
    file_points,
    float32_pose_tolerance,
    receive_while,
    total_frames,
)
from suit_senders import (
    ROKOKO_BODY,
    ROKOKO_FINGERS,
    ROKOKO_ROLES,
    rokoko_actor,
    rokoko_v2,
    rokoko_v3,
)
from synthetic import bvh_text, with_reference_pose

SENDER = "192.168.1.20:50123"
RNG = np.random.default_rng(7)
MIRROR = np.diag([-1.0, 1.0, 1.0])  # Unity's left-handed x against the right-handed frame
REASONS = {"oversize", "lz4", "unparseable", "nesting", "fields", "skeleton", "streams",
           "non-finite", "quaternion", "face", "prop"}  # fmt: skip


def _pose() -> tuple[dict[str, list[float]], dict[str, list[float]]]:
    """Every v3 joint at a random place (metres), turned at random (unit quaternions x y z w)."""
    joints = ROKOKO_BODY + ROKOKO_FINGERS
    positions = {j: RNG.normal(scale=0.5, size=3).tolist() for j in joints}
    turns = Rotation.random(len(joints), rng=RNG).as_quat()
    return positions, {j: turns[k].tolist() for k, j in enumerate(joints)}


def _expected(positions: dict[str, list[float]], gloves: tuple[bool, bool]) -> np.ndarray:
    names = list(ROKOKO_ROLES)
    for role, hand, glove in ((9, "leftHand", gloves[0]), (10, "rightHand", gloves[1])):
        names[role] = names[role] if glove else hand
    return np.array([positions[n] for n in names]) @ MIRROR


def _frames(events: list[Event]) -> list[Frame]:
    return [e for e in events if isinstance(e, Frame)]


def _reasons(events: list[Event]) -> list[str]:
    return [e.reason for e in events if isinstance(e, Invalid)]


@pytest.mark.parametrize("lz4", [False, True])
def test_an_actor_gives_its_role_joints_mirrored_and_the_hip_rotation(lz4: bool) -> None:
    positions, rotations = _pose()
    data = rokoko_v3(12.25, [rokoko_actor("Dancer", positions, rotations)], lz4=lz4)
    assert data.startswith(b"\x04\x22\x4d\x18") == lz4
    (frame,) = RokokoDecoder().decode(data, 3.0, SENDER)
    assert isinstance(frame, Frame)
    assert (frame.stream, frame.t_s, frame.arrival_s, frame.counter) == (
        f"{SENDER} Dancer", 12.25, 3.0, None,
    )  # fmt: skip
    np.testing.assert_allclose(frame.positions, _expected(positions, (True, True)), atol=1e-15)
    hip = Rotation.from_quat(rotations["hip"]).as_matrix()
    assert frame.pelvis_rotation is not None
    np.testing.assert_allclose(frame.pelvis_rotation, MIRROR @ hip @ MIRROR, atol=1e-12)
    assert frame.positions.shape == (len(ROLES), 3)


def test_without_a_glove_the_finger_is_the_hand_and_a_glove_put_on_resets() -> None:
    positions, rotations = _pose()
    decoder = RokokoDecoder()
    gloves = (False, True)
    first = decoder.decode(rokoko_v3(0.0, [rokoko_actor("A", positions, rotations,
                                                        gloves=gloves)]), 0.0, SENDER)  # fmt: skip
    np.testing.assert_allclose(_frames(first)[0].positions, _expected(positions, gloves))
    skeleton = decoder.skeleton(f"{SENDER} A")
    assert skeleton is not None
    assert skeleton.joint_names[skeleton.role_joints[ROLES.index("finger_l")]] == "leftHand"
    events = decoder.decode(rokoko_v3(0.1, [rokoko_actor("A", positions, rotations)]), 0.1, SENDER)
    assert isinstance(events[0], Reset) and events[0].reason == "joints changed"
    np.testing.assert_allclose(_frames(events)[0].positions, _expected(positions, (True, True)))


def test_two_actors_are_two_streams_and_faces_and_props_are_counted() -> None:
    positions, rotations = _pose()
    actors = [rokoko_actor("A", positions, rotations, face=True),
              rokoko_actor("B", positions, rotations)]  # fmt: skip
    events = RokokoDecoder(source="rokoko://x").decode(rokoko_v3(1.0, actors, props=2), 0, SENDER)
    assert [f.stream for f in _frames(events)] == [f"{SENDER} A", f"{SENDER} B"]
    invalid = {e.reason: e for e in events if isinstance(e, Invalid)}
    assert set(invalid) == {"face", "prop"}
    assert invalid["face"].stream == f"{SENDER} A"
    assert invalid["prop"].stream == "rokoko://x" and "2 props ignored" in invalid["prop"].detail


def test_version_2_joints_sit_on_the_actor() -> None:
    positions, _ = _pose()
    (frame,) = RokokoDecoder().decode(rokoko_v2(5.5, "Old", positions), 0.0, SENDER)
    assert isinstance(frame, Frame) and frame.t_s == 5.5 and frame.stream == f"{SENDER} Old"
    np.testing.assert_allclose(frame.positions, _expected(positions, (False, False)))


def test_brackets_inside_strings_do_not_count_as_nesting() -> None:
    positions, rotations = _pose()
    name = '{["\\' * (4 * MAX_DEPTH) + '\\"[['  # escaped quotes and backslashes too
    events = RokokoDecoder().decode(rokoko_v3(0.0, [rokoko_actor(name, positions, rotations)]),
                                    0.0, SENDER)  # fmt: skip
    assert _frames(events)[0].stream == f"{SENDER} {name}"


def _valid(**changes: Any) -> dict[str, Any]:
    positions, rotations = _pose()
    actor = rokoko_actor("A", positions, rotations)
    for joint, value in changes.items():
        actor["body"][joint] = value
    return {"version": 3, "scene": {"timestamp": 1.0, "actors": [actor]}}


def _text(document: Any) -> bytes:
    return json.dumps(document).encode()


def _nested(depth: int) -> bytes:
    """A document whose ``scene.x`` is ``depth`` nested lists (4 + depth deep in all)."""
    return b'{"scene": {"timestamp": 0, "actors": [], "x": ' + b"[" * depth + b"]" * depth + b"}}"


_VALID = _text(_valid())
_BOMB = lz4.frame.compress(b'{"a":"' + b"x" * (2 * MAX_JSON_BYTES) + b'"}')


@pytest.mark.parametrize(
    ("data", "reason", "detail"),
    [
        (b"{" + b" " * MAX_DATAGRAM_BYTES, "oversize", "bytes > 65507"),
        (_BOMB, "oversize", f"inflates past {MAX_JSON_BYTES} bytes"),
        (lz4.frame.compress(_VALID)[:-6], "lz4", "ends before its end mark"),
        (lz4.frame.compress(_VALID) + b"xy", "lz4", "2 bytes after the LZ4 frame's end mark"),
        (b"\x04\x22\x4d\x18" + b"\xff" * 20, "lz4", "LZ4 frame of 24 bytes"),
        (b"\x00\x01garbage", "unparseable", "neither an LZ4 frame nor a JSON object"),
        (b'{"scene": {', "unparseable", "JSON of 11 bytes"),
        (b"{" + b'"\xff"' + b":1}", "unparseable", "JSON of"),
        (_nested(MAX_DEPTH - 1), "nesting", f"nested {MAX_DEPTH + 1} deep; at most {MAX_DEPTH}"),
        (_nested(5000), "unparseable", "JSON of"),  # past the parser's recursion limit
        (b"{}", "fields", "no scene object (v3) and no actors list (v2)"),
        (b'{"scene": {"actors": {}}}', "fields", "actors is a dict, not a list"),
        (b'{"scene": {"timestamp": "now", "actors": []}}', "fields", "expected a number"),
        (b'{"scene": {"timestamp": NaN, "actors": []}}', "non-finite", "scene.timestamp is nan"),
        (b'{"scene": {"timestamp": 1, "actors": [{"body": {}}]}}', "fields", "no name string"),
        (_text(_valid(leftToe=None)), "skeleton", "'A': no leftToe joint"),
        (_text(_valid(head={"position": [0, 1, 2]})), "fields", "head.position is not an object"),
        (_text(_valid(neck={"position": {"x": 1, "y": "2", "z": 3}})), "fields",
         "neck.position.y is '2'; expected a number"),
        (_text(_valid(neck={"position": {"x": 1, "y": math.inf, "z": 3}})), "non-finite",
         "neck.position.y is inf"),
        (_text(_valid(hip={"position": {"x": 0, "y": 1, "z": 0},
                           "rotation": {"x": 0, "y": 0, "z": 0, "w": 2}})), "quaternion",
         "hip rotation of norm 2"),
    ],
)  # fmt: skip
def test_what_cannot_be_read_is_counted(data: bytes, reason: str, detail: str) -> None:
    events = RokokoDecoder().decode(data, 0.0, SENDER)
    assert len(events) == 1 and isinstance(events[0], Invalid), events
    assert events[0].reason == reason and detail in events[0].detail, events[0]


def test_actors_beyond_the_limit_are_counted_not_kept() -> None:
    positions, rotations = _pose()
    positions = {joint: positions[joint] for joint in ROKOKO_ROLES}  # one datagram holds them
    actors = [rokoko_actor(f"a{k}", positions, rotations) for k in range(MAX_STREAMS + 3)]
    events = RokokoDecoder().decode(rokoko_v3(0.0, actors, lz4=True), 0.0, SENDER)
    assert len(_frames(events)) == MAX_STREAMS and _reasons(events) == ["streams"] * 3


# Fuzzing: any bytes give events, never an exception; garbage never costs a good frame.
@settings(max_examples=400, deadline=None)
@given(st.binary(max_size=400))
def test_any_bytes_decode_to_counted_events_never_an_exception(data: bytes) -> None:
    for datagram in (data, b"{" + data, lz4.frame.compress(data), b"\x04\x22\x4d\x18" + data):
        for event in RokokoDecoder().decode(datagram, 0.0, SENDER):
            assert isinstance(event, Invalid) and event.reason in REASONS, event


_JSON = st.recursive(
    st.none() | st.booleans() | st.floats() | st.integers() | st.text(max_size=5),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=5), inner,
                                                                max_size=4),
    max_leaves=30,
)  # fmt: skip


@pytest.mark.slow
@settings(max_examples=300, deadline=None)
@given(st.sampled_from(["scene", "actors", "body", "leftHand", "position", "timestamp"]), _JSON)
def test_any_json_in_any_field_gives_counted_events(field: str, value: Any) -> None:
    document = _valid()
    scene, actor = document["scene"], document["scene"]["actors"][0]
    where = {"scene": document, "actors": scene, "timestamp": scene, "body": actor,
             "leftHand": actor["body"], "position": actor["body"]["neck"]}  # fmt: skip
    where[field][field] = value
    for event in RokokoDecoder().decode(_text(document), 0.0, SENDER):
        assert isinstance(event, Frame) or event.reason in REASONS, event


@pytest.mark.slow
def test_a_stream_interleaved_with_garbage_loses_no_frame() -> None:
    decoder = RokokoDecoder()
    positions, rotations = _pose()
    n_frames = 0
    for k in range(200):
        data = rokoko_v3(k / 60, [rokoko_actor("A", positions, rotations)], lz4=bool(k % 2))
        frames = _frames(decoder.decode(data, 0.0, SENDER))
        n_frames += len(frames)
        assert frames[0].t_s == k / 60
        cut = int(RNG.integers(1, len(data)))
        for garbage in (RNG.bytes(int(RNG.integers(0, 300))), data[:cut], data + b"}"):
            assert all(isinstance(e, Invalid) for e in decoder.decode(garbage, 0.0, SENDER))
    assert n_frames == 200


# Shared clips: `send --format rokoko` over real UDP into the engine gives the file's points.
ROKOKO_CLIPS = [
    "modern_dance/cmu_05_06.bvh",
    "basketball/cmu_06_02.bvh",
    "bow/bandai1_bow_happy_001.bvh",
]


@pytest.mark.slow
@pytest.mark.parametrize("lz4", [False, True])
@pytest.mark.parametrize("clip_name", ROKOKO_CLIPS)
def test_shared_clips_sent_as_rokoko_give_the_files_points(clip_name: str, lz4: bool) -> None:
    path = require_shared() / clip_name
    clip = clip_frames(path)
    source = open_source("rokoko://127.0.0.1:0")
    assert isinstance(source, OscUdpSource)

    async def feed() -> None:
        to = f"rokoko://127.0.0.1:{source.port}?lz4={int(lz4)}"
        summary = await send_bvh(path, to, format="rokoko", speed=20.0)
        assert summary.n_frames == clip.times_s.size

    sink, engine = asyncio.run(
        engine_run(
            source, feed, lambda e: total_frames(e) == clip.times_s.size,
            started=lambda: bound(source),
        )
    )  # fmt: skip
    ((stream, counts),) = engine.summary().items()
    assert stream.endswith(f" {path.stem}") and counts["invalid"] == {}
    # Studio writes each float32 as its shortest text, which lies within one float32 step of the
    # value sent (2 rounding steps, positions and quaternion alike); the timestamp is exact
    tolerance = float32_pose_tolerance(clip, 2, 2)
    assert_points_close(sink.results(stream), file_points(clip), atol_q=tolerance)


def _send_and_receive(path: Path, query: str) -> tuple[list[Event], list[Frame]]:
    async def run() -> tuple[list[Event], list[Frame]]:
        replay = BvhReplay(path, speed="max")
        await replay.start()
        expected = [e async for e in replay.events() if isinstance(e, Frame)]
        source = open_source("rokoko://127.0.0.1:0")
        assert isinstance(source, OscUdpSource)
        await source.start()
        to = f"rokoko://127.0.0.1:{source.port}{query}"
        sending = asyncio.ensure_future(
            send_bvh(path, to, format="rokoko", speed=40.0, stream="Solo")
        )
        events = await receive_while(sending, source, at_least=len(expected))
        summary = sending.result()
        assert summary.n_frames == len(expected) and summary.to == to.partition("?")[0]
        return events, expected

    return asyncio.run(asyncio.wait_for(run(), TIMEOUT_S))


@pytest.mark.parametrize("query", ["", "?lz4=1"])
def test_send_gives_the_replays_frames_within_float32(tmp_path: Path, query: str) -> None:
    path = tmp_path / "solo.bvh"
    path.write_text(with_reference_pose(bvh_text(n_frames=120, frame_time_s=1 / 60)))
    events, expected = _send_and_receive(path, query)
    assert all(isinstance(e, Frame) for e in events) and len(events) == len(expected)
    assert {e.stream for e in events} == {events[0].stream} and events[0].stream.endswith(" Solo")
    scale = float(np.abs(expected[0].positions).max())
    for got, want in zip(_frames(events), expected, strict=True):
        assert got.t_s == want.t_s  # float64 text
        # the shortest text of a float32: within one float32 step of the value
        np.testing.assert_allclose(got.positions, want.positions, rtol=0, atol=2.0**-23 * scale)
        assert got.pelvis_rotation is not None and want.pelvis_rotation is not None
        np.testing.assert_allclose(got.pelvis_rotation, want.pelvis_rotation, atol=8 * 2.0**-24)


def test_send_mistakes_name_the_destination(tmp_path: Path) -> None:
    path = tmp_path / "solo.bvh"
    path.write_text(bvh_text(n_frames=10))
    for to, fmt, message in [
        ("osc://127.0.0.1:9", "rokoko", "--format rokoko goes to rokoko://HOST:PORT"),
        ("rokoko://127.0.0.1:9", "vmc", "a rokoko:// destination takes --format rokoko"),
        ("mvn://127.0.0.1:9", "rokoko", "--format rokoko goes to rokoko://HOST:PORT"),
        ("rokoko://127.0.0.1:9?lz4=2", "rokoko", "lz4 must be 0 (plain JSON) or 1"),
        ("rokoko://127.0.0.1:9?zip=1", "rokoko", "unknown option 'zip'"),
        ("rokoko://127.0.0.1:99999", "rokoko", "port must be a whole number from 0 to 65535"),
    ]:
        with pytest.raises(SourceError, match=re.escape(message)):
            asyncio.run(send_bvh(path, to, format=fmt))


def test_suit_urls_default_their_ports_and_name_their_mistakes(
    capsys: pytest.CaptureFixture[str],
) -> None:
    from mocap_stream.adapters.suits.mvn import MvnDecoder
    from mocap_stream.adapters.urls import packet_decoder

    for url, host, port in [("rokoko://", "127.0.0.1", 14043), ("mvn://0.0.0.0", "0.0.0.0", 9763),
                            ("ROKOKO://[::1]:5000", "::1", 5000)]:  # fmt: skip
        source = open_source(url)
        assert isinstance(source, OscUdpSource)
        assert (source.host, source.requested_port) == (host, port)
    assert isinstance(open_source("mvn://:1").decoder, MvnDecoder)  # type: ignore[attr-defined]
    assert isinstance(packet_decoder("rokoko://:14043"), RokokoDecoder)

    async def bind_everywhere() -> None:
        source = open_source("mvn://0.0.0.0:0")
        await source.start()
        await source.close()

    asyncio.run(bind_everywhere())
    assert "give mvn://127.0.0.1:PORT to keep it private" in capsys.readouterr().err
    for url, message in [
        ("rokoko:127.0.0.1:1", "a suit source is written rokoko://HOST:PORT or mvn://HOST:PORT"),
        ("rokoko://h:1/x", "rokoko://h:1/x: a suit source is written rokoko://HOST:PORT, nothing"),
        ("mvn://h:1?format=02", "unknown option 'format'"),
        ("mvn://h:x", "port must be a whole number from 0 to 65535"),
    ]:
        with pytest.raises(SourceError, match=re.escape(message)):
            open_source(url)


def test_an_lz4_bomb_costs_no_more_memory_than_the_limit() -> None:
    bomb = lz4.frame.compress(b"[" + b"0," * (6 * MAX_JSON_BYTES) + b"0]")  # 12 MiB inflated
    assert len(bomb) < MAX_DATAGRAM_BYTES
    tracemalloc.start()
    try:
        events = RokokoDecoder().decode(bomb, 0.0, SENDER)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert _reasons(events) == ["oversize"]
    assert peak < 3 * MAX_JSON_BYTES, peak
