"""A computer too busy to read its frames, as the viewer shows it: the kernel drops real datagrams
on a small receive buffer while the reader cannot run, and a real websocket client and a real
headless Chromium page are told so by the real engine and hub."""

from __future__ import annotations

import asyncio
import fcntl
import json
import socket
import struct
import sys
import termios
from typing import Any

import numpy as np
import pytest
from browser_helpers import browser_page, connected, run, shot
from browser_helpers import until as page_until
from mocap_stream.adapters.osc.native import NativeDecoder, encode_frame, encode_skeleton
from mocap_stream.adapters.osc.udp import OscUdpSource
from mocap_stream.live.engine import Engine
from mocap_stream.method.skeleton import map_roles
from mocap_stream.viewer.server import start_viewer
from websockets.asyncio.client import ClientConnection, connect

from live_helpers import REFERENCE, bound, role_clip, total_frames, until
from synthetic import skeleton
from viewer_helpers import shipped_hub

NAMES = tuple(name for name, _, _ in skeleton())
SOURCE = "osc://busy"
N_BURST = 400  # datagrams sent while the reader cannot run; the 4 KiB buffer holds a few


def _pending(sock: socket.socket) -> int:
    """Bytes waiting in the socket's receive queue (FIONREAD)."""
    return struct.unpack("i", fcntl.ioctl(sock.fileno(), termios.FIONREAD, b"\0" * 4))[0]


async def _busy_reason(client: ClientConnection, count: int) -> dict[str, Any]:
    """The first ``busy`` stream message whose reason gives ``count`` frames dropped."""
    while True:
        message = json.loads(await client.recv())
        wanted = f"the computer is too busy: {count} frames dropped"
        if message["type"] == "stream" and message["state"] == "busy":
            if message["reason"].startswith(wanted):
                return dict(message)


@pytest.mark.slow
@pytest.mark.browser
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="SO_RXQ_OVFL is Linux's")
def test_the_page_says_the_computer_is_too_busy_when_the_kernel_drops_frames(
    playwright_factory: Any,
) -> None:
    positions, _ = role_clip(n_frames=N_BURST + 1)
    joints = np.zeros((N_BURST + 1, len(NAMES), 3))
    joints[:, map_roles(NAMES).indices] = positions
    frames = [encode_frame("a", k, k / 60, pose) for k, pose in enumerate(joints)]

    async def test() -> None:
        hub = shipped_hub()
        server = await start_viewer(hub, port=0)
        source = OscUdpSource(
            "127.0.0.1", 0, NativeDecoder(source=SOURCE), name=SOURCE,
            receive_buffer_bytes=4096,  # the kernel's least: a few datagrams
        )  # fmt: skip
        engine = Engine(REFERENCE)
        running = asyncio.create_task(engine.run([source], [hub]))
        ws = f"ws://127.0.0.1:{server.port}/ws"
        async with browser_page(playwright_factory) as page, connect(ws) as before:
            await page.goto(server.url)
            await connected(page)
            assert await page.evaluate("document.getElementById('busy').hidden")
            await until(lambda: bound(source) or running.done(), what="the source to bind")
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as client:
                target = ("127.0.0.1", source.port)
                client.sendto(encode_skeleton("a", NAMES), target)
                await until(lambda: source.skeleton("a") is not None, what="the skeleton")
                # a burst while this task holds the loop: the reader is not scheduled, the
                # kernel's buffer fills and the rest is dropped
                for frame in frames[:-1]:
                    client.sendto(frame, target)
                await until(
                    lambda: source._sock is not None and _pending(source._sock) == 0,
                    what="the buffer to be read",
                )
                # the kernel stamps its drop count on the datagrams queued after the drops
                client.sendto(frames[-1], target)
                await until(
                    lambda: total_frames(engine) + source.kernel_dropped == N_BURST + 1,
                    what="every frame taken or dropped",
                )
            dropped = source.kernel_dropped
            assert 0 < dropped < N_BURST, dropped
            said = await asyncio.wait_for(_busy_reason(before, dropped), timeout=10)
            assert said["stream"] == SOURCE
            line = f"{SOURCE}: the computer is too busy: {dropped} frames dropped by the system"
            await page_until(
                page, f"document.getElementById('busy').textContent.startsWith({line!r})"
            )
            # the source has no performer card; the performer it carried has one
            await page_until(page, "document.querySelectorAll('#streams li').length > 0")
            cards = await page.evaluate(
                "[...document.querySelectorAll('#streams li')].map((li) => li.dataset.stream)"
            )
            assert cards == ["a"]
            await shot(page, "viewer-busy")
            assert page.errors == []
            async with connect(ws) as after:  # a page that connects later is told in the hello
                hello = json.loads(await after.recv())
            busy = [s for s in hello["streams"] if s["state"] == "busy"]
            reason = f"the computer is too busy: {dropped} frames dropped by the system before"
            assert busy == [
                {"stream": SOURCE, "state": "busy", "reason": f"{reason} they were read"}
            ]
        await source.close()
        await running
        await server.close()

    run(test)
