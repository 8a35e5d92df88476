"""Marks through the viewer, with real websocket clients against a real viewer and engine: a
page's mark goes into the engine (stamped, recorded, printed as `watch --json` prints it) and
back to every page; a page without the token cannot open the socket at all, and the refusal is
counted and said; a wrong label is refused to that page with why, and goes nowhere; an archive's
category with no cloud point carries why in the hello."""

from __future__ import annotations

import asyncio
import io
import json
from collections.abc import Awaitable, Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest
from mocap_stream.adapters.files.bvh import BvhReplay
from mocap_stream.archive.format import default_archive_path, load_archive
from mocap_stream.live.engine import Engine, archive_reference
from mocap_stream.live.sinks import LineSink
from mocap_stream.recording.export import read_contents
from mocap_stream.recording.recorder import Recorder
from mocap_stream.viewer import protocol
from mocap_stream.viewer.hub import ViewerHub
from mocap_stream.viewer.marks import PAGE, PageMarks
from mocap_stream.viewer.scene import archive_scene
from mocap_stream.viewer.server import ViewerServer, start_viewer
from websockets.asyncio.client import ClientConnection, connect
from websockets.exceptions import InvalidStatus

from conftest import TIMEOUT_S
from synthetic import bvh_text

TOKEN = "s3cret"
SHIPPED = load_archive(default_archive_path())


def run(test: Callable[[], Awaitable[None]]) -> None:
    async def guarded() -> None:
        async with asyncio.timeout(3 * TIMEOUT_S):
            await test()

    asyncio.run(guarded())


async def next_of(page: ClientConnection, kind: str) -> dict[str, Any]:
    """The page's next message of type ``kind`` (points and statuses pass by)."""
    while True:
        message = json.loads(await page.recv())
        if message["type"] == kind:
            return dict(message)


class Live:
    """A viewer with a running engine: a looping BVH performer ``dancer`` and the pages' marks,
    recorded to ``path``, its lines as `watch --json` prints them in ``lines``."""

    def __init__(self, path: Path, bvh: Path) -> None:
        reference = archive_reference(SHIPPED)
        self.page_marks = PageMarks()
        self.hub = ViewerHub(archive_scene(SHIPPED), config=reference.config, marks=self.page_marks)
        self.recorder = Recorder(path)
        self.performer = BvhReplay(bvh, loop=True, stream="dancer")
        self.recorder.attach(self.performer, f"bvh:{bvh}")
        self.recorder.attach(self.page_marks, PAGE)
        self.engine = Engine(reference, taps=[self.recorder.tap])
        self.lines = io.StringIO()
        self.warned: list[str] = []
        self.server: ViewerServer | None = None
        self.task: asyncio.Task[None] | None = None

    async def __aenter__(self) -> Live:
        self.server = await start_viewer(self.hub, port=0, token=TOKEN, warn=self.warned.append)
        sinks = [self.hub, self.recorder, LineSink(self.lines, as_json=True)]
        self.task = asyncio.create_task(self.engine.run([self.performer, self.page_marks], sinks))
        return self

    async def __aexit__(self, *exc: object) -> None:
        assert self.task is not None and self.server is not None
        self.task.cancel()
        await asyncio.gather(self.task, return_exceptions=True)
        await self.server.close()
        await self.recorder.close()

    def url(self, token: str | None = TOKEN) -> str:
        assert self.server is not None
        query = "" if token is None else f"?token={token}"
        return f"ws://127.0.0.1:{self.server.port}/ws{query}"


@pytest.fixture
def bvh(tmp_path: Path) -> Path:
    path = tmp_path / "dancer.bvh"
    path.write_text(bvh_text(n_frames=600))
    return path


@pytest.mark.slow
def test_a_pages_mark_goes_through_the_engine_into_the_recording_and_to_every_page(
    tmp_path: Path, bvh: Path
) -> None:
    take = tmp_path / "take.mrec"

    async def test() -> None:
        async with Live(take, bvh) as live, connect(live.url()) as marker:
            hello = await next_of(marker, "hello")
            assert hello["takes_marks"] is True and hello["marks"] == []
            async with connect(live.url()) as watcher:
                await next_of(watcher, "hello")
                await next_of(marker, "point")  # the performer's frames have come
                await marker.send(json.dumps({"type": "mark", "label": " section B "}))
                seen = [await next_of(page, "mark") for page in (marker, watcher)]
                assert seen[0] == seen[1]
                mark = seen[0]
                assert mark["label"] == "section B" and mark["stream"] is None
                assert mark["times_s"]["dancer"] > 0  # stamped by the engine: dancer's time
                await marker.send(json.dumps({"type": "mark", "label": "lift", "stream": "dancer"}))
                lift = await next_of(watcher, "mark")
                assert lift["stream"] == "dancer" and list(lift["times_s"]) == ["dancer"]
                assert lift["times_s"]["dancer"] >= mark["times_s"]["dancer"]
            async with connect(live.url()) as late:  # a page that opens later is told them
                hello = await next_of(late, "hello")
                assert hello["marks"] == [
                    {k: m[k] for k in ("stream", "label", "times_s")} for m in (mark, lift)
                ]
        printed = [json.loads(line) for line in live.lines.getvalue().splitlines()]
        marks = [line for line in printed if line["type"] == "mark"]
        assert marks == [{k: v for k, v in m.items() if k != "v"} for m in (mark, lift)]
        recorded = read_contents(take).marks
        assert [(m.stream, m.label, dict(m.times_s)) for m in recorded] == [
            (m["stream"], m["label"], m["times_s"]) for m in (mark, lift)
        ]

    run(test)


