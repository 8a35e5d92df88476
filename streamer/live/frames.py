"""What a live source hands the engine: frames, notices of bad input, stream resets and marks.

Every source (a BVH replay, an OSC port, a serial line, a recording) is a :class:`Source`: it is
started, yields :data:`Event` objects asynchronously, and is closed. The engine does not know
which kind it is. Pure data here; no sockets, files or clocks.

Shapes: positions ``(n_roles, 3)`` float64 in :data:`~mocap_stream.method.skeleton.ROLES` order, in
the source's length unit; pelvis_rotation ``(3, 3)`` (columns are the pelvis's axes in world).
"""

from __future__ import annotations

import abc
import math
from collections.abc import AsyncIterator, Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True, eq=False)
class Frame:
    """One skeleton pose of one performer.

    Attributes
    ----------
    stream : str
        Stream id: one performer (a sender's id, or the source's name for a file).
    t_s : float
        The sender's timestamp, seconds; the features depend on these times only.
    arrival_s : float
        When it reached this process, ``time.monotonic()`` seconds (for latency).
    counter : int or None
        The sender's frame counter, where it has one.
    positions : ndarray, (n_roles, 3)
    pelvis_rotation : ndarray (3, 3) or None
        The pelvis joint's global rotation where the source knows it; else the engine estimates
        it from the hips and neck.
    """

    stream: str
    t_s: float
    arrival_s: float
    counter: int | None
    positions: np.ndarray
    pelvis_rotation: np.ndarray | None = None


# The Invalid reason of datagrams the kernel dropped before this process read them (the
# computer is too busy); its count is how many.
KERNEL_DROPPED = "kernel dropped"


@dataclass(frozen=True)
class Invalid:
    """Input a source could not use (counted per stream and reason, never fatal).

    Attributes
    ----------
    stream : str
        The stream it was meant for, or the source's name when that cannot be told.
    reason : str
        A short, stable key such as ``"unparseable"``, ``"no skeleton"``, ``"blob length"``.
    detail : str
        What was wrong and where (address, sender, byte offset), for the log.
    count : int
        How many inputs it stands for (1, or the datagrams the kernel dropped in one turn).
    """

    stream: str
    reason: str
    detail: str
    count: int = 1


@dataclass(frozen=True)
class Reset:
    """A stream starts again from nothing (its skeleton changed, its sender restarted)."""

    stream: str
    reason: str


@dataclass(frozen=True)
class Mark:
    """A label at a moment of one performer's time, or of every performer's.

    A mark's moment is taken on the performers' own clocks: the time of each stream's last
    frame before the mark arrived (:class:`MarkTimes` fills ``times_s`` as the events pass).

    Attributes
    ----------
    stream : str or None
        The performer it is for; None for all of them.
    label : str
        What it says ("section B").
    arrival_s : float
        When it reached this process, ``time.monotonic()`` seconds.
    times_s : mapping of str to float, or None
        Per stream: its last frame's sender time, seconds, when the mark arrived (the named
        stream's only, or every stream's for a mark of all); empty for a stream that had had no
        frame yet; None until stamped.
    """

    stream: str | None
    label: str
    arrival_s: float
    times_s: Mapping[str, float] | None = None


Event = Frame | Invalid | Reset | Mark


def mark_dict(mark: Mark) -> dict[str, Any]:
    """The JSON record of a mark (``watch --json``, the viewer's ``mark``): ``stream`` (None:
    every performer), ``label``, and ``times_s``, each stamped stream's time of the mark in
    seconds."""
    return {"stream": mark.stream, "label": mark.label, "times_s": dict(mark.times_s or {})}


class MarkTimes:
    """Each stream's last frame time, for the marks that pass by (pure bookkeeping).

    :meth:`see` takes every event in the order a source yields it and returns it, a mark with
    its ``times_s`` filled in (a mark stamped already, a replayed one, is left as it is).
    """

    def __init__(self) -> None:
        self.latest_s: dict[str, float] = {}  # stream -> its last finite frame time, seconds

    def see(self, event: Event) -> Event:
        if isinstance(event, Frame):
            if math.isfinite(event.t_s):
                self.latest_s[event.stream] = event.t_s
        elif isinstance(event, Reset):
            self.latest_s.pop(event.stream, None)
        elif isinstance(event, Mark) and event.times_s is None:
            if event.stream is None:
                times_s = dict(self.latest_s)
            else:
                known = event.stream in self.latest_s
                times_s = {event.stream: self.latest_s[event.stream]} if known else {}
            return Mark(event.stream, event.label, event.arrival_s, times_s)
        return event


PacketTap = Callable[[bytes, float, str], None]  # packet, arrival (monotonic s), sender


@dataclass(frozen=True, eq=False)
class Skeleton:
    """The joints a stream's sender declared, and which fills each role (for recordings).

    Attributes
    ----------
    joint_names : tuple of str, (n_joints,)
    role_joints : ndarray of int, (n_roles,)
        Index into ``joint_names`` of each role's joint, in ROLES order.
    """

    joint_names: tuple[str, ...]
    role_joints: np.ndarray


class Source(abc.ABC):
    """A live input: ``await start()``, then ``async for event in events()``, then ``close()``.

    ``start`` raises :class:`~mocap_stream.errors.SourceError` naming the source when it cannot
    begin (a missing file, a port in use). ``events`` ends when the source is exhausted (a file
    played once) or closed.
    """

    name: str
    # A source of marks only (the keyboard, a control port): it runs beside the others, and the
    # run ends when they have ended.
    auxiliary: bool = False

    @abc.abstractmethod
    async def start(self) -> None: ...

    @abc.abstractmethod
    def events(self) -> AsyncIterator[Event]: ...

    @abc.abstractmethod
    async def close(self) -> None: ...

    def opened(self) -> str:
        """What a command says once the source has started: where it listens or what it reads
        (``listening on osc://127.0.0.1:9000 (vmc)``), so that a user knows to start sending."""
        return f"{self.name}: open"

    def skeleton(self, stream: str) -> Skeleton | None:
        """The skeleton ``stream`` has now, where the source knows it (a recorder writes it down
        as the stream starts); None by default."""
        return None

    def tap_packets(self, tap: PacketTap) -> bool:
        """Hand every packet this source receives (a datagram, a serial packet) to ``tap`` as
        it arrives, before decoding; False, by default, for a source without packets."""
        return False
