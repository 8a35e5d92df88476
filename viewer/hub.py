"""The fan-out hub: the :class:`~mocap_stream.live.sinks.Sink` the engine puts results into,
and every connected page's share of them. Writes to the pages' sockets; binds nothing (the
server, :mod:`.server`, hands it each page's connection).

:class:`ViewerHub` is a :class:`~mocap_stream.live.sinks.Sink`: the engine puts results into it
and never waits. ``put`` only keeps the newest item per stream and kind, and schedules a fan-out a
moment later (:data:`QUIET_S` after the last put, at most :data:`MAX_WAIT_S` after the first), so
that the points of a hop's streams go out together. The fan-out encodes each message once and hands
a page that keeps up all its new messages in one write; a page that lags gets them in its
latest-value slots (one per stream and message type), so it skips points instead of queueing them. A
page whose socket takes nothing for ``stall_s`` seconds is dropped. A page may send
:data:`MAX_CONTROLS_PER_S` controls a second (bursts of :data:`CONTROL_BURST`) of at most 4 KiB;
more closes that page only.

A page's ``mark`` control, its label checked, goes into the engine through :class:`PageMarks`
(refused to that page alone, with why, when the label is wrong or nothing live runs); every
stamped mark the engine puts, from any route, goes to every page, each one, paused or not.
"""

from __future__ import annotations

import asyncio
import collections
import socket
from dataclasses import dataclass, field
from typing import Any

from mocap_stream.live.frames import Mark
from mocap_stream.live.results import Result, State, StreamStatus
from mocap_stream.live.sinks import Sink
from mocap_stream.method.windows import WindowConfig
from mocap_stream.viewer import protocol
from mocap_stream.viewer.marks import PageMarks
from websockets.asyncio.server import ServerConnection
from websockets.exceptions import ConnectionClosed
from websockets.frames import Frame, Opcode
from websockets.protocol import State as WsState

STALL_S = 10.0  # a page whose socket accepts nothing for this long is dropped
SEND_BUFFER_BYTES = 16 * 1024  # per page, in the kernel and in websockets: a short backlog
# A fan-out waits until no result has come for QUIET_S seconds (the engine scores streams whose
# windows end together about a millisecond apart), but never longer than MAX_WAIT_S after the
# first: one write per page then carries them all.
QUIET_S = 0.002
MAX_WAIT_S = 0.010
MAX_IGNORED = 50  # messages that are not controls, before the page is closed as abusive
# A person clicks a few times a second; a page sending more is a program: it is closed.
MAX_CONTROLS_PER_S = 20.0
CONTROL_BURST = 40.0


@dataclass(eq=False)
class _Page:
    """One connected page: its pending messages, latest only per key, and its controls."""

    connection: ServerConnection
    pending: dict[tuple[str, str], str] = field(default_factory=dict)
    wake: asyncio.Event = field(default_factory=asyncio.Event)
    selected: str | None = None
    paused: bool = False
    ignored: int = 0
    sending: bool = False  # its writer is inside a send
    budget: float = CONTROL_BURST  # messages it may still send now (refilled with time)
    budget_at_s: float = 0.0  # the loop's time the budget was counted at

    @property
    def ready(self) -> bool:
        """Nothing is waiting for this page and its socket takes data: write at once."""
        return (
            not self.pending
            and not self.sending
            and self.connection.transport.get_write_buffer_size() < SEND_BUFFER_BYTES
        )

    def offer(self, key: tuple[str, str], text: str) -> None:
        self.pending.pop(key, None)  # the newest goes last, replacing any older of its key
        self.pending[key] = text
        self.wake.set()

    def take(self) -> list[str]:
        batch = list(self.pending.values())
        self.pending.clear()
        self.wake.clear()
        return batch

    def write_now(self, frames: bytes) -> None:
        """Hand whole websocket ``frames`` (:func:`text_frame`) to the socket, without waiting
        (the caller has checked :attr:`ready`).

        This writes to the transport, below websockets' public API, on purpose: its
        ``broadcast`` frames and writes each message to each page apart (one frame build and
        one write per page per message, where this joins a page's messages into one write of
        frames built once). Measured on 2 shared cores at 200 pages, 8 points a fan-out: the
        fan-out step took 3.6 / 3.9 ms median here against 91 / 59 ms with ``broadcast``
        (load average 4 to 7.7), and ``benchmarks/fanout.py --mode hub --seconds 5`` gave
        14 ms median at 200 pages here against 157 ms. So websockets is pinned in
        pyproject.toml to the releases this was tested with (17.x), whose server frames are
        unmasked and, with ``compression=None``, carry no extension."""
        if frames and self.connection.state is WsState.OPEN:  # else closing: about to be removed
            self.connection.transport.write(frames)


