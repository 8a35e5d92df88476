"""How many 120 Hz performers one engine process holds: native OSC (or VMC) over loopback from
another process.

For each count of streams, a sender process (pinned to the second core) plays that many copies
of the demonstration performer, each with its own phase, in the project's OSC format at the given
rate; this process (pinned to the first core) runs the engine on a real UDP port. Printed per
count: the time of one feature update (each scored window's share of its batch; median, p99)
beside the bare FFT of the same padded length, the arrival-to-result latency (median, p99),
frames lost (sent but never taken, plus counter gaps), and the engine process's CPU share.

``--format vmc``: each performer is a VMC sender of its own (its own socket, so its own
stream), one bundle of 55 bones per frame stamped with NTP time (``benchmarks/vmc_load.py``);
VMC has no frame counter, so only frames never taken count as lost. VMC senders send at 60 Hz.

``--format rokoko`` / ``--format mvn``: each performer a Rokoko Studio actor of 63 joints in an
LZ4 datagram from its own socket (its own stream), or an MVN character (its own character id, one
socket) of 23 segments; every performer plays the same demonstration frames
(``benchmarks/suits_load.py``, whose decode costs per frame are printed first). Rokoko has no frame
counter, so only frames never taken count as lost; MVN's sample counter shows gaps. Rokoko
streams at 60 Hz, MVN at 60 or 120 Hz.

``--format axis``: the performers are avatars of one Perception Neuron Axis sender (one socket),
each a binary BVH-broadcast frame of Axis Neuron's 59 joints without displacement per tick
(``benchmarks/axis_load.py``, whose decode costs per frame are printed first); the frame index is
the counter, so gaps show. Axis broadcasts at 60 to 120 Hz.
``--skeleton cmu31``: the native senders declare a 31-joint CMU skeleton (the joints beyond the
roles at the pelvis), ``vmc55`` Unity's 55 HumanBodyBones (as VMC senders send them; the bones
beyond the roles at the pelvis), ``unity19`` (the default) one joint per role; ``--no-pelvis``:
they send positions only, as position-only senders do, so the engine estimates every pelvis
rotation.
``--through watch``: the engine is the real ``mocap-stream watch --source osc://... --json``, a
subprocess on the first core writing its points to a file; its points are counted there and its
frames, losses and kernel drops read from the summary it prints when stopped (no per-window time
then). ``--through serve``: the same with the real ``mocap-stream serve --source osc://...`` on
the first core, its points counted by a real websocket client on its viewer port (a process of
this script on the second core, beside the sender; ``points`` is what that page received, of
those the summary says were served: a page that lags skips to the newest point), its frames,
losses and kernel drops read from its summary. ``--contend``: a CPU-bound process pinned to the
engine's core for the whole run. Every table is headed by this machine's bare FFT time, so that
figures compare across machines as ratios.

``--lsl`` (the ``lsl`` extra): then, beside those, the same counts of performers as LSL streams
from another process, one ``lsl:`` inlet each (``benchmarks/lsl.py`` measures them): frames
per second one inlet takes, and push-to-result latency (median, p99) with the frames lost:

    .venv/bin/python benchmarks/live.py [--streams 1,8,32,64] [--seconds 20] [--rate-hz 120]
    .venv/bin/python benchmarks/live.py --format vmc --rate-hz 60 [--streams 1,32,64,96]
    .venv/bin/python benchmarks/live.py --format rokoko --rate-hz 60 [--streams 1,8,16]
    .venv/bin/python benchmarks/live.py --format mvn --rate-hz 120 [--streams 1,8,32]
    .venv/bin/python benchmarks/live.py --format axis --rate-hz 120 [--streams 1,8,32]
    .venv/bin/python benchmarks/live.py --lsl [--streams 1,8,32]
    .venv/bin/python benchmarks/live.py --through watch --skeleton cmu31 --no-pelvis [--contend]
    .venv/bin/python benchmarks/live.py --through serve [--streams 8,32,64] [--contend]
    .venv/bin/python benchmarks/live.py --skeleton vmc55 [--through watch|serve]
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import errno
import json
import os
import re
import resource
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

import numpy as np
from mocap_stream.adapters.decoder import Decoder
from mocap_stream.adapters.files.demo_motion import demo_frames
from mocap_stream.adapters.osc.humanoid import BONES
from mocap_stream.adapters.osc.native import NativeDecoder, encode_frame, encode_skeleton
from mocap_stream.adapters.osc.udp import OscUdpSource
from mocap_stream.adapters.osc.vmc import VmcDecoder
from mocap_stream.adapters.suits.axis import AxisDecoder
from mocap_stream.adapters.suits.mvn import MvnDecoder
from mocap_stream.adapters.suits.rokoko import RokokoDecoder
from mocap_stream.archive.format import default_archive_path, load_archive
from mocap_stream.live import engine as engine_module
from mocap_stream.live.engine import Engine, Reference
from mocap_stream.live.results import Result, StreamStatus
from mocap_stream.live.ring import StreamBuffer
from mocap_stream.live.sinks import Sink
from mocap_stream.method.skeleton import LAYOUTS, ROLES, map_roles
from mocap_stream.method.windows import window_features
from scipy.spatial.transform import Rotation

# the senders' skeletons: one distinct name per role, CMU's 31 joints (cmu-mb names), or
# Unity's 55 HumanBodyBones as VMC senders name them, in Unity's order
SKELETONS = {
    "unity19": [LAYOUTS["unity"][role][0] for role in ROLES],
    "cmu31": (
        "Hips LHipJoint LeftUpLeg LeftLeg LeftFoot LeftToeBase RHipJoint RightUpLeg RightLeg "
        "RightFoot RightToeBase LowerBack Spine Spine1 Neck Neck1 Head LeftShoulder LeftArm "
        "LeftForeArm LeftHand LeftFingerBase LeftHandIndex1 LThumb RightShoulder RightArm "
        "RightForeArm RightHand RightFingerBase RightHandIndex1 RThumb"
    ).split(),
    "vmc55": list(BONES),
}


def send_vmc(n_streams: int, port: int, seconds: float, rate_hz: float) -> None:
    """The VMC sender process: every performer's bundle each tick from its own socket."""
    from vmc_load import demo_bundles, stamped

    n_frames = int(seconds * rate_hz)
    cycle = demo_bundles(np.arange(int(60 * rate_hz)) / rate_hz)  # the demonstration's minute
    phase = [k * len(cycle) // max(n_streams, 1) for k in range(n_streams)]
    sockets = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(n_streams)]
    print("ready", flush=True)  # what came before (making the datagrams) is not timed
    start = time.monotonic()
    for i in range(n_frames):
        delay = start + i / rate_hz - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        for k, out in enumerate(sockets):
            out.sendto(
                stamped(cycle[(i + phase[k]) % len(cycle)], i / rate_hz), ("127.0.0.1", port)
            )
    print(n_frames, flush=True)


