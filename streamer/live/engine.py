"""The live engine: sources' events in, every stream's point every hop out to the sinks. asyncio.

Each source runs in its own task and hands its events to one bounded queue (a file source waits
when it is full; a network source has already taken its datagrams off the socket). The engine
takes every queued event, places frames on their stream's
:class:`~mocap_stream.live.ring.StreamBuffer`, scores all windows that came due in one batch (all
streams together), finds each point's nearest reference-cloud point, and puts the results into every
sink. Sinks never block it. A watchdog marks streams stale when no frame has arrived for
``max_gap_s`` of wall time. A sender that restarts (its clock goes back beyond ``max_gap_s``, or its
clock and counter go back together) restarts its stream: a "reset" status, then "new" and "live"
again. Taps (a recorder) see every event as a source yields it, before the queue; like sinks, they
must not block. A mark is stamped with the performers' last frame times as it leaves its source
(:class:`~mocap_stream.live.frames.MarkTimes`, one for all sources), so that taps and sinks see
the same moment; auxiliary sources (the keyboard, a control port) do not keep a run going. A
source that reports kernel drops (``Invalid`` with reason ``"kernel dropped"``) is said ``busy``,
a status named after the source, at most every :data:`BUSY_EVERY_S`.
"""

from __future__ import annotations

import asyncio
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from mocap_stream.archive.evaluate import nearest
from mocap_stream.archive.format import Archive
from mocap_stream.errors import FeatureError
from mocap_stream.live.frames import (
    KERNEL_DROPPED,
    Event,
    Frame,
    Invalid,
    Mark,
    MarkTimes,
    Reset,
    Source,
)
from mocap_stream.live.lifecycle import started, warn
from mocap_stream.live.results import Result, State, StreamStatus
from mocap_stream.live.ring import DueWindow, Pose, StreamBuffer, StreamCounts, pose_frames
from mocap_stream.live.sinks import Sink
from mocap_stream.method.windows import WindowConfig, speed_features

QUEUE_EVENTS = 10_000  # between the sources and the engine
BATCH_EVENTS = 2_000  # events taken per round before the due windows are scored
# Windows scored as one stack: a stack costs each window about the same as one alone, so the
# results of windows that end together go out every SCORE_CHUNK windows, not after all.
SCORE_CHUNK = 8
# Streams known only from bad input (a frame before its skeleton, say) each keep their counts
# up to this many; the rest are counted together, so invented stream ids cannot grow memory.
MAX_UNHEARD = 64
UNHEARD = "(other streams without a frame)"
# A source whose frames the kernel drops is said busy (a status) at most this often, seconds:
# under load a line a turn would add to the load; the newest count follows within this time.
BUSY_EVERY_S = 1.0
Tap = Callable[[Source, Event], None]  # sees each event and the source it came from


@dataclass(frozen=True, eq=False)
class Reference:
    """The reference clouds a live point is placed among.

    Attributes
    ----------
    points : ndarray, (n_points, 2)
        (q_I, q_C) of every window of every reference clip, made under ``config``.
    labels : ndarray of str, (n_points,)
        Category of each point.
    config : WindowConfig
    """

    points: np.ndarray
    labels: np.ndarray
    config: WindowConfig


def archive_reference(
    archive: Archive,
    *,
    window_s: float | None = None,
    hop_s: float | None = None,
    grid_hz: float | None = None,
    max_gap_s: float | None = None,
) -> Reference:
    """The archive's clouds under the live configuration it records, with any of ``window_s``
    (seconds), ``hop_s`` (seconds), ``grid_hz`` (Hz) and ``max_gap_s`` (seconds; it changes no
    point, so any serves) that is given replaced (:meth:`Archive.config_for`: of a version-3
    archive, its configuration with those values, its own ``height_s`` included).

    Raises
    ------
    ArchiveError
        When the archive's clouds were made under another configuration (or it has none); the
        message gives the command that rebuilds it.
    """
    changes = {
        name: value
        for name, value in (
            ("window_s", window_s),
            ("hop_s", hop_s),
            ("grid_hz", grid_hz),
            ("max_gap_s", max_gap_s),
        )
        if value is not None
    }
    config = archive.config_for(**changes)
    points, labels = archive.live_reference(config)
    return Reference(points, labels, config)


