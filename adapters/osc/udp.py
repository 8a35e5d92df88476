"""OSC over UDP: a listening source, and a sender. Thin asyncio layers; decoding is elsewhere.

:class:`OscUdpSource` binds a UDP port (127.0.0.1 unless told otherwise; any other address
prints a one-line warning on stderr when bound), hands each datagram to
a pure decoder (such as :class:`~mocap_stream.adapters.osc.native.NativeDecoder`) as it arrives,
and queues the events for :meth:`OscUdpSource.events`. It reads its own socket (python-osc's
servers drop unparseable datagrams without a word, and its default dispatcher withholds bundles
stamped with a future time tag): each time the socket is readable it takes every datagram waiting,
up to :data:`RECEIVE_PER_TURN` (a bound, so that the viewer's pages are not kept waiting), so
that the engine gets them as one round.

Kernel drops: on Linux the socket asks for SO_RXQ_OVFL, the count of datagrams the kernel dropped
because the socket's buffer was full (this process was not reading fast enough: the computer is
too busy). Each turn that finds the count grown yields one ``Invalid(source name, "kernel
dropped", "N datagrams dropped ...", count=N)``; the total is :attr:`OscUdpSource.kernel_dropped`.

Overflow: the queue holds ``queue_size`` events (default :data:`QUEUE_SIZE`). While it is full,
new frames and Invalid events are dropped and counted per stream in
:attr:`OscUdpSource.dropped`. Where the stream goes on (the first event that finds room, or
:meth:`~OscUdpSource.close`), each stream that lost events gets one ``Invalid(stream, "queue
full", "N events dropped ...")``: one per overflow, the exact count in its detail and in
``dropped``. Resets are never dropped.
"""

from __future__ import annotations

import asyncio
import errno
import socket
import struct
import sys
import time
from collections.abc import AsyncIterator

from mocap_stream.adapters.addresses import exposure_warning
from mocap_stream.adapters.decoder import Decoder
from mocap_stream.errors import SourceError
from mocap_stream.live.frames import (
    KERNEL_DROPPED,
    Event,
    Invalid,
    PacketTap,
    Reset,
    Skeleton,
    Source,
)

QUEUE_SIZE = 10_000  # events; at 120 Hz, 32 streams fill it in 2.6 s of a stalled reader
# Asked of the kernel so that bursts wait in the socket rather than being lost; Linux grants at
# most net.core.rmem_max (the default buffer, about 200 kB, holds some 150 datagrams on loopback).
RECEIVE_BUFFER_BYTES = 4 * 1024 * 1024
RECEIVE_PER_TURN = 64  # datagrams read each time the socket is readable; then others (pages) run
MAX_DATAGRAM_BYTES = 65_535
# Linux's SO_RXQ_OVFL (40 where the socket module lacks the name): each datagram read then
# carries the socket's count of datagrams dropped so far, as a uint32.
SO_RXQ_OVFL = getattr(socket, "SO_RXQ_OVFL", 40)