def send_suit(format_: str, n_streams: int, port: int, seconds: float, rate_hz: float) -> None:
    """The suit sender process: Rokoko actors from a socket each, or MVN characters from one."""
    from suits_load import mvn_datagrams, rokoko_datagrams

    n_frames = int(seconds * rate_hz)
    times_s = np.arange(n_frames) / rate_hz
    rokoko_ = format_ == "rokoko"
    # MVN: character 0's datagrams, each performer's id written into header byte 16 as sent
    frames = (
        rokoko_datagrams(times_s, "Dancer", compress=True) if rokoko_ else mvn_datagrams(times_s, 0)
    )
    sockets = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
               for _ in range(n_streams if rokoko_ else 1)]  # fmt: skip
    print("ready", flush=True)  # what came before (making the datagrams) is not timed
    start = time.monotonic()
    for i in range(n_frames):
        delay = start + i / rate_hz - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        for k in range(n_streams):
            if rokoko_:
                sockets[k].sendto(frames[i], ("127.0.0.1", port))
            else:
                datagram = frames[i][:16] + bytes([k]) + frames[i][17:]
                sockets[0].sendto(datagram, ("127.0.0.1", port))
    print(n_frames, flush=True)


def send_axis(n_streams: int, port: int, seconds: float, rate_hz: float) -> None:
    """The Axis sender process: every avatar's binary frame each tick, from one socket."""
    from axis_load import datagrams

    n_frames = int(seconds * rate_hz)
    times_s = np.arange(n_frames) / rate_hz
    frames = [datagrams(times_s, k) for k in range(n_streams)]
    out = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    print("ready", flush=True)  # what came before (making the datagrams) is not timed
    start = time.monotonic()
    for i in range(n_frames):
        delay = start + i / rate_hz - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        for k in range(n_streams):
            out.sendto(frames[k][i], ("127.0.0.1", port))
    print(n_frames, flush=True)


