"""The viewer page in a real headless Chromium (Debian's package), driven by Playwright.

Skipped, with the reason, when the browser or Playwright is missing; failed instead under
CI=true. Screenshots go to tests/artifacts/ (not committed).
"""

from __future__ import annotations

import asyncio
import itertools
import json
import signal
import socket
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from dataclasses import replace
from pathlib import Path
from typing import Any
from urllib.parse import quote

from browser_helpers import browser_page, connected, feed, run, shot, until
from mocap_stream.archive.format import default_archive_path, load_archive
from mocap_stream.live.results import State, StreamStatus
from mocap_stream.viewer.hub import ViewerHub
from mocap_stream.viewer.scene import Mark, archive_scene
from mocap_stream.viewer.server import start_viewer

from synthetic import changing_bvh_text
from viewer_helpers import (
    COMMAND,
    CONFIG,
    demo_results,
    free_udp_port,
    page_port,
    running,
    send,
    shipped_hub,
    stop,
    wait_listening,
)

SHIPPED = load_archive(default_archive_path())
N_WINDOWS = sum(len(clip.cloud or ()) for clip in SHIPPED.clips)  # 1078 in the shipped archive


async def drawn_colours(page: Any) -> int:
    """Distinct colours on the scatter canvas, a blank canvas has one."""
    return int(
        await page.evaluate(
            """() => {
              const c = document.getElementById("scatter");
              const d = c.getContext("2d").getImageData(0, 0, c.width, c.height).data;
              const seen = new Set();
              for (let i = 0; i < d.length; i += 4 * 7) seen.add(d[i] << 16 | d[i+1] << 8 | d[i+2]);
              return seen.size;
            }"""
        )
    )


def test_the_page_draws_the_archive_and_a_moving_live_point(playwright_factory: Any) -> None:
    async def test() -> None:
        hub = shipped_hub()
        server = await start_viewer(hub, port=0)
        results = demo_results("dancer", 70.0)
        async with browser_page(playwright_factory) as page:
            response = await page.goto(server.url)
            assert response.status == 200
            await connected(page)
            await until(page, "mocapViewer.frames > 0")
            hook = await page.evaluate(
                "({r: mocapViewer.drawnReference, g: mocapViewer.drawnRegions})"
            )
            assert hook["r"] == N_WINDOWS  # the page opens on the window clouds
            assert hook["g"] >= 11  # every category with 3 or more clips
            assert await drawn_colours(page) > 20
            assert await page.text_content("#legend") and "walk (25)" in await page.text_content(
                "#legend"
            )
            await shot(page, "archive")
            hub.put(StreamStatus("dancer", State.NEW, "first frame"))
            await page.wait_for_selector("#streams li")
            assert "warming up" in await page.text_content("#streams li")
            calm = [r for r in results if r.t_s < 18]
            await feed(hub, calm)
            await until(
                page,
                f"mocapViewer.liveMarkers.dancer?.q_I === {calm[-1].q_I}",
            )
            before = await page.evaluate("mocapViewer.liveMarkers.dancer")
            fast = [r for r in results if 45 < r.t_s < 60]
            await feed(hub, fast)
            await until(page, f"mocapViewer.liveMarkers.dancer.q_I === {fast[-1].q_I}")
            after = await page.evaluate("mocapViewer.liveMarkers.dancer")
            assert after["x"] > before["x"] + 100  # fast motion: far to the right, in pixels
            walk = await page.evaluate(
                "mocapViewer.state.hello.archive.categories.find((c) => c.name === 'walk')"
            )
            assert fast[-1].nearest_category == "walk" and after["colour"] == walk["colour"]
            card = await page.text_content("#streams li")
            assert "nearest walk" in card and "60.0 Hz" in card and "latency 3 ms" in card
            assert await page.text_content("#connection") == "live"
            assert await page.is_visible("#spectrum-panel")  # the selected performer's plots
            await until(page, "mocapViewer.state.spectrum !== null")
            await shot(page, "live")
            hub.put(StreamStatus("dancer", State.STALE, "no frame for 0.61 s"))
            await until(page, "mocapViewer.liveMarkers.dancer.stale")
            assert "STALE" in await page.text_content("#streams li")
            await shot(page, "stale")
            await page.set_viewport_size({"width": 390, "height": 844})
            await page.wait_for_timeout(300)
            await shot(page, "phone", full_page=True)
            width = await page.evaluate("document.documentElement.scrollWidth")
            assert width <= 390  # nothing sticks out sideways at phone width
            async with page.expect_download() as download_info:
                await page.click("#export")
            download = await download_info.value
            path = await download.path()
            assert Path(path).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
            assert download.suggested_filename.endswith(".png")
            assert page.errors == []
        await server.close()

    run(test)


