"""OSCeleton's messages (a Kinect skeleton through OpenNI/NITE) -> frames. Pure.

What OSCeleton sends (its README and source; default port 7110)::

    /new_user   i user        /new_skel  i user        /lost_user  i user
    /joint      s name, i user, f x, f y, f z

Each user of each sender (``"host:port user N"``) is its own stream. There is no frame marker: a
user's joint set is the joints that arrive before the first one comes again, and from then on a
frame is complete when every joint of the set has arrived once since the last frame. A joint that
comes again before that (OSCeleton leaves out joints it tracks with low confidence) drops the
unfinished frame, counted as ``incomplete frame``. A frame's time is its bundle's time tag where
the sender stamps one, else the arrival of its last joint (OSCeleton sends "immediately").

Coordinates: by default OSCeleton scales OpenNI's millimetres into x = (1280 - X) / 2560,
y = (960 - Y) / 1920, z = Z / 1280 (hence its "x, y in [0, 1], z in [0, 7]"); ``format=osceleton``
undoes that, so that the skeleton keeps its proportions (z would count twice as much as x).
``format=osceleton-raw`` reads the millimetres OSCeleton sends with ``-xr`` as they are. Other
multipliers or offsets (``-mx``, ``-ox``...) would distort the features and must not be given.

The skeleton has no fingers or toes: the ``openni`` layout fills the fingers with the hands and
the toes with the feet (README, "OSCeleton's skeleton", says what that does to the points).

==================  ==========================================================================
reason              what was wrong
==================  ==========================================================================
``unparseable``     not an OSC packet
``unknown address`` an address other than the four above and ``/mocap/mark`` (:mod:`.marks`)
``arguments``       too few or mistyped arguments
``extra arguments`` more arguments than those read (used; the rest ignored)
``skeleton``        a joint set that cannot fill the roles
``streams``         a new user beyond :data:`MAX_STREAMS`
``incomplete frame`` a joint came again before the frame had every joint
``non-finite``      a NaN or infinite coordinate
==================  ==========================================================================
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import cast

import numpy as np
from mocap_stream.adapters.decoder import unparsable
from mocap_stream.adapters.osc.marks import MARK_ADDRESS, decode_mark
from mocap_stream.adapters.osc.wire import (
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
from mocap_stream.method.skeleton import map_roles

JOINT_ADDRESS = "/joint"
USER_ADDRESSES = ("/new_user", "/new_skel", "/lost_user")
MAX_STREAMS = 64  # users kept per decoder
# OSCeleton's default scaling of OpenNI millimetres: mm = offset + scale * normalised
_OFFSET_MM = np.array([1280.0, 960.0, 0.0])
_SCALE_MM = np.array([-2560.0, -1920.0, 1280.0])
# the joints OSCeleton sends for a tracked user (NITE tracks neither collars, wrists nor fingertips)
JOINTS = (
    "head neck torso l_shoulder l_elbow l_hand r_shoulder r_elbow r_hand "
    "l_hip l_knee l_foot r_hip r_knee r_foot"
).split()


@dataclass
class _User:
    joints: frozenset[str] | None = None  # None until the first joint comes again
    role_indices: np.ndarray | None = None  # (n_roles,) into sorted(joints)
    pending: dict[str, tuple[float, float, float]] = field(default_factory=dict)
    pending_t_s: float = 0.0  # the frame's time: of its last joint
    pending_arrival_s: float = 0.0


class OsceletonDecoder:
    """Per-user joint sets and the decoding of OSCeleton datagrams into events.

    Parameters
    ----------
    source : str
        The source's name: the stream of input that names no user.
    raw : bool
        Coordinates are OpenNI millimetres (``-xr``), not OSCeleton's default scaling.
    """

    def __init__(self, *, source: str = "osc", raw: bool = False) -> None:
        self.source = source
        self.raw = raw
        self._users: dict[str, _User] = {}

    def decode(self, datagram: bytes, arrival_s: float, sender: str) -> list[Event]:
        """Events of one datagram, in order (``arrival_s`` in ``time.monotonic()`` seconds)."""
        try:
            packet = parse_packet(datagram)
        except DecodeError as exc:
            return [unparsable(self.source, datagram, sender, exc)]
        tag = packet.time_tag if isinstance(packet, OscBundle) else IMMEDIATELY
        t_s = tag / (1 << 32) if tag != IMMEDIATELY else arrival_s  # only 1 means "now"
        tally, events = Tally(), []
        for message in iter_messages(packet):
            where = f"{sender} {message.address}"
            if message.address == JOINT_ADDRESS:
                events += self._joint(message, sender, where, t_s, arrival_s, tally)
            elif message.address in USER_ADDRESSES:
                events += self._user_message(message, sender, where, tally)
            elif message.address == MARK_ADDRESS:
                events.append(decode_mark(message, arrival_s, where, self.source))
            else:
                tally.add(self.source, "unknown address", f"{where}: not an OSCeleton address")
        return events + tally.events()

    def _user_message(
        self, message: OscMessage, sender: str, where: str, tally: Tally
    ) -> list[Event]:
        tags = message.type_tags
        if tags[:1] != "i":
            tally.add(self.source, "arguments", f"{where}: type tags ',{tags}'; expected ',i'")
            return []
        stream = f"{sender} user {cast(int, message.args[0])}"
        if len(tags) > 1:
            tally.add(stream, "extra arguments", f"{where}: type tags ',{tags}'; read ',i'")
        if message.address == "/new_skel" or self._users.pop(stream, None) is None:
            return []
        return [Reset(stream, "lost user" if message.address == "/lost_user" else "new user")]

    def _joint(
        self,
        message: OscMessage,
        sender: str,
        where: str,
        t_s: float,
        arrival_s: float,
        tally: Tally,
    ) -> list[Event]:
        tags = message.type_tags
        stream = f"{sender} user {cast(int, message.args[1])}" if tags[:2] == "si" else self.source
        if tags[:5] != "sifff":
            detail = f"{where}: type tags ',{tags}'; expected ',sifff' (joint, user, x, y, z)"
            tally.add(stream, "arguments", detail)
            return []
        if len(tags) > 5:
            tally.add(stream, "extra arguments", f"{where}: type tags ',{tags}'; read ',sifff'")
        name = cast(str, message.args[0])
        xyz = cast(tuple[float, float, float], message.args[2:5])
        user = self._users.get(stream)
        if user is None:
            if len(self._users) >= MAX_STREAMS:
                detail = f"{where}: more than {MAX_STREAMS} users; {stream!r} is ignored"
                tally.add(self.source, "streams", detail)
                return []
            user = self._users[stream] = _User()
        events: list[Event] = []
        if user.joints is None:
            if name in user.pending:  # the first cycle is over: it is the joint set
                events += self._learn(user, stream, where)
                user.pending = {}
        elif name not in user.joints:
            return []  # a joint outside the set (tracked now and then): not needed
        elif name in user.pending:
            missing = sorted(user.joints - user.pending.keys())
            detail = f"{where}: {name!r} came again before {missing} of {stream!r}"
            events.append(Invalid(stream, "incomplete frame", detail))
            user.pending = {}
        user.pending[name] = xyz
        user.pending_t_s, user.pending_arrival_s = t_s, arrival_s
        if user.joints is not None and len(user.pending) == len(user.joints):
            events.append(self._frame(user, stream, where))
        return events

    def _learn(self, user: _User, stream: str, where: str) -> list[Event]:
        """Take the pending joints as the user's set; the first frame if they fill the roles."""
        names = sorted(user.pending)
        try:
            roles = map_roles(names, source=f"{where} {stream!r}")
        except SkeletonError as exc:
            return [Invalid(stream, "skeleton", str(exc))]
        user.joints, user.role_indices = frozenset(names), roles.indices
        return [self._frame(user, stream, where)]

    def _frame(self, user: _User, stream: str, where: str) -> Event:
        assert user.joints is not None and user.role_indices is not None
        xyz = np.array([user.pending.pop(name) for name in sorted(user.joints)])
        if not np.isfinite(xyz).all():
            return Invalid(stream, "non-finite", f"{where}: a NaN or infinite coordinate")
        mm = xyz if self.raw else _OFFSET_MM + _SCALE_MM * xyz
        return Frame(
            stream, user.pending_t_s, user.pending_arrival_s, None, mm[user.role_indices], None
        )


