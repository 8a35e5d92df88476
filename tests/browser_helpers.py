"""Headless Chromium (Debian's package) driven by Playwright, for the tests of pages.

Skipped, with the reason, when the browser or Playwright is missing; failed instead under
CI=true. Screenshots go to tests/artifacts/ (not committed).
"""

from __future__ import annotations

import asyncio
import os
from collections.abc import AsyncIterator, Awaitable, Callable
from contextlib import asynccontextmanager
from pathlib import Path
from typing import Any

import pytest
from mocap_stream.viewer.hub import ViewerHub

from conftest import REPO, TIMEOUT_S

CHROMIUM = Path("/usr/bin/chromium")
ARTIFACTS = REPO / "tests" / "artifacts"
BROWSER_ARGS = [
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
]  # fmt: skip
WAIT_MS = TIMEOUT_S * 1000


def require_browser() -> Any:
    try:
        from playwright.async_api import async_playwright
    except ImportError as exc:
        reason = f"Playwright for Python is not installed ({exc}); pip install '.[test]'"
    else:
        if CHROMIUM.is_file():
            return async_playwright
        reason = f"no Chromium at {CHROMIUM}; apt-get install chromium chromium-driver"
    if os.environ.get("CI") == "true":
        pytest.fail(reason)
    pytest.skip(reason)


def run(test: Callable[[], Awaitable[None]]) -> None:
    async def guarded() -> None:
        async with asyncio.timeout(3 * TIMEOUT_S):
            await test()

    asyncio.run(guarded())


@asynccontextmanager
async def browser_page(factory: Any, width: int = 1600, height: int = 1000) -> AsyncIterator[Any]:
    """A fresh page; page errors are collected in ``page.errors``."""
    async with factory() as playwright:
        browser = await playwright.chromium.launch(executable_path=str(CHROMIUM), args=BROWSER_ARGS)
        page = await browser.new_page(viewport={"width": width, "height": height})
        page.errors = []
        page.on("pageerror", lambda error: page.errors.append(str(error)))
        try:
            yield page
        finally:
            await browser.close()


async def shot(page: Any, name: str, *, full_page: bool = False) -> None:
    ARTIFACTS.mkdir(exist_ok=True)
    await page.screenshot(path=str(ARTIFACTS / f"{name}.png"), full_page=full_page)


async def until(page: Any, expression: str) -> None:
    """Wait for a JavaScript expression to hold (as a function: the page's CSP forbids eval)."""
    await page.wait_for_function(f"() => ({expression})", timeout=WAIT_MS)


async def connected(page: Any) -> None:
    await until(
        page,
        "window.mocapViewer && mocapViewer.state.connected && mocapViewer.state.hello !== null",
    )


async def feed(hub: ViewerHub, results: list[Any], *, gap_s: float = 0.02) -> None:
    for result in results:
        hub.put(result)
        await asyncio.sleep(gap_s)
