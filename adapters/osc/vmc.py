"""The VMC protocol's bone messages (a Marionette's side): datagrams -> frames. Pure.

What is read (VMC specification, ``marionette-spec``)::

    /VMC/Ext/Root/Pos  s "root", f px py pz, f qx qy qz qw [, f sx sy sz, f ox oy oz]
    /VMC/Ext/Bone/Pos  s bone, f px py pz, f qx qy qz qw   local pose, Unity HumanBodyBones name
    /VMC/Ext/T         f time_s                             the sender's relative time
    /mocap/mark        s label [, s stream]                 a mark (:mod:`.marks`)

Every sender address (``host:port``, or the serial device) is its own stream, and its messages
are read in the order they come, across datagrams: senders send a frame as one bundle, as several
bundles (VirtualMotionCapture: bones 13 to a bundle, then the root, the last bones and ``T``), or
as one message or bundle per message (``vmcp``'s ``send()``). A frame gathers the root, bones and
a time, and closes

1. at ``/VMC/Ext/T``, which is its time; a ``T`` followed by bones in its own datagram (SlimeVR
   sends ``T`` first) is the time of the frame those bones begin instead;
2. at a bone it holds already, or a second ``/VMC/Ext/Root/Pos``: the next frame has begun;
3. at the end of a datagram, once it holds the bones of the sender's previous frame and no ``T``
   is still to come for it (its ``T`` came first, or the sender sends none).

Latency: none where ``T`` ends the frame (VirtualMotionCapture, ``vmcp``), nor after the first
frame where the rest of the frame needs no waiting (3.); the first frame of a sender that sends
no ``T``, or sends it first, waits for the next frame to begin (one frame period, 17 ms at 60 Hz),
as does every frame whose bones change from the previous one's.

A frame's time is its ``T``; a frame of a sender that sends ``T`` but closed without one (a
datagram lost) is counted ``no time``, not timed by another clock. ``T`` is a float32, so its
resolution coarsens as the sender's clock runs: 0.5 ms after 68 minutes, 2 ms after 4.6 hours (an
eighth of a 60 Hz frame); epoch seconds (1.8e9) resolve only 128 s. A ``T`` equal to the one
before it, twice running, does not advance: the sender's frames are then timed by their last
bundle's time tag (NTP seconds since 1900; a future one is used at once), else their arrival
time, after one ``frozen time`` count and a Reset. A sender that sends no ``T`` is timed so from
the start.

The bones are posed by :func:`~mocap_stream.method.kinematics.chain_kinematics` in Unity's frame
(the root's pose, then each bone's local position and rotation; its parent is its nearest present
ancestor, :mod:`.humanoid`); the pelvis rotation is the Hips' global rotation. The root's scale and
offset (v2.1) are not applied: they are for mixed-reality compositing.

Bundles go through :func:`scan_bundle`, a reader of the bundles real senders send (every bone
message laid out ``,sfffffff``) that is several times faster than a general OSC parse
(``benchmarks/vmc_load.py``); anything else in them is parsed by
:func:`~mocap_stream.adapters.osc.wire.parse_packet`.

Input that cannot be used, as Invalid events (per datagram, one per stream and reason,
:mod:`.tally`); other ``/VMC/`` addresses (blend shapes, cameras, devices...) are part of the
protocol and ignored without a count:

==================  ==========================================================================
reason              what was wrong
==================  ==========================================================================
``unparseable``     not an OSC packet
``unknown address`` an address outside ``/VMC/`` (but ``/mocap/mark``)
``arguments``       too few or mistyped arguments of the three messages read
``extra arguments`` more arguments than those read (used; the rest ignored, as VMC says)
``unknown bone``    a bone name that is not a HumanBodyBones name
``skeleton``        bones that cannot fill the roles (no Neck, no Head, a limb missing)
``streams``         a new sender beyond :data:`MAX_STREAMS`
``non-finite``      a NaN or infinite time, position or quaternion component of a used bone
``quaternion``      a used quaternion whose norm is not within 0.01 of 1
``no time``         a frame of a sender that sends ``/VMC/Ext/T`` closed without its ``T``
``frozen time``     ``/VMC/Ext/T`` stopped advancing (once per sender: the time source changes)
==================  ==========================================================================

A sender whose set of posed bones changes (another avatar) gets a :class:`~mocap_stream.live.frames.
Reset` before its next frame.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import cast

import numpy as np
from mocap_stream.adapters.decoder import unparsable
from mocap_stream.adapters.osc.humanoid import BONES, Hierarchy, hierarchy
from mocap_stream.adapters.osc.marks import MARK_ADDRESS, decode_mark
from mocap_stream.adapters.osc.native import QUATERNION_NORM_TOLERANCE, quaternion_to_matrix
from mocap_stream.adapters.osc.wire import (
    BUNDLE_TAG,
    IMMEDIATELY,
    OscBundle,
    OscMessage,
    encode_bundle,
    encode_message,
    iter_messages,
    parse_packet,
)
from mocap_stream.adapters.tally import Tally
from mocap_stream.errors import DecodeError, SkeletonError
from mocap_stream.live.frames import Event, Frame, Invalid, Reset
from mocap_stream.method.kinematics import chain_kinematics

ROOT_ADDRESS = "/VMC/Ext/Root/Pos"
BONE_ADDRESS = "/VMC/Ext/Bone/Pos"
TIME_ADDRESS = "/VMC/Ext/T"
MAX_STREAMS = 256  # senders kept per decoder
NTP_SECOND = 1 << 32  # time tag units per second
_KNOWN_BONES = frozenset(BONES) | {"LastBone"}  # senders send the enum's end marker too
_BONE_PREFIX = b"/VMC/Ext/Bone/Pos\x00\x00\x00,sfffffff\x00\x00\x00"
_SIZE = struct.Struct(">i")
_SEVEN = struct.Struct(">7f")
_IDENTITY = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0)

Pose = tuple[float, ...]  # px py pz qx qy qz qw


@dataclass(frozen=True)
class Scanned:
    """A datagram read by :func:`scan_bundle`.

    Attributes
    ----------
    time_tag : int or None
        The bundle's time tag; None for a datagram that is a message.
    bones : list of (str, Pose)
        ``/VMC/Ext/Bone/Pos`` messages of the fixed layout, name and 7 floats, in order.
    messages : list of OscMessage
        Every other message, in order (nested bundles flattened).
    bones_before : list of int, (len(messages),)
        How many of ``bones`` come before each message: the datagram's order.
    """

    time_tag: int | None
    bones: list[tuple[str, Pose]]
    messages: list[OscMessage]
    bones_before: list[int]


def scan_bundle(data: bytes) -> Scanned:
    """Read a datagram, taking the bone messages of a bundle by their fixed layout.

    A bundle element that is exactly ``/VMC/Ext/Bone/Pos ,sfffffff`` is read with one slice and
    one unpack; any other element goes through the general parser. Gives the same messages as
    :func:`~mocap_stream.adapters.osc.wire.parse_packet` (``tests/adapters/test_vmc.py`` checks it
    against python-osc's parse of the same bytes).

    Raises
    ------
    DecodeError
        reason ``"unparseable"``, the general parser's message (byte offset and what was wrong).
    """
    if not data.startswith(BUNDLE_TAG) or len(data) < 16:
        return _general(parse_packet(data))
    bones: list[tuple[str, Pose]] = []
    messages: list[OscMessage] = []
    bones_before: list[int] = []
    offset, end = 16, len(data)
    try:
        while offset < end:
            if end - offset < 4:
                raise DecodeError("stray bytes", reason="unparseable")
            (size,) = _SIZE.unpack_from(data, offset)
            start, stop = offset + 4, offset + 4 + size
            if size <= 0 or size % 4 or stop > end:
                raise DecodeError("element size", reason="unparseable")
            offset = stop
            if data.startswith(_BONE_PREFIX, start):
                name_at = start + len(_BONE_PREFIX)
                nul = data.find(b"\x00", name_at, stop)
                floats_at = name_at + (nul - name_at) // 4 * 4 + 4
                if nul >= 0 and floats_at + 28 == stop:
                    name = data[name_at:nul].decode("utf-8")
                    bones.append((name, _SEVEN.unpack_from(data, floats_at)))
                    continue
            parsed = list(iter_messages(parse_packet(data[start:stop])))
            messages += parsed
            bones_before += [len(bones)] * len(parsed)
    except (DecodeError, UnicodeDecodeError):
        # the general parser decides, and says where: it raises with the datagram's offsets
        return _general(parse_packet(data))
    (time_tag,) = struct.unpack_from(">Q", data, 8)
    return Scanned(time_tag, bones, messages, bones_before)


def _general(packet: OscMessage | OscBundle) -> Scanned:
    """A packet the general parser read: every message, no bone read by its layout."""
    messages = list(iter_messages(packet))
    tag = packet.time_tag if isinstance(packet, OscBundle) else None
    return Scanned(tag, [], messages, [0] * len(messages))


@dataclass
class _Sender:
    root: Pose = _IDENTITY  # the last root sent; it stays until another comes
    pending: dict[str, Pose] = field(default_factory=dict)  # bones of the open frame
    pending_root: bool = False  # a Root/Pos came in the open frame
    pending_t_s: float | None = None  # the open frame's /VMC/Ext/T
    pending_tag: int = IMMEDIATELY  # the time tag of the open frame's last bundle of bones
    pending_arrival_s: float = 0.0  # when its last bone came
    names: frozenset[str] = frozenset()  # the bones of the previous frame
    bones: tuple[str, ...] | None = None  # the posed bones of the previous frame
    sends_t: bool = False  # a /VMC/Ext/T has timed a frame
    last_t_s: float | None = None  # the previous frame's T
    repeats: int = 0  # frames running whose T equals the one before
    frozen: bool = False  # T does not advance: frames are timed by tag or arrival


# What a datagram holds, in order: ("bone", name, pose), ("root", pose) or ("time", t_s)
_Item = tuple[str, str, Pose] | tuple[str, Pose] | tuple[str, float] | tuple[str, Event]


class VmcDecoder:
    """Per-sender state and the decoding of VMC datagrams into events.

    Parameters
    ----------
    source : str
        The source's name (its URL): the stream of input from a sender not yet known.
    """

    def __init__(self, *, source: str = "osc") -> None:
        self.source = source
        self._senders: dict[str, _Sender] = {}

    def decode(self, datagram: bytes, arrival_s: float, sender: str) -> list[Event]:
        """Events of one datagram, in order (frames it closes; see the module's rule).

        Parameters
        ----------
        datagram : bytes
        arrival_s : float
            ``time.monotonic()`` seconds; each frame's ``arrival_s``, and its time when the
            sender gives none.
        sender : str
            ``"host:port"``: the stream id.
        """
        try:
            scanned = scan_bundle(datagram)
        except DecodeError as exc:
            stream = sender if sender in self._senders else self.source
            return [unparsable(stream, datagram, sender, exc)]
        state = self._senders.get(sender)
        if state is None:
            if len(self._senders) >= MAX_STREAMS:
                detail = f"{sender}: more than {MAX_STREAMS} senders; this one is ignored"
                return [Invalid(self.source, "streams", detail)]
            state = self._senders[sender] = _Sender()
        tally, events = Tally(), []
        items = _items(scanned, tally, sender, arrival_s)
        last_bone = max((k for k, item in enumerate(items) if item[0] == "bone"), default=-1)
        tag = IMMEDIATELY if scanned.time_tag is None else scanned.time_tag
        for k, item in enumerate(items):
            if item[0] == "bone":
                name, pose = cast(tuple[str, str, Pose], item)[1:]
                if name not in _KNOWN_BONES:
                    tally.add(sender, "unknown bone", f"{sender} {BONE_ADDRESS}: bone {name!r}")
                    continue
                if name in state.pending:  # the next frame has begun
                    events += self._close(state, sender)
                state.pending[name] = pose
                state.pending_arrival_s, state.pending_tag = arrival_s, tag
            elif item[0] == "root":
                if state.pending_root and state.pending:
                    events += self._close(state, sender)
                state.root, state.pending_root = cast(Pose, item[1]), True
            elif item[0] == "mark":
                events.append(cast(Event, item[1]))
            else:
                t_s = cast(float, item[1])
                if k < last_bone:  # T first: the time of the bones that follow
                    if state.pending:
                        events += self._close(state, sender)
                    state.pending_t_s, state.sends_t = t_s, True
                elif state.pending:  # T last: the time of the bones before it
                    if state.pending_t_s is None:
                        state.pending_t_s = t_s
                    state.sends_t = True
                    events += self._close(state, sender)
        if (
            state.pending
            and (state.pending_t_s is not None or not state.sends_t)
            and state.pending.keys() == state.names
        ):
            events += self._close(state, sender)
        return events + tally.events()

    def _close(self, state: _Sender, sender: str) -> list[Event]:
        """The frame of the open frame's bones (or why there is none); opens the next."""
        pending, t_s = state.pending, state.pending_t_s
        state.pending, state.pending_t_s, state.pending_root = {}, None, False
        state.names = frozenset(pending)
        events: list[Event] = []
        if t_s is not None and not state.frozen:
            state.repeats = state.repeats + 1 if t_s == state.last_t_s else 0
            state.last_t_s = t_s
            if state.repeats >= 2:
                state.frozen = True
                detail = (
                    f"{sender} {TIME_ADDRESS}: {t_s!r} s three frames running (a clock a float32 "
                    "cannot resolve, such as epoch seconds): timed by time tag or arrival from now"
                )
                said = f"frozen time: {TIME_ADDRESS} does not advance; timed by tag or arrival"
                events += [Invalid(sender, "frozen time", detail), Reset(sender, said)]
        if state.frozen or not state.sends_t:
            tag = state.pending_tag  # only 1 means "now"
            t_s = tag / NTP_SECOND if tag != IMMEDIATELY else state.pending_arrival_s
        elif t_s is None:
            detail = f"{sender} {BONE_ADDRESS}: a frame closed without its {TIME_ADDRESS}"
            return [*events, Invalid(sender, "no time", detail)]
        try:
            skeleton = hierarchy(frozenset(pending))
        except SkeletonError as exc:
            return [*events, Invalid(sender, "skeleton", f"{sender} {BONE_ADDRESS}: {exc}")]
        if state.bones is not None and state.bones != skeleton.bones:
            events.append(Reset(sender, "bones changed"))
        state.bones = skeleton.bones
        frame = _frame(skeleton, state.root, pending, sender, t_s, state.pending_arrival_s)
        return [*events, frame]


def _items(scanned: Scanned, tally: Tally, sender: str, arrival_s: float) -> list[_Item]:
    """The bones, roots, times and marks of a datagram in its order (others ignored or
    counted)."""
    items: list[_Item] = []
    taken = 0
    for message, before in zip(scanned.messages, scanned.bones_before, strict=True):
        items += [("bone", name, pose) for name, pose in scanned.bones[taken:before]]
        taken = before
        where = f"{sender} {message.address}"
        if message.address == BONE_ADDRESS:
            bone = _pose(message, 1, tally, sender, where)
            if bone is not None:
                items.append(("bone", cast(str, message.args[0]), bone))
        elif message.address == ROOT_ADDRESS:
            root = _pose(message, 1, tally, sender, where, documented=(8, 14))
            if root is not None:
                items.append(("root", root))
        elif message.address == TIME_ADDRESS:
            t_s = _time(message, tally, sender, where)
            if t_s is not None:
                items.append(("time", t_s))
        elif message.address == MARK_ADDRESS:
            items.append(("mark", decode_mark(message, arrival_s, where, sender)))
        elif not message.address.startswith("/VMC/"):
            tally.add(sender, "unknown address", f"{where}: not a VMC address")
    items += [("bone", name, pose) for name, pose in scanned.bones[taken:]]
    return items


def _frame(
    skeleton: Hierarchy,
    root: Pose,
    pending: dict[str, Pose],
    sender: str,
    t_s: float,
    arrival_s: float,
) -> Event:
    poses = np.array([root, *(pending[bone] for bone in skeleton.bones)])  # (1 + n_bones, 7)
    where = f"{sender} {BONE_ADDRESS}"
    if not (math.isfinite(t_s) and np.isfinite(poses).all()):
        detail = f"{where}: a non-finite time ({t_s}), position or quaternion of a posed bone"
        return Invalid(sender, "non-finite", detail)
    norms = np.linalg.norm(poses[:, 3:], axis=1)
    off = np.flatnonzero(~(np.abs(norms - 1.0) <= QUATERNION_NORM_TOLERANCE))
    if off.size:
        name = ("root", *skeleton.bones)[off[0]]
        detail = (
            f"{where}: {name} quaternion of norm {norms[off[0]]:.6g}; must be a unit "
            f"quaternion (within {QUATERNION_NORM_TOLERANCE})"
        )
        return Invalid(sender, "quaternion", detail)
    parents = (-1, *(parent + 1 for parent in skeleton.parents))  # the root is joint 0
    positions, quaternions = chain_kinematics(parents, poses[:, :3], poses[:, 3:] / norms[:, None])
    role_positions = positions[1 + skeleton.roles.indices]
    pelvis = quaternion_to_matrix(quaternions[1 + skeleton.roles.indices[0]])
    return Frame(sender, float(t_s), arrival_s, None, role_positions, pelvis)


def _pose(
    message: OscMessage,
    first: int,
    tally: Tally,
    sender: str,
    where: str,
    *,
    documented: tuple[int, ...] = (8,),
) -> Pose | None:
    """The 7 floats after the name of a Bone/Pos or Root/Pos message, or None (counted)."""
    tags = message.type_tags
    if tags[:8] != "sfffffff":
        detail = f"{where}: type tags ',{tags}'; expected ',sfffffff' (name, position, quaternion)"
        tally.add(sender, "arguments", detail)
        return None
    if len(tags) not in documented:
        tally.add(sender, "extra arguments", f"{where}: type tags ',{tags}'; read ',sfffffff'")
    return cast(Pose, message.args[first : first + 7])


def _time(message: OscMessage, tally: Tally, sender: str, where: str) -> float | None:
    tags = message.type_tags
    if tags[:1] not in ("f", "d"):
        tally.add(sender, "arguments", f"{where}: type tags ',{tags}'; expected ',f' (time)")
        return None
    if len(tags) > 1:
        tally.add(sender, "extra arguments", f"{where}: type tags ',{tags}'; read ',f'")
    return float(cast(float, message.args[0]))


def encode_bones(
    bones: Sequence[str],
    local_positions: np.ndarray,
    local_quaternions: np.ndarray,
    *,
    t_s: float | None = None,
    time_tag: int = IMMEDIATELY,
    root: np.ndarray | None = None,
) -> bytes:
    """One frame as a VMC sender bundles it: the root, every bone, then the time.

    Parameters
    ----------
    bones : sequence of str, (n_bones,)
        HumanBodyBones names.
    local_positions : ndarray, (n_bones, 3)
    local_quaternions : ndarray, (n_bones, 4)
        ``x y z w``; all values rounded to float32 on the wire.
    t_s : float, optional
        Sent as ``/VMC/Ext/T`` (float32) when given.
    time_tag : int
        The bundle's NTP time tag.
    root : ndarray (7,), optional
        The root's ``px py pz qx qy qz qw``; identity when not given.
    """
    root_pose = _IDENTITY if root is None else tuple(float(v) for v in root)
    messages = [encode_message(ROOT_ADDRESS, "sfffffff", ["root", *root_pose])]
    for name, position, quaternion in zip(
        bones, local_positions.tolist(), local_quaternions.tolist(), strict=True
    ):
        messages.append(encode_message(BONE_ADDRESS, "sfffffff", [name, *position, *quaternion]))
    if t_s is not None:
        messages.append(encode_message(TIME_ADDRESS, "f", [t_s]))
    return encode_bundle(messages, time_tag=time_tag)


def ntp_time_tag(t_s: float) -> int:
    """The OSC time tag of ``t_s`` seconds (NTP: seconds since 1900 in units of 2^-32 s)."""
    return round(t_s * NTP_SECOND)
