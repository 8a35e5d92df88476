"""Marks over OSC: ``/mocap/mark`` in (on any OSC port, and on a ``--control`` port) and out
(``--send``). Pure: messages in, events or bytes out.

::

    in:   /mocap/mark  s label [, s stream]          a mark of that stream, or of every stream
    out:  /mocap/mark  s label, s stream, d t_s      one per stamped stream: its time of the mark

A mark's moment is each performer's last frame time when it arrives (see
:class:`~mocap_stream.live.frames.Mark`), so the sender needs no clock of the performers'.
:class:`ControlDecoder` reads the marks of a control port, which takes no frames. A label or a
stream id longer than :data:`MAX_LABEL_CHARS`, an empty one, or other argument types make an
``Invalid(..., "arguments", ...)`` naming the sender.
"""

from __future__ import annotations

from typing import cast

from mocap_stream.adapters.decoder import unparsable
from mocap_stream.adapters.osc.wire import OscMessage, encode_message, iter_messages, parse_packet
from mocap_stream.errors import DecodeError
from mocap_stream.live.frames import Event, Invalid, Mark

MARK_ADDRESS = "/mocap/mark"
MAX_LABEL_CHARS = 200  # a label is a few words; a longer one is a mistake, not a mark


def decode_mark(message: OscMessage, arrival_s: float, where: str, source: str) -> Event:
    """The mark a ``/mocap/mark`` message says, or why it says none.

    Parameters
    ----------
    message : OscMessage
    arrival_s : float
        ``time.monotonic()`` seconds.
    where : str
        ``"host:port /mocap/mark"``, for the detail of an Invalid.
    source : str
        The source's name: the stream of an Invalid.
    """
    tags = message.type_tags
    texts = cast(tuple[str, ...], message.args)
    if tags not in ("s", "ss") or not all(0 < len(t) <= MAX_LABEL_CHARS for t in texts):
        detail = (
            f"{where}: type tags ',{tags}' {list(message.args)!r:.80}; expected ',s[s]': a "
            f"label, then optionally a stream id, each of 1 to {MAX_LABEL_CHARS} characters"
        )
        stream = texts[1] if tags == "ss" and texts[1] else source
        return Invalid(stream, "arguments", detail)
    return Mark(texts[1] if tags == "ss" else None, texts[0], arrival_s)


def encode_mark_request(label: str, stream: str | None = None) -> bytes:
    """The incoming ``/mocap/mark`` a sender sends: ``label``, of ``stream`` or of every stream."""
    if stream is None:
        return encode_message(MARK_ADDRESS, "s", [label])
    return encode_message(MARK_ADDRESS, "ss", [label, stream])


def encode_mark(label: str, stream: str, t_s: float) -> bytes:
    """The outgoing ``/mocap/mark`` of one stream's moment of a mark."""
    return encode_message(MARK_ADDRESS, "ssd", [label, stream, float(t_s)])


class ControlDecoder:
    """The decoder of a control port: ``/mocap/mark`` only; anything else is an Invalid.

    Parameters
    ----------
    source : str
        The port's name (its URL), the stream of every Invalid.
    """

    def __init__(self, *, source: str = "control") -> None:
        self.source = source

    def decode(self, datagram: bytes, arrival_s: float, sender: str) -> list[Event]:
        try:
            packet = parse_packet(datagram)
        except DecodeError as exc:
            return [unparsable(self.source, datagram, sender, exc)]
        events: list[Event] = []
        for message in iter_messages(packet):
            where = f"{sender} {message.address}"
            if message.address == MARK_ADDRESS:
                events.append(decode_mark(message, arrival_s, where, self.source))
            else:
                detail = f"{where}: a control port reads {MARK_ADDRESS} only"
                events.append(Invalid(self.source, "unknown address", detail))
        return events
