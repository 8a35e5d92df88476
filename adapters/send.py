"""Play a BVH file or a recording out as a live sender would (``mocap-stream send``), to UDP or
a serial line.

A BVH file's frames and their pace are a :class:`~mocap_stream.adapters.files.bvh.BvhReplay`'s
(the file's own timestamps, drift-free pacing, lead-in dropped, loops continuing). What each
frame becomes (``format``):

- ``native``: the skeleton first and again every second of the replay's pace (wall time at a
  finite speed; at ``speed="max"``, every second of frames), then every frame with its counter,
  float64 timestamp, the role joints' positions and the pelvis quaternion. The skeleton lists the
  joints that fill the 19 roles, each once, under the file's own names, so the receiver fills the
  same roles; a joint that fills two roles (a hand standing in for the fingers) is sent once.
- ``vmc``: one bundle per frame as a VMC Performer sends it: the root (identity), a
  ``/VMC/Ext/Bone/Pos`` for the HumanBodyBones bone of each role's joint (its local position and
  rotation in Unity's frame: x mirrored, from the file's forward kinematics), and ``/VMC/Ext/T``;
  the bundle's time tag is the frame's time (2^-32 s steps, so the times survive, where
  ``/VMC/Ext/T``'s float32 would not).
- ``osceleton``: one bundle per frame of OSCeleton's 15 ``/joint`` messages for user 1 (the
  file's length unit taken as millimetres, scaled as OSCeleton scales), after ``/new_user`` and
  ``/new_skel``; time-tagged like the VMC bundles.
- ``rokoko`` (to ``rokoko://HOST:PORT[?lz4=1]``): one JSON v3 datagram per frame, as Rokoko
  Studio's Custom Streaming sends it (LZ4 framed with ``lz4=1``): an actor named by the stream
  id, the role joints' world positions and rotations (from the file's forward kinematics) in
  Unity's frame (x mirrored), the finger joints and ``hasLeftGlove``/``hasRightGlove`` only where
  the file's finger is another joint than its hand; ``scene.timestamp`` the frame's time.
- ``mvn`` (to ``mvn://HOST:PORT``): one ``MXTP02`` datagram per frame, as the Xsens MVN network
  streamer sends it: character 0, the role joints as their MVN segments (positions and
  quaternions turned into MVN's z-up frame), the index fingers' proximal phalanges with a
  finger count of 40 where the file has fingers; the sample counter is the frame counter, the
  time code the frame's time in whole milliseconds; a meta datagram naming the character by the
  stream id first and again every second. The file's length unit is sent as metres, in both.
- ``axis``, ``axis-binary`` (to ``axis://HOST:PORT``, UDP): one datagram per frame as Perception
  Neuron's Axis broadcasts BVH data, the string or the binary form
  (:mod:`~mocap_stream.adapters.suits.axis`): avatar 0 named by the stream id, the file's own
  channel values for the frame (float32; the displacement on when joints other than the root have
  position channels), the binary frame index the frame counter. The receiver takes the same file
  as its skeleton.

A recording (:func:`send_recording`) plays every stream as recorded, at the session's pace
(:class:`~mocap_stream.adapters.files.recording.RecordingSource`). It holds each frame's role
positions and pelvis rotation (when one came), at the times they came: not the bones VMC and
OSCeleton send, nor the joint rotations along a calibrated skeleton, timed by frame index at a
fixed rate, that Axis sends. It goes out as

- ``native``: per stream its skeleton, again every second and whenever it changes, under the
  sender's own joint names (Unity's for a stream recorded without them), its frames, and its marks
  (``/mocap/mark``, in their place). A rotation that came in over OSC goes out as a float32
  quaternion that decodes to exactly that rotation (:func:`wire_quaternion`), so a recorded OSC
  session sent again gives the receiver the same frames, bit for bit.
- ``rokoko``: per frame one actor named by the stream id, the role joints' positions (the finger
  joints and glove flags where the stream's finger is another joint than its hand), the hip's
  rotation the pelvis rotation (for a stream recorded without one, the rotation the engine
  estimates from the hips and neck; the identity where it cannot), every other joint's rotation
  the identity: a recording does not carry it. ``scene.timestamp`` is the frame's time.
- ``mvn``: per frame one sample of a character named by the stream id (meta first and every
  second): type ``02`` with the Pelvis quaternion the pelvis rotation, the other segments'
  quaternions the identity (not carried), or, for a frame without a pelvis rotation, type ``03``
  (one point per segment, y up, centimetres), which the receiver treats as positions only; a
  stream takes a character id for each type it sends. Each role's position is on the segment the
  decoder reads for it, the finger on the index finger's proximal phalanx (40 finger segments)
  where it is its own joint; the segments that fill no role (L5 to T8, shoulders) are not sent.
  The sample counter is the frame counter, the time code the frame's time in whole ms.

Marks go out in ``native`` only (a suit's stream has none); a frame recorded without a counter goes
out with its place in its stream.

Destinations: ``osc://HOST:PORT`` (one datagram per packet), or ``serial:DEVICE[?baud=...&
format=slip|text]``: SLIP-framed packets (END before and after), or ``format=text`` lines (a
line end, the ``# joints`` header, then a line per frame and the header again every second;
``native`` only).

``speed="max"`` sends as fast as it can: a receiver in another process on the same machine then
loses datagrams once its socket buffer fills (the kernel's limit, ``net.core.rmem_max`` on
Linux). To feed an engine without loss, give a high finite speed (``--speed 20`` plays a minute
in 3 s). A receiver in the same event loop loses nothing at ``max``, as the replay lets it run
every few frames.

``lsl:NAME`` (:func:`send_lsl`) publishes a BVH replay (the frames and pace of
:class:`~mocap_stream.adapters.files.bvh.BvhReplay`) as a float32 motion stream of type MoCap:
X, Y, Z of each joint that fills a role, then the pelvis joint's quaternion, with the XDF
motion-capture channel description
(:func:`~mocap_stream.adapters.lsl.channels.mocap_channels`). The source_id is the stream id, so an
inlet recovers when the sender restarts. It waits for a first consumer before it plays, so that none
of the file is lost; frame n is stamped ``start + (t_n - t_0)``, ``start`` the LSL time of the first
frame: the file's own intervals at any speed, so its points are the file's. It gives its outlet
:data:`LINGER_S` to send the last samples before it closes it.
"""

