"""Marks on the viewer page in a real headless Chromium (Debian's package), driven by
Playwright: a label typed into a `serve` page and Enter (or picked, for one performer, and the
button) is recorded by `serve --record` and ticks the trail and the performer's timeline; a
wrong label and a lost server are said on the page; a mark of every performer ticks each, its
label shown as text even when it holds markup; a category with no cloud point is greyed on
the legend, saying why.

Skipped, with the reason, when the browser or Playwright is missing; failed under CI=true.
"""

from __future__ import annotations

import signal
import subprocess
from pathlib import Path
from typing import Any

import pytest
from browser_helpers import (
    browser_page,
    connected,
    feed,
    run,
    shot,
    until,
)
from mocap_stream.archive.format import load_archive
from mocap_stream.live.frames import Mark
from mocap_stream.recording.export import read_contents
from mocap_stream.viewer.hub import ViewerHub
from mocap_stream.viewer.scene import archive_scene
from mocap_stream.viewer.server import start_viewer

from synthetic import bvh_text, make_separable_dataset
from viewer_helpers import (
    COMMAND,
    CONFIG,
    demo_results,
    free_udp_port,
    page_port,
    running,
    shipped_hub,
    stop,
    wait_listening,
)

pytestmark = [pytest.mark.browser, pytest.mark.slow]


def console_errors(page: Any) -> list[str]:
    """The page's console errors from now on (a list that fills as they come)."""
    errors: list[str] = []
    page.on(
        "console", lambda message: errors.append(message.text) if message.type == "error" else None
    )
    return errors


def test_a_label_typed_into_the_page_is_recorded_and_ticks_the_trail_and_timeline(
    playwright_factory: Any, tmp_path: Path
) -> None:
    bvh = tmp_path / "dancer.bvh"
    bvh.write_text(bvh_text(n_frames=600))
    take = tmp_path / "take.mrec"
    udp = free_udp_port()
    osc = f"osc://127.0.0.1:{udp}"

    async def test() -> None:
        with running("serve", "--source", osc, "--record", str(take), "--port", "0") as serve:
            port, _ = page_port(serve)
            wait_listening(udp)
            sender = subprocess.Popen(
                [*COMMAND, "send", str(bvh), "--to", osc, "--loop"],
                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            )  # fmt: skip
            try:
                async with browser_page(playwright_factory) as page:
                    console = console_errors(page)
                    await page.goto(f"http://127.0.0.1:{port}/")
                    await connected(page)
                    await until(page, "mocapViewer.liveMarkers.dancer !== undefined")
                    await page.fill("#mark-label", "section B")
                    await page.press("#mark-label", "Enter")
                    await until(page, "mocapViewer.trailTicks.some((t) => t.label === 'section B')")
                    card = page.locator('#streams li[data-stream="dancer"]')
                    tick = card.locator('.timeline-tick[data-label="section B"]')
                    await tick.wait_for()
                    status = await page.text_content("#mark-status")
                    assert status and status.startswith("marked “section B” of every performer: ")
                    assert await page.input_value("#mark-label") == ""
                    used = "(os) => os.map((o) => o.value)"
                    assert await page.eval_on_selector_all("#mark-labels option", used) == [
                        "section B"
                    ]
                    # one performer's mark, by the button
                    await page.select_option("#mark-stream", "dancer")
                    await page.fill("#mark-label", "lift")
                    await page.click("#mark-send")
                    await card.locator('.timeline-tick[data-label="lift"]').wait_for()
                    await until(page, "mocapViewer.trailTicks.some((t) => t.label === 'lift')")
                    titles = [await tick.get_attribute("title")]
                    titles.append(
                        await card.locator(".timeline-tick").nth(1).get_attribute("title")
                    )
                    labels = await card.locator(".timeline-labels").text_content()
                    await shot(page, "marks")
                    # a wrong label: refused by the server, said on the page
                    await page.evaluate("mocapViewer.sendMark('one\\ttwo', null)")
                    await until(page, "document.getElementById('mark-status').className === 'bad'")
                    assert await page.text_content("#mark-status") == (
                        "not marked: a label is one line of text: character U+0009 is not allowed"
                    )
                    assert console == [] and page.errors == []
                    sender.terminate()
                    sender.wait(timeout=10)
                    stop(serve, signal.SIGINT)
                    await until(page, "!mocapViewer.state.connected")
                    await page.fill("#mark-label", "too late")
                    await page.press("#mark-label", "Enter")
                    assert await page.text_content("#mark-status") == (
                        "not marked: no connection to the server"
                    )
                    assert page.errors == []
            finally:
                sender.kill()
                sender.wait()
        marks = read_contents(take).marks
        assert [(m.stream, m.label) for m in marks] == [(None, "section B"), ("dancer", "lift")]
        times = [dict(m.times_s)["dancer"] for m in marks]
        assert 0 < times[0] <= times[1]
        assert titles == [f"section B · {times[0]:.1f} s", f"lift · {times[1]:.1f} s"]
        assert labels == f"section B {times[0]:.1f} s · lift {times[1]:.1f} s"

    run(test)


