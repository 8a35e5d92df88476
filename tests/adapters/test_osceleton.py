"""OSCeleton: frames from joint sets, the coordinate scaling, users, every reason, fuzzing, real
UDP, and shared clips through the engine with the reduced skeleton's difference measured."""

from __future__ import annotations

import asyncio
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mocap_stream.adapters import open_source
from mocap_stream.adapters.osc.osceleton import (
    JOINTS,
    MAX_STREAMS,
    OsceletonDecoder,
    encode_joints,
    encode_user,
)
from mocap_stream.adapters.osc.udp import OscUdpSource
from mocap_stream.adapters.osc.vmc import ntp_time_tag
from mocap_stream.live.frames import Event, Frame, Invalid, Reset
from mocap_stream.method.skeleton import ROLES
from pythonosc.osc_bundle import OscBundle as PyOscBundle
from pythonosc.osc_bundle_builder import IMMEDIATELY, OscBundleBuilder
from pythonosc.osc_message_builder import OscMessageBuilder
from pythonosc.udp_client import UDPClient

from conftest import require_shared
from live_helpers import (
    assert_points_close,
    bound,
    clip_frames,
    engine_run,
    file_points,
    receive_while,
    total_frames,
)

SENDER = "127.0.0.1:7000"
STREAM = f"{SENDER} user 1"
RNG = np.random.default_rng(8)
# the role each OSCeleton joint stands for
ROLE_OF = {
    "head": "head", "neck": "neck", "torso": "pelvis",
    "l_shoulder": "shoulder_l", "l_elbow": "elbow_l", "l_hand": "wrist_l",
    "r_shoulder": "shoulder_r", "r_elbow": "elbow_r", "r_hand": "wrist_r",
    "l_hip": "hip_l", "l_knee": "knee_l", "l_foot": "ankle_l",
    "r_hip": "hip_r", "r_knee": "knee_r", "r_foot": "ankle_r",
}  # fmt: skip
COLUMNS = [ROLES.index(ROLE_OF[name]) for name in JOINTS]
STAND_INS = {"finger_l": "wrist_l", "finger_r": "wrist_r", "toe_l": "ankle_l", "toe_r": "ankle_r"}


def _joint(name: str, user: int, xyz: np.ndarray | list[float], tags: str = "sifff") -> bytes:
    builder = OscMessageBuilder("/joint")
    for value, tag in zip([name, user, *map(float, xyz)], tags, strict=False):
        builder.add_arg(value, tag)
    return builder.build().dgram


def _oscelet_bundle(user: int, scaled: np.ndarray, timestamp: float = IMMEDIATELY) -> bytes:
    """One frame as OSCeleton sends it, built by python-osc: scaled coordinates (15, 3)."""
    builder = OscBundleBuilder(timestamp)
    for name, xyz in zip(JOINTS, scaled, strict=True):
        message = OscMessageBuilder("/joint")
        message.add_arg(name, "s")
        message.add_arg(user, "i")
        for value in xyz:
            message.add_arg(float(value), "f")
        builder.add_content(message.build())
    return builder.build().dgram


def _mm() -> np.ndarray:
    """A plausible skeleton in OpenNI millimetres, (15, 3)."""
    return np.array([0.0, 0.0, 2500.0]) + RNG.normal(scale=400.0, size=(len(JOINTS), 3))


def _scaled(mm: np.ndarray) -> np.ndarray:
    """OSCeleton's default scaling, written out from its source."""
    x, y, z = mm.T
    return np.stack([(1280 - x) / 2560, (960 - y) / 1920, z * 7.8125 / 10000], axis=1)


def _frames(events: list[Event]) -> list[Frame]:
    return [e for e in events if isinstance(e, Frame)]


def test_the_first_frame_comes_when_a_joint_comes_again_then_at_each_complete_set() -> None:
    decoder = OsceletonDecoder()
    poses = [_mm() for _ in range(3)]
    assert decoder.decode(_oscelet_bundle(1, _scaled(poses[0])), 1.0, SENDER) == []
    events = decoder.decode(_oscelet_bundle(1, _scaled(poses[1])), 2.0, SENDER)
    first, second = _frames(events)  # the first set is learned at the second bundle's "head"
    assert (first.stream, first.t_s, first.arrival_s, first.counter) == (STREAM, 1.0, 1.0, None)
    assert second.t_s == 2.0
    for frame, mm in zip((first, second), poses, strict=False):
        expected = mm.astype(np.float64)[[JOINTS.index(j) for j in _joint_of_roles()]]
        np.testing.assert_allclose(frame.positions, expected, rtol=0, atol=2e-3)  # float32 of [0,1]
        assert frame.pelvis_rotation is None
    third = _frames(decoder.decode(_oscelet_bundle(1, _scaled(poses[2])), 3.0, SENDER))
    assert len(third) == 1 and third[0].t_s == 3.0