@dataclass(frozen=True)
class Health:
    """A stream's input as a window came due, for its result: taken then, not when the batch is
    scored, so that the result does not depend on how many events came in the same round."""

    fill: float
    input_hz: float
    late: int
    duplicate: int
    invalid: int
    dropped: int


@dataclass
class StreamState:
    """A stream's buffer, counts and what was last said about it."""

    buffer: StreamBuffer | None
    counts: StreamCounts
    last_arrival_s: float = -math.inf
    state: State = State.NEW  # NEW, LIVE or STALE
    points: int = 0
    invalid_detail: dict[str, str] = field(default_factory=dict)  # last detail per reason


class Engine:
    """Runs the sliding-window features over any number of sources and streams.

    Parameters
    ----------
    reference : Reference
        Its configuration is the engine's; a silence longer than its ``max_gap_s`` (sender time
        between frames, or wall time since the last frame) makes a stream stale.
    taps : sequence of Tap
        Called with every event and its source as the source yields it (must not block).
    clock : callable
        The wall clock in seconds that frames' ``arrival_s`` are read on (latency, staleness).
    warn : callable
        Told, as one line, of a tap or sink that failed and was removed.
    announce : callable, optional
        Told, as one line, of each source as it starts (where it listens, what it reads).
    """

    def __init__(
        self,
        reference: Reference,
        *,
        taps: Sequence[Tap] = (),
        clock: Callable[[], float] = time.monotonic,
        warn: Callable[[str], None] = warn,
        announce: Callable[[str], None] | None = None,
    ) -> None:
        self.taps = list(taps)
        self.reference = reference
        self.config = reference.config
        self.clock = clock
        self.warn = warn
        self.announce = announce
        self.streams: dict[str, StreamState] = {}
        self._unheard: set[str] = set()  # streams that have had bad input and no frame yet
        self._sinks: list[Sink] = []
        self._due: list[tuple[str, DueWindow, Health]] = []
        self._mark_times = MarkTimes()
        self._busy_said_s: dict[str, float] = {}  # per source: when it was last said busy
        self._busy_unsaid: set[str] = set()  # sources with kernel drops not yet said

    async def run(self, sources: Sequence[Source], sinks: Sequence[Sink]) -> None:
        """Start every source, then serve until all of them end (or the task is cancelled).

        Sources are started before anything runs, so that one that cannot start (a missing
        file, a port in use) raises its SourceError at once; those already started are closed.
        Auxiliary sources do not count: the run ends with the last of the others (and goes on
        until cancelled when every source is auxiliary).
        """
        self._sinks = list(sinks)
        async with started(sources, self.announce):
            queue: asyncio.Queue[Event | None] = asyncio.Queue(QUEUE_EVENTS)
            ending = [not s.auxiliary for s in sources]
            pumps = [
                asyncio.create_task(self._pump(s, queue, ends=e))
                for s, e in zip(sources, ending, strict=True)
            ]
            watchdog = asyncio.create_task(self._watch_stale())
            try:
                await self._consume(queue, sum(ending) or -1)
            finally:
                watchdog.cancel()
                for pump in pumps:
                    pump.cancel()
                await asyncio.gather(*pumps, watchdog, return_exceptions=True)

    async def _pump(
        self, source: Source, queue: asyncio.Queue[Event | None], *, ends: bool
    ) -> None:
        try:
            async for event in source.events():
                event = self._mark_times.see(event)
                for tap in list(self.taps):
                    try:
                        tap(source, event)
                    except Exception as exc:  # as a broken sink: removed, the rest go on
                        self.taps.remove(tap)
                        self.warn(f"mocap-stream: a tap failed and was removed: {exc!r}")
                await queue.put(event)
        finally:
            if ends:
                await queue.put(None)  # this source has ended

    async def _consume(self, queue: asyncio.Queue[Event | None], n_sources: int) -> None:
        """Take events until ``n_sources`` have ended (-1: until cancelled)."""
        running = n_sources
        while running:
            event: Event | None = await queue.get()
            events = []
            for _ in range(BATCH_EVENTS):
                if event is None:
                    running -= 1
                else:
                    events.append(event)
                if queue.empty():
                    break
                event = queue.get_nowait()
            self.handle_round(events)
            self.score()
            await asyncio.sleep(0)  # let sources and sinks run between rounds

    def handle(self, event: Event) -> None:
        """Apply one event to its stream (pure bookkeeping; scoring waits for :meth:`score`)."""
        self.handle_round([event])

    def handle_round(self, events: Sequence[Event]) -> None:
        """Apply a round's events to their streams, in order, as :meth:`handle` one by one would;
        the frames' own work (pelvis frame, heights) is done for all of them at once."""
        poses = iter(pose_frames([event for event in events if isinstance(event, Frame)]))
        for event in events:
            if isinstance(event, Invalid):
                heard = self._state_of_invalid(event.stream)
                self._count_invalid(heard, event.reason, event.detail, event.count)
                if event.reason == KERNEL_DROPPED:
                    self._busy_unsaid.add(event.stream)
                continue
            if isinstance(event, Mark):
                self._say_mark(event)
                continue
            self._unheard.discard(event.stream)
            state = self.streams.get(event.stream)
            if state is None:
                state = self.streams[event.stream] = StreamState(None, StreamCounts())
            if isinstance(event, Reset):
                self._reset(state, event.stream, event.reason)
            else:
                self._take(event, next(poses), state)
        if self._busy_unsaid:
            self._say_busy()

    def _state_of_invalid(self, stream: str) -> StreamState:
        """The state bad input for ``stream`` is counted in: its own, unless it has never had a
        frame and :data:`MAX_UNHEARD` such streams are counted already."""
        if stream not in self.streams:
            if len(self._unheard) >= MAX_UNHEARD:
                stream = UNHEARD
            else:
                self._unheard.add(stream)
        state = self.streams.get(stream)
        if state is None:
            state = self.streams[stream] = StreamState(None, StreamCounts())
        return state

    def _reset(self, state: StreamState, stream: str, reason: str) -> None:
        state.buffer, state.state = None, State.NEW  # LIVE is said again after a full window
        self._say(StreamStatus(stream, State.RESET, reason))

    def _take(self, frame: Frame, pose: Pose, state: StreamState) -> None:
        if not pose.finite:
            self._count_invalid(state, "non-finite", f"{frame.stream}: a frame holds NaN or inf")
            return
        restart = state.buffer.restart_reason(frame) if state.buffer is not None else None
        if restart is not None:  # the sender restarted: a new grid from this frame on
            self._reset(state, frame.stream, restart)
        if state.buffer is None:
            state.buffer = StreamBuffer(self.config)
            state.buffer.counts = state.counts  # one set of counts across resets
            self._say(StreamStatus(frame.stream, State.NEW, "first frame"))
        try:
            due, gap = state.buffer.push(frame, pose)
        except FeatureError as exc:
            self._count_invalid(state, "pose", f"{frame.stream}: {exc}")
            return
        state.last_arrival_s = frame.arrival_s
        if gap and state.state != State.STALE:
            state.state = State.STALE
            self._say(StreamStatus(frame.stream, State.STALE, "a gap in the sender's timestamps"))
        if due:
            counts, buffer = state.counts, state.buffer
            health = Health(
                buffer.fill, buffer.input_hz, counts.late, counts.duplicate, counts.n_invalid,
                counts.dropped,
            )  # fmt: skip
            self._due.extend((frame.stream, window, health) for window in due)

    def score(self) -> list[Result]:
        """Score every window that came due, in one batch, and hand the results to the sinks;
        returns them too, oldest first (for a caller without sinks)."""
        due, self._due = self._due, []
        results: list[Result] = []
        for start in range(0, len(due), SCORE_CHUNK):
            results += self._score_chunk(due[start : start + SCORE_CHUNK])
        return results

    def _score_chunk(self, due: list[tuple[str, DueWindow, Health]]) -> list[Result]:
        """Score ``due`` windows as one stack and hand their results to the sinks at once."""
        speed = np.stack([window.speed for _, window, _ in due])
        q, psd = speed_features(speed, self.config)
        moving = np.flatnonzero(~np.isnan(q[:, 0]))
        index, distance = nearest(self.reference.points, q[moving])
        now_s = self.clock()
        results: list[Result] = []
        for k, i in enumerate(moving):
            stream, window, health = due[i]
            state = self.streams[stream]
            if state.state != State.LIVE:
                state.state = State.LIVE
                self._say(StreamStatus(stream, State.LIVE, "a full window of frames"))
            state.points += 1
            results.append(
                Result(
                    stream=stream,
                    t_s=window.t_s,
                    q_I=float(q[i, 0]),
                    q_C=float(q[i, 1]),
                    nearest_category=str(self.reference.labels[index[k]]),
                    distance=float(distance[k]),
                    window_s=self.config.window_s,
                    fill=health.fill,
                    input_hz=health.input_hz,
                    latency_ms=1e3 * (now_s - window.arrival_s),
                    late=health.late,
                    duplicate=health.duplicate,
                    invalid=health.invalid,
                    dropped=health.dropped,
                    stale=False,
                    speed=speed[i],
                    psd=psd[i],
                )
            )
            self._say(results[-1])
        return results

    def _count_invalid(self, state: StreamState, reason: str, detail: str, count: int = 1) -> None:
        state.counts.invalid[reason] = state.counts.invalid.get(reason, 0) + count
        state.invalid_detail[reason] = detail

    def _say(self, item: Result | StreamStatus) -> None:
        for sink in list(self._sinks):
            try:
                sink.put(item)
            except Exception as exc:  # a broken sink must not stop the engine or the others
                self._sinks.remove(sink)
                self.warn(f"mocap-stream: a sink failed and was removed: {exc!r}")

    def _say_busy(self) -> None:
        """Say each source with kernel drops not yet said busy, unless said within
        :data:`BUSY_EVERY_S`: the count so far, in the reason."""
        now_s = self.clock()
        for source in list(self._busy_unsaid):
            if now_s - self._busy_said_s.get(source, -math.inf) < BUSY_EVERY_S:
                continue
            self._busy_unsaid.discard(source)
            self._busy_said_s[source] = now_s
            state = self._state_of_invalid(source)
            n = state.counts.invalid.get(KERNEL_DROPPED, 0)
            reason = (
                f"the computer is too busy: {n} frames dropped by the system before they were read"
            )
            self._say(StreamStatus(source, State.BUSY, reason))

    def _say_mark(self, mark: Mark) -> None:
        for sink in list(self._sinks):
            try:
                sink.mark(mark)
            except Exception as exc:
                self._sinks.remove(sink)
                self.warn(f"mocap-stream: a sink failed and was removed: {exc!r}")

    async def _watch_stale(self) -> None:
        while True:
            await asyncio.sleep(self.config.max_gap_s / 2)
            if self._busy_unsaid:
                self._say_busy()
            now_s = self.clock()
            for name, state in self.streams.items():
                silent_s = now_s - state.last_arrival_s
                if state.state == State.LIVE and silent_s > self.config.max_gap_s:
                    state.state = State.STALE
                    self._say(StreamStatus(name, State.STALE, f"no frame for {silent_s:.2f} s"))

    def summary(self) -> dict[str, dict[str, object]]:
        """Per stream: frames taken, points given, every count, and as measured now over the
        newest window's grid samples (over those so far while the first window fills), the
        input rate ``input_hz`` and the ``fill``; ``span_s``, the sender seconds from the
        stream's first frame (since its last reset) to its newest."""
        return {
            name: {
                "frames": state.counts.frames,
                "points": state.points,
                "late": state.counts.late,
                "duplicate": state.counts.duplicate,
                "dropped": state.counts.dropped,
                "invalid": dict(state.counts.invalid),
                "state": state.state,
                **_measured(state.buffer),
            }
            for name, state in self.streams.items()
        }


def _measured(buffer: StreamBuffer | None) -> dict[str, float]:
    """A stream's input rate (Hz), fill (0 to 1) and span (seconds) now; 0 before a frame."""
    if buffer is None or buffer.t0_s is None:
        return {"input_hz": 0.0, "fill": 0.0, "span_s": 0.0}
    span_s = buffer.last_t_s - buffer.t0_s
    return {"input_hz": buffer.input_hz, "fill": buffer.fill, "span_s": span_s}
