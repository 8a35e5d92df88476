"""Sinks: what takes the engine's results, and ``watch``'s printer that writes lines.

A :class:`Sink` is anything that takes results and status changes without waiting (a printer, the
websocket viewer, an OSC sender, a recorder): ``put`` must return at once, so a slow sink loses
old items, never the engine's pace. The printer's thread writes, so a blocked pipe never stalls
the engine; when the reader falls behind, the oldest unwritten lines are dropped and counted.
"""

from __future__ import annotations

import abc
import asyncio
import collections
import json
import threading
from typing import TextIO

from mocap_stream.live.frames import Mark, mark_dict
from mocap_stream.live.results import Result, StreamStatus

BACKLOG_LINES = 1_000
# A JSON line is the viewer's message of the same type, version and fields included
# (docs/viewer-protocol.md), so that one reader takes both.
PROTOCOL_VERSION = 1


class Sink(abc.ABC):
    """Takes results, status changes and marks without ever making the engine wait."""

    @abc.abstractmethod
    def put(self, item: Result | StreamStatus) -> None:
        """Take ``item`` at once (queue it, or drop an older one)."""

    def mark(self, mark: Mark) -> None:
        """Take a stamped mark at once; a sink that has no use for marks ignores them."""
        return None

    @abc.abstractmethod
    async def close(self) -> None:
        """Flush and release what the sink holds."""


def result_line(item: Result | StreamStatus | Mark, *, as_json: bool) -> str:
    """One line for a result, a status change or a mark: compact text, or a JSON object."""
    if isinstance(item, Mark):
        if as_json:
            return json.dumps({"type": "mark", **mark_dict(item)})
        times = ", ".join(f"{stream} t={t_s:.2f}s" for stream, t_s in (item.times_s or {}).items())
        return f"mark {item.label!r} of {item.stream or 'every stream'}: {times or 'no frame yet'}"
    if isinstance(item, StreamStatus):
        if as_json:
            return json.dumps({"type": "stream", "v": PROTOCOL_VERSION, **item.__dict__})
        return f"{item.stream}: {item.state} ({item.reason})"
    if as_json:
        return json.dumps({"type": "point", "v": PROTOCOL_VERSION, **item.as_dict()})
    return (
        f"{item.stream} t={item.t_s:.2f}s q_I={item.q_I:.3f} q_C={item.q_C:.3f} "
        f"{item.nearest_category} d={item.distance:.3f} | {item.input_hz:.0f} Hz "
        f"fill {item.fill:.2f} {item.latency_ms:.1f} ms late {item.late} dup {item.duplicate} "
        f"drop {item.dropped} bad {item.invalid}"
    )


class LineSink(Sink):
    """Writes each item as a line to ``out`` from a thread of its own.

    Attributes
    ----------
    skipped : int
        Lines dropped because the reader fell more than :data:`BACKLOG_LINES` behind.
    """

    def __init__(self, out: TextIO, *, as_json: bool = False) -> None:
        self._out = out
        self._as_json = as_json
        self._lines: collections.deque[str] = collections.deque()
        self._ready = threading.Condition()
        self._closing = False
        self.skipped = 0
        self._thread = threading.Thread(target=self._write, name="line-sink", daemon=True)
        self._thread.start()

    def put(self, item: Result | StreamStatus) -> None:
        self._line(result_line(item, as_json=self._as_json))

    def mark(self, mark: Mark) -> None:
        self._line(result_line(mark, as_json=self._as_json))

    def _line(self, line: str) -> None:
        with self._ready:
            if len(self._lines) >= BACKLOG_LINES:
                self._lines.popleft()
                self.skipped += 1
            self._lines.append(line)
            self._ready.notify()

    def _write(self) -> None:
        while True:
            with self._ready:
                while not self._lines and not self._closing:
                    self._ready.wait()
                if not self._lines:
                    return
                lines = list(self._lines)
                self._lines.clear()
            try:
                self._out.write("".join(f"{line}\n" for line in lines))
                self._out.flush()
            except (OSError, ValueError):  # the reader left (closed pipe): nothing more to do
                return

    async def close(self) -> None:
        """Write what is queued, then stop the thread."""
        with self._ready:
            self._closing = True
            self._ready.notify()
        await asyncio.to_thread(self._thread.join)