def _joint_of_roles() -> list[str]:
    """The OSCeleton joint that fills each role (hands for fingers, feet for ankles and toes)."""
    joint_of = {role: joint for joint, role in ROLE_OF.items()}
    joint_of |= {stand_in: joint_of[source] for stand_in, source in STAND_INS.items()}
    return [joint_of[role] for role in ROLES]


def test_the_scaling_is_undone_exactly_and_raw_is_read_as_it_is() -> None:
    mm = np.round(_mm(), 1)
    scaled_decoder, raw_decoder = OsceletonDecoder(), OsceletonDecoder(raw=True)
    for _ in range(2):
        scaled = _frames(scaled_decoder.decode(encode_joints(1, JOINTS, mm), 0.0, SENDER))
        raw = _frames(raw_decoder.decode(encode_joints(1, JOINTS, mm, raw=True), 0.0, SENDER))
    rows = [JOINTS.index(j) for j in _joint_of_roles()]
    np.testing.assert_allclose(raw[0].positions, mm.astype(np.float32)[rows], rtol=0, atol=0)
    # x in [0, 1] as float32 resolves 2560 mm * 2^-24 = 1.5e-4 mm
    np.testing.assert_allclose(scaled[0].positions, mm[rows], rtol=0, atol=2560 * 2.0**-24)
    assert _scaled(mm)[0, 0] == pytest.approx((1280 - mm[0, 0]) / 2560)


def test_a_time_tag_is_the_frame_time() -> None:
    decoder = OsceletonDecoder()
    for k in range(3):
        tag = ntp_time_tag(100.0 + k / 30)
        events = decoder.decode(encode_joints(1, JOINTS, _mm(), time_tag=tag), 9.0, SENDER)
    (frame,) = _frames(events)
    assert frame.t_s == pytest.approx(100.0 + 2 / 30, abs=2.0**-32)


def test_users_are_streams_and_new_or_lost_users_reset() -> None:
    decoder = OsceletonDecoder()
    for _ in range(2):
        for user in (1, 2):
            decoder.decode(encode_joints(user, JOINTS, _mm()), 0.0, SENDER)
    assert decoder.decode(encode_user("/new_skel", 2), 0.0, SENDER) == []
    assert decoder.decode(encode_user("/lost_user", 2), 0.0, SENDER) == [
        Reset(f"{SENDER} user 2", "lost user")
    ]
    assert decoder.decode(encode_user("/lost_user", 2), 0.0, SENDER) == []  # already gone
    assert decoder.decode(encode_user("/new_user", 1), 0.0, SENDER) == [Reset(STREAM, "new user")]
    events = decoder.decode(encode_joints(2, JOINTS, _mm()), 0.0, SENDER)
    assert events == []  # user 2 learns its joint set again


def test_a_joint_missing_from_a_frame_drops_that_frame_only() -> None:
    decoder = OsceletonDecoder()
    for _ in range(2):
        decoder.decode(encode_joints(1, JOINTS, _mm()), 0.0, SENDER)
    low_confidence = [j for j in JOINTS if j != "l_hand"]  # OSCeleton leaves it out
    mm = _mm()
    assert decoder.decode(encode_joints(1, low_confidence, mm[:-1]), 0.0, SENDER) == []
    events = decoder.decode(encode_joints(1, JOINTS, _mm()), 1.0, SENDER)
    invalid, frame = events
    assert isinstance(invalid, Invalid) and invalid.reason == "incomplete frame"
    assert invalid.detail == f"{SENDER} /joint: 'head' came again before ['l_hand'] of {STREAM!r}"
    assert isinstance(frame, Frame) and frame.t_s == 1.0


def test_a_joint_outside_the_set_is_ignored() -> None:
    decoder = OsceletonDecoder()
    names = [*JOINTS, "l_collar"]
    decoder.decode(encode_joints(1, JOINTS, _mm()), 0.0, SENDER)
    events = decoder.decode(encode_joints(1, names, np.vstack([_mm(), _mm()[:1]])), 0.0, SENDER)
    assert len(_frames(events)) == 2 and len(events) == 2