def test_the_view_toggle_switches_between_whole_clips_and_window_clouds(
    playwright_factory: Any,
) -> None:
    async def test() -> None:
        marks = (
            Mark("my_clip.bvh", 0.5, 2.0, "whole clip"),
            Mark("my_clip.bvh (windows)", 0.9, 2.4, "window median"),
        )
        hub = ViewerHub(archive_scene(SHIPPED, marks=marks))  # `view`: nothing live
        server = await start_viewer(hub, port=0)
        async with browser_page(playwright_factory) as page:
            await page.goto(server.url)
            await connected(page)
            await until(page, "mocapViewer.drawnReference > 0")
            assert await page.evaluate("mocapViewer.state.view") == "cloud"
            assert await page.evaluate("mocapViewer.drawnReference") == N_WINDOWS
            # over the window clouds, the clip's window median alone
            assert await page.evaluate("mocapViewer.drawnMarks") == 1
            label = await page.evaluate("mocapViewer.markLabels[0]")
            assert label["text"] == "my_clip.bvh"
            await shot(page, "clouds")
            await page.click("#view-toggle")
            await until(page, "mocapViewer.drawnReference === 146")
            assert await page.evaluate("mocapViewer.drawnMarks") == 1  # its whole-clip point
            whole = await page.evaluate("mocapViewer.markLabels[0]")
            assert whole["text"] == "my_clip.bvh" and whole["px"] != label["px"]
            assert await page.text_content("#view-toggle") == "Showing: whole clips"
            assert "no live source" in await page.text_content("footer")
            badge = await page.text_content("#connection")
            assert "offline" in badge and "live" not in badge.replace("no live source", "")
            assert await page.get_attribute("#connection", "class") == "badge "  # not green
            assert await page.is_hidden("#spectrum-panel")  # no performer to plot
            assert page.errors == []
        await server.close()

    run(test)


def test_the_labels_of_many_clips_neither_overlap_nor_leave_the_plot(
    playwright_factory: Any,
) -> None:
    async def test() -> None:
        crowd = [Mark(f"take_{k:02d}.bvh", 1.0 + 0.01 * k, 2.0, "whole clip") for k in range(8)]
        far = Mark("a_very_long_name_of_a_clip_far_beyond_the_archive.bvh", 40.0, 9.0, "whole clip")
        hub = ViewerHub(archive_scene(SHIPPED, marks=(*crowd, far)))
        server = await start_viewer(hub, port=0)
        async with browser_page(playwright_factory, width=1400, height=900) as page:
            await page.goto(server.url)
            await connected(page)
            await page.click("#view-toggle")  # whole clips: the marks of kind "whole clip"
            await until(page, "mocapViewer.drawnMarks === 9")
            labels = await page.evaluate("mocapViewer.markLabels")
            box = await page.evaluate("mocapViewer.plotBox")
            for label in labels:  # every label, and every point (the axes grew), inside the plot
                assert box["left"] <= label["x"] and label["x"] + label["w"] <= box["right"]
                assert box["top"] <= label["y"] and label["y"] + label["h"] <= box["bottom"]
                assert box["left"] <= label["px"] <= box["right"], label
                assert box["top"] <= label["py"] <= box["bottom"], label
                x, y, w, h, px, py = (label[k] for k in ("x", "y", "w", "h", "px", "py"))
                assert x >= px + 10 or x + w <= px - 10 or y >= py + 10 or y + h <= py - 10, label
            for a, b in itertools.combinations(labels, 2):
                apart_x = a["x"] + a["w"] <= b["x"] or b["x"] + b["w"] <= a["x"]
                apart_y = a["y"] + a["h"] <= b["y"] or b["y"] + b["h"] <= a["y"]
                assert apart_x or apart_y, (a, b)
            await shot(page, "many-clip-labels")
            assert page.errors == []
        await server.close()

    run(test)