@pytest.mark.slow
def test_without_the_token_no_socket_opens_and_the_refusal_is_counted_and_said(
    tmp_path: Path, bvh: Path
) -> None:
    async def test() -> None:
        async with Live(tmp_path / "take.mrec", bvh) as live:
            for url in (live.url(None), live.url("wrong"), live.url("s3cre")):
                with pytest.raises(InvalidStatus) as refused:
                    async with connect(url) as page:
                        await page.send(json.dumps({"type": "mark", "label": "intruder"}))
                assert refused.value.response.status_code == 403
            assert live.server is not None
            assert live.server.refused == {"wrong or missing token": 3}
            assert len(live.warned) == 1 and "wrong or missing token" in live.warned[0]
            assert "127.0.0.1:" in live.warned[0]
            async with connect(live.url()) as page:
                await next_of(page, "hello")
                await page.send(json.dumps({"type": "mark", "label": "ours"}))
                assert (await next_of(page, "mark"))["label"] == "ours"  # the first to pass
            await live.server.close()
            assert live.warned[-1] == (
                "mocap-stream: viewer: refused 3 requests: 3 wrong or missing token"
            )
            live.server = await start_viewer(live.hub, port=0)  # __aexit__ closes one

    run(test)


@pytest.mark.slow
def test_a_wrong_label_is_refused_to_its_page_with_why_and_goes_nowhere(
    tmp_path: Path, bvh: Path
) -> None:
    take = tmp_path / "take.mrec"
    wrong = {
        "": "a label cannot be empty",
        "   ": "a label cannot be empty",
        "x" * 201: "a label has at most 200 characters; this one has 201",
        "one\ttwo": "a label is one line of text: character U+0009 is not allowed",
        "line\nbreak": "a label is one line of text: character U+000A is not allowed",
    }

    async def test() -> None:
        async with Live(take, bvh) as live, connect(live.url()) as page:
            await next_of(page, "hello")
            for label, reason in wrong.items():
                await page.send(json.dumps({"type": "mark", "label": label}))
                refused = await next_of(page, "mark_refused")
                assert refused == {
                    "type": "mark_refused", "v": 1, "label": label.strip()[:200], "reason": reason
                }  # fmt: skip
            assert live.hub.refused_marks == len(wrong)
            assert live.hub.ignored_messages == 0  # a person's mistake, not a program's noise
            await page.send(json.dumps({"type": "mark", "label": "x" * 200}))
            assert (await next_of(page, "mark"))["label"] == "x" * 200  # the first to pass
        assert [m.label for m in read_contents(take).marks] == ["x" * 200]

    run(test)


def test_a_viewer_without_an_engine_says_a_mark_would_go_nowhere() -> None:
    async def test() -> None:
        hub = ViewerHub(archive_scene(SHIPPED))
        server = await start_viewer(hub, port=0)
        try:
            async with connect(f"ws://127.0.0.1:{server.port}/ws") as page:
                assert (await next_of(page, "hello"))["takes_marks"] is False
                await page.send(json.dumps({"type": "mark", "label": "B"}))
                reason = (await next_of(page, "mark_refused"))["reason"]
                assert reason == "this viewer runs no live engine: a mark would go nowhere"
        finally:
            await server.close()

    run(test)


def test_only_a_well_formed_mark_is_a_control() -> None:
    assert protocol.parse_control('{"type": "mark", "label": "A", "stream": "d"}') == (
        protocol.Control("mark", "d", "A")
    )
    for message in (
        '{"type": "mark"}',
        '{"type": "mark", "label": 3}',
        '{"type": "mark", "label": "A", "stream": ""}',
        '{"type": "mark", "label": "A", "stream": 7}',
        '{"type": "mark", "label": "A", "token": "s3cret"}',
        json.dumps({"type": "mark", "label": "A", "stream": "d" * 201}),
    ):
        assert protocol.parse_control(message) is None, message


def test_a_category_with_no_cloud_point_says_why_in_the_hello() -> None:
    short = "bow"
    clips = tuple(replace(c, cloud=()) if c.category == short else c for c in SHIPPED.clips)
    scene = archive_scene(replace(SHIPPED, clips=clips))
    reasons = {c["name"]: c["no_cloud"] for c in scene["categories"]}
    assert reasons.pop(short) == "no cloud point: every clip of it is shorter than one 3 s window"
    assert set(reasons.values()) == {None}
    assert {c["no_cloud"] for c in archive_scene(SHIPPED)["categories"]} == {None}
