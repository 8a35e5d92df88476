"""One live window's cost, piece by piece, beside the bare FFT it contains; pinned to one core.

The demonstration performer at 120 Hz, under the shipped archive's live configuration, is pushed
frame by frame through a stream's ring (:class:`~mocap_stream.live.ring.StreamBuffer`), and its
due windows are scored by an engine against the archive's clouds. Each piece is repeated
(``--calls``) in turn with a bare ``numpy.fft.rfft`` of the padded length, so that both run warm
and see the same load; the medians (over windows of the medians over calls) are printed in
microseconds and as ratios to the FFT. In a running engine other work runs between two windows
and both cost more (``benchmarks/live.py`` times them there):

- ``window alone``: :func:`~mocap_stream.method.windows.window_features` on one window's samples
  (the offline rule: the whole window filtered);
- ``ring: speed``: the ring's work for a due window (its speed, with the stream-wide filter of
  the grid samples that came since the last window);
- ``engine: score``: the engine's scoring of a stack of windows (``--stack``, default
  ``SCORE_CHUNK``), per window: spectrum, q_I, q_C, the nearest reference point, the result;
- ``live, all in``: the sum of the two.

    .venv/bin/python benchmarks/window_cost.py [--seconds 60] [--stack 8] [--repeats 3] [--calls 50]
"""

from __future__ import annotations

import argparse
import os
import time
from collections.abc import Callable, Sequence

import numpy as np
from mocap_stream.adapters.files.demo_motion import demo_frames
from mocap_stream.archive.format import default_archive_path, load_archive
from mocap_stream.live.engine import SCORE_CHUNK, Engine, Health, Reference, StreamState
from mocap_stream.live.frames import Frame
from mocap_stream.live.ring import DueWindow, StreamBuffer, StreamCounts
from mocap_stream.method.windows import WindowConfig, window_features

RATE_HZ = 120.0


def fft_then(call: Callable[[], object], n_fft: int, calls: int) -> tuple[float, float]:
    """Median seconds of a bare FFT (a speed signal padded to ``n_fft``) and of ``call``, called
    in turn ``calls`` times."""
    speed = np.random.default_rng(0).normal(size=179)
    times = []
    for _ in range(calls):
        start = time.perf_counter()
        np.fft.rfft(speed, n=n_fft)
        middle = time.perf_counter()
        call()
        times.append((middle - start, time.perf_counter() - middle))
    fft_s, call_s = np.median(times, axis=0)
    return float(fft_s), float(call_s)


class TimedBuffer(StreamBuffer):
    """The ring, with each due window's speed timed after a bare FFT (seconds)."""

    times: list[tuple[float, float]]
    calls: int

    def _window_speed(self, j: int, samples: np.ndarray) -> np.ndarray:
        made_to = self._speed_to  # each call makes the same new steps again

        def again() -> np.ndarray:
            self._speed_to = made_to
            return super(TimedBuffer, self)._window_speed(j, samples)

        self.times.append(fft_then(again, self.config.spectrum.n_fft, self.calls))
        return again()


def due_windows(
    config: WindowConfig, seconds: float, calls: int
) -> tuple[list[DueWindow], TimedBuffer]:
    """Every window of ``seconds`` of the demonstration at :data:`RATE_HZ`, and the ring's times."""
    t_s = np.arange(round(seconds * RATE_HZ)) / RATE_HZ
    positions, rotation = demo_frames(t_s)
    buffer = TimedBuffer(config)
    buffer.times, buffer.calls = [], calls
    due: list[DueWindow] = []
    for k, t in enumerate(t_s):
        due += buffer.push(Frame("s", float(t), 0.0, k, positions[k], rotation[k]))[0]
    return due, buffer


def measure(config: WindowConfig, reference: Reference, args: argparse.Namespace) -> dict:
    """Median microseconds of each piece and of the FFT beside it."""
    n_fft, calls = config.spectrum.n_fft, args.calls
    due, buffer = due_windows(config, args.seconds, calls)
    alone = [fft_then(lambda w=w: window_features(w.samples[None], w.height, config), n_fft, calls)
             for w in due]  # fmt: skip
    engine = Engine(reference)
    health = Health(1.0, RATE_HZ, 0, 0, 0, 0)
    scored = []
    engine.streams["s"] = StreamState(None, StreamCounts())
    for start in range(0, len(due) - args.stack + 1, args.stack):
        chunk = [("s", w, health) for w in due[start : start + args.stack]]
        fft_s, score_s = fft_then(lambda c=chunk: engine._score_chunk(c), n_fft, calls)
        scored.append((fft_s, score_s / args.stack))  # each window's share
    pieces = {"window alone": alone, "ring: speed": buffer.times, "engine: score": scored}
    out = {name: np.median(np.array(times), axis=0) * 1e6 for name, times in pieces.items()}
    return out


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=60.0, help="of the demonstration")
    parser.add_argument("--stack", type=int, default=SCORE_CHUNK, help="windows scored at once")
    parser.add_argument("--repeats", type=int, default=3, help="runs, each printed")
    parser.add_argument("--calls", type=int, default=50, help="of each piece per window")
    args = parser.parse_args(argv)
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {0})
    archive = load_archive(default_archive_path())
    config = archive.live or WindowConfig()
    reference = Reference(*archive.live_reference(config), config)
    print(
        f"window {config.window_s:g} s at {config.grid_hz:g} Hz, FFT of {config.spectrum.n_fft}, "
        f"stacks of {args.stack}; one core"
    )
    print(f"{'run':>3} {'load':>5} {'FFT us':>7} " + " ".join(
        f"{name + ' us':>17} {'x FFT':>5}" for name in
        ("window alone", "ring: speed", "engine: score", "live, all in")))  # fmt: skip
    for run in range(1, args.repeats + 1):
        got = measure(config, reference, args)
        fft_us = float(np.median([fft for fft, _ in got.values()]))
        pieces = [piece for _, piece in got.values()]
        pieces.append(pieces[1] + pieces[2])
        cells = " ".join(f"{us:17.1f} {us / fft_us:5.1f}" for us in pieces)
        print(f"{run:>3} {os.getloadavg()[0]:5.2f} {fft_us:7.1f} {cells}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