from __future__ import annotations

import asyncio
import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np
from mocap_stream.adapters.addresses import parse_osc_url
from mocap_stream.adapters.files.bvh import BvhReplay, ReplayFrames
from mocap_stream.adapters.files.pacing import Speed
from mocap_stream.adapters.files.recording import RecordingSource
from mocap_stream.adapters.lsl.channels import MOCAP_TYPE, mocap_channels
from mocap_stream.adapters.lsl.outlet import LINGER_S, MANUFACTURER, stream_info
from mocap_stream.adapters.lsl.source import POLL_S, import_pylsl
from mocap_stream.adapters.osc import osceleton, vmc
from mocap_stream.adapters.osc.humanoid import hierarchy, local_pose
from mocap_stream.adapters.osc.marks import encode_mark_request
from mocap_stream.adapters.osc.native import encode_frame, encode_skeleton, quaternion_to_matrix
from mocap_stream.adapters.osc.udp import OscUdpSender
from mocap_stream.adapters.serial import text as serial_text
from mocap_stream.adapters.serial.port import SerialWriter
from mocap_stream.adapters.serial.slip import slip_encode
from mocap_stream.adapters.suits import axis, mvn, rokoko
from mocap_stream.adapters.suits.address import parse_suit_url
from mocap_stream.adapters.urls import OSC_FORMATS, parse_serial_url
from mocap_stream.errors import SourceError
from mocap_stream.live.frames import Frame, Mark, Skeleton
from mocap_stream.method.bvh import read_bvh
from mocap_stream.method.kinematics import forward_kinematics
from mocap_stream.method.skeleton import LAYOUTS, PELVIS, ROLES, RoleMap
from mocap_stream.method.speed import pelvis_rotation_faults
from mocap_stream.recording.format import MAGIC
from scipy.spatial.transform import Rotation

SKELETON_EVERY_S = 1.0  # seconds of the replay's pace between two skeleton messages (or headers)
FORMATS = ("native", "vmc", "osceleton", "rokoko", "mvn", "axis", "axis-binary")
SUIT_FORMATS = ("rokoko", "mvn")  # each goes to a URL of its own scheme
RECORDING_FORMATS = ("native", *SUIT_FORMATS)  # what carries a recording's role positions
MVN_CHARACTER_MAX = 255  # the header's u8 character id
MVN_U32 = 2**32 - 1  # the header's sample counter and time code (ms)
AXIS_FORMATS = ("axis", "axis-binary")  # to axis://HOST:PORT only
# The HumanBodyBones bone of each role (the receiver's `unity` layout, without its fallbacks)
ROLE_BONES = (
    "Hips LeftUpperLeg RightUpperLeg LeftUpperArm RightUpperArm LeftLowerArm RightLowerArm "
    "LeftHand RightHand LeftIndexProximal RightIndexProximal LeftLowerLeg RightLowerLeg "
    "LeftFoot RightFoot LeftToes RightToes Neck Head"
).split()
# OSCeleton's joints and the role each is taken from
OSCELETON_ROLES = {
    "head": "head", "neck": "neck", "torso": "pelvis",
    "l_shoulder": "shoulder_l", "l_elbow": "elbow_l", "l_hand": "wrist_l",
    "r_shoulder": "shoulder_r", "r_elbow": "elbow_r", "r_hand": "wrist_r",
    "l_hip": "hip_l", "l_knee": "knee_l", "l_foot": "ankle_l",
    "r_hip": "hip_r", "r_knee": "knee_r", "r_foot": "ankle_r",
}  # fmt: skip
UNNAMED = Skeleton(tuple(LAYOUTS["unity"][role][0] for role in ROLES), np.arange(len(ROLES)))
_STEPS = np.array(list(itertools.product((0, -1, 1), repeat=4)))  # float32 steps to try


