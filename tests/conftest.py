"""Shared test plumbing: where the shared reference clips are, and the one timing knob."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import pytest

REPO = Path(__file__).resolve().parents[1]
# Override with MOCAP_STREAM_DATA=/path/to/mocap (a folder holding MANIFEST.tsv).
SHARED_MOCAP = Path(os.environ.get("MOCAP_STREAM_DATA", REPO.parent / "shared" / "mocap"))
# Every test timeout derives from this; scale it on slow machines.
TIMEOUT_S = 30.0 * float(os.environ.get("MOCAP_STREAM_TIMEOUT_FACTOR", "1"))


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """The tiers by place: everything under tests/system runs whole systems in processes (slow);
    every test that drives Chromium (through the ``playwright_factory`` fixture) is a browser
    test, and the LSL files carry their own marker."""
    for item in items:
        path = item.path.relative_to(REPO / "tests")
        if path.parts[0] == "system":
            item.add_marker(pytest.mark.slow)
        if "playwright_factory" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.browser)
        if path.stem.startswith("test_lsl"):
            item.add_marker(pytest.mark.lsl)


@pytest.fixture
def playwright_factory() -> Any:
    """Playwright's ``async_playwright`` for a test that drives Chromium (browser_helpers)."""
    from browser_helpers import require_browser

    return require_browser()


def shared_clips() -> list[Path]:
    """The shared BVH clips, or [] when the folder is absent (tests then skip or fail)."""
    return sorted(SHARED_MOCAP.glob("*/*.bvh")) if SHARED_MOCAP.is_dir() else []


def require_shared() -> Path:
    """The shared clip folder; skip when absent, but fail in CI where it must be present."""
    if (SHARED_MOCAP / "MANIFEST.tsv").is_file():
        return SHARED_MOCAP
    reason = f"shared reference clips not found at {SHARED_MOCAP} (set MOCAP_STREAM_DATA)"
    if os.environ.get("CI") == "true":
        pytest.fail(reason)
    pytest.skip(reason)


def require_camera() -> None:
    """Skip when the ``camera`` extra (MediaPipe, OpenCV) or scikit-image is missing, but fail
    under tests/run-camera.sh (MOCAP_STREAM_CAMERA=1), which installs them (.ci/run runs it)."""
    try:
        import cv2  # noqa: F401
        import mediapipe  # noqa: F401
        import skimage  # noqa: F401
    except ImportError as exc:
        reason = f"the camera extra is not installed (bash tests/run-camera.sh installs it): {exc}"
        if os.environ.get("MOCAP_STREAM_CAMERA") == "1":
            pytest.fail(reason)
        pytest.skip(reason)