def encode_joints(
    user: int,
    names: Sequence[str],
    positions_mm: np.ndarray,
    *,
    raw: bool = False,
    time_tag: int = IMMEDIATELY,
) -> bytes:
    """One frame as OSCeleton sends it: a bundle of ``/joint`` messages.

    Parameters
    ----------
    user : int
    names : sequence of str, (n_joints,)
    positions_mm : ndarray, (n_joints, 3)
        OpenNI millimetres; scaled as OSCeleton scales them unless ``raw``; float32 on the wire.
    time_tag : int
        OSCeleton itself sends "immediately"; a stamp carries the sender's frame time.
    """
    scaled = positions_mm if raw else (positions_mm - _OFFSET_MM) / _SCALE_MM
    messages = [
        encode_message(JOINT_ADDRESS, "sifff", [name, user, *xyz])
        for name, xyz in zip(names, scaled.tolist(), strict=True)
    ]
    return encode_bundle(messages, time_tag=time_tag)


def encode_user(address: str, user: int) -> bytes:
    """``/new_user``, ``/new_skel`` or ``/lost_user`` of ``user``."""
    if address not in USER_ADDRESSES:
        raise ValueError(f"address {address!r} must be one of {USER_ADDRESSES}")
    return encode_message(address, "i", [user])
