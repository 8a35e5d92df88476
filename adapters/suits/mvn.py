"""The Xsens MVN network streamer's datagrams -> frames. Pure: datagrams in.

What is read ("MVN real-time network streaming Protocol Specification", Xsens, revision N of
September 2018; the header's segment counts are MVN 2019's): every datagram starts with a
24-byte big-endian header::

    6s  "MXTP" + message type as two ASCII digits ("02")
    u32 sample counter      u8 datagram counter (index; 0x80 marks the last)   u8 items
    u32 time code (ms)      u8 character id     u8 body segments   u8 props   u8 finger segments
    2x  reserved            u16 payload size (bytes after the header)

then ``items`` items of one layout, all big-endian:

====  =====================================================  =====  ========================
type  item                                                   bytes  frame, unit
====  =====================================================  =====  ========================
02    i32 segment id, f32 x y z, f32 q1..q4 (w x y z)        32     z up, metres
01    i32 segment id, f32 x y z, f32 Euler x y z (degrees)   28     y up, centimetres
03    i32 point id (256 x segment id + local id), f32 x y z  16     y up, centimetres
12    i32 length, UTF-8 ``tag:value`` lines (``name:``)      --     meta data
====  =====================================================  =====  ========================

Each character id of each sender is its own stream: ``"host:port NAME"`` when a meta datagram
named it before its first pose, else ``"host:port character N"`` (kept for the decoder's life).
A frame's time is the header's time code (ms, so frames are placed to 1 ms), its counter the
sample counter. A sample split over several datagrams (same sample counter, datagram index 0, 1,
..., the last flagged) is joined before it is read; one whose parts do not all come before the
next sample's is counted ``incomplete sample``.

Roles from the 23 body segments (README "Xsens MVN"): Pelvis; Left/RightUpperLeg, LowerLeg,
Foot, Toe; Left/RightUpperArm, ForeArm, Hand; Neck; Head. The finger is the index finger's
proximal phalanx where the sample carries finger-tracking segments (its points, for 03), else the
hand. Props and the other segments are not used. The project's frames are y up: type 02's z-up
positions and rotations are turned by the cyclic swap (x, y, z) -> (y, z, x) (a rotation, so
handedness holds); 01 and 03 are y up already. Positions are kept in metres (01 and 03 divided
by 100). The pelvis rotation is the Pelvis segment's quaternion (02); for 01 (the Euler order is
not specified) and 03 (points only) the engine estimates it from the hips and neck. Type 03's
points are virtual markers, not joints: each role takes the marker of its segment with the lowest
local id, whichever marker set MVN sends; prefer 02.

A character's pose type is the first one it sends; other pose types are counted. Time code (25),
scale (13), joint angles and kinematics (20-24) are part of the protocol and ignored without a
count; the Unity3D type 05 and unknown types are counted.

==================  ==========================================================================
reason              what was wrong
==================  ==========================================================================
``unparseable``     shorter than the header, or not ``MXTP``
``payload size``    a payload size other than the datagram's, or than items x item size
``header``          more than 4 props, a finger count other than 0 or 40
``message type``    a type this decoder does not read (05, an unknown one)
``pose type``       a second pose type for a character
``split``           a datagram index above :data:`MAX_PARTS`, or a sample over
                    :data:`MAX_SAMPLE_BYTES`
``incomplete sample`` a split sample some part of which never came
``segment count``   more items than the header's segment counts allow, or an id twice
``skeleton``        a sample without one of the role segments
``meta``            a meta datagram whose string does not fit its payload or is not UTF-8
``streams``         a new character beyond :data:`MAX_STREAMS`
``non-finite``      a NaN or infinite position or pelvis quaternion of a role segment
``quaternion``      a pelvis quaternion whose norm is not within 0.01 of 1
==================  ==========================================================================
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from mocap_stream.adapters.osc.native import QUATERNION_NORM_TOLERANCE, quaternion_to_matrix
from mocap_stream.live.frames import Event, Frame, Invalid, Reset, Skeleton

HEADER = struct.Struct(">6sIBBIBBBB2xH")
MAGIC = b"MXTP"
DEFAULT_PORT = 9763  # the specification's ("9=X, M=6, E=3")
LAST_PART = 0x80  # the datagram counter's flag on a sample's last datagram
ITEM_BYTES = {b"02": 32, b"01": 28, b"03": 16}  # pose types
IGNORED = frozenset((b"04", b"10", b"11", b"13", b"20", b"21", b"22", b"23", b"24", b"25"))
MAX_PARTS = 16  # datagrams of one sample (a full sample with fingers and props takes 1 or 2)
MAX_SAMPLE_BYTES = 16_384  # payload of one sample (67 segments of 32 bytes take 2144)
MAX_STREAMS = 64  # characters kept per decoder
MAX_PROPS, FINGER_SEGMENTS = 4, 40
# Body segment ids (index + 1, specification table 1), and each role's, in ROLES order
SEGMENTS = (
    "Pelvis L5 L3 T12 T8 Neck Head RightShoulder RightUpperArm RightForeArm RightHand "
    "LeftShoulder LeftUpperArm LeftForeArm LeftHand RightUpperLeg RightLowerLeg RightFoot "
    "RightToe LeftUpperLeg LeftLowerLeg LeftFoot LeftToe"
).split()
ROLE_SEGMENTS = (
    "Pelvis LeftUpperLeg RightUpperLeg LeftUpperArm RightUpperArm LeftForeArm RightForeArm "
    "LeftHand RightHand LeftHand RightHand LeftLowerLeg RightLowerLeg LeftFoot RightFoot "
    "LeftToe RightToe Neck Head"
).split()
ROLE_IDS = np.array([SEGMENTS.index(name) + 1 for name in ROLE_SEGMENTS])
FINGER_ROLES = (9, 10)  # finger_l, finger_r in ROLES
# The index finger's proximal phalanx after the props: left carpus + 5, right carpus + 5
FINGER_IDS = (24 + 5, 44 + 5)
FINGER_NAMES = ("LeftSecondPP", "RightSecondPP")
_Z_UP_TO_Y_UP = [1, 2, 0]  # (x, y, z) -> (y, z, x): MVN's y (left) becomes x, z (up) y
_ITEMS = {
    b"02": np.dtype([("id", ">i4"), ("v", ">f4", (7,))]),
    b"01": np.dtype([("id", ">i4"), ("v", ">f4", (6,))]),
    b"03": np.dtype([("id", ">i4"), ("v", ">f4", (3,))]),
}


@dataclass
class _Sample:
    """The parts of a split sample gathered so far."""

    counter: int
    parts: dict[int, bytes] = field(default_factory=dict)
    last: int | None = None
    n_bytes: int = 0


@dataclass
class _Character:
    stream: str
    pose: bytes  # its pose type
    ids: tuple[int, ...] = ()  # the segment (or point) id of each role in its last frame
    pending: _Sample | None = None


@dataclass(frozen=True)
class Header:
    """A datagram's header fields (the specification's names)."""

    kind: bytes
    sample: int
    part: int
    items: int
    time_ms: int
    character: int
    n_body: int
    n_props: int
    n_fingers: int
    payload: int

    @property
    def last(self) -> bool:
        return bool(self.part & LAST_PART)


def read_header(datagram: bytes) -> Header | None:
    """The header, or None when the datagram is too short or not ``MXTP``."""
    if len(datagram) < HEADER.size or not datagram.startswith(MAGIC):
        return None
    ident, *fields = HEADER.unpack_from(datagram)
    return Header(ident[4:], *fields)


class MvnDecoder:
    """Per-character state and the decoding of MVN datagrams into events.

    Parameters
    ----------
    source : str
        The source's name (its URL): the stream of input no character can be told from.
    """

    def __init__(self, *, source: str = "mvn") -> None:
        self.source = source
        self._characters: dict[tuple[str, int], _Character] = {}
        self._names: dict[tuple[str, int], str] = {}  # meta names not yet given to a stream
        self._skeletons: dict[str, Skeleton] = {}

    def skeleton(self, stream: str) -> Skeleton | None:
        """The MVN segments filling the stream's roles (a hand stands in for a finger)."""
        return self._skeletons.get(stream)

    def decode(self, datagram: bytes, arrival_s: float, sender: str) -> list[Event]:
        """Events of one datagram (``arrival_s``: ``time.monotonic()`` s; ``sender``:
        ``"host:port"``)."""
        header = read_header(datagram)
        if header is None:
            detail = f"{sender}: datagram of {len(datagram)} bytes: no MXTP header"
            return [Invalid(self.source, "unparseable", detail)]
        where = f"{sender} MXTP{header.kind.decode('latin-1')} sample {header.sample}"
        if len(datagram) != HEADER.size + header.payload:
            detail = f"{where}: payload size {header.payload} but {len(datagram) - 24} bytes came"
            return [Invalid(self.source, "payload size", detail)]
        if header.kind == b"12":
            return self._meta(header, datagram[HEADER.size :], sender, where)
        if header.kind in IGNORED:
            return []
        if header.kind not in ITEM_BYTES:
            detail = f"{where}: message type not read (send 02: position + quaternion)"
            return [Invalid(self.source, "message type", detail)]
        if header.items * ITEM_BYTES[header.kind] != header.payload:
            detail = (
                f"{where}: {header.items} items of {ITEM_BYTES[header.kind]} bytes but a "
                f"payload of {header.payload}"
            )
            return [Invalid(self.source, "payload size", detail)]
        if header.n_props > MAX_PROPS or header.n_fingers not in (0, FINGER_SEGMENTS):
            detail = f"{where}: {header.n_props} props, {header.n_fingers} finger segments"
            return [Invalid(self.source, "header", detail)]
        key = (sender, header.character)
        character = self._characters.get(key)
        if character is None:
            if len(self._characters) >= MAX_STREAMS:
                detail = f"{where}: more than {MAX_STREAMS} characters; this one is ignored"
                return [Invalid(self.source, "streams", detail)]
            label = self._names.pop(key, None) or f"character {header.character}"
            character = self._characters[key] = _Character(f"{sender} {label}", header.kind)
        if header.kind != character.pose:
            detail = f"{where}: the character sends type {character.pose.decode()} already"
            return [Invalid(character.stream, "pose type", detail)]
        events: list[Event] = []
        payload = self._join(character, header, datagram[HEADER.size :], where, events)
        if payload is not None:
            events += self._frame(character, header, payload, arrival_s, where)
        return events

    def _join(
        self, character: _Character, header: Header, part: bytes, where: str, events: list[Event]
    ) -> bytes | None:
        """The sample's whole payload once its last part is in; None until then."""
        index = header.part & ~LAST_PART
        pending = character.pending
        if pending is not None and pending.counter != header.sample:
            missing = "the last" if pending.last is None else f"of {pending.last + 1}"
            detail = f"{where}: sample {pending.counter} lacks parts ({missing} never came)"
            events.append(Invalid(character.stream, "incomplete sample", detail))
            pending = character.pending = None
        if index == 0 and header.last:
            return part
        if pending is None:
            pending = character.pending = _Sample(header.sample)
        if index >= MAX_PARTS or pending.n_bytes + len(part) > MAX_SAMPLE_BYTES:
            detail = (
                f"{where}: part {index}: a sample of more than {MAX_PARTS} parts or "
                f"{MAX_SAMPLE_BYTES} bytes"
            )
            events.append(Invalid(character.stream, "split", detail))
            character.pending = None
            return None
        pending.n_bytes += len(part) - len(pending.parts.get(index, b""))
        pending.parts[index] = part
        if header.last:
            pending.last = index
        if pending.last is None or len(pending.parts) <= pending.last:
            return None
        character.pending = None
        return b"".join(pending.parts[k] for k in range(pending.last + 1))

    def _frame(
        self, character: _Character, header: Header, payload: bytes, arrival_s: float, where: str
    ) -> list[Event]:
        stream = character.stream
        items = np.frombuffer(payload, dtype=_ITEMS[header.kind])
        ids = items["id"]
        n_segments = header.n_body + header.n_props + header.n_fingers
        if header.kind != b"03" and header.n_body and ids.size > n_segments:
            detail = (
                f"{where}: {ids.size} items; the header counts {header.n_body} segments, "
                f"{header.n_props} props and {header.n_fingers} finger segments"
            )
            return [Invalid(stream, "segment count", detail)]
        if header.kind == b"03":
            ids = ids // 256  # a point's segment; its lowest local id first (sorted below)
        order = np.argsort(items["id"], kind="stable")
        unique, first = np.unique(ids[order], return_index=True)
        if header.kind != b"03" and unique.size != ids.size:
            return [Invalid(stream, "segment count", f"{where}: a segment id comes twice")]
        wanted = ROLE_IDS.copy()
        names = list(ROLE_SEGMENTS)
        if header.n_fingers:
            for role, finger_id, name in zip(FINGER_ROLES, FINGER_IDS, FINGER_NAMES, strict=True):
                if np.any(unique == finger_id + header.n_props):
                    wanted[role], names[role] = finger_id + header.n_props, name
        at = np.searchsorted(unique, wanted)
        found = (at < unique.size) & (unique[np.minimum(at, unique.size - 1)] == wanted)
        if not found.all():
            lacking = sorted({names[k] for k in np.flatnonzero(~found)})
            return [Invalid(stream, "skeleton", f"{where}: no {', '.join(lacking)} segment")]
        values = items["v"][order[first[at]]].astype(np.float64)  # (n_roles, 3 + ...)
        if not np.isfinite(values[:, :3]).all() or not np.isfinite(values[0]).all():
            detail = f"{where}: a NaN or infinite position or pelvis rotation of a role segment"
            return [Invalid(stream, "non-finite", detail)]
        pelvis = None
        if header.kind == b"02":
            positions = values[:, _Z_UP_TO_Y_UP]
            w, x, y, z = values[0, 3:]
            norm = float(np.sqrt(w * w + x * x + y * y + z * z))
            if not abs(norm - 1.0) <= QUATERNION_NORM_TOLERANCE:
                detail = f"{where}: Pelvis quaternion of norm {norm:.6g}; must be a unit one"
                return [Invalid(stream, "quaternion", detail)]
            pelvis = quaternion_to_matrix(np.array([y, z, x, w]))  # its axis turned as positions
        else:
            positions = values[:, :3] / 100.0  # centimetres
        events: list[Event] = []
        key = tuple(int(i) for i in wanted)
        if character.ids != key:
            if character.ids:
                events.append(Reset(stream, "segments changed"))
            character.ids, self._skeletons[stream] = key, _skeleton(names)
        t_s = header.time_ms / 1000.0
        return [*events, Frame(stream, t_s, arrival_s, header.sample, positions, pelvis)]

    def _meta(self, header: Header, payload: bytes, sender: str, where: str) -> list[Event]:
        """Take a ``name:`` tag for the character, if it has no stream yet."""
        (size,) = struct.unpack_from(">i", payload) if len(payload) >= 4 else (-1,)
        try:
            if not 0 <= size <= len(payload) - 4:
                raise ValueError(f"a string of {size} bytes in a payload of {len(payload)}")
            text = payload[4 : 4 + size].decode("utf-8")
        except ValueError as exc:
            return [Invalid(self.source, "meta", f"{where}: {exc}")]
        key = (sender, header.character)
        for line in text.splitlines():
            tag, colon, value = line.partition(":")
            if tag == "name" and colon and value.strip() and key not in self._characters:
                if len(self._names) < MAX_STREAMS:
                    self._names[key] = value.strip()
        return []