@dataclass(frozen=True)
class SendSummary:
    """What a send did: frames and skeleton messages (or headers) sent, to which address."""

    n_frames: int
    n_skeletons: int
    to: str


def role_joints(roles: RoleMap) -> tuple[tuple[str, ...], np.ndarray]:
    """The distinct joints that fill the roles, in role order of first use.

    Returns
    -------
    names : tuple of str, (n_joints,)
    role_columns : ndarray of int, (n_joints,)
        For each joint, a role column it fills (into role-ordered positions).
    """
    first: dict[str, int] = {}
    for column, name in enumerate(roles.names):
        first.setdefault(name, column)
    return tuple(first), np.array(list(first.values()), dtype=np.intp)


class _Output(Protocol):
    name: str

    async def send(self, data: bytes) -> None: ...

    async def close(self) -> None: ...


class _Udp:
    def __init__(self, sender: OscUdpSender, name: str) -> None:
        self._sender, self.name = sender, name

    async def send(self, data: bytes) -> None:
        self._sender.send(data)

    async def close(self) -> None:
        self._sender.close()


class _Serial:
    def __init__(self, writer: SerialWriter, frame: Callable[[bytes], bytes]) -> None:
        self._writer, self._frame, self.name = writer, frame, writer.name

    async def send(self, data: bytes) -> None:
        await self._writer.write(self._frame(data))

    async def close(self) -> None:
        await self._writer.close()


async def _open_output(to: str, format_: str) -> tuple[_Output, bool]:
    """The destination of ``to``, and whether it takes text lines rather than OSC packets."""
    scheme = to.partition(":")[0].lower()
    if scheme in SUIT_FORMATS or format_ in SUIT_FORMATS:
        if format_ not in SUIT_FORMATS:
            raise SourceError(f"{to}: a {scheme}:// destination takes --format {scheme}")
        if scheme != format_:
            raise SourceError(f"{to}: --format {format_} goes to {format_}://HOST:PORT")
        suit = parse_suit_url(to, what="destination", extra=("lz4",) if scheme == "rokoko" else ())
        sender = await OscUdpSender.open(suit.host, suit.port, name=suit.name)
        return _Udp(sender, suit.name), False
    if to.lower().startswith("axis") or format_ in AXIS_FORMATS:
        if format_ not in AXIS_FORMATS or not to.lower().startswith("axis://"):
            raise SourceError(f"{to}: --format axis or axis-binary goes to axis://HOST:PORT (UDP)")
        axis_to = axis.parse_axis_url(to, what="destination")
        sender = await OscUdpSender.open(axis_to.host, axis_to.port, name=axis_to.name)
        return _Udp(sender, axis_to.name), False
    if to.lower().startswith("serial:"):
        address = parse_serial_url(to, what="destination")
        if "osc=" in to.partition("?")[2]:
            raise SourceError(f"{to}: the OSC format of a send is --format's, not osc=")
        text = address.format == "text"
        if text and format_ != "native":
            raise SourceError(f"{to}: text lines carry positions only; give --format native")
        writer = await SerialWriter.open(address.device, address.baud, name=address.name)
        return _Serial(writer, (lambda data: data) if text else slip_encode), text
    target = parse_osc_url(to, formats=OSC_FORMATS, what="destination")
    if "format=" in to.partition("?")[2]:
        raise SourceError(f"{to}: the format of a send is --format's, not format=")
    sender = await OscUdpSender.open(target.host, target.port, name=target.name)
    return _Udp(sender, target.name), False


def is_recording(path: str | Path) -> bool:
    """Whether ``path`` starts as a recording does (False for a file that cannot be read)."""
    try:
        with open(path, "rb") as file:
            return file.read(len(MAGIC)) == MAGIC
    except OSError:
        return False


async def send_file(
    path: str | Path,
    to: str,
    *,
    format: str = "native",
    speed: Speed = 1.0,
    loop: bool = False,
    stream: str | None = None,
    joint_map: dict[str, str] | None = None,
) -> SendSummary:
    """:func:`send_recording` for a recording, :func:`send_bvh` for anything else.

    Raises
    ------
    SourceError
        As they do; and for ``stream`` with a recording, whose streams keep their ids.
    """
    if not is_recording(path):
        return await send_bvh(
            path, to, format=format, speed=speed, loop=loop, stream=stream, joint_map=joint_map
        )
    if stream is not None:
        raise SourceError(f"{path}: a recording keeps its streams' ids; drop --stream-id")
    return await send_recording(path, to, format=format, speed=speed, loop=loop)


