"""The project's own OSC format: datagrams <-> frames. Pure: bytes in, events or bytes out.

Two addresses (README, "The OSC input format")::

    /mocap/skeleton  s stream_id, s joint_name ...       at start and about once a second
    /mocap/frame     s stream_id, i frame_counter, d|f timestamp_s,
                     b positions [, b pelvis_quaternion]
    /mocap/mark      s label [, s stream_id]             a mark (:mod:`.marks`)

positions: little-endian float32, ``(n_joints, 3)`` row-major, in the skeleton's joint order and
the sender's length unit. pelvis_quaternion: the pelvis joint's global rotation, 4 little-endian
float32 ``x y z w``; without it the engine estimates the pelvis frame from the positions.

:class:`NativeDecoder` keeps each stream's skeleton and turns every datagram into a list of
events; input it cannot use becomes an :class:`~mocap_stream.live.frames.Invalid` (reasons below),
never an exception. The detail names the sender and the address.

==================  ==========================================================================
reason              what was wrong
==================  ==========================================================================
``unparseable``     not an OSC packet (:func:`~mocap_stream.adapters.osc.wire.parse_packet`)
``unknown address`` an address other than the three above
``arguments``       wrong argument types or count, or an empty stream id
``skeleton``        joint names that repeat or that no layout (or the joint map) can fill
``streams``         a skeleton for a new stream beyond :data:`MAX_STREAMS`
``no skeleton``     a frame of a stream whose skeleton has not arrived
``blob length``     a blob whose size does not match the skeleton (or 16 for the quaternion)
``byte order``      a pelvis quaternion of norm 1 only when read as big-endian float32: the
                    sender writes big-endian (positions cannot be told so: a NaN is valid)
``non-finite``      a NaN or infinite timestamp, role-joint position or quaternion component
``quaternion``      a quaternion whose norm is not within :data:`QUATERNION_NORM_TOLERANCE` of 1
``other sender``    a frame from a second sender address while the stream's sender is still
                    sending (heard within :data:`SENDER_HOLD_S`)
==================  ==========================================================================

Two senders claiming one stream id: the first one's frames are taken; the other's are counted
as ``other sender`` until the first has been silent for :data:`SENDER_HOLD_S` of arrival time,
and the other then takes the stream over (a sender that restarts from a new port does so too).
Two senders behind one address (host and port) cannot be told apart.

Only the joints that fill the 19 roles are checked and kept: a NaN in a joint the method does not
use is harmless. A stream's skeleton that changes (other joint names) yields a
:class:`~mocap_stream.live.frames.Reset` before its next frames; the same skeleton again changes
nothing.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from typing import cast

import numpy as np
from mocap_stream.adapters.decoder import unparsable
from mocap_stream.adapters.osc.marks import MARK_ADDRESS, decode_mark
from mocap_stream.adapters.osc.wire import OscMessage, encode_message, iter_messages, parse_packet
from mocap_stream.errors import DecodeError, SkeletonError
from mocap_stream.live.frames import Event, Frame, Invalid, Reset, Skeleton
from mocap_stream.method.skeleton import map_roles

SKELETON_ADDRESS = "/mocap/skeleton"
FRAME_ADDRESS = "/mocap/frame"
MAX_STREAMS = 256  # skeletons kept per decoder: memory stays bounded whatever senders invent
SENDER_HOLD_S = 1.0  # arrival seconds a silent sender keeps its stream from another sender
QUATERNION_NORM_TOLERANCE = 0.01  # float32 unit quaternions are within 1e-6 of norm 1
_FRAME_TAGS = ("sidb", "sifb", "sidbb", "sifbb")


@dataclass(frozen=True)
class _Skeleton:
    joint_names: tuple[str, ...]
    role_indices: np.ndarray  # (n_roles,) column of each role in the sender's joint list


class NativeDecoder:
    """Per-stream skeleton state and the decoding of datagrams into events.

    Parameters
    ----------
    source : str
        The source's name (its URL); the stream of an Invalid that names no stream.
    joint_map : dict, optional
        role -> joint name, for skeletons no known layout fills (see
        :func:`~mocap_stream.method.skeleton.map_roles`).
    """

    def __init__(self, *, source: str = "osc", joint_map: dict[str, str] | None = None) -> None:
        self.source = source
        self._joint_map = joint_map
        self._skeletons: dict[str, _Skeleton] = {}
        self._senders: dict[str, tuple[str, float]] = {}  # stream -> its sender, last arrival_s

    def decode(self, datagram: bytes, arrival_s: float, sender: str) -> list[Event]:
        """Events of one datagram (a message or a bundle), in order.

        Parameters
        ----------
        datagram : bytes
        arrival_s : float
            When it arrived, ``time.monotonic()`` seconds; becomes each frame's ``arrival_s``.
        sender : str
            ``"host:port"`` of the sender, for the details of Invalid events.
        """
        try:
            packet = parse_packet(datagram)
        except DecodeError as exc:
            return [unparsable(self.source, datagram, sender, exc)]
        events: list[Event] = []
        for message in iter_messages(packet):
            where = f"{sender} {message.address}"
            if message.address == FRAME_ADDRESS:
                events.append(self._owned(self._frame(message, arrival_s, where), sender))
            elif message.address == SKELETON_ADDRESS:
                events += self._skeleton(message, where)
            elif message.address == MARK_ADDRESS:
                events.append(decode_mark(message, arrival_s, where, self.source))
            else:
                detail = (
                    f"{where}: this port reads {SKELETON_ADDRESS}, {FRAME_ADDRESS} and "
                    f"{MARK_ADDRESS}"
                )
                events.append(Invalid(self.source, "unknown address", detail))
        return events

    def skeleton(self, stream: str) -> Skeleton | None:
        """The joints ``stream`` last declared and the role each fills, or None."""
        known = self._skeletons.get(stream)
        return None if known is None else Skeleton(known.joint_names, known.role_indices)

    def _stream_of(self, message: OscMessage) -> str:
        first = message.args[0] if message.type_tags[:1] == "s" else None
        return cast(str, first) if first else self.source

    def _skeleton(self, message: OscMessage, where: str) -> list[Event]:
        stream = self._stream_of(message)
        tags = message.type_tags
        if len(tags) < 2 or tags != "s" * len(tags) or not message.args[0]:
            detail = (
                f"{where}: type tags ',{tags}' (stream id {message.args[:1]}); expected "
                "',ss...': a non-empty stream id, then one or more joint names"
            )
            return [Invalid(stream, "arguments", detail)]
        names = cast(tuple[str, ...], message.args[1:])
        known = self._skeletons.get(stream)
        if known is not None and known.joint_names == names:
            return []
        events: list[Event] = []
        if known is not None:
            del self._skeletons[stream]
            self._senders.pop(stream, None)
            events.append(Reset(stream, "skeleton changed"))
        repeated = sorted(name for name, count in Counter(names).items() if count > 1)
        if repeated:
            detail = f"{where}: joint names repeat: {repeated}"
            return [*events, Invalid(stream, "skeleton", detail)]
        try:
            roles = map_roles(names, joint_map=self._joint_map, source=f"{where} stream {stream!r}")
        except SkeletonError as exc:
            return [*events, Invalid(stream, "skeleton", str(exc))]
        if len(self._skeletons) >= MAX_STREAMS:
            detail = f"{where}: more than {MAX_STREAMS} streams; stream {stream!r} is ignored"
            return [*events, Invalid(stream, "streams", detail)]
        self._skeletons[stream] = _Skeleton(names, roles.indices)
        return events

    def _owned(self, event: Event, sender: str) -> Event:
        """``event`` if it is not a frame from a second sender of its stream (module docstring)."""
        if not isinstance(event, Frame):
            return event
        owner, last_s = self._senders.get(event.stream, (sender, -math.inf))
        if owner != sender and event.arrival_s - last_s <= SENDER_HOLD_S:
            detail = (
                f"{sender} {FRAME_ADDRESS}: stream {event.stream!r} frame {event.counter} is "
                f"already sent by {owner}; one sender per stream id"
            )
            return Invalid(event.stream, "other sender", detail)
        self._senders[event.stream] = (sender, event.arrival_s)
        return event

    def _frame(self, message: OscMessage, arrival_s: float, where: str) -> Event:
        stream = self._stream_of(message)
        if message.type_tags not in _FRAME_TAGS:
            detail = (
                f"{where}: type tags ',{message.type_tags}'; expected ',si(d|f)b[b]' (stream id, "
                "frame counter, timestamp, positions[, pelvis quaternion])"
            )
            return Invalid(stream, "arguments", detail)
        counter, t_s = cast(tuple[int, float], message.args[1:3])
        blobs = cast(tuple[bytes, ...], message.args[3:])
        skeleton = self._skeletons.get(stream)
        if skeleton is None:
            detail = f"{where}: frame {counter} of stream {stream!r} before its {SKELETON_ADDRESS}"
            return Invalid(stream, "no skeleton", detail)
        n_joints = len(skeleton.joint_names)
        if len(blobs[0]) != n_joints * 12:
            detail = (
                f"{where}: stream {stream!r} frame {counter}: positions blob of "
                f"{len(blobs[0])} bytes; its skeleton has {n_joints} joints, so "
                f"{n_joints * 12} (joints x 3 float32)"
            )
            return Invalid(stream, "blob length", detail)
        if len(blobs) == 2 and len(blobs[1]) != 16:
            detail = (
                f"{where}: stream {stream!r} frame {counter}: pelvis quaternion blob of "
                f"{len(blobs[1])} bytes; expected 16 (4 float32 x y z w)"
            )
            return Invalid(stream, "blob length", detail)
        positions = _floats(blobs[0], "<f4").reshape(n_joints, 3)[skeleton.role_indices]
        quaternion = _floats(blobs[1], "<f4") if blobs[1:] else None
        if (
            quaternion is not None
            and not _is_unit(quaternion)
            and _is_unit(_floats(blobs[1], ">f4"))
        ):
            detail = (
                f"{where}: stream {stream!r} frame {counter}: the pelvis quaternion is a unit "
                "quaternion only when read as big-endian float32: the sender writes big-endian, "
                "and this format's blobs are little-endian"
            )
            return Invalid(stream, "byte order", detail)
        finite = math.isfinite(t_s) and bool(np.isfinite(positions).all())
        if not finite or (quaternion is not None and not np.isfinite(quaternion).all()):
            detail = (
                f"{where}: stream {stream!r} frame {counter}: a non-finite timestamp ({t_s}), "
                "role-joint position or quaternion component"
            )
            return Invalid(stream, "non-finite", detail)
        rotation = None
        if quaternion is not None:
            norm = float(np.linalg.norm(quaternion))
            if not abs(norm - 1.0) <= QUATERNION_NORM_TOLERANCE:
                detail = (
                    f"{where}: stream {stream!r} frame {counter}: pelvis quaternion of norm "
                    f"{norm:.6g}; must be a unit quaternion (within {QUATERNION_NORM_TOLERANCE})"
                )
                return Invalid(stream, "quaternion", detail)
            rotation = quaternion_to_matrix(quaternion)
        return Frame(stream, float(t_s), arrival_s, counter, positions, rotation)


def _floats(blob: bytes, dtype: str) -> np.ndarray:
    """A blob of float32 as float64 (n,); a signalling NaN becomes a NaN without a warning."""
    with np.errstate(invalid="ignore"):
        return np.frombuffer(blob, dtype=dtype).astype(np.float64)


def _is_unit(quaternion: np.ndarray) -> bool:
    return bool(np.isfinite(quaternion).all()) and (
        abs(float(np.linalg.norm(quaternion)) - 1.0) <= QUATERNION_NORM_TOLERANCE
    )


def quaternion_to_matrix(quaternion: np.ndarray) -> np.ndarray:
    """The rotation matrix (3, 3) of a quaternion (4,) ``x y z w`` of any non-zero norm.

    Active convention: ``R @ v`` turns ``v``; for a joint's global rotation the columns are its
    axes in world, as :func:`~mocap_stream.method.kinematics.forward_kinematics` returns.
    """
    x, y, z, w = quaternion / np.linalg.norm(quaternion)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def encode_skeleton(stream: str, joint_names: Sequence[str]) -> bytes:
    """The ``/mocap/skeleton`` message of ``stream`` with ``joint_names`` (n_joints,)."""
    return encode_message(SKELETON_ADDRESS, "s" * (1 + len(joint_names)), [stream, *joint_names])


def encode_frame(
    stream: str,
    counter: int,
    t_s: float,
    positions: np.ndarray,
    pelvis_quaternion: np.ndarray | None = None,
    *,
    float64_time: bool = True,
) -> bytes:
    """The ``/mocap/frame`` message of one pose.

    Parameters
    ----------
    stream : str
    counter : int
        Frame counter, int32.
    t_s : float
        Sender's timestamp, seconds; sent as float64 (``d``), or float32 (``f``) when
        ``float64_time`` is false.
    positions : ndarray, (n_joints, 3)
        In the skeleton's order; rounded to float32.
    pelvis_quaternion : ndarray (4,) or None
        ``x y z w``, rounded to float32.
    """
    positions = np.asarray(positions, dtype=np.float64)
    if positions.ndim != 2 or positions.shape[1] != 3:
        raise ValueError(f"positions of shape {positions.shape}: need (n_joints, 3)")
    tags = "si" + ("d" if float64_time else "f") + "b"
    args: list[str | int | float | bytes] = [stream, counter, float(t_s)]
    args.append(positions.astype("<f4").tobytes())
    if pelvis_quaternion is not None:
        quaternion = np.asarray(pelvis_quaternion, dtype=np.float64)
        if quaternion.shape != (4,):
            raise ValueError(f"pelvis_quaternion of shape {quaternion.shape}: need (4,)")
        tags += "b"
        args.append(quaternion.astype("<f4").tobytes())
    return encode_message(FRAME_ADDRESS, tags, args)
