"""What a transport needs of a wire decoder, and the Invalid of a datagram that does not parse.
Pure.

A datagram transport (UDP) hands each datagram to a :class:`Decoder`; a stream transport (a
serial line) hands it the bytes as they come, and tells it with ``cut()`` when the stream broke.
"""

from __future__ import annotations

from typing import Protocol

from mocap_stream.errors import DecodeError
from mocap_stream.live.frames import Event, Invalid


class Decoder(Protocol):
    """Bytes in, events out; never raises for bad input (pure: no sockets, no clocks)."""

    def decode(self, datagram: bytes, arrival_s: float, sender: str) -> list[Event]: ...


class StreamDecoder(Decoder, Protocol):
    """A decoder of a byte stream: ``decode`` takes any chunk of it."""

    def cut(self) -> list[Event]:
        """The stream broke: forget any unfinished packet or line (an Invalid if there was)."""


def unparsable(stream: str, datagram: bytes, sender: str, exc: DecodeError) -> Invalid:
    """The Invalid of ``datagram`` from ``sender`` that did not parse: its size and ``exc``."""
    return Invalid(stream, exc.reason, f"{sender}: datagram of {len(datagram)} bytes: {exc}")