async def send_bvh(
    path: str | Path,
    to: str,
    *,
    format: str = "native",
    speed: Speed = 1.0,
    loop: bool = False,
    stream: str | None = None,
    joint_map: dict[str, str] | None = None,
) -> SendSummary:
    """Play ``path`` to ``to`` (``osc://HOST:PORT`` or ``serial:DEVICE``); returns when it ends.

    Parameters
    ----------
    format : str
        ``native``, ``vmc`` or ``osceleton`` (module docstring).
    stream : str, optional
        The stream id (native and text), the Rokoko actor's or MVN character's name (a VMC
        stream is its sender, an OSCeleton one its user); default the file's stem.
    joint_map : dict, optional
        role -> joint name, for a file whose skeleton no layout knows.

    Raises
    ------
    SourceError
        The file cannot be read or posed, or ``to`` is not a usable destination.
    """
    if format not in FORMATS:
        raise SourceError(f"format {format!r} must be one of {', '.join(FORMATS)}")
    output, text = await _open_output(to, format)
    replay = BvhReplay(path, speed=speed, loop=loop, stream=stream, joint_map=joint_map)
    try:
        await replay.start()
        assert replay.frames is not None
        every_s = SKELETON_EVERY_S * (1.0 if replay.speed == "max" else replay.speed)
        if text:
            encode = _text_encoder(replay.frames, replay.stream, every_s)
        elif format == "native":
            encode = _native_encoder(replay.frames, replay.stream, every_s)
        elif format == "vmc":
            encode = _vmc_encoder(replay.frames, replay.path)
        elif format == "rokoko":
            encode = _rokoko_encoder(replay.frames, replay.path, replay.stream, _lz4_option(to))
        elif format == "mvn":
            encode = _mvn_encoder(replay.frames, replay.path, replay.stream, every_s)
        elif format in AXIS_FORMATS:
            encode = _axis_encoder(replay.frames, replay.path, replay.stream, format)
        else:
            encode = _osceleton_encoder(replay.frames)
        n_frames = n_skeletons = 0
        async for frame in replay.events():
            assert isinstance(frame, Frame) and frame.counter is not None  # a replay's frames
            packets, n_headers = encode(frame)
            for packet in packets:
                await output.send(packet)
            n_frames, n_skeletons = n_frames + 1, n_skeletons + n_headers
    finally:
        await output.close()
        await replay.close()
    return SendSummary(n_frames, n_skeletons, output.name)


# An encoder turns a replayed frame into packets, and says how many were skeletons or headers.
Encoder = Callable[[Frame], tuple[list[bytes], int]]


def _row(frames: ReplayFrames, frame: Frame) -> int:
    """The frame's row among the played frames (counters continue across loops)."""
    assert frame.counter is not None
    return (frame.counter - frames.lead_in_frames) % frames.positions.shape[0]


def _every(every_s: float) -> Callable[[float], bool]:
    """True at the first frame time and then once ``every_s`` has passed since the last True."""
    last = [-math.inf]

    def due(t_s: float) -> bool:
        if t_s - last[0] >= every_s:
            last[0] = t_s
            return True
        return False

    return due


def _native_encoder(frames: ReplayFrames, stream: str, every_s: float) -> Encoder:
    names, columns = role_joints(frames.roles)
    quaternions = Rotation.from_matrix(frames.pelvis_rotation).as_quat()  # x y z w per frame
    skeleton, due = encode_skeleton(stream, names), _every(every_s)

    def encode(frame: Frame) -> tuple[list[bytes], int]:
        head = [skeleton] if due(frame.t_s) else []
        body = encode_frame(
            stream, frame.counter or 0, frame.t_s, frame.positions[columns],
            quaternions[_row(frames, frame)],
        )  # fmt: skip
        return [*head, body], len(head)

    return encode


def _text_encoder(frames: ReplayFrames, stream: str, every_s: float) -> Encoder:
    names, columns = role_joints(frames.roles)
    header, due = serial_text.encode_header(names), _every(every_s)
    started = [False]

    def encode(frame: Frame) -> tuple[list[bytes], int]:
        head = [header] if due(frame.t_s) else []
        if not started[0]:  # a reader skips to the first line end: let that be before the header
            head, started[0] = [b"\n" + header], True
        line = serial_text.encode_line(stream, frame.t_s, frame.positions[columns])
        return [*head, line], len(head)

    return encode