LAYOUT_GAPS = """() => {
  const ids = ["scatter", "legend", "streams-panel", "spectrum-panel", "footer"];
  const boxes = [document.querySelector("header"), ...ids.map((id) => document.getElementById(id))]
    .filter((e) => !e.hidden).map((e) => e.getBoundingClientRect());
  return boxes.slice(1).map((b, i) => b.top - boxes[i].bottom);
}"""


def test_the_footer_is_in_view_at_1400_by_900_and_a_phone_has_no_gaps(
    playwright_factory: Any,
) -> None:
    async def test() -> None:
        hub = shipped_hub()
        server = await start_viewer(hub, port=0)
        async with browser_page(playwright_factory, width=1400, height=900) as page:
            await page.goto(server.url)
            await connected(page)
            await feed(hub, demo_results("dancer", 10.0)[:4])
            await until(page, "mocapViewer.state.spectrum !== null")
            assert await page.is_visible("#spectrum-panel")
            footer = await page.evaluate("document.getElementById('footer').offsetTop")
            height = await page.evaluate("document.getElementById('footer').offsetHeight")
            assert footer + height <= 900, (footer, height)
            assert await page.evaluate("document.documentElement.scrollHeight") <= 900
            await shot(page, "desktop-1400x900")
            await page.set_viewport_size({"width": 390, "height": 844})
            await page.wait_for_timeout(300)
            gaps = await page.evaluate(LAYOUT_GAPS)
            assert len(gaps) == 5 and max(gaps) <= 24, gaps  # 1rem apart at most, no holes
            assert await page.evaluate("document.documentElement.scrollWidth") <= 390
            await shot(page, "phone-390x844", full_page=True)
            assert page.errors == []
        await server.close()

    run(test)


def test_the_page_reconnects_after_a_server_restart(playwright_factory: Any) -> None:
    async def test() -> None:
        server = await start_viewer(shipped_hub(), port=0)
        port = server.port
        async with browser_page(playwright_factory) as page:
            await page.goto(server.url)
            await connected(page)
            await server.close()
            await until(page, "!mocapViewer.state.connected")
            assert "reconnecting" in await page.text_content("#connection")
            await asyncio.sleep(1.0)  # the page retries meanwhile, and backs off
            hub = shipped_hub()
            server = await start_viewer(hub, port=port)
            await until(page, "mocapViewer.state.connected && mocapViewer.state.reconnects === 1")
            await feed(hub, demo_results("after restart", 10.0)[:3])
            await until(page, "mocapViewer.liveMarkers['after restart'] !== undefined")
            assert page.errors == []
        await server.close()

    run(test)


def test_every_card_says_disconnected_at_once_when_the_socket_drops(
    playwright_factory: Any,
) -> None:
    async def test() -> None:
        hub = shipped_hub()
        server = await start_viewer(hub, port=0)
        streams = ("dancer", "singer", "drummer")
        async with browser_page(playwright_factory) as page:
            await page.goto(server.url)
            await connected(page)
            per_stream = [demo_results(stream, 10.0)[:4] for stream in streams]
            for results in zip(*per_stream, strict=True):
                await feed(hub, list(results))
            await until(page, "Object.keys(mocapViewer.liveMarkers).length === 3")
            cards = await page.locator("#streams li").all_text_contents()
            assert len(cards) == 3 and all("60.0 Hz" in card for card in cards), cards
            await server.close()
            await until(page, "!mocapViewer.state.connected")
            # the list is rebuilt in the animation frame after the close: one frame, no message
            drawn = await page.evaluate("() => mocapViewer.frames")
            await until(page, f"mocapViewer.frames > {drawn}")
            cards = await page.locator("#streams li").all_text_contents()
            assert all("DISCONNECTED" in card for card in cards), cards
            assert not any("Hz" in card or "live" in card for card in cards), cards
            assert await page.locator("#streams li.stale").count() == 3
            await until(page, "Object.values(mocapViewer.liveMarkers).every((m) => m.stale)")
            await shot(page, "disconnected")
            assert page.errors == []

    run(test)