def text_frame(text: str) -> bytes:
    """``text`` as a websocket text message on the wire from this server: built once for every
    page, as a server's frames are unmasked and this one negotiates no extension (no
    compression), so every page's bytes are the same."""
    return Frame(Opcode.TEXT, text.encode()).serialize(mask=False, extensions=[])


class ViewerHub(Sink):
    """Fans results out to every connected page without making the engine wait.

    ``put`` must be called on the event loop's thread (the engine runs there; from another
    thread, use ``loop.call_soon_threadsafe(hub.put, item)``). Each message is encoded once, in
    the fan-out, and shared by every page.

    Parameters
    ----------
    archive : dict
        The hello's archive scene (:func:`mocap_stream.viewer.scene.archive_scene`).
    config : WindowConfig or None
        The engine's configuration; None when nothing live runs (``mocap-stream view``).
    stall_s : float
        A page whose socket accepts nothing for this long is dropped, seconds.
    marks : PageMarks or None
        Where the pages' marks go (a source of the engine's); None: the pages cannot mark.
    """

    def __init__(
        self,
        archive: dict[str, Any],
        *,
        config: WindowConfig | None = None,
        stall_s: float = STALL_S,
        marks: PageMarks | None = None,
    ) -> None:
        self.archive = archive
        self.config = config
        self.stall_s = stall_s
        self.marks = marks
        self._marks: collections.deque[Mark] = collections.deque(maxlen=protocol.MAX_HELLO_MARKS)
        self._n_marks = 0  # marks fanned out so far: each one's slot key on a page
        self.refused_marks = 0  # page marks refused (a wrong label, nothing live)
        self._pages: set[_Page] = set()
        self._streams: dict[str, dict[str, str]] = {}
        self._latest: dict[tuple[str, str], str] = {}
        self._hello: str | None = None  # the encoded hello, until the streams change
        self._spectra: dict[str, tuple[Result, str]] = {}  # per stream: its last spectrum's text
        self._results: dict[str, Result] = {}
        self._fresh: dict[tuple[str, str], Result | StreamStatus] = {}  # put since the fan-out
        self._fan_out_at: asyncio.TimerHandle | None = None
        self._first_fresh_s = 0.0  # the loop's time of the oldest item waiting
        self.dropped_pages = 0  # stalled pages dropped so far
        self.ignored_messages = 0  # page messages that were not controls
        self.closed_for_rate = 0  # pages closed for sending too many messages a second

    @property
    def n_pages(self) -> int:
        return len(self._pages)

    def put(self, item: Result | StreamStatus) -> None:
        """Keep ``item`` for the next fan-out (the newest per stream and kind); returns at once."""
        if isinstance(item, StreamStatus):
            key = ("stream", item.stream)
            self._streams[item.stream] = {
                "stream": item.stream, "state": item.state, "reason": item.reason
            }  # fmt: skip
            self._hello = None
        else:
            key = ("point", item.stream)
            if item.stream not in self._streams:
                self._streams[item.stream] = {
                    "stream": item.stream, "state": State.LIVE, "reason": ""
                }  # fmt: skip
                self._hello = None
            self._results[item.stream] = item
        self._fresh.pop(key, None)  # the newest goes last
        self._fresh[key] = item
        loop = asyncio.get_running_loop()
        now_s = loop.time()
        if self._fan_out_at is None:
            self._first_fresh_s = now_s
        else:
            self._fan_out_at.cancel()
        due_s = min(now_s + QUIET_S, self._first_fresh_s + MAX_WAIT_S)
        self._fan_out_at = loop.call_at(due_s, self._fan_out)

    def _fan_out(self) -> None:
        """Encode what was put since the last fan-out, once, and offer it to every page:
        statuses and points first, then each page's selected spectrum."""
        self._fan_out_at = None
        fresh, self._fresh = self._fresh, {}
        texts: dict[tuple[str, str], str] = {}
        for key, item in fresh.items():
            if isinstance(item, StreamStatus):
                texts[key] = protocol.encode(protocol.stream_message(item))
            else:
                texts[key] = protocol.encode(protocol.point_message(item))
        self._latest.update(texts)
        watched = {p.selected for p in self._pages if not p.paused}
        for (kind, stream), item in fresh.items():
            if kind == "point" and stream in watched and isinstance(item, Result):
                texts["spectrum", stream] = self._spectrum(item)
        frames = {key: text_frame(text) for key, text in texts.items()}
        # pages that want the same messages share one joined write
        batches: dict[tuple[bool, str | None], tuple[list[tuple[str, str]], bytes]] = {}
        for page in list(self._pages):
            spectrum = page.selected if ("spectrum", page.selected) in texts else None
            group = (page.paused, spectrum)
            if group not in batches:
                keys = _wanted(page.paused, spectrum, texts)
                batches[group] = keys, b"".join(frames[k] for k in keys)
            keys, data = batches[group]
            if page.ready:
                page.write_now(data)
            else:  # its writer sends these when its socket takes data again
                for key in keys:
                    page.offer(key, texts[key])

    def _spectrum(self, result: Result) -> str:
        """The spectrum message of ``result``, encoded once however many pages select it."""
        cached = self._spectra.get(result.stream)
        if cached is not None and cached[0] is result:
            return cached[1]
        assert self.config is not None  # results come only from an engine, which has one
        message = protocol.spectrum_message(
            result, dt_s=self.config.dt_s, freqs_hz=self.config.spectrum.freqs_hz,
            k1=self.config.k1,
        )  # fmt: skip
        text = protocol.encode(message)
        self._spectra[result.stream] = result, text
        return text

    def hello(self) -> str:
        """The hello as text, encoded again only after the streams changed (it holds the whole
        archive: a page that connects again and again must not cost an encoding each time)."""
        if self._hello is None:
            message = protocol.hello_message(
                config=self.config,
                archive=self.archive,
                streams=list(self._streams.values()),
                takes_marks=self.marks is not None,
                marks=tuple(self._marks),
            )
            self._hello = protocol.encode(message)
        return self._hello

    def mark(self, mark: Mark) -> None:
        """Send a stamped mark (from any route) to every page, not as a latest value: each
        mark reaches each page, paused or not; returns at once."""
        self._marks.append(mark)
        self._hello = None
        self._n_marks += 1
        text = protocol.encode(protocol.mark_message(mark))
        for page in self._pages:
            page.offer(("mark", str(self._n_marks)), text)

    def _take_mark(self, page: _Page, control: protocol.Control) -> None:
        """A page's mark into the engine, or to that page why not."""
        problem = protocol.label_problem(control.label)
        if self.marks is None:
            problem = "this viewer runs no live engine: a mark would go nowhere"
        elif problem is None:
            self.marks.put(control.label, control.stream)
            return
        self.refused_marks += 1
        refused = protocol.mark_refused_message(control.label, problem)
        page.offer(("mark_refused", ""), protocol.encode(refused))

    async def handler(self, connection: ServerConnection) -> None:
        """Serve one page: hello, then its latest-value slots, while reading its controls."""
        sock = connection.transport.get_extra_info("socket")
        if sock is not None:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, SEND_BUFFER_BYTES)
        page = _Page(connection)
        n_marks = self._n_marks  # those in the hello
        try:
            async with asyncio.timeout(self.stall_s):
                await connection.send(self.hello())
        except (TimeoutError, ConnectionClosed):
            connection.transport.abort()
            return
        for key, text in self._latest.items():
            page.offer(key, text)
        missed = min(self._n_marks - n_marks, len(self._marks))  # put while the hello went out
        for i, mark in enumerate(list(self._marks)[len(self._marks) - missed :]):
            page.offer(("mark", str(n_marks + 1 + i)), protocol.encode(protocol.mark_message(mark)))
        self._pages.add(page)
        writer = asyncio.create_task(self._write(page))
        try:
            async for message in connection:
                refused = self._control(page, message)
                if refused is not None:  # say why, then read nothing more of it (RFC 6455 7.1.7)
                    self._pages.discard(page)
                    async with connection.send_context():
                        connection.protocol.fail(1008, refused)
                    break
        except ConnectionClosed:
            pass
        finally:
            self._pages.discard(page)
            writer.cancel()

    async def _write(self, page: _Page) -> None:
        while True:
            await page.wake.wait()
            page.sending = True
            for text in page.take():
                try:
                    async with asyncio.timeout(self.stall_s):
                        await page.connection.send(text)
                except TimeoutError:  # it stopped reading: drop it, the others go on
                    self.dropped_pages += 1
                    self._pages.discard(page)
                    page.connection.transport.abort()
                    return
                except ConnectionClosed:
                    return
            page.sending = False

    def _control(self, page: _Page, message: str | bytes) -> str | None:
        """Apply a page's control; the reason to close the page once it sends too many
        messages, or too many that are not controls."""
        now_s = asyncio.get_running_loop().time()
        refill = (now_s - page.budget_at_s) * MAX_CONTROLS_PER_S
        page.budget, page.budget_at_s = min(CONTROL_BURST, page.budget + refill) - 1, now_s
        if page.budget < 0:
            self.closed_for_rate += 1
            return f"more than {MAX_CONTROLS_PER_S:g} messages a second"
        control = protocol.parse_control(message)
        if control is None:
            page.ignored += 1
            self.ignored_messages += 1
            return None if page.ignored <= MAX_IGNORED else "only select, pause, resume and mark"
        if control.kind == "select":
            page.selected = control.stream
            last = self._results.get(control.stream) if control.stream else None
            if last is not None and not page.paused and self.config is not None:
                page.offer(("spectrum", last.stream), self._spectrum(last))
        elif control.kind == "mark":
            self._take_mark(page, control)
        elif control.kind == "pause":
            page.paused = True
        else:
            page.paused = False
            for key, text in self._latest.items():
                page.offer(key, text)
        return None

    async def close(self) -> None:
        """Close every page's socket (each page then reconnects with backoff)."""
        if self._fan_out_at is not None:
            self._fan_out_at.cancel()
            self._fan_out_at = None
        pages = list(self._pages)
        self._pages.clear()
        await asyncio.gather(*(p.connection.close(1001, "server stopping") for p in pages))


def _wanted(
    paused: bool, spectrum: str | None, texts: dict[tuple[str, str], str]
) -> list[tuple[str, str]]:
    """The keys of ``texts`` a page takes: statuses always; unless it paused, points and the
    ``spectrum`` of the stream it selected (None: none of this fan-out)."""
    if paused:
        return [k for k in texts if k[0] == "stream"]
    keys = [k for k in texts if k[0] != "spectrum"]
    return keys if spectrum is None else [*keys, ("spectrum", spectrum)]