def _vmc_encoder(frames: ReplayFrames, path: Path) -> Encoder:
    """Bundles of the role bones' local poses, computed for every played frame at once."""
    bones, columns = vmc_bones(frames.roles)
    bvh = read_bvh(path)  # the role joints' global rotations, which the replay does not keep
    joints = [bvh.joint_names.index(frames.roles.names[c]) for c in columns]
    _, rotations = forward_kinematics(bvh, rotations_of=joints)
    rotations = rotations[frames.lead_in_frames :]
    skeleton = hierarchy(frozenset(bones))
    order = [bones.index(bone) for bone in skeleton.bones]  # parents first
    mirror = np.diag([-1.0, 1.0, 1.0])  # BVH's right-handed frame -> Unity's left-handed one
    positions = frames.positions[:, columns[order]] @ mirror
    turned = mirror @ rotations[:, order] @ mirror
    local_positions, local_rotations = local_pose(skeleton.parents, positions, turned)
    quaternions = Rotation.from_matrix(local_rotations.reshape(-1, 3, 3)).as_quat()
    quaternions = quaternions.reshape(*local_rotations.shape[:2], 4)

    def encode(frame: Frame) -> tuple[list[bytes], int]:
        row = _row(frames, frame)
        bundle = vmc.encode_bones(
            skeleton.bones, local_positions[row], quaternions[row],
            time_tag=vmc.ntp_time_tag(frame.t_s),
        )  # fmt: skip
        return [bundle], 0

    return encode


def _axis_encoder(frames: ReplayFrames, path: Path, stream: str, format_: str) -> Encoder:
    """Datagrams of the file's own channel values, frame by frame (the receiver's skeleton)."""
    values, displacement = axis.motion_values(read_bvh(path))
    try:
        axis.encode_binary(values[0], frame_index=0, displacement=displacement, avatar_name=stream)
        if format_ == "axis":
            axis.encode_string(values[0], avatar_name=stream)
    except ValueError as exc:
        raise SourceError(f"{path}: --stream-id: {exc}") from exc

    def encode(frame: Frame) -> tuple[list[bytes], int]:
        row = values[_row(frames, frame) + frames.lead_in_frames]
        if format_ == "axis":
            return [axis.encode_string(row, avatar_name=stream)], 0
        counter = frame.counter or 0
        datagram = axis.encode_binary(
            row, frame_index=counter, displacement=displacement, avatar_name=stream
        )
        return [datagram], 0

    return encode


def vmc_bones(roles: RoleMap) -> tuple[list[str], np.ndarray]:
    """The HumanBodyBones names a file's roles are sent as, and each one's role column.

    A role whose joint already went out under another bone (a hand standing in for the fingers)
    is left out: the receiver fills it the same way (IndexProximal absent: the Hand).
    """
    _, columns = role_joints(roles)
    return [ROLE_BONES[c] for c in columns], columns


def _osceleton_encoder(frames: ReplayFrames) -> Encoder:
    names = list(OSCELETON_ROLES)
    columns = np.array([ROLES.index(OSCELETON_ROLES[name]) for name in names])
    started = [False]

    def encode(frame: Frame) -> tuple[list[bytes], int]:
        head = []
        if not started[0]:
            head = [osceleton.encode_user(a, 1) for a in ("/new_user", "/new_skel")]
            started[0] = True
        tag = vmc.ntp_time_tag(frame.t_s)
        bundle = osceleton.encode_joints(1, names, frame.positions[columns], time_tag=tag)
        return [*head, bundle], 0

    return encode


def _lz4_option(to: str) -> bool:
    """A ``rokoko://`` destination's ``lz4`` option: 0 (plain JSON, the default) or 1."""
    value = parse_suit_url(to, what="destination", extra=("lz4",)).options.get("lz4", "0")
    if value not in ("0", "1"):
        raise SourceError(f"{to}: lz4 must be 0 (plain JSON) or 1 (LZ4 frames)")
    return value == "1"


def _role_rotations(frames: ReplayFrames, path: Path) -> np.ndarray:
    """Global rotations (n_played, n_roles, 3, 3) of each role's joint, from the file's forward
    kinematics (the replay keeps the pelvis's only)."""
    names, _ = role_joints(frames.roles)
    bvh = read_bvh(path)
    _, rotations = forward_kinematics(bvh, rotations_of=[bvh.joint_names.index(n) for n in names])
    return rotations[frames.lead_in_frames :, [names.index(n) for n in frames.roles.names]]


def _with_fingers(names: Sequence[str]) -> tuple[tuple[bool, bool], list[int]]:
    """Whether each finger role has a joint of its own (not the hand), and the role columns to
    send: all but a finger that is its hand (the receiver takes the hand then). ``names``: the
    joint of each role (n_roles,)."""
    fingers = (names[9] != names[7], names[10] != names[8])
    return fingers, [r for r in range(len(ROLES)) if r not in (9, 10) or fingers[r - 9]]


def _quaternions(rotations: np.ndarray) -> np.ndarray:
    """``x y z w`` (..., 4) of rotation matrices (..., 3, 3)."""
    flat = Rotation.from_matrix(rotations.reshape(-1, 3, 3)).as_quat()
    return flat.reshape(*rotations.shape[:-2], 4)