def test_the_performer_list_is_rebuilt_once_a_frame_not_once_a_message(
    playwright_factory: Any,
) -> None:
    async def test() -> None:
        hub = shipped_hub()
        server = await start_viewer(hub, port=0)
        streams = [f"performer {k}" for k in range(40)]
        async with browser_page(playwright_factory) as page:
            await page.goto(server.url)
            await connected(page)
            before = await page.evaluate(
                "({renders: mocapViewer.listRenders, messages: mocapViewer.state.messages})"
            )
            per_stream = [demo_results(stream, 10.0)[:3] for stream in streams]
            for results in zip(*per_stream, strict=True):
                for result in results:  # one fan-out: 40 messages arrive together
                    hub.put(result)
                await asyncio.sleep(0.05)
            await until(page, "document.querySelectorAll('#streams li').length === 40")
            await until(page, f"mocapViewer.state.messages >= {before['messages'] + 3 * 40}")
            after = await page.evaluate(
                "({renders: mocapViewer.listRenders, messages: mocapViewer.state.messages})"
            )
            renders = after["renders"] - before["renders"]
            messages = after["messages"] - before["messages"]
            assert renders < messages / 4, (renders, messages)
            assert page.errors == []
        await server.close()

    run(test)


FOREIGN_PAGE = b"""<!doctype html><title>foreign</title><script>
const ws = new WebSocket(new URLSearchParams(location.search).get("ws"));
ws.onmessage = (e) => { document.title = "got " + JSON.parse(e.data).type; };
ws.onclose = () => { if (!document.title.startsWith("got")) document.title = "refused"; };
</script>"""


