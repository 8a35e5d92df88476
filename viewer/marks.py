"""The viewer page's marks as a source of the engine's, beside ``--control`` and the keyboard:
what a page's ``mark`` control asks (checked by the hub, :mod:`.hub`) comes out of
:class:`PageMarks` as a :class:`~mocap_stream.live.frames.Mark`, so that the engine stamps,
records and sends it on as every other. A thin asyncio queue; touches no socket.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import AsyncIterator

from mocap_stream.live.frames import Event, Mark, Source

PAGE = "viewer"  # the source's name, and its URL in a recording


class PageMarks(Source):
    """Marks typed into the viewer's pages; auxiliary, as a control port is (a run ends when
    its motion sources end)."""

    auxiliary = True

    def __init__(self) -> None:
        self.name = PAGE
        self._queue: asyncio.Queue[Event | None] = asyncio.Queue()

    def put(self, label: str, stream: str | None) -> None:
        """A mark of ``stream`` (None: every performer) arriving now; ``label`` already checked
        (:func:`~mocap_stream.viewer.protocol.label_problem`). Called on the loop's thread."""
        self._queue.put_nowait(Mark(stream, label, time.monotonic()))

    async def start(self) -> None:
        return None

    def opened(self) -> str:
        return f"{self.name}: takes the marks typed into the page"

    async def events(self) -> AsyncIterator[Event]:
        while (event := await self._queue.get()) is not None:
            yield event

    async def close(self) -> None:
        self._queue.put_nowait(None)
