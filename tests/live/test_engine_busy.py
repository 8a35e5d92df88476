"""A source whose datagrams the kernel dropped is said busy: a status named after the source,
with the count so far, at most once a second, the newest count following the last drop."""

from __future__ import annotations

from mocap_stream.live.engine import BUSY_EVERY_S, Engine
from mocap_stream.live.frames import KERNEL_DROPPED, Invalid
from mocap_stream.live.results import State, StreamStatus

from live_helpers import REFERENCE, ListSink


def _dropped(n: int) -> Invalid:
    return Invalid("osc://busy", KERNEL_DROPPED, f"osc://busy: {n} datagrams dropped", count=n)


def _said(sink: ListSink) -> list[tuple[str, State, str]]:
    return [(i.stream, i.state, i.reason) for i in sink.items if isinstance(i, StreamStatus)]


def _busy(n: int) -> tuple[str, State, str]:
    reason = f"the computer is too busy: {n} frames dropped by the system before they were read"
    return ("osc://busy", State.BUSY, reason)


def test_kernel_drops_are_said_at_once_then_at_most_once_a_second_with_the_total() -> None:
    now_s = [100.0]
    engine, sink = Engine(REFERENCE, clock=lambda: now_s[0]), ListSink()
    engine._sinks = [sink]
    engine.handle(_dropped(3))
    assert _said(sink) == [_busy(3)]
    now_s[0] += BUSY_EVERY_S / 2
    engine.handle_round([_dropped(4), _dropped(5)])
    engine.handle(Invalid("osc://busy", "unparseable", "not OSC"))  # not a drop: nothing said
    assert _said(sink) == [_busy(3)]
    now_s[0] += BUSY_EVERY_S / 2
    engine._say_busy()  # as the watchdog does: the newest total, once its second has passed
    engine._say_busy()
    assert _said(sink) == [_busy(3), _busy(12)]
    assert engine.summary()["osc://busy"]["invalid"] == {KERNEL_DROPPED: 12, "unparseable": 1}