DECODERS = {"native": NativeDecoder, "vmc": VmcDecoder, "rokoko": RokokoDecoder, "mvn": MvnDecoder}


def decoder_of(format_: str, rate_hz: float) -> Decoder:
    """A new decoder of ``format_``; Axis's skeleton has the sender's rate as its Frame Time."""
    if format_ == "axis":
        from axis_load import skeleton

        return AxisDecoder(skeleton(rate_hz))
    return DECODERS[format_]()


def send(
    n_streams: int, port: int, seconds: float, rate_hz: float, skeleton: str, pelvis: bool
) -> None:
    """The sender process: every stream's frame each tick, paced against the start time."""
    n_frames = int(seconds * rate_hz)
    t_s = np.arange(n_frames) / rate_hz
    offsets = np.arange(n_streams) * 60.0 / max(n_streams, 1)  # each in another demo phase
    names = SKELETONS[skeleton]
    role_joints = map_roles(names).indices  # where the receiver reads each role
    packets = []
    for k in range(n_streams):
        positions, rotation = demo_frames(t_s + offsets[k])
        joints = np.repeat(positions[:, :1], len(names), axis=1)  # the rest at the pelvis
        joints[:, role_joints] = positions
        quaternions = Rotation.from_matrix(rotation).as_quat() if pelvis else [None] * n_frames
        packets.append(
            [encode_frame(f"p{k}", i, t_s[i], joints[i], quaternions[i]) for i in range(n_frames)]
        )
    skeletons = [encode_skeleton(f"p{k}", names) for k in range(n_streams)]
    out = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    print("ready", flush=True)  # what came before (making the datagrams) is not timed
    start = time.monotonic()
    for i in range(n_frames):
        if i % int(rate_hz) == 0:
            for skeleton in skeletons:
                out.sendto(skeleton, ("127.0.0.1", port))
        delay = start + i / rate_hz - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        for k in range(n_streams):
            out.sendto(packets[k][i], ("127.0.0.1", port))
    print(n_frames, flush=True)


class TimedBuffer(StreamBuffer):
    """The ring, with the time of its work for each due window (its speed) summed, seconds."""

    pending_s = 0.0  # since the engine's last scoring batch

    def _window_speed(self, j: int, samples: np.ndarray) -> np.ndarray:
        start = time.perf_counter()
        speed = super()._window_speed(j, samples)
        TimedBuffer.pending_s += time.perf_counter() - start
        return speed


class TimedEngine(Engine):
    """The engine, with each scoring batch timed (seconds, windows in it), the ring's work for
    its windows included (the engine's rings are :class:`TimedBuffer`)."""

    batches: list[tuple[float, int]]

    def score(self) -> list[Result]:
        n = len(self._due)
        start = time.perf_counter()
        results = super().score()
        if n:
            self.batches.append((time.perf_counter() - start + TimedBuffer.pending_s, n))
        TimedBuffer.pending_s = 0.0
        return results


