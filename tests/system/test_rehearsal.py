"""A rehearsal, start to finish, in real processes over real OSC: a take of three sections sent
to `watch --record` with a mark sent to its control port as each section starts; an archive
built from the take's marks; a second take sent into `serve` against that archive, which finds
each section's category, its first mark sent to serve's control port and the others typed into
the viewer page, in a real headless Chromium, as their sections show on it; and the report of
both takes."""

from __future__ import annotations

import asyncio
import json
import signal
import socket
import subprocess
import time
from html.parser import HTMLParser
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from browser_helpers import browser_page, connected, until
from mocap_stream.adapters.osc.marks import encode_mark_request
from mocap_stream.archive.format import load_archive
from mocap_stream.recording.export import read_contents

from conftest import TIMEOUT_S
from recording_helpers import COMMAND, free_udp_port, run, start, wait_listening
from synthetic import sections_bvh_text
from viewer_helpers import page_port

pytestmark = [pytest.mark.slow, pytest.mark.browser]
SECTIONS = ("arms", "legs", "chest")


def _points_until(watch: subprocess.Popen[str], t_s: float) -> None:
    """Read watch's lines until a point at or after ``t_s`` (its frames have come)."""
    assert watch.stdout is not None
    deadline = time.monotonic() + TIMEOUT_S
    while time.monotonic() < deadline:
        line = json.loads(watch.stdout.readline() or '{"type": "end"}')
        assert line["type"] != "end", "watch ended"
        if line["type"] == "point" and line["t_s"] >= t_s:
            return
    raise AssertionError(f"no point at {t_s} s within {TIMEOUT_S} s")


async def _mark_on_the_page(
    factory: Any, page_url: str, play: list[str], stream: str, marks: dict[str, float]
) -> None:
    """Open the page, run ``play`` (a `send`), and as the page shows ``stream``'s first point
    at or after each of ``marks``'s times (seconds) type its label and Enter; return once the
    marks have come back to the page and ``play`` has ended."""
    async with browser_page(factory) as page:
        await page.goto(page_url)
        await connected(page)
        sender = await asyncio.create_subprocess_exec(*play, stdout=asyncio.subprocess.DEVNULL)
        try:
            for label, starts_s in marks.items():
                shown = f"mocapViewer.state.streams.get('{stream}')?.last?.t_s >= {starts_s}"
                await until(page, shown)
                await page.fill("#mark-label", label)
                await page.press("#mark-label", "Enter")
                tick = f'#streams li[data-stream="{stream}"] .timeline-tick[data-label="{label}"]'
                await page.locator(tick).wait_for()
            assert await sender.wait() == 0
        finally:
            if sender.returncode is None:
                sender.kill()
                await sender.wait()
        assert page.errors == []


class SegmentRows(HTMLParser):
    """The report's segment rows of each performer: label -> its data-values."""

    def __init__(self) -> None:
        super().__init__()
        self.rows: dict[str, dict[str, list[float]]] = {}
        self.section = ""
        self.label: str | None = None

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        found = dict(attrs)
        if tag == "section":
            self.section = found.get("id") or ""
        elif tag == "tr":
            self.label = found.get("data-label") if self.section.startswith("take-") else None
            if self.label:
                self.rows.setdefault(self.section, {})[self.label] = []
        elif tag == "td" and self.label and "data-value" in found:
            self.rows[self.section][self.label].append(float(found["data-value"] or "nan"))