@asynccontextmanager
async def foreign_site() -> AsyncIterator[str]:
    """Another local web site (another port, so another origin) whose page opens the socket
    named in its ``?ws=`` query."""

    async def respond(reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        await reader.readuntil(b"\r\n\r\n")
        writer.write(
            b"HTTP/1.1 200 OK\r\nContent-Type: text/html\r\nConnection: close\r\n"
            + f"Content-Length: {len(FOREIGN_PAGE)}\r\n\r\n".encode() + FOREIGN_PAGE
        )  # fmt: skip
        await writer.drain()
        writer.close()

    site = await asyncio.start_server(respond, "127.0.0.1", 0)
    try:
        yield f"http://127.0.0.1:{site.sockets[0].getsockname()[1]}"
    finally:
        site.close()
        await site.wait_closed()


async def foreign_attempt(page: Any, site: str, socket_url: str) -> str:
    """The foreign page's title once its socket opened ("got hello") or was refused."""
    await page.goto(f"{site}/?ws={quote(socket_url, safe='')}")
    await until(page, "document.title === 'refused' || document.title.startsWith('got')")
    return str(await page.title())


def test_a_foreign_page_cannot_open_the_socket(playwright_factory: Any) -> None:
    async def test() -> None:
        async with foreign_site() as site, browser_page(playwright_factory) as page:
            server = await start_viewer(shipped_hub(), port=0)
            socket_url = f"ws://127.0.0.1:{server.port}/ws"
            assert await foreign_attempt(page, site, socket_url) == "refused"
            await server.close()
            # allowed by the user, that origin gets in, but with a token only with the token
            server = await start_viewer(shipped_hub(), port=0, token="t0ken", allow_origins=[site])
            socket_url = f"ws://127.0.0.1:{server.port}/ws"
            assert await foreign_attempt(page, site, socket_url + "?token=t0ken") == "got hello"
            assert await foreign_attempt(page, site, socket_url + "?token=guess") == "refused"
            assert await foreign_attempt(page, site, socket_url) == "refused"
            await server.close()

    run(test)


def test_the_token_guards_the_page_in_the_browser(playwright_factory: Any) -> None:
    async def test() -> None:
        server = await start_viewer(shipped_hub(), port=0, token="a&b c")
        base = f"http://127.0.0.1:{server.port}"
        async with browser_page(playwright_factory) as page:
            for path in ("/", "/viewer.js", "/viewer.css", "/favicon.svg"):
                assert (await page.goto(base + path)).status == 403
            loaded: dict[str, int] = {}
            page.on("response", lambda r: loaded.__setitem__(r.url.removeprefix(base), r.status))
            response = await page.goto(server.url)
            assert response.status == 200
            await connected(page)  # viewer.js ran, and opened the socket with the token
            await until(page, "getComputedStyle(document.body).display === 'flex'")  # viewer.css
            page_files = ("/", "/viewer.js", "/viewer.css")
            assert [loaded.get(path + "?token=a%26b%20c") for path in page_files] == [200] * 3
            assert all(status == 200 for status in loaded.values()), loaded
            assert page.errors == []
        await server.close()

    run(test)


def test_stream_ids_with_markup_show_as_text(playwright_factory: Any) -> None:
    async def test() -> None:
        hub = shipped_hub()
        server = await start_viewer(hub, port=0)
        name = '<script>window.pwned=1</script><img src=x onerror="window.pwned=2">'
        async with browser_page(playwright_factory) as page:
            await page.goto(server.url)
            await connected(page)
            hub.put(StreamStatus(name, State.NEW, "<b>bold</b>"))
            await feed(hub, demo_results(name, 10.0)[:4])
            await until(page, "Object.keys(mocapViewer.liveMarkers).length === 1")
            assert await page.text_content("#streams .stream-name") == name
            assert await page.locator("#streams img, #streams script").count() == 0
            assert await page.evaluate("window.pwned") is None
            assert name in await page.text_content("#spectrum-stream")
            await shot(page, "markup-as-text")
        await server.close()

    run(test)


def test_category_names_with_markup_show_as_text(playwright_factory: Any) -> None:
    async def test() -> None:
        name = '<img src=x onerror="window.pwned=1"><script>window.pwned=2</script>'
        # the archive's "walk" renamed everywhere it is a category (clip ids are "walk/...")
        scene = json.loads(json.dumps(archive_scene(SHIPPED)).replace('"walk"', json.dumps(name)))
        assert sum(c["name"] == name for c in scene["categories"]) == 1
        hub = ViewerHub(scene, config=CONFIG)
        server = await start_viewer(hub, port=0)
        stream = "<b>dancer</b>"
        async with browser_page(playwright_factory) as page:
            await page.goto(server.url)
            await connected(page)
            await page.click("#view-toggle")  # whole clips: the legend and every clip's marker
            results = [replace(r, nearest_category=name) for r in demo_results(stream, 10.0)[:4]]
            await feed(hub, results)
            await until(page, "Object.keys(mocapViewer.liveMarkers).length === 1")
            assert f"{name} (25)" in await page.text_content("#legend")
            assert f"nearest {name}" in await page.text_content("#streams li")
            assert await page.evaluate("document.querySelectorAll('img, b').length") == 0
            assert await page.evaluate("document.scripts.length") == 1  # viewer.js alone
            assert await page.evaluate("window.pwned") is None
            assert page.errors == []
            await shot(page, "category-markup-as-text")
        await server.close()

    run(test)


async def moved(page: Any, stream: str, before: dict[str, float], *, px: float) -> dict[str, Any]:
    """The stream's marker once it is at least ``px`` pixels from ``before``."""
    key = json.dumps(stream)
    await until(
        page,
        f"mocapViewer.liveMarkers[{key}] !== undefined && Math.hypot("
        f"mocapViewer.liveMarkers[{key}].x - {before['x']}, "
        f"mocapViewer.liveMarkers[{key}].y - {before['y']}) >= {px}",
    )
    return dict(await page.evaluate(f"mocapViewer.liveMarkers[{key}]"))


def test_serve_moves_the_marker_of_a_sent_stream_and_the_page_survives_a_restart(
    playwright_factory: Any, tmp_path: Path
) -> None:
    take = tmp_path / "take.bvh"
    take.write_text(changing_bvh_text())  # calm, then brisk: the point moves far to the right
    udp = free_udp_port()
    serve_args = ("serve", "--port", "0", "--source", f"osc://127.0.0.1:{udp}")

    async def test() -> None:
        async with browser_page(playwright_factory) as page:
            with running(*serve_args) as serve:
                port, _ = page_port(serve)
                await page.goto(f"http://127.0.0.1:{port}/")
                await connected(page)
                wait_listening(udp)
                sending = asyncio.create_task(asyncio.to_thread(send, take, udp, speed=2.0))
                await until(page, "mocapViewer.liveMarkers.take !== undefined")
                first = await page.evaluate("mocapViewer.liveMarkers.take")
                await shot(page, "serve-calm")
                after = await moved(page, "take", first, px=100)
                assert after["q_I"] > first["q_I"] + 5 and after["x"] > first["x"]
                await sending
                await until(page, "mocapViewer.liveMarkers.take.stale")
                await shot(page, "serve-brisk-then-stale")
                assert stop(serve, signal.SIGTERM)[1].count("take: 480 frames") == 1
            assert serve.returncode == 143
            await until(page, "!mocapViewer.state.connected")
            again = ("serve", "--port", str(port), "--source", f"osc://127.0.0.1:{udp}")
            with running(*again) as serve:
                page_port(serve)
                wait_listening(udp)
                await until(
                    page, "mocapViewer.state.connected && mocapViewer.state.reconnects === 1"
                )
                # the new server's hello lists no stream: the old marker goes at the next draw
                await until(page, "Object.keys(mocapViewer.liveMarkers).length === 0")
                await asyncio.to_thread(send, take, udp, speed=8.0)
                await until(page, "mocapViewer.liveMarkers.take !== undefined")
                await shot(page, "serve-after-restart")
                stop(serve, signal.SIGINT)
            assert page.errors == []

    run(test)


def test_demo_shows_the_performer_moving(playwright_factory: Any) -> None:
    async def test() -> None:
        with running("demo", "--port", "0", "--no-open") as demo:
            port, _ = page_port(demo)
            async with browser_page(playwright_factory) as page:
                await page.goto(f"http://127.0.0.1:{port}/")
                await connected(page)
                await until(page, "mocapViewer.liveMarkers['demo dancer'] !== undefined")
                first = await page.evaluate("mocapViewer.liveMarkers['demo dancer']")
                await shot(page, "demo-first-point")
                await moved(page, "demo dancer", first, px=0.5)  # calm: a small sway
                await until(page, "mocapViewer.state.spectrum !== null")
                card = await page.text_content("#streams li")
                assert "demo dancer" in card and "nearest " in card and "60.0 Hz" in card
                await shot(page, "demo-moving")
                assert page.errors == []
            stop(demo, signal.SIGINT)
        assert demo.returncode == 130

    run(test)


def test_serve_draws_the_point_of_an_engine_on_another_computer(
    playwright_factory: Any, tmp_path: Path
) -> None:
    from lsl_helpers import unique  # LSL on this machine only, for the processes started here

    take = tmp_path / "take.bvh"
    take.write_text(changing_bvh_text(calm_s=3.0, brisk_s=2.0))
    prefix = unique("stage")
    remote = json.dumps(f"take@{socket.gethostname()}")  # the outlet's source_id @ its computer

    async def test() -> None:
        async with browser_page(playwright_factory) as page:
            with running("serve", "--port", "0", "--features-from", f"lsl:{prefix}") as serve:
                port, _ = page_port(serve)
                await page.goto(f"http://127.0.0.1:{port}/")
                await connected(page)
                watch = await asyncio.create_subprocess_exec(
                    *COMMAND, "watch", "--json", "--source", f"bvh:{take}",
                    "--send", f"lsl:{prefix}", stdout=asyncio.subprocess.PIPE,
                )  # fmt: skip
                await until(page, f"mocapViewer.liveMarkers[{remote}] !== undefined")
                card = await page.text_content("#streams li")
                # no fill from another computer: no warm-up shown, and no NaN
                assert "filling" not in card and "warming" not in card and "NaN" not in card
                assert "live" in card and "computed on another computer · latency" in card
                await page.click("#streams li")  # its spectrum is not sent: the plots say so
                await until(page, "mocapViewer.state.spectrum !== null")
                await shot(page, "remote-engine")
                out, _ = await watch.communicate()
                points = [json.loads(line) for line in out.decode().splitlines()]
                last = [p for p in points if p["type"] == "point"][-1]
                await until(page, f"mocapViewer.liveMarkers[{remote}].q_I === {last['q_I']}")
                await until(page, f"mocapViewer.liveMarkers[{remote}].stale")
                assert "STALE" in await page.text_content("#streams li")
                stop(serve, signal.SIGINT)
            assert serve.returncode == 130
            assert page.errors == []

    run(test)