class Latencies(Sink):
    def __init__(self) -> None:
        self.latency_ms: list[float] = []

    def put(self, item: Result | StreamStatus) -> None:
        if isinstance(item, Result):
            self.latency_ms.append(item.latency_ms)

    async def close(self) -> None:
        pass


def cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def sender_command(args: argparse.Namespace, n_streams: int, port: int) -> list[str]:
    """The sender subprocess's command line: ``n_streams`` performers to ``port``."""
    return [
        sys.executable, __file__, "--send", str(n_streams), "--port", str(port),
        "--seconds", str(args.seconds), "--rate-hz", str(args.rate_hz), "--format", args.format,
        "--skeleton", args.skeleton, *(["--no-pelvis"] if args.no_pelvis else []),
    ]  # fmt: skip


async def run(reference: Reference, n_streams: int, args: argparse.Namespace) -> dict:
    format_ = args.format
    source = OscUdpSource("127.0.0.1", 0, decoder_of(format_, args.rate_hz))
    engine = TimedEngine(reference)
    engine.batches = []
    sink = Latencies()
    task = asyncio.create_task(engine.run([source], [sink]))
    while source._sock is None:
        await asyncio.sleep(0.01)
    sender = await asyncio.create_subprocess_exec(
        *sender_command(args, n_streams, source.port), stdout=subprocess.PIPE
    )
    assert sender.stdout is not None
    await sender.stdout.readline()  # "ready": timed from its first datagram
    cpu0, wall0 = cpu_s(), time.monotonic()
    out, _ = await sender.communicate()
    await asyncio.sleep(0.5)  # the last datagrams
    cpu, wall = cpu_s() - cpu0, time.monotonic() - wall0
    task.cancel()
    with contextlib.suppress(asyncio.CancelledError):
        await task
    sent = int(out.decode().split()[-1]) * n_streams
    summary = engine.summary()
    taken = sum(int(s["frames"]) for s in summary.values())  # type: ignore[call-overload]
    gaps = sum(int(s["dropped"]) for s in summary.values())  # type: ignore[call-overload]
    kernel = source.kernel_dropped
    per_window = [t / n for t, n in engine.batches for _ in range(n)]
    return {
        "update_us": np.percentile(per_window, [50, 99]) * 1e6 if per_window else [np.nan] * 2,
        "latency_ms": np.percentile(sink.latency_ms, [50, 99]) if sink.latency_ms else [np.nan] * 2,
        "lost": sent - taken,
        "gaps": gaps,
        "kernel": kernel,
        "cpu": cpu / wall,
        "points": len(sink.latency_ms),
    }


SUMMARY_LINE = re.compile(
    r"^mocap-stream: (\S+): (\d+) frames?, (\d+) points?[;:] .*dropped (\d+);"
)


THROUGH = {
    "engine": "engine",
    "watch": "mocap-stream watch --json",
    "serve": "mocap-stream serve, one websocket page",
}
WATCH_URLS = {
    "native": "osc://127.0.0.1:{port}",
    "vmc": "osc://127.0.0.1:{port}?format=vmc",
    "rokoko": "rokoko://127.0.0.1:{port}",
    "mvn": "mvn://127.0.0.1:{port}",
}