def _rokoko_encoder(frames: ReplayFrames, path: Path, stream: str, compress: bool) -> Encoder:
    gloves, columns = _with_fingers(frames.roles.names)
    joints = [rokoko.JOINTS[c] for c in columns]
    mirror = np.diag([-1.0, 1.0, 1.0])  # BVH's right-handed frame -> Unity's left-handed one
    quaternions = _quaternions(mirror @ _role_rotations(frames, path)[:, columns] @ mirror)

    def encode(frame: Frame) -> tuple[list[bytes], int]:
        positions = frame.positions[columns] @ mirror
        datagram = rokoko.encode_scene(
            frame.t_s, stream, joints, positions, quaternions[_row(frames, frame)],
            gloves=gloves, compress=compress,
        )  # fmt: skip
        return [datagram], 0

    return encode


def _mvn_encoder(frames: ReplayFrames, path: Path, stream: str, every_s: float) -> Encoder:
    fingers, columns = _with_fingers(frames.roles.names)
    ids = mvn.ROLE_IDS.copy()
    ids[[9, 10]] = mvn.FINGER_IDS  # no props: the index fingers' proximal phalanges
    ids = ids[columns]
    to_z_up = [2, 0, 1]  # y-up (x, y, z) -> MVN's (z, x, y): forward x, left y, up z
    rotations = _quaternions(_role_rotations(frames, path)[:, columns])
    quaternions = rotations[..., [3, *to_z_up]]  # w, then the axis in MVN's frame
    meta, due = mvn.encode_meta(0, stream), _every(every_s)

    def encode(frame: Frame) -> tuple[list[bytes], int]:
        head = [meta] if due(frame.t_s) else []
        datagram = mvn.encode_pose(
            frame.counter or 0, round(frame.t_s * 1000), 0, ids,
            frame.positions[columns][:, to_z_up], quaternions[_row(frames, frame)],
            n_fingers=mvn.FINGER_SEGMENTS if any(fingers) else 0,
        )  # fmt: skip
        return [*head, datagram], len(head)

    return encode


@dataclass
class _Stream:
    """What goes out for one stream of a recording: its skeleton message, the role columns
    sent, and whether its rotations have come as float32 quaternions so far."""

    key: tuple[tuple[str, ...], bytes]
    skeleton: bytes
    columns: np.ndarray
    roles: tuple[str, ...]  # the joint of each role
    due: Callable[[float], bool]
    n_frames: int = 0
    exact: bool = True


async def send_recording(
    path: str | Path, to: str, *, format: str = "native", speed: Speed = 1.0, loop: bool = False
) -> SendSummary:
    """Play the recording ``path`` to ``to`` (``osc://HOST:PORT``, or ``serial:DEVICE`` with
    SLIP; ``rokoko://`` or ``mvn://`` for those formats); returns when it ends.

    Raises
    ------
    SourceError
        The recording cannot be read, ``to`` is not a usable destination, ``format`` is not one
        of :data:`RECORDING_FORMATS`, or a frame does not fit MVN's header fields.
    """
    if format in AXIS_FORMATS:
        raise SourceError(
            f"{path}: a recording holds role positions at the times they came; Axis sends joint "
            "rotations along a calibrated skeleton, timed by frame index at a fixed rate. Send "
            "the recording with --format native, mvn or rokoko, or the BVH file it was made "
            f"from with --format {format}"
        )
    if format not in RECORDING_FORMATS:
        raise SourceError(
            f"{path}: a recording holds role positions, not the bones --format {format} sends; "
            "give --format native, mvn or rokoko"
        )
    output, text = await _open_output(to, format)
    replay = RecordingSource(path, speed=speed, loop=loop)
    try:
        if text:
            raise SourceError(f"{to}: a recording goes out as OSC packets; give format=slip")
        await replay.start()
        every_s = SKELETON_EVERY_S * (1.0 if speed == "max" else float(speed))
        suit: RecordedEncoder | None = None
        if format == "rokoko":
            suit = _recorded_rokoko(_lz4_option(to))
        elif format == "mvn":
            suit = _recorded_mvn(path, every_s)
        streams: dict[str, _Stream] = {}
        n_frames = n_skeletons = 0
        async for frame in replay.events():
            if isinstance(frame, Mark):  # the receiver stamps it with the same frames' times
                if suit is None:  # a suit's stream carries no marks
                    await output.send(encode_mark_request(frame.label, frame.stream))
                continue
            if not isinstance(frame, Frame):
                continue  # a recorded notice or reset: the receiver makes its own
            sent = _recorded_stream(streams, frame.stream, replay, every_s)
            counter = sent.n_frames if frame.counter is None else frame.counter
            if suit is not None:
                packets, n_heads = suit(frame, sent.roles, counter)
            else:
                packets, n_heads = _recorded_native(frame, sent, counter)
            for packet in packets:
                await output.send(packet)
            n_skeletons += n_heads
            sent.n_frames, n_frames = sent.n_frames + 1, n_frames + 1
    finally:
        await output.close()
        await replay.close()
    return SendSummary(n_frames, n_skeletons, output.name)


