"""One abusive page beside --pages good ones, on the rig of ``load.py`` (``mocap-stream serve``,
--streams performers at 120 Hz, pages in processes of their own): the good pages' figures
before, during and after the abuse, one line each.

The abusive page is a process of its own that connects and then, by --kind:

- ``controls``: sends valid ``select`` controls (each asks the server for a spectrum) at
  --rate-hz (10,000 a second);
- ``oversized``: sends one message over the 4 KiB limit.

Once closed, it connects again after --reconnect-s (0.5 s: what the viewer page waits before
its first retry) and goes on; ``--reconnect-s 0``: at once, as a hostile program would.

Its line gives its connections, the close codes it got and the messages it sent. For the good
pages: ``load.py``'s figures (latency from a frame's due time to the page, points per page,
points skipped, pages open, frames lost).

Run from the repo root:

    .venv/bin/python benchmarks/abusive_page.py [--kind controls|oversized] [--pages 50]
        [--streams 32] [--phase-s 20] [--rate-hz 10000] [--reconnect-s 0.5]
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import socket
import struct
import sys
import time
from collections import Counter
from multiprocessing.connection import Connection

from load import Page, Rig, stream_ids
from mocap_stream.viewer.protocol import MAX_CONTROL_BYTES


def masked_frame(opcode: int, payload: bytes) -> bytes:
    """One client frame of any length (a client must mask)."""
    mask = os.urandom(4)
    n = len(payload)
    length = bytes([0x80 | n]) if n < 126 else bytes([0x80 | 126]) + struct.pack("!H", n)
    masked = bytes(b ^ mask[i % 4] for i, b in enumerate(payload))
    return bytes([0x80 | opcode]) + length + mask + masked


def abuser_main(pipe: Connection, port: int, kind: str, rate_hz: float, reconnect_s: float) -> None:
    """Abuse until told to stop; then send what happened."""
    select = json.dumps({"type": "select", "stream": stream_ids(1)[0]}).encode()
    message = masked_frame(1, select if kind == "controls" else b"x" * (MAX_CONTROL_BYTES + 1))
    closes: Counter[str] = Counter()
    connections = sent = sent_before = 0
    start_s = began_s = time.monotonic()
    while not pipe.poll():
        page = Page.connect(port, None)
        page.sock.setblocking(True)  # sends wait for the server (a partial frame would be junk)
        connections += 1
        code = None
        while code is None and not pipe.poll():
            due = round((time.monotonic() - start_s) * rate_hz) - (sent - sent_before)
            burst = min(200, max(1, due)) if kind == "controls" else 1
            try:
                page.sock.sendall(message * burst)
                sent += burst
            except OSError:
                code = "reset"
            try:
                data = page.sock.recv(1 << 20, socket.MSG_DONTWAIT)
            except BlockingIOError:
                data = None
            except OSError:
                data = b""
            if data == b"":
                code = code or "eof"
            elif data:
                page.buffer += data
                for opcode, payload in page.frames():
                    if opcode == 8:
                        code = str(struct.unpack("!H", payload[:2])[0]) if payload else "none"
            if kind == "oversized" and code is None:
                time.sleep(0.0005)
            elif kind == "controls":
                time.sleep(0.001)
        if code is not None:
            closes[code] += 1
        page.sock.close()
        time.sleep(reconnect_s)
        start_s, sent_before = time.monotonic(), sent  # the rate counts from each connection
    pipe.recv()
    wall_s = time.monotonic() - began_s
    pipe.send(
        {
            "abuser": kind,
            "connections": connections,
            "per_s": round(connections / wall_s, 1),
            "close_codes": dict(closes),
            "messages_sent": sent,
            "messages_per_s": round(sent / wall_s),
        }
    )


def phase(rig: Rig, name: str, seconds: float) -> None:
    end_s = time.monotonic() + seconds
    while time.monotonic() < end_s:
        time.sleep(min(1.0, end_s - time.monotonic()))
        rig.sample()
    line = rig.report()
    line.pop("_sent")
    print(json.dumps({"phase": name, **line}), flush=True)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--kind", choices=("controls", "oversized"), default="controls")
    parser.add_argument("--pages", type=int, default=50)
    parser.add_argument("--streams", type=int, default=32)
    parser.add_argument("--phase-s", type=float, default=20.0)
    parser.add_argument("--rate-hz", type=float, default=10_000.0, help="controls a second")
    parser.add_argument("--reconnect-s", type=float, default=0.5, help="0: at once")
    args = parser.parse_args()
    print(
        f"# {args.streams} performers at 120 Hz, {args.pages} good pages, one abusive page "
        f"({args.kind}, again {args.reconnect_s:g} s after each close); {args.phase_s:g} s a "
        f"phase; {os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f} before",
        flush=True,
    )
    rig = Rig(args.streams, 120.0, args.pages, 100)
    phase(rig, "warm-up", 8.0)  # the first windows fill
    phase(rig, "before", args.phase_s)
    mine, theirs = mp.get_context("spawn").Pipe()
    abuser = mp.get_context("spawn").Process(
        target=abuser_main, args=(theirs, rig.port, args.kind, args.rate_hz, args.reconnect_s)
    )
    abuser.start()
    phase(rig, "during", args.phase_s)
    mine.send("stop")
    print(json.dumps(mine.recv()), flush=True)
    abuser.join()
    phase(rig, "after", args.phase_s)
    final = rig.stop()
    print(json.dumps({"phase": "end", **final}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