def run_watch(n_streams: int, args: argparse.Namespace) -> dict:
    """``mocap-stream watch --json`` as a subprocess on the first core, its points to a file."""
    port = free_udp_port()
    url = WATCH_URLS[args.format].format(port=port)
    with tempfile.TemporaryDirectory() as folder:
        points_path = Path(folder) / "points.jsonl"
        with points_path.open("w") as points_file:
            watch = subprocess.Popen(
                [sys.executable, "-m", "mocap_stream", "watch", "--json", "--source", url],
                stdout=points_file, stderr=subprocess.PIPE, text=True,
                preexec_fn=lambda: os.sched_setaffinity(0, {0}),
            )  # fmt: skip
            while not udp_port_taken(port):
                time.sleep(0.05)
            sender = subprocess.Popen(
                sender_command(args, n_streams, port), stdout=subprocess.PIPE, text=True
            )
            assert sender.stdout is not None
            sender.stdout.readline()  # "ready": timed from its first datagram
            cpu0, wall0 = process_cpu_s(watch.pid), time.monotonic()
            sent_line, _ = sender.communicate()
            time.sleep(0.5)  # the last datagrams
            cpu, wall = process_cpu_s(watch.pid) - cpu0, time.monotonic() - wall0
            watch.send_signal(signal.SIGINT)
            _, errors = watch.communicate(timeout=60)
        points = [json.loads(line) for line in points_path.read_text().splitlines()]
    latency_ms = [p["latency_ms"] for p in points if p.get("type") == "point"]
    row, _ = command_row(errors, url, int(sent_line.split()[-1]) * n_streams, latency_ms)
    return row | {"cpu": cpu / wall}


def command_row(errors: str, url: str, sent: int, latency_ms: list[float]) -> tuple[dict, int]:
    """A table row (all but the CPU share) of a command run as a subprocess, from the summary it
    printed when stopped (``errors``, its stderr; the performers' lines summed, the source's own,
    named by ``url``, left out), the frames ``sent`` and the points' latencies (ms); and the
    points the summary says the command made."""
    frames = points = gaps = 0
    for line in errors.splitlines():
        if (match := SUMMARY_LINE.match(line)) and not match.group(1).startswith(url[:6]):
            frames += int(match.group(2))
            points += int(match.group(3))
            gaps += int(match.group(4))
    row = {
        "update_us": [np.nan] * 2,
        "latency_ms": np.percentile(latency_ms, [50, 99]) if latency_ms else [np.nan] * 2,
        "lost": sent - frames,
        "gaps": gaps,
        "kernel": sum(int(n) for n in re.findall(r"kernel dropped (\d+)", errors)),
        "points": len(latency_ms),
    }
    return row, points


def run_serve(n_streams: int, args: argparse.Namespace) -> dict:
    """``mocap-stream serve`` as a subprocess on the first core; its points counted by a real
    websocket client on its viewer port (a process of this script on the second core, beside
    the sender), its frames, losses and kernel drops read from the summary it prints when
    stopped."""
    port = free_udp_port()
    url = WATCH_URLS[args.format].format(port=port)
    serve = subprocess.Popen(
        [sys.executable, "-m", "mocap_stream", "serve", "--port", "0", "--source", url],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        preexec_fn=lambda: os.sched_setaffinity(0, {0}),
    )  # fmt: skip
    assert serve.stdout is not None
    found = re.search(r"http://127\.0\.0\.1:(\d+)/", serve.stdout.readline())
    assert found, "serve printed no viewer address"
    while not udp_port_taken(port):
        time.sleep(0.05)
    page = subprocess.Popen(
        [sys.executable, __file__, "--page", found.group(1)], stdout=subprocess.PIPE, text=True
    )
    assert page.stdout is not None
    page.stdout.readline()  # "ready": its hello came
    sender = subprocess.Popen(
        sender_command(args, n_streams, port), stdout=subprocess.PIPE, text=True
    )
    assert sender.stdout is not None
    sender.stdout.readline()  # "ready": timed from its first datagram
    cpu0, wall0 = process_cpu_s(serve.pid), time.monotonic()
    sent_line, _ = sender.communicate()
    time.sleep(0.5)  # the last datagrams
    cpu, wall = process_cpu_s(serve.pid) - cpu0, time.monotonic() - wall0
    serve.send_signal(signal.SIGINT)  # it closes the page's socket, which then reports
    _, errors = serve.communicate(timeout=60)
    seen, _ = page.communicate(timeout=60)
    latency_ms = json.loads(seen)["latency_ms"]
    row, served = command_row(errors, url, int(sent_line.split()[-1]) * n_streams, latency_ms)
    return row | {"cpu": cpu / wall, "served": served}