# A recorded frame, the joint of each of its roles and its counter -> packets, and how many of
# them were skeletons or meta datagrams.
RecordedEncoder = Callable[[Frame, tuple[str, ...], int], tuple[list[bytes], int]]


def _recorded_native(frame: Frame, sent: _Stream, counter: int) -> tuple[list[bytes], int]:
    head = [sent.skeleton] if sent.due(frame.t_s) else []
    quaternion = None
    if frame.pelvis_rotation is not None and sent.exact:
        quaternion, sent.exact = wire_quaternion(frame.pelvis_rotation)
    elif frame.pelvis_rotation is not None:  # once none was exact (a BVH replay's)
        quaternion = Rotation.from_matrix(frame.pelvis_rotation).as_quat()
    positions = frame.positions[sent.columns]
    return [*head, encode_frame(frame.stream, counter, frame.t_s, positions, quaternion)], len(head)


def _recorded_rokoko(compress: bool) -> RecordedEncoder:
    """A recorded frame as one actor's JSON v3: the role joints' positions, the hip's rotation
    the pelvis rotation (estimated as the engine does where none was recorded), every other
    rotation the identity (a recording does not carry it)."""
    mirror = np.diag([-1.0, 1.0, 1.0])  # right-handed -> Unity's left-handed frame

    def encode(frame: Frame, roles: tuple[str, ...], counter: int) -> tuple[list[bytes], int]:
        gloves, columns = _with_fingers(roles)
        rotation = frame.pelvis_rotation
        if rotation is None:
            estimated, fault = pelvis_rotation_faults(frame.positions[None])
            rotation = np.eye(3) if fault[0] else estimated[0]
        quaternions = np.tile([0.0, 0.0, 0.0, 1.0], (len(columns), 1))
        quaternions[PELVIS] = Rotation.from_matrix(mirror @ rotation @ mirror).as_quat()
        datagram = rokoko.encode_scene(
            frame.t_s, frame.stream, [rokoko.JOINTS[c] for c in columns],
            frame.positions[columns] @ mirror, quaternions, gloves=gloves, compress=compress,
        )  # fmt: skip
        return [datagram], 0

    return encode


def _recorded_mvn(path: str | Path, every_s: float) -> RecordedEncoder:
    """A recorded frame as one MVN sample of its stream's character: type 03 (points, y up,
    centimetres) for a frame without a pelvis rotation; type 02 for one with it, the Pelvis
    segment's quaternion that rotation and the others' the identity (a recording does not carry
    them). Each role's position is on its segment (``mvn.ROLE_SEGMENTS``; a finger of its own on
    the index finger's proximal phalanx, with 40 finger segments in the header); the segments that
    fill no role are not sent. A stream takes a character id for each of the two types it sends,
    named by the stream id (a meta datagram before its first sample and then every
    ``every_s``)."""
    characters: dict[tuple[str, bool], tuple[int, Callable[[float], bool]]] = {}
    z_up = [2, 0, 1]  # y-up (x, y, z) -> MVN's (z, x, y): forward x, left y, up z

    def encode(frame: Frame, roles: tuple[str, ...], counter: int) -> tuple[list[bytes], int]:
        rotated = frame.pelvis_rotation is not None
        if (frame.stream, rotated) not in characters:
            if len(characters) > MVN_CHARACTER_MAX:
                raise SourceError(f"{path}: more than {MVN_CHARACTER_MAX + 1} MVN characters")
            characters[frame.stream, rotated] = (len(characters), _every(every_s))
        character, due = characters[frame.stream, rotated]
        time_ms = round(frame.t_s * 1000)
        if not (0 <= time_ms <= MVN_U32 and 0 <= counter <= MVN_U32):
            raise SourceError(
                f"{path}: stream {frame.stream!r} frame {counter} at {frame.t_s} s: MVN's sample "
                "counter and time code (ms) are 0 to 2^32 - 1"
            )
        head = [mvn.encode_meta(character, frame.stream)] if due(frame.t_s) else []
        fingers, columns = _with_fingers(roles)
        ids = mvn.ROLE_IDS.copy()
        ids[list(mvn.FINGER_ROLES)] = mvn.FINGER_IDS  # no props
        n_fingers = mvn.FINGER_SEGMENTS if any(fingers) else 0
        positions = frame.positions[columns]
        if frame.pelvis_rotation is None:
            datagram = mvn.encode_points(
                counter, time_ms, character, ids[columns], positions * 100.0, n_fingers=n_fingers
            )
        else:
            quaternions = np.tile([1.0, 0.0, 0.0, 0.0], (len(columns), 1))  # w x y z
            x, y, z, w = Rotation.from_matrix(frame.pelvis_rotation).as_quat()
            quaternions[PELVIS] = [w, *np.array([x, y, z])[z_up]]
            datagram = mvn.encode_pose(
                counter, time_ms, character, ids[columns], positions[:, z_up], quaternions,
                n_fingers=n_fingers,
            )  # fmt: skip
        return [*head, datagram], len(head)

    return encode