LABEL = 'together <img src=x onerror="window.marked = 1">'  # a label is text, never markup


def test_a_mark_of_every_performer_ticks_each_trail_at_its_nearest_point(
    playwright_factory: Any,
) -> None:
    async def test() -> None:
        hub = shipped_hub()
        server = await start_viewer(hub, port=0)
        try:
            async with browser_page(playwright_factory) as page:
                console = console_errors(page)
                await page.goto(server.url)
                await connected(page)
                first = [r for r in demo_results("ana", 12.0) if r.t_s > 5]
                second = [r for r in demo_results("ben", 30.0) if r.t_s > 23]
                await feed(hub, first + second)  # each its own fan-out: whole trails
                await until(page, f"mocapViewer.liveMarkers.ben?.q_I === {second[-1].q_I}")
                at = {"ana": first[3].t_s + 0.2, "ben": second[6].t_s - 0.2}
                hub.mark(Mark(None, LABEL, 0.0, at))
                await until(page, "mocapViewer.trailTicks.length === 2")
                ticks = await page.evaluate("mocapViewer.trailTicks")
                placed = {t["stream"]: (t["q_I"], t["q_C"], t["label"]) for t in ticks}
                assert placed == {
                    "ana": (first[3].q_I, first[3].q_C, LABEL),
                    "ben": (second[6].q_I, second[6].q_C, LABEL),
                }
                for stream in ("ana", "ben"):
                    card = page.locator(f'#streams li[data-stream="{stream}"]')
                    title = await card.locator(".timeline-tick").get_attribute("title")
                    assert title == f"{LABEL} · {at[stream]:.1f} s"
                    shown = await card.locator(".timeline-labels").text_content()
                    assert shown == f"{LABEL} {at[stream]:.1f} s"  # as text, never markup
                assert await page.locator("#streams img, #mark-labels img").count() == 0
                assert await page.evaluate("window.marked === undefined")
                await shot(page, "mark-of-all")
                assert console == [] and page.errors == []
        finally:
            await server.close()

    run(test)


def test_a_category_with_no_cloud_point_is_greyed_on_the_legend_with_why(
    playwright_factory: Any, tmp_path: Path
) -> None:
    root = make_separable_dataset(tmp_path / "clips", n_clips=2)
    (root / "turn").mkdir()
    for i in range(2):  # 2.5 s: shorter than one 3 s window, so no cloud point
        (root / "turn" / f"turn{i}.bvh").write_text(bvh_text(n_frames=150, seed=5 + i))
    path = tmp_path / "short.json"
    built = subprocess.run(
        [*COMMAND, "archive", "build", str(root), "--out", str(path), "--jobs", "2"],
        capture_output=True, text=True, check=False,
    )  # fmt: skip
    assert built.returncode == 0, built.stderr
    archive = load_archive(path)
    assert archive.live == CONFIG and archive.categories_without_cloud() == ["turn"]

    async def test() -> None:
        hub = ViewerHub(archive_scene(archive), config=CONFIG)
        server = await start_viewer(hub, port=0)
        try:
            async with browser_page(playwright_factory) as page:
                console = console_errors(page)
                await page.goto(server.url)
                await connected(page)
                greyed = page.locator("#legend li.no-cloud")
                assert await greyed.count() == 1
                assert await greyed.text_content() == "turn (2)"
                assert await greyed.get_attribute("title") == (
                    "turn: no cloud point: every clip of it is shorter than one 3 s window; "
                    "live points are never placed in it"
                )
                opacity = await greyed.evaluate("(li) => Number(getComputedStyle(li).opacity)")
                assert opacity < 1
                others = page.locator("#legend li:not(.no-cloud)")
                assert await others.count() == len(set(archive.labels.tolist())) - 1
                assert await others.first.get_attribute("title") is None
                await shot(page, "legend-no-cloud")
                assert console == [] and page.errors == []
        finally:
            await server.close()

    run(test)