def _skeleton(names: list[str]) -> Skeleton:
    distinct = tuple(dict.fromkeys(names))
    return Skeleton(distinct, np.array([distinct.index(n) for n in names]))


def encode_pose(
    sample: int,
    time_ms: int,
    character: int,
    segment_ids: Sequence[int] | np.ndarray,
    positions: np.ndarray,
    quaternions: np.ndarray,
    *,
    n_fingers: int = 0,
) -> bytes:
    """One sample as one MVN ``MXTP02`` datagram (23 body segments, no props).

    Parameters
    ----------
    segment_ids : sequence of int, (n_items,)
    positions : ndarray, (n_items, 3)
        MVN's z-up frame, metres; float32 on the wire.
    quaternions : ndarray, (n_items, 4)
        ``w x y z`` (q1 re, q2 i, q3 j, q4 k); float32 on the wire.
    n_fingers : int
        The header's finger-tracking segment count (0 or 40).
    """
    items = np.empty(len(segment_ids), dtype=_ITEMS[b"02"])
    items["id"] = segment_ids
    items["v"] = np.hstack([positions, quaternions])
    payload = items.tobytes()
    head = HEADER.pack(
        b"MXTP02", sample, LAST_PART, len(items), time_ms, character, len(SEGMENTS), 0,
        n_fingers, len(payload),
    )  # fmt: skip
    return head + payload