def count_points(port: int) -> None:
    """The page process: a websocket client on the viewer's ``port`` that keeps every point's
    latency until the server closes the socket, then prints them as JSON."""
    from websockets.exceptions import ConnectionClosed
    from websockets.sync.client import connect

    latency_ms: list[float] = []
    with connect(f"ws://127.0.0.1:{port}/ws", max_size=None) as page:
        page.recv()  # the hello
        print("ready", flush=True)
        with contextlib.suppress(ConnectionClosed):
            while True:
                message = json.loads(page.recv())
                if message["type"] == "point":
                    latency_ms.append(message["latency_ms"])
    print(json.dumps({"latency_ms": latency_ms}), flush=True)


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def udp_port_taken(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        try:
            probe.bind(("127.0.0.1", port))
        except OSError as exc:
            return exc.errno == errno.EADDRINUSE
        return False


def process_cpu_s(pid: int) -> float:
    """User and system CPU seconds of process ``pid`` so far (Linux's /proc)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


@contextlib.contextmanager
def contending(on: bool) -> Iterator[None]:
    """A CPU-bound process pinned to the first core (the engine's) while inside, if ``on``."""
    if not on:
        yield
        return
    busy = subprocess.Popen(
        [sys.executable, "-c", "while True: pass"],
        preexec_fn=lambda: os.sched_setaffinity(0, {0}),
    )
    try:
        yield
    finally:
        busy.kill()
        busy.wait()


def timed(call: Callable[[], object], repeats: int = 2000) -> float:
    """Median seconds of one call."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        call()
        times.append(time.perf_counter() - start)
    return float(np.median(times))


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--streams", default="1,8,32,64")
    parser.add_argument("--seconds", type=float, default=20.0)
    parser.add_argument("--rate-hz", type=float, default=120.0)
    parser.add_argument("--format", choices=(*DECODERS, "axis"), default="native")
    parser.add_argument("--skeleton", choices=tuple(SKELETONS), default="unity19")
    parser.add_argument("--no-pelvis", action="store_true", help="positions only (native)")
    parser.add_argument("--through", choices=("engine", "watch", "serve"), default="engine")
    parser.add_argument("--contend", action="store_true", help="a busy loop on the engine's core")
    parser.add_argument("--lsl", action="store_true", help="LSL inlets too, beside OSC")
    parser.add_argument("--send", type=int, help=argparse.SUPPRESS)
    parser.add_argument("--port", type=int, help=argparse.SUPPRESS)
    parser.add_argument("--page", type=int, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.page is not None:
        with contextlib.suppress(OSError):
            os.sched_setaffinity(0, {1})
        count_points(args.page)
        return 0
    if args.format != "native" and (args.skeleton != "unity19" or args.no_pelvis):
        parser.error("--skeleton and --no-pelvis are the native format's")
    if args.send is not None:
        with contextlib.suppress(OSError):
            os.sched_setaffinity(0, {1})
        if args.format in ("rokoko", "mvn"):
            send_suit(args.format, args.send, args.port, args.seconds, args.rate_hz)
            return 0
        if args.format == "axis":
            send_axis(args.send, args.port, args.seconds, args.rate_hz)
        elif args.format == "vmc":
            send_vmc(args.send, args.port, args.seconds, args.rate_hz)
        else:
            pelvis = not args.no_pelvis
            send(args.send, args.port, args.seconds, args.rate_hz, args.skeleton, pelvis)
        return 0
    with contextlib.suppress(OSError):
        os.sched_setaffinity(0, {0})
    engine_module.StreamBuffer = TimedBuffer  # type: ignore[attr-defined]  # its rings timed
    archive = load_archive(default_archive_path())
    assert archive.live is not None
    config = archive.live
    reference = Reference(*archive.live_reference(config), config)
    rng = np.random.default_rng(0)
    window = rng.normal(size=(1, config.n_window, len(ROLES), 3))
    speed = rng.normal(size=config.n_window - 1)
    fft_us = timed(lambda: np.fft.rfft(speed, n=config.spectrum.n_fft)) * 1e6
    single_us = timed(lambda: window_features(window, 1.0, config), 500) * 1e6
    if args.format in ("rokoko", "mvn"):
        from suits_load import decode_costs

        for name, us in decode_costs():
            print(f"decode per frame: {name:<40} {us:8.1f} us")
    if args.format == "axis":
        from axis_load import decode_costs as axis_costs

        for name, us in axis_costs(args.rate_hz):
            print(f"decode per frame: {name:<40} {us:8.1f} us")
    skeleton = f" {args.skeleton}{', no pelvis' if args.no_pelvis else ''}"
    print(
        f"{THROUGH[args.through]} on one core"
        f"{' shared with a busy loop' if args.contend else ''}; {args.format}"
        f"{skeleton if args.format == 'native' else ''}, {args.rate_hz:g} Hz per stream for "
        f"{args.seconds:g} s; window "
        f"{config.window_s:g} s at {config.grid_hz:g} Hz, FFT of {config.spectrum.n_fft}; "
        f"load average {os.getloadavg()[0]:.2f}"
    )
    print(
        f"bare FFT {fft_us:.1f} us; one window alone (the offline rule) {single_us:.1f} us "
        f"({single_us / fft_us:.1f}x the FFT)"
    )
    print(
        f"{'streams':>7} {'update us p50':>13} {'p99':>6} {'x FFT':>6} {'latency ms p50':>14} "
        f"{'p99':>6} {'lost':>6} {'gaps':>5} {'kernel':>6} {'CPU':>5} {'points':>7}"
    )
    for n in (int(s) for s in args.streams.split(",")):
        with contending(args.contend):
            if args.through == "watch":
                r = run_watch(n, args)
            elif args.through == "serve":
                r = run_serve(n, args)
            else:
                r = asyncio.run(run(reference, n, args))
        print(
            f"{n:>7} {r['update_us'][0]:>13.1f} {r['update_us'][1]:>6.1f} "
            f"{r['update_us'][0] / fft_us:>6.1f} {r['latency_ms'][0]:>14.2f} "
            f"{r['latency_ms'][1]:>6.2f} {r['lost']:>6} {r['gaps']:>5} {r['kernel']:>6} "
            f"{r['cpu']:>5.0%} {r['points']:>7}"
            f"{'' if 'served' not in r else ' of ' + str(r['served']) + ' served'}",
            flush=True,
        )
    if args.lsl:
        print(f"bare FFT {fft_us:.1f} us (this machine)")
        lsl_beside(args.streams, args.seconds, args.rate_hz)
    return 0


def lsl_beside(streams: str, seconds: float, rate_hz: float) -> None:
    """The same performers over LSL: one inlet's frames per second, then latency per count."""
    import lsl  # benchmarks/lsl.py, beside this file; it needs the lsl extra

    fps = asyncio.run(lsl.throughput(40_000, rate_hz, with_engine=True))
    print(f"LSL: one inlet and the engine take {fps:,.0f} frames/s", flush=True)
    print(f"{'streams':>7} {'LSL push->result ms p50':>23} {'p99':>6} {'lost':>6} {'points':>7}")
    for n in (int(s) for s in streams.split(",")):
        r = asyncio.run(lsl.latency(n, seconds, rate_hz))
        push = np.percentile(r["push"], [50, 99])
        print(
            f"{n:>7} {push[0]:>23.2f} {push[1]:>6.2f} {int(r['lost']):>6} {r['push'].size:>7}",
            flush=True,
        )


if __name__ == "__main__":
    sys.exit(main())