def test_a_rehearsal_from_marked_takes_to_the_report(
    tmp_path: Path, playwright_factory: Any
) -> None:
    first = tmp_path / "take1.bvh"
    first.write_text(sections_bvh_text({"arms": 8, "legs": 8, "chest": 8}))
    take1 = tmp_path / "take1.mrec"
    port, control = free_udp_port(), free_udp_port()
    watch = start("watch", "--json", "--source", f"osc://127.0.0.1:{port}", "--control",
                  f"osc://127.0.0.1:{control}", "--record", str(take1))  # fmt: skip
    try:
        wait_listening(port, watch)
        wait_listening(control, watch)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as director:
            director.sendto(encode_mark_request("arms"), ("127.0.0.1", control))
            sender = subprocess.Popen(
                [*COMMAND, "send", str(first), "--to", f"osc://127.0.0.1:{port}", "--speed", "2"],
                stdout=subprocess.DEVNULL,
            )
            for label, starts_s in (("legs", 8.5), ("chest", 16.5)):
                _points_until(watch, starts_s)
                director.sendto(encode_mark_request(label), ("127.0.0.1", control))
        assert sender.wait(timeout=TIMEOUT_S) == 0
        time.sleep(0.5)  # the last datagrams land
        watch.send_signal(signal.SIGINT)
        _, stderr = watch.communicate(timeout=TIMEOUT_S)
    finally:
        if watch.poll() is None:
            watch.kill()
            watch.communicate()
    marks = read_contents(take1).marks
    assert [m.label for m in marks] == list(SECTIONS), stderr
    assert marks[0].times_s == ()  # before the first frame: the segment starts at it
    assert 8.5 <= dict(marks[1].times_s)["take1"] < dict(marks[2].times_s)["take1"]

    sections = tmp_path / "sections.json"
    built = run("archive", "build", "--segments-from-marks", str(take1), "--out", str(sections))
    assert built.returncode == 0, built.stderr
    archive = load_archive(sections)
    assert [c.category for c in archive.clips] == list(SECTIONS)
    assert all(c.cloud for c in archive.clips)

    # the second take, danced a little differently, sent into serve: the first mark to its
    # control port, the others typed into the page as their sections (from 7 and 16 s) show
    second = tmp_path / "take2.bvh"
    second.write_text(sections_bvh_text({"arms": 7, "legs": 9, "chest": 8}, seed=1))
    take2 = tmp_path / "take2.mrec"
    port2, control2 = free_udp_port(), free_udp_port()
    serve = start("serve", "--source", f"osc://127.0.0.1:{port2}", "--archive", str(sections),
                  "--control", f"osc://127.0.0.1:{control2}", "--record", str(take2),
                  "--port", "0")  # fmt: skip
    try:
        wait_listening(port2, serve)
        wait_listening(control2, serve)
        viewer, _ = page_port(serve)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as director:
            director.sendto(encode_mark_request("arms"), ("127.0.0.1", control2))
        play = [*COMMAND, "send", str(second), "--to", f"osc://127.0.0.1:{port2}", "--speed", "2"]
        typed = {"legs": 7.5, "chest": 16.5}
        page = f"http://127.0.0.1:{viewer}/"
        asyncio.run(_mark_on_the_page(playwright_factory, page, play, "take2", typed))
        time.sleep(0.5)
        serve.send_signal(signal.SIGINT)
        _, stderr = serve.communicate(timeout=TIMEOUT_S)
    finally:
        if serve.poll() is None:
            serve.kill()
            serve.communicate()
    contents = read_contents(take2)
    assert [m.label for m in contents.marks] == list(SECTIONS), stderr
    urls = [contents.reader.sources[m.source].url for m in contents.marks]
    assert urls == [f"osc://127.0.0.1:{control2}", "viewer", "viewer"]  # legs, chest: the page
    # each typed mark inside its section (legs 7 to 16 s, chest 16 to 24 s), after the point
    # the page showed
    assert 7.5 <= dict(contents.marks[1].times_s)["take2"] < 16.0, contents.marks
    assert 16.5 <= dict(contents.marks[2].times_s)["take2"] < 24.0, contents.marks

    report = tmp_path / "rehearsal.html"
    made = run("report", str(take1), str(take2), "--archive", str(sections), "--out", str(report))
    assert made.returncode == 0, made.stderr
    rows = SegmentRows()
    rows.feed(report.read_text())
    assert list(rows.rows) == ["take-0", "take-1"]
    for take in ("take-0", "take-1"):
        assert list(rows.rows[take]) == list(SECTIONS)
        for label, values in rows.rows[take].items():
            seconds_nearest = values[3:]  # after points, median q_I, median q_C
            assert SECTIONS[int(np.argmax(seconds_nearest))] == label, (take, label, values)
