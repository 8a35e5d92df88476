"""Load and soak of the whole live path: ``mocap-stream serve`` (the real command, its own
process) with --streams performers at --rate-hz from a sender process and --pages websocket
pages in page processes, for --minutes; a line of figures every --every-s seconds and at the end.

- The sender plays the demonstration performer in the project's OSC format, one socket, each
  stream in its own phase of the dance and started a share of a hop after the one before (as
  performers who start at different moments, so that windows end spread over the hop). Frame n
  is due at ``start + n / rate_hz`` on CLOCK_MONOTONIC, one clock for every process of the
  machine, and is stamped with that time; a point's ``t_s`` is then the due time of the frame
  that completed its window. ``--in-step``: every stream starts on the same tick instead, so
  that all performers' windows end at the same instant (the fan-out's worst case: every point of
  a hop at once).
- The pages are minimal websocket clients on plain sockets (``fanout.py`` says why not a
  library's), each selecting the first stream as the viewer page does, so that each also gets
  that stream's spectrum every hop; pings are answered.

Every line is JSON: ``rss_mb`` of the serve process (``VmRSS``, sampled each second; its
maximum in the interval), frames sent and ``lost``, both so far (the late, duplicate and
dropped frames, counter gaps, that the engine reports in its points, and the datagrams the
kernel dropped on the engine's socket),
``pages_open`` (pages whose socket is open), points per page (least, median, most) against the
points the engine made, ``skipped`` (points a page never got: its latest-value slots kept the
newer), and latencies in ms, p50 / p99 / max: ``due_to_page`` from the frame's due time at the
sender to the parsed point in a page, ``engine`` from the frame's arrival to the result (the
point's own ``latency_ms``), and ``rest`` (the difference: sender lag, the loopback hop, the
fan-out and the page's reading). Also CPU shares (% of one core) and the machine's load.
The final line adds the engine's own summary (frames taken per stream against those sent) and
``rss_growth_mb``: the rise of resident memory after the warm-up (the first quarter of the run).

Run from the repo root (ten minutes; ``tests/system/test_load.py`` runs one minute):

    .venv/bin/python benchmarks/load.py [--minutes 10] [--every-s 60] [--streams 32]
        [--rate-hz 120] [--pages 200] [--per-process 100] [--in-step]
"""

from __future__ import annotations

import argparse
import base64
import json
import multiprocessing as mp
import os
import re
import selectors
import signal
import socket
import struct
import subprocess
import sys
import time
from array import array
from dataclasses import dataclass, field
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

import numpy as np
from mocap_stream.adapters.files.demo import JOINT_NAMES, loop_frames
from mocap_stream.adapters.osc.native import encode_frame, encode_skeleton
from mocap_stream.method.windows import WindowConfig

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests"))
from viewer_helpers import free_udp_port, wait_listening  # noqa: E402

HOP_S = WindowConfig().hop_s
BIN_MS = 0.05  # latency histograms' resolution
MAX_MS = 5000.0
BINS = np.arange(0.0, MAX_MS + BIN_MS, BIN_MS)
SUMMARY = re.compile(
    r"mocap-stream: (?P<stream>.+): (?P<frames>\d+) frames?, (?P<points>\d+) points?(?:: [^;]+)?; "
    r"late (?P<late>\d+), duplicate (?P<duplicate>\d+), dropped (?P<dropped>\d+); "
    r"invalid: (?P<invalid>.+)"
)


def stream_ids(n: int) -> list[str]:
    return [f"p{k}" for k in range(n)]


# ---------------------------------------------------------------- the sender