def test_unbundled_joints_make_frames_too() -> None:
    decoder = OsceletonDecoder()
    frames = []
    for k in range(3):
        for name, xyz in zip(JOINTS, _scaled(_mm()), strict=True):
            frames += _frames(decoder.decode(_joint(name, 1, xyz), float(k), SENDER))
    assert [f.t_s for f in frames] == [0.0, 1.0, 2.0]


@pytest.mark.parametrize(
    ("datagram", "reason", "detail"),
    [
        (b"\x00garbage", "unparseable", f"{SENDER}: datagram of 8 bytes: byte 0: neither"),
        (_joint("head", 1, [0, 0]), "arguments", "type tags ',siff'; expected ',sifff'"),
        (_joint("head", 1, [0, 0, 0], tags="siffd"), "arguments", "',siffd'"),
        (_joint("head", 1, [0, 0, 0, 0.9], "siffff"), "extra arguments", "read ',sifff'"),
        (OscMessageBuilder("/new_user").build().dgram, "arguments", "expected ',i'"),
        (OscMessageBuilder("/hand").build().dgram, "unknown address", "not an OSCeleton address"),
    ],
)
def test_reasons(datagram: bytes, reason: str, detail: str) -> None:
    events = OsceletonDecoder(source="osc://test").decode(datagram, 0.0, SENDER)
    assert [e.reason for e in events if isinstance(e, Invalid)] == [reason], events
    assert detail in events[0].detail  # type: ignore[union-attr]


def test_skeleton() -> None:
    decoder = OsceletonDecoder()
    names = [j for j in JOINTS if j != "neck"]
    for _ in range(2):
        events = decoder.decode(encode_joints(1, names, _mm()[:-1]), 0.0, SENDER)
    invalid = events[0]
    assert isinstance(invalid, Invalid) and invalid.reason == "skeleton"
    assert invalid.stream == STREAM and "unknown skeleton" in invalid.detail


def test_streams() -> None:
    decoder = OsceletonDecoder(source="osc://test")
    for user in range(MAX_STREAMS):
        decoder.decode(_joint("head", user, [0, 0, 0]), 0.0, SENDER)
    (invalid,) = decoder.decode(_joint("head", MAX_STREAMS, [0, 0, 0]), 0.0, SENDER)
    assert isinstance(invalid, Invalid) and (invalid.stream, invalid.reason) == (
        "osc://test",
        "streams",
    )


def test_non_finite() -> None:
    decoder = OsceletonDecoder()
    decoder.decode(encode_joints(1, JOINTS, _mm()), 0.0, SENDER)
    mm = _mm()
    mm[3, 1] = math.nan
    events = decoder.decode(encode_joints(1, JOINTS, mm), 0.0, SENDER)
    assert [e.reason for e in events if isinstance(e, Invalid)] == ["non-finite"]


@settings(max_examples=400, deadline=None)
@given(st.binary(max_size=400))
def test_any_bytes_decode_to_events_never_an_exception(data: bytes) -> None:
    for datagram in (data, b"#bundle\x00" + data, b"/joint\x00\x00" + data):
        assert all(isinstance(e, Frame | Invalid | Reset) for e in OsceletonDecoder().decode(
            datagram, 0.0, SENDER))  # fmt: skip


@settings(max_examples=300, deadline=None)
@given(st.lists(st.sampled_from(JOINTS + ["x", ""]), max_size=40), st.integers(0, 3))
def test_any_joint_sequence_never_raises(names: list[str], user: int) -> None:
    decoder = OsceletonDecoder()
    for name in names:
        for event in decoder.decode(_joint(name, user, [0.5, 0.5, 2.0]), 0.0, SENDER):
            assert isinstance(event, Frame | Invalid | Reset)