def _recorded_stream(
    streams: dict[str, _Stream], stream: str, replay: RecordingSource, every_s: float
) -> _Stream:
    """The stream's sending state; new, its skeleton due at once, when its skeleton changed."""
    skeleton = replay.skeleton(stream) or UNNAMED
    key = (skeleton.joint_names, np.asarray(skeleton.role_joints).tobytes())
    sent = streams.get(stream)
    if sent is None or sent.key != key:
        per_role = tuple(skeleton.joint_names[int(j)] for j in skeleton.role_joints)
        names, columns = role_joints(
            RoleMap("recorded", per_role, np.asarray(skeleton.role_joints))
        )
        n_frames = 0 if sent is None else sent.n_frames
        sent = streams[stream] = _Stream(
            key, encode_skeleton(stream, names), columns, per_role, _every(every_s), n_frames
        )
    return sent


def wire_quaternion(rotation: np.ndarray) -> tuple[np.ndarray, bool]:
    """The float32 quaternion (4,) ``x y z w`` to send for ``rotation`` (3, 3), and whether it
    decodes (:func:`~mocap_stream.adapters.osc.native.quaternion_to_matrix`) to ``rotation``
    exactly.

    A rotation decoded from a float32 quaternion comes back from scipy's quaternion within one
    float32 step per component; of those steps, the first that decodes exactly is taken.
    """
    nearest = Rotation.from_matrix(rotation).as_quat().astype(np.float32)
    for steps in _STEPS:
        candidate = nearest.copy()
        moved = steps != 0
        toward = (steps[moved] * np.inf).astype(np.float32)
        candidate[moved] = np.nextafter(nearest[moved], toward)
        if np.array_equal(quaternion_to_matrix(candidate.astype(np.float64)), rotation):
            return candidate, True
    return nearest, False


async def send_lsl(
    path: str | Path,
    to: str,
    *,
    speed: Speed = 1.0,
    loop: bool = False,
    stream: str | None = None,
    waiting: Callable[[str], None] | None = None,
    joint_map: dict[str, str] | None = None,
) -> SendSummary:
    """Publish ``path`` as the LSL motion stream ``to`` (``lsl:NAME``); returns when the file
    ends.

    Parameters
    ----------
    joint_map : dict, optional
        role -> joint name, for a file whose skeleton no layout knows.
    waiting : callable, optional
        Told (a sentence) when the outlet is up and waits for its first consumer.

    Raises
    ------
    SourceError
        ``to`` names no stream, pylsl is missing, or the file cannot be read or posed.
    """
    scheme, _, name = to.partition(":")
    if scheme.lower() != "lsl" or not name:
        raise SourceError(f"{to}: an LSL stream to send to is written lsl:NAME")
    pylsl = import_pylsl(to)
    replay = BvhReplay(path, speed=speed, loop=loop, stream=stream, joint_map=joint_map)
    await replay.start()
    assert replay.frames is not None
    frames = replay.frames
    names, columns = role_joints(frames.roles)
    info = stream_info(
        pylsl, name, MOCAP_TYPE, mocap_channels(names, pelvis=frames.roles.names[PELVIS]),
        rate_hz=1.0 / frames.dt_s, channel_format=pylsl.cf_float32, source_id=replay.stream,
        groups={"acquisition": MANUFACTURER},
    )  # fmt: skip
    outlet = pylsl.StreamOutlet(info)
    # w x y z of every played frame; a frame's row follows from its counter (bvh_replay)
    quaternions = Rotation.from_matrix(frames.pelvis_rotation).as_quat()[:, [3, 0, 1, 2]]
    n_played = quaternions.shape[0]
    if waiting is not None:
        waiting(f"{to} is up; waiting for a consumer (an inlet or LabRecorder) to play")
    while not await asyncio.to_thread(outlet.wait_for_consumers, POLL_S):
        pass
    n_frames = 0
    start_s = first_s = 0.0
    try:
        async for frame in replay.events():
            assert isinstance(frame, Frame) and frame.counter is not None  # a replay's frames
            if n_frames == 0:
                start_s, first_s = pylsl.local_clock(), frame.t_s
            quaternion = quaternions[(frame.counter - frames.lead_in_frames) % n_played]
            sample = np.concatenate([frame.positions[columns].ravel(), quaternion])
            outlet.push_sample(sample.astype(np.float32), start_s + (frame.t_s - first_s))
            n_frames += 1
        await asyncio.sleep(LINGER_S)
    finally:
        await replay.close()
    return SendSummary(n_frames, 0, to)