def sender_main(
    pipe: Connection, udp_port: int, n_streams: int, rate_hz: float, in_step: bool
) -> None:
    """Send every stream's frames until told to stop; answer each "report" with the frames sent
    per stream and how far behind its due time each tick went out (ms). ``in_step``: every
    stream from the first tick, else each started a share of a hop after the one before."""
    positions, quaternions = loop_frames(rate_hz)
    n_loop = positions.shape[0]
    streams = stream_ids(n_streams)
    skeletons = [encode_skeleton(s, JOINT_NAMES) for s in streams]
    per_hop = round(HOP_S * rate_hz)
    first_tick = [0 if in_step else k * per_hop // n_streams for k in range(n_streams)]
    phase = [k * n_loop // n_streams for k in range(n_streams)]
    sent = [0] * n_streams
    behind_ms = array("d")
    out = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    to = ("127.0.0.1", udp_port)
    start_s = time.monotonic() + 0.1
    tick = 0
    while True:
        if pipe.poll():
            request = pipe.recv()
            pipe.send({"sent": list(sent), "behind_ms": np.frombuffer(behind_ms).copy()})
            behind_ms = array("d")
            if request == "stop":
                return
        due_s = start_s + tick / rate_hz
        delay_s = due_s - time.monotonic()
        if delay_s > 0:
            time.sleep(delay_s)
        behind_ms.append(1000.0 * (time.monotonic() - due_s))
        for k, stream in enumerate(streams):
            n = tick - first_tick[k]  # this stream's frame counter
            if n < 0:
                continue
            if n % round(rate_hz) == 0:
                out.sendto(skeletons[k], to)
            i = (n + phase[k]) % n_loop
            out.sendto(encode_frame(stream, n, due_s, positions[i], quaternions[i]), to)
            sent[k] += 1
        tick += 1


# ---------------------------------------------------------------- the pages


@dataclass(eq=False)
class Page:
    """A minimal websocket client; the frames it receives parsed by hand."""

    sock: socket.socket
    buffer: bytearray = field(default_factory=bytearray)
    open: bool = True
    got_hello: bool = False
    points: int = 0  # in this interval
    skipped: int = 0
    last_t_s: dict[str, float] = field(default_factory=dict)

    @classmethod
    def connect(cls, port: int, select: str | None) -> Page:
        sock = socket.create_connection(("127.0.0.1", port))
        key = base64.b64encode(os.urandom(16)).decode()
        sock.sendall(
            f"GET /ws HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\n"
            f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\n"
            "Sec-WebSocket-Version: 13\r\n\r\n".encode()
        )
        head = b""
        while b"\r\n\r\n" not in head:
            head += sock.recv(4096)
        head, rest = head.split(b"\r\n\r\n", 1)
        assert head.startswith(b"HTTP/1.1 101"), head
        page = cls(sock, bytearray(rest))
        if select is not None:
            page.send(1, json.dumps({"type": "select", "stream": select}).encode())
        sock.setblocking(False)
        return page

    def send(self, opcode: int, payload: bytes) -> None:
        """A short masked frame (a client must mask)."""
        mask = os.urandom(4)
        masked = bytes(b ^ mask[i % 4] for i, b in enumerate(payload))
        self.sock.sendall(bytes([0x80 | opcode, 0x80 | len(payload)]) + mask + masked)

    def frames(self) -> list[tuple[int, bytes]]:
        """Take the complete frames out of the buffer, as (opcode, payload)."""
        found, at, buffer = [], 0, self.buffer
        while len(buffer) - at >= 2:
            length, start = buffer[at + 1] & 0x7F, at + 2
            if length == 126:
                length, start = struct.unpack_from("!H", buffer, at + 2)[0], at + 4
            elif length == 127:
                length, start = struct.unpack_from("!Q", buffer, at + 2)[0], at + 10
            if len(buffer) < start + length:
                break
            found.append((buffer[at] & 0x0F, bytes(buffer[start : start + length])))
            at = start + length
        del buffer[:at]
        return found


@dataclass
class Tally:
    """What a page process saw in one interval."""

    due_to_page: array = field(default_factory=lambda: array("d"))
    engine: array = field(default_factory=lambda: array("d"))
    counts: dict[str, list[int]] = field(default_factory=dict)  # stream -> late, dup, dropped


def read_page(page: Page, now_s: float, tally: Tally) -> None:
    try:
        data = page.sock.recv(1 << 20)
    except (BlockingIOError, InterruptedError):
        return
    except OSError:
        data = b""
    if not data:
        page.open = False
        return
    page.buffer += data
    for opcode, payload in page.frames():
        if opcode == 9:  # ping
            page.send(10, payload)
        elif opcode == 8:
            page.open = False
        elif opcode == 1 and payload.startswith(b'{"type":"point"'):
            point = json.loads(payload)
            stream, t_s = point["stream"], point["t_s"]
            tally.due_to_page.append(1000.0 * (now_s - t_s))
            tally.engine.append(point["latency_ms"])
            tally.counts[stream] = [point["late"], point["duplicate"], point["dropped"]]
            last = page.last_t_s.get(stream)
            if last is not None:
                page.skipped += max(0, round((t_s - last) / HOP_S) - 1)
            page.last_t_s[stream] = t_s
            page.points += 1


def pages_main(pipe: Connection, port: int, n_pages: int, select: str | None) -> None:
    """Connect ``n_pages`` pages, then read them all until told to stop; answer each "report"
    with this interval's figures."""
    pages = [Page.connect(port, select) for _ in range(n_pages)]
    pipe.send("connected")
    tally = Tally()
    with selectors.DefaultSelector() as selector:
        for page in pages:
            selector.register(page.sock, selectors.EVENT_READ, page)
        selector.register(pipe.fileno(), selectors.EVENT_READ, None)
        while True:
            ready = selector.select()
            now_s = time.monotonic()
            for key, _ in ready:
                if key.data is None:
                    request = pipe.recv()
                    pipe.send(
                        {
                            "due_to_page": np.frombuffer(tally.due_to_page).copy(),
                            "engine": np.frombuffer(tally.engine).copy(),
                            "counts": tally.counts,
                            "points": [p.points for p in pages],
                            "skipped": [p.skipped for p in pages],
                            "open": [p.open for p in pages],
                        }
                    )
                    tally = Tally()
                    for page in pages:
                        page.points = page.skipped = 0
                    if request == "stop":
                        return
                else:
                    read_page(key.data, now_s, tally)
                    if not key.data.open:
                        selector.unregister(key.data.sock)


# ---------------------------------------------------------------- the coordinator


def resident_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    raise RuntimeError(f"no VmRSS for process {pid}")


def cpu_s(pid: int) -> float:
    """CPU seconds (user + system) process ``pid`` has used so far (Linux)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def kernel_drops(pid: int, udp_port: int) -> int:
    """Datagrams the kernel dropped on the UDP socket bound to ``udp_port`` (/proc/PID/net/udp:
    its receive buffer was full)."""
    for line in Path(f"/proc/{pid}/net/udp").read_text().splitlines()[1:]:
        fields = line.split()
        if int(fields[1].split(":")[1], 16) == udp_port:
            return int(fields[-1])
    raise RuntimeError(f"no UDP socket on port {udp_port} in process {pid}")


def percentiles(histogram: np.ndarray, values: np.ndarray | None = None) -> list[float]:
    """p50, p99 and max in ms: from ``values`` when given, else from the histogram's bins."""
    if values is not None:
        if values.size == 0:
            return [float("nan")] * 3
        return [round(float(v), 2) for v in (*np.percentile(values, [50, 99]), values.max())]
    cumulative = np.cumsum(histogram)
    if cumulative[-1] == 0:
        return [float("nan")] * 3
    at = [np.searchsorted(cumulative, q * cumulative[-1]) for q in (0.5, 0.99)]
    top = np.flatnonzero(histogram)[-1]
    return [round(float(BINS[i + 1]), 2) for i in (*at, top)]


class Rig:
    """The serve process, the sender and the page processes; figures by interval."""

    def __init__(
        self, n_streams: int, rate_hz: float, n_pages: int, per_process: int, in_step: bool
    ) -> None:
        self.n_streams, self.rate_hz, self.n_pages = n_streams, rate_hz, n_pages
        self.udp_port = free_udp_port()
        self.serve = subprocess.Popen(
            [sys.executable, "-m", "mocap_stream", "serve", "--port", "0",
             "--source", f"osc://127.0.0.1:{self.udp_port}"],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )  # fmt: skip
        assert self.serve.stdout is not None
        line = self.serve.stdout.readline()
        found = re.search(r"http://127\.0\.0\.1:(\d+)/", line)
        assert found, line
        self.port = int(found.group(1))
        wait_listening(self.udp_port)
        ctx = mp.get_context("spawn")
        self.page_pipes: list[Connection] = []
        self.workers = []
        for k in range(0, n_pages, per_process):
            mine, theirs = ctx.Pipe()
            count = min(per_process, n_pages - k)
            worker = ctx.Process(
                target=pages_main, args=(theirs, self.port, count, stream_ids(n_streams)[0])
            )
            worker.start()
            self.workers.append(worker)
            self.page_pipes.append(mine)
        for pipe in self.page_pipes:
            assert pipe.recv() == "connected"
        self.sender_pipe, theirs = ctx.Pipe()
        self.sender = ctx.Process(
            target=sender_main, args=(theirs, self.udp_port, n_streams, rate_hz, in_step)
        )
        self.sender.start()
        self.start_s = time.monotonic()
        self.rss: list[tuple[float, float]] = []  # (seconds since the start, MB)
        self.histograms = {k: np.zeros(len(BINS) - 1) for k in ("due_to_page", "engine", "rest")}
        self.open_least = n_pages
        self.points_least = None
        self._last = self._cpu_now()

    def _cpu_now(self) -> dict[str, float]:
        return {
            "at_s": time.monotonic(),
            "serve": cpu_s(self.serve.pid),
            "sender": cpu_s(self.sender.pid),  # type: ignore[arg-type]
            "pages": sum(cpu_s(w.pid) for w in self.workers),  # type: ignore[arg-type]
        }

    def sample(self) -> None:
        self.rss.append((time.monotonic() - self.start_s, resident_mb(self.serve.pid)))

    def report(self, request: str = "report") -> dict[str, Any]:
        """This interval's figures (since the last report)."""
        self.sender_pipe.send(request)
        for pipe in self.page_pipes:
            pipe.send(request)
        sender = self.sender_pipe.recv()
        parts = [pipe.recv() for pipe in self.page_pipes]
        cpu, last = self._cpu_now(), self._last
        self._last = cpu
        wall_s = cpu["at_s"] - last["at_s"]
        due = np.concatenate([p["due_to_page"] for p in parts])
        engine = np.concatenate([p["engine"] for p in parts])
        rest = due - engine
        for name, values in (("due_to_page", due), ("engine", engine), ("rest", rest)):
            self.histograms[name] += np.histogram(np.clip(values, 0, MAX_MS), BINS)[0]
        counts: dict[str, list[int]] = {}
        for part in parts:
            for stream, c in part["counts"].items():
                counts[stream] = list(np.maximum(counts.get(stream, [0, 0, 0]), c))
        points = np.concatenate([p["points"] for p in parts])
        n_open = int(sum(sum(p["open"]) for p in parts))
        self.open_least = min(self.open_least, n_open)
        least = int(points.min())
        self.points_least = least if self.points_least is None else min(self.points_least, least)
        lost = [int(sum(c[i] for c in counts.values())) for i in (0, 1, 2)]
        in_interval = [(t, mb) for t, mb in self.rss if t >= last["at_s"] - self.start_s]
        return {
            "t_s": round(cpu["at_s"] - self.start_s, 1),
            "rss_mb": round(max(mb for _, mb in in_interval or self.rss[-1:]), 1),
            "frames_sent": sum(sender["sent"]),
            "lost": {
                "late_duplicate_dropped": lost,
                "kernel_drops": kernel_drops(self.serve.pid, self.udp_port),
            },
            "pages_open": n_open,
            "points_per_page": [least, int(np.median(points)), int(points.max())],
            "points_made": round(wall_s * self.n_streams / HOP_S),
            "skipped": int(sum(sum(p["skipped"]) for p in parts)),
            "ms": {
                "due_to_page": percentiles(np.empty(0), due),
                "engine": percentiles(np.empty(0), engine),
                "rest": percentiles(np.empty(0), rest),
                "sender_behind": percentiles(np.empty(0), sender["behind_ms"]),
            },
            "cpu_pct": {
                k: round(100 * (cpu[k] - last[k]) / wall_s) for k in ("serve", "sender", "pages")
            },
            "load_avg": float(Path("/proc/loadavg").read_text().split()[0]),
            "_sent": sender["sent"],
        }

    def stop(self) -> dict[str, Any]:
        """The last interval, then the engine's own summary and the whole run's figures."""
        last = self.report("stop")
        sent = last.pop("_sent")
        time.sleep(0.5)  # the last datagrams reach the engine
        self.serve.send_signal(signal.SIGINT)
        _, stderr = self.serve.communicate(timeout=60)
        for process in (self.sender, *self.workers):
            process.join(timeout=10)
        taken = {m["stream"]: m for m in map(SUMMARY.search, stderr.splitlines()) if m}
        streams = stream_ids(self.n_streams)
        frames = [int(taken[s]["frames"]) if s in taken else 0 for s in streams]
        warm = [mb for t, mb in self.rss if t >= self.rss[-1][0] / 4]
        return {
            **last,
            "final": True,
            "streams_in_summary": len(taken),
            "frames_sent_total": sum(sent),
            "frames_taken_total": sum(frames),
            "frames_lost_most_in_a_stream": max(s - f for s, f in zip(sent, frames, strict=True)),
            "late_duplicate_dropped_total": [
                sum(int(m[k]) for m in taken.values()) for k in ("late", "duplicate", "dropped")
            ],
            "invalid": sorted({m["invalid"] for m in taken.values()}),
            "rss_mb_after_warmup": [round(warm[0], 1), round(max(warm), 1)],
            "rss_growth_mb": round(max(warm) - warm[0], 1),
            "pages_open_least": self.open_least,
            "points_per_page_least_in_an_interval": self.points_least,
            "ms_whole_run": {k: percentiles(h) for k, h in self.histograms.items()},
            "exit_code": self.serve.returncode,
        }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--minutes", type=float, default=10.0)
    parser.add_argument("--every-s", type=float, default=60.0)
    parser.add_argument("--streams", type=int, default=32)
    parser.add_argument("--rate-hz", type=float, default=120.0)
    parser.add_argument("--pages", type=int, default=200)
    parser.add_argument("--per-process", type=int, default=100, help="pages per process")
    parser.add_argument("--in-step", action="store_true", help="every window ends at once")
    args = parser.parse_args()
    print(
        f"# {args.streams} performers at {args.rate_hz:g} Hz into `mocap-stream serve`, "
        f"{args.pages} pages, {args.minutes:g} min{', in step' if args.in_step else ''}; "
        f"{os.cpu_count()} cores, load average "
        f"{Path('/proc/loadavg').read_text().split()[0]} before",
        flush=True,
    )
    rig = Rig(args.streams, args.rate_hz, args.pages, args.per_process, args.in_step)
    end_s = rig.start_s + 60.0 * args.minutes
    next_s = rig.start_s + args.every_s
    while True:
        time.sleep(max(0.0, min(1.0, next_s - time.monotonic(), end_s - time.monotonic())))
        rig.sample()
        now_s = time.monotonic()
        if now_s >= end_s - 0.01:
            break
        if now_s >= next_s - 0.01:
            line = rig.report()
            line.pop("_sent")
            print(json.dumps(line), flush=True)
            next_s += args.every_s
    print(json.dumps(rig.stop()), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