class OscUdpSource(Source):
    """Listen on ``host:port`` for OSC datagrams and yield the decoder's events.

    Parameters
    ----------
    host : str
        Address to bind; 127.0.0.1 keeps the port private to this machine.
    port : int
        UDP port; 0 picks a free one (see :attr:`port` after :meth:`start`).
    decoder : Decoder
    name : str, optional
        For messages; default ``osc://HOST:PORT``.
    format : str, optional
        The decoder's format, for the line that says where the source listens.
    queue_size : int
        Events held for a reader that falls behind.
    receive_buffer_bytes : int
        The socket buffer asked of the kernel (SO_RCVBUF), bytes.
    """

    def __init__(
        self,
        host: str,
        port: int,
        decoder: Decoder,
        *,
        name: str | None = None,
        format: str | None = None,
        queue_size: int = QUEUE_SIZE,
        receive_buffer_bytes: int = RECEIVE_BUFFER_BYTES,
    ) -> None:
        self.host, self.requested_port, self.format = host, port, format
        self.name = name or f"osc://{host}:{port}"
        self.decoder, self.queue_size = decoder, queue_size
        self.receive_buffer_bytes = receive_buffer_bytes
        self.dropped: dict[str, int] = {}  # stream -> events lost to a full queue, in total
        self.kernel_dropped = 0  # datagrams the kernel dropped (SO_RXQ_OVFL), in total
        self._unreported: dict[str, int] = {}  # stream -> lost since its last "queue full"
        self._queue: asyncio.Queue[Event | None] = asyncio.Queue()  # None: closed
        self._sock: socket.socket | None = None
        self._packet_tap: PacketTap | None = None

    @property
    def port(self) -> int:
        """The bound UDP port (after :meth:`start`)."""
        if self._sock is None:
            raise RuntimeError(f"{self.name}: not started")
        return int(self._sock.getsockname()[1])

    async def start(self) -> None:
        """Bind the port; SourceError naming the URL if it cannot (port in use, bad address)."""
        loop = asyncio.get_running_loop()
        try:
            infos = await loop.getaddrinfo(
                self.host, self.requested_port, type=socket.SOCK_DGRAM, flags=socket.AI_PASSIVE
            )
            family, _, _, _, address = infos[0]
            sock = socket.socket(family, socket.SOCK_DGRAM)
            try:
                sock.setblocking(False)
                sock.bind(address)
            except OSError:
                sock.close()
                raise
        except OSError as exc:
            if exc.errno == errno.EADDRINUSE:
                raise SourceError(
                    f"{self.name}: port in use (another program listens on UDP port "
                    f"{self.requested_port}; stop it or choose another port)"
                ) from exc
            raise SourceError(f"{self.name}: cannot listen: {exc.strerror or exc}") from exc
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, self.receive_buffer_bytes)
        try:
            sock.setsockopt(socket.SOL_SOCKET, SO_RXQ_OVFL, 1)
        except OSError:
            pass  # not Linux: kernel drops go uncounted
        self._sock = sock
        loop.add_reader(sock.fileno(), self._readable)
        scheme = self.name.partition("://")[0] if "://" in self.name else "osc"  # rokoko://, mvn://
        private = f"give {scheme}://127.0.0.1:PORT to keep it private"
        warning = exposure_warning(self.host, f"the source {self.name}", private)
        if warning is not None:
            print(f"mocap-stream: {warning}", file=sys.stderr)

    def opened(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        format_ = f" ({self.format})" if self.format else ""
        return f"listening on osc://{host}:{self.port}{format_}"

    async def events(self) -> AsyncIterator[Event]:
        """Events as datagrams arrive, until :meth:`close`."""
        while (event := await self._queue.get()) is not None:
            yield event

    async def close(self) -> None:
        if self._sock is not None:
            asyncio.get_running_loop().remove_reader(self._sock.fileno())
            self._sock.close()
            self._sock = None
        self._report_drops()
        self._queue.put_nowait(None)

    def skeleton(self, stream: str) -> Skeleton | None:
        """The decoder's skeleton of ``stream``, for decoders that keep one."""
        lookup = getattr(self.decoder, "skeleton", None)
        return None if lookup is None else lookup(stream)

    def tap_packets(self, tap: PacketTap) -> bool:
        self._packet_tap = tap
        return True

    def _readable(self) -> None:
        """Every datagram waiting, up to :data:`RECEIVE_PER_TURN`, and the kernel's drop count."""
        assert self._sock is not None
        dropped_before = total = self.kernel_dropped
        for _ in range(RECEIVE_PER_TURN):
            try:
                datagram, ancillary, _, address = self._sock.recvmsg(
                    MAX_DATAGRAM_BYTES, socket.CMSG_SPACE(4)
                )
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                continue  # an ICMP error for an earlier send; a listening socket sends nothing
            for level, kind, data in ancillary:
                if level == socket.SOL_SOCKET and kind == SO_RXQ_OVFL and len(data) >= 4:
                    total = max(total, struct.unpack("=I", data[:4])[0])
            self._received(datagram, f"{address[0]}:{address[1]}")
        if total > dropped_before:
            self.kernel_dropped = total
            detail = (
                f"{self.name}: {total - dropped_before} datagrams dropped by the kernel "
                f"({total} in all): this process did not read them in time; the computer is "
                "too busy"
            )
            notice = Invalid(self.name, KERNEL_DROPPED, detail, count=total - dropped_before)
            self._queue.put_nowait(notice)

    def _received(self, datagram: bytes, sender: str) -> None:
        arrival_s = time.monotonic()
        if self._packet_tap is not None:
            self._packet_tap(datagram, arrival_s, sender)
        for event in self.decoder.decode(datagram, arrival_s, sender):
            room = self._queue.qsize() < self.queue_size
            if room:
                self._report_drops()
            if room or isinstance(event, Reset):
                self._queue.put_nowait(event)
            else:  # a mark of every performer is counted under the source's name
                stream = event.stream or self.name
                self.dropped[stream] = self.dropped.get(stream, 0) + 1
                self._unreported[stream] = self._unreported.get(stream, 0) + 1

    def _report_drops(self) -> None:
        for stream, count in self._unreported.items():
            detail = f"{self.name}: {count} events dropped: the reader fell behind"
            self._queue.put_nowait(Invalid(stream, "queue full", detail))
        self._unreported.clear()


class OscUdpSender:
    """Send datagrams to ``host:port`` from an unconnected socket.

    Unconnected, so that a receiver that is not (yet) listening costs nothing: no ICMP
    "port unreachable" error comes back to stop the sender.
    """

    def __init__(self, transport: asyncio.DatagramTransport, address: tuple[str, int]) -> None:
        self._transport, self.address = transport, address

    @classmethod
    async def open(cls, host: str, port: int, *, name: str) -> OscUdpSender:
        """Resolve ``host`` and open a socket; SourceError naming ``name`` if it cannot."""
        loop = asyncio.get_running_loop()
        try:
            infos = await loop.getaddrinfo(host, port, type=socket.SOCK_DGRAM)
            family, _, _, _, address = infos[0]
            transport, _ = await loop.create_datagram_endpoint(
                asyncio.DatagramProtocol, family=family
            )
        except OSError as exc:
            raise SourceError(f"{name}: cannot send there: {exc.strerror or exc}") from exc
        return cls(transport, (str(address[0]), int(address[1])))

    def send(self, datagram: bytes) -> None:
        self._transport.sendto(datagram, self.address)

    def close(self) -> None:
        self._transport.close()