def test_a_stream_interleaved_with_garbage_loses_no_frame() -> None:
    rng = np.random.default_rng(2)
    decoder = OsceletonDecoder()
    n_frames = 0
    for k in range(300):
        bundle = encode_joints(1, JOINTS, _mm(), time_tag=ntp_time_tag(k / 30))
        n_frames += len(_frames(decoder.decode(bundle, 0.0, SENDER)))
        cut = int(rng.integers(1, len(bundle) // 4)) * 4 + int(rng.integers(1, 4))
        for garbage in (rng.bytes(int(rng.integers(0, 200))), bundle[:cut]):
            assert all(isinstance(e, Invalid) for e in decoder.decode(garbage, 0.0, SENDER))
    assert n_frames == 300  # the first one when the second began, the rest as they completed


def test_real_udp_from_python_osc_at_kinects_30_hz() -> None:
    n_frames = 15
    bundles = [_oscelet_bundle(1, _scaled(_mm())) for _ in range(n_frames + 1)]

    async def run() -> list[Event]:
        source = open_source("osc://127.0.0.1:0?format=osceleton")
        assert isinstance(source, OscUdpSource)
        await source.start()

        async def send() -> None:
            with UDPClient("127.0.0.1", source.port) as client:
                client.send(PyOscBundle(_user_bundle()))
                for data in bundles:
                    client.send(PyOscBundle(data))
                    await asyncio.sleep(1 / 30)

        return await receive_while(send(), source, at_least=n_frames + 1)

    events = asyncio.run(run())
    frames = _frames(events)
    assert len(frames) == len(events) == n_frames + 1
    assert frames[0].stream.startswith("127.0.0.1:") and frames[0].stream.endswith(" user 1")
    intervals = np.diff([f.t_s for f in frames[1:]])  # arrival times: about 1/30 s apart
    assert 0.02 < float(np.median(intervals)) < 0.1


def _user_bundle() -> bytes:
    builder = OscBundleBuilder(IMMEDIATELY)
    message = OscMessageBuilder("/new_user")
    message.add_arg(1, "i")
    builder.add_content(message.build())
    return builder.build().dgram


# Shared clips sent as OSCeleton: only 15 joints reach the engine.
NTP_NOW_S = 3_900_000_000.0
BODY_MM = 1700.0  # the clip scaled to a person as a Kinect measures one, in millimetres
# Tolerance in q, as for VMC (tests/adapters/test_vmc.py): the NTP time tags' float64 resolution
# near 3.9e9 s (2.4e-7 s) moves q by up to 1.2e-4; OSCeleton's scaling into [0, 1] as float32
# resolves 2560 mm x 2^-24 = 1.5e-4 mm, 1e-7 of the body, which moves q by about 1e-6.
Q_TOLERANCE = 1.2e-4
CLIPS = ["modern_dance/cmu_05_06.bvh", "basketball/cmu_06_02.bvh", "bow/bandai1_bow_happy_001.bvh"]


@pytest.mark.slow
@pytest.mark.parametrize("raw", [False, True])
@pytest.mark.parametrize("clip_name", CLIPS)
def test_shared_clips_sent_as_osceleton(clip_name: str, raw: bool) -> None:
    clip = clip_frames(require_shared() / clip_name)
    full = file_points(clip)
    mm = clip.positions * (BODY_MM / full.height)
    source = open_source(f"osc://127.0.0.1:0?format=osceleton{'-raw' if raw else ''}")
    assert isinstance(source, OscUdpSource)

    async def feed() -> None:
        with UDPClient("127.0.0.1", source.port) as client:
            for k, t_s in enumerate(clip.times_s):
                tag = ntp_time_tag(NTP_NOW_S + t_s)
                client.send(
                    PyOscBundle(encode_joints(1, JOINTS, mm[k, COLUMNS], raw=raw, time_tag=tag))
                )
                await asyncio.sleep(0)

    sink, engine = asyncio.run(
        engine_run(
            source, feed, lambda e: total_frames(e) == clip.times_s.size,
            started=lambda: bound(source),
        )
    )  # fmt: skip
    ((stream, counts),) = engine.summary().items()
    assert stream.endswith(" user 1") and counts["invalid"] == {}
    # What the engine sees: the hands stand in for the fingers, the feet (OpenNI's ankles) for
    # the toes, and the pelvis rotation is estimated from the hips and the neck.
    reduced = clip.positions.copy()
    for role, source_role in STAND_INS.items():
        reduced[:, ROLES.index(role)] = reduced[:, ROLES.index(source_role)]
    expected = file_points(clip, positions=reduced, pelvis_rotation=None)
    results = sink.results(stream)
    assert_points_close(results, expected, atol_q=Q_TOLERANCE, t_offset_s=NTP_NOW_S)
    # The difference from the file's own points, measured on these three clips: a median 0.10 to
    # 0.20 in q_I and 0.09 to 0.13 in q_C per clip, at most 0.39 and 0.43 (README, "OSCeleton").
    difference = np.abs(np.array([[r.q_I, r.q_C] for r in results]) - full.q)
    assert 0.05 < float(np.median(difference[:, 0])) < 0.25
    assert float(difference.max()) < 0.5