def encode_points(
    sample: int,
    time_ms: int,
    character: int,
    segment_ids: Sequence[int] | np.ndarray,
    positions_cm: np.ndarray,
    *,
    n_fingers: int = 0,
) -> bytes:
    """One sample as one MVN ``MXTP03`` datagram (point positions; 23 body segments, no props):
    one point per segment, of local id 0 (point id 256 x segment id).

    Parameters
    ----------
    segment_ids : sequence of int, (n_items,)
    positions_cm : ndarray, (n_items, 3)
        Y up, centimetres; float32 on the wire.
    n_fingers : int
        The header's finger-tracking segment count (0 or 40).
    """
    items = np.empty(len(segment_ids), dtype=_ITEMS[b"03"])
    items["id"] = np.asarray(segment_ids) * 256
    items["v"] = positions_cm
    payload = items.tobytes()
    head = HEADER.pack(
        b"MXTP03", sample, LAST_PART, len(items), time_ms, character, len(SEGMENTS), 0,
        n_fingers, len(payload),
    )  # fmt: skip
    return head + payload


def encode_meta(character: int, name: str) -> bytes:
    """The meta datagram (``MXTP12``) naming ``character``."""
    text = f"name:{name}\n".encode()
    payload = struct.pack(">i", len(text)) + text
    return HEADER.pack(b"MXTP12", 0, LAST_PART, 1, 0, character, 0, 0, 0, len(payload)) + payload
