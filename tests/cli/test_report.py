"""`mocap-stream report` on two recorded takes of three marked sections, against an archive
built from the first take's marks: its numbers equal `watch --json` on the same recordings, the
second take finds each section's category, and the page renders whole in headless Chromium
from disk (every section, no console error, no request but the file)."""

from __future__ import annotations

import asyncio
import json
import math
import subprocess
import sys
from html.parser import HTMLParser
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from browser_helpers import browser_page, shot
from mocap_stream.archive.evaluate import davies_bouldin

from conftest import TIMEOUT_S
from recording_helpers import record_take, run
from synthetic import sections_bvh_text

pytestmark = pytest.mark.slow
RATE_HZ = 60.0
HOP_S, WINDOW_S = 0.5, 3.0  # the default live configuration's
CATEGORIES = ["arms", "legs", "chest"]  # the archive's order: the first take's marks


class Tables(HTMLParser):
    """Each section's table rows: (section id, table class, row label, the data-values)."""

    def __init__(self) -> None:
        super().__init__()
        self.rows: list[tuple[str, str, str, list[float]]] = []
        self.section = self.table = ""
        self.scripts = 0

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        found = dict(attrs)
        if tag == "section":
            self.section = found.get("id") or ""
        elif tag == "table":
            self.table = found.get("class") or ""
        elif tag == "tr":  # a row without a label: a table's header, or a lone figure
            self.rows.append((self.section, self.table, found.get("data-label") or "", []))
        elif tag == "td" and "data-value" in found and self.rows:
            self.rows[-1][3].append(float(found["data-value"] or "nan"))
        elif tag in ("script", "link", "img", "iframe"):
            self.scripts += 1


@pytest.fixture(scope="module")
def takes(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[Path]]:
    folder = tmp_path_factory.mktemp("rehearsal")
    recordings = []
    for k, (seconds, marks) in enumerate(
        [({"arms": 8, "legs": 8, "chest": 8}, {30: "arms", 510: "legs", 990: "chest"}),
         ({"arms": 7, "legs": 9, "chest": 8}, {30: "arms", 450: "legs", 990: "chest"})]
    ):  # fmt: skip
        bvh = folder / f"take{k + 1}.bvh"
        bvh.write_text(sections_bvh_text(seconds, rate_hz=RATE_HZ, seed=k))
        recordings.append(record_take(bvh, folder / f"take{k + 1}.mrec", marks))
    archive = folder / "sections.json"
    built = run("archive", "build", "--segments-from-marks", str(recordings[0]), "--out",
                str(archive), "--jobs", "1")  # fmt: skip
    assert built.returncode == 0, built.stderr
    return archive, recordings


def watch_take(archive: Path, recording: Path) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """watch --json's points and marks of a recording replayed as fast as it goes."""
    watched = run("watch", "--json", "--archive", str(archive), "--source",
                  f"recording:{recording}?speed=max")  # fmt: skip
    assert watched.returncode == 0, watched.stderr
    lines = [json.loads(line) for line in watched.stdout.splitlines()]
    return [x for x in lines if x["type"] == "point"], [x for x in lines if x["type"] == "mark"]


def expected_segments(
    points: list[dict[str, Any]], marks: list[dict[str, Any]], stream: str
) -> list[Any]:
    """Each segment between watch's marks: label, points, median q_I and q_C, seconds nearest
    each category, computed from watch's lines alone."""
    times = [(m["times_s"].get(stream, -math.inf), m["label"]) for m in marks]
    rows = []
    for k, (start_s, label) in enumerate(times):
        end_s = times[k + 1][0] if k + 1 < len(times) else math.inf
        inside = [p for p in points if start_s <= p["t_s"] < end_s]
        nearest = [HOP_S * sum(p["nearest_category"] == c for p in inside) for c in CATEGORIES]
        rows.append((label, [float(len(inside)),
                             float(np.median([p["q_I"] for p in inside])),
                             float(np.median([p["q_C"] for p in inside])), *nearest]))  # fmt: skip
    return rows


def test_the_reports_numbers_are_watchs_and_the_second_take_finds_each_section(
    takes: tuple[Path, list[Path]], tmp_path: Path
) -> None:
    archive, recordings = takes
    out = tmp_path / "report.html"
    made = run("report", *map(str, recordings), "--archive", str(archive), "--out", str(out))
    assert made.returncode == 0, made.stderr
    page = Tables()
    page.feed(out.read_text())
    assert page.scripts == 0
    watched = [watch_take(archive, r) for r in recordings]
    windows: list[tuple[int, float, float, float, str]] = []  # take, t_s, q_I, q_C, label
    for k, (points, marks) in enumerate(watched):
        shown = [(label, values) for section, table, label, values in page.rows
                 if section == f"take-{k}" and table == "segments" and label]  # fmt: skip
        assert shown == expected_segments(points, marks, f"take{k + 1}")
        times = [(m["times_s"][f"take{k + 1}"], m["label"]) for m in marks]
        for p in points:
            label = next((lab for t, lab in reversed(times) if p["t_s"] >= t), None)
            if label is not None:
                windows.append((k, p["t_s"], p["q_I"], p["q_C"], label))
    # the second take: each section spends most of its time nearest its own category
    for label, values in expected_segments(*watched[1], "take2"):
        assert CATEGORIES[int(np.argmax(values[3:]))] == label
    # separability, from watch's points: DB index, and 1-NN with frame-sharing windows left out
    labels = np.array([w[4] for w in windows])
    points = np.array([[w[2], w[3]] for w in windows])
    hits = []
    for i, (take, t_s, *_rest) in enumerate(windows):
        others = [j for j, w in enumerate(windows) if w[0] != take or abs(w[1] - t_s) >= WINDOW_S]
        j = min(others, key=lambda j: float(np.linalg.norm(points[j] - points[i])))
        hits.append(labels[j] == labels[i])
    shown_scores = {label: values for section, _, label, values in page.rows
                    if section == "separability" and label}  # fmt: skip
    for label in CATEGORIES:
        mine = [h for h, lab in zip(hits, labels, strict=True) if lab == label]
        assert shown_scores[label] == [float(len(mine)), float(np.mean(mine))]
    assert f'data-value="{davies_bouldin(points, labels)[0]!r}"' in out.read_text()
    assert f'data-value="{float(np.mean(hits))!r}"' in out.read_text()


def test_the_report_renders_whole_in_chromium_from_disk(
    takes: tuple[Path, list[Path]], tmp_path: Path, playwright_factory: Any
) -> None:
    archive, recordings = takes
    out = tmp_path / "report.html"
    assert run("report", *map(str, recordings), "--archive", str(archive), "--out",
               str(out)).returncode == 0  # fmt: skip

    async def look() -> tuple[list[str], list[str], dict[str, Any]]:
        async with browser_page(playwright_factory, 1100, 900) as page:
            requests: list[str] = []
            page.on("console", lambda m: page.errors.append(m.text) if m.type == "error" else None)
            page.on("request", lambda r: requests.append(r.url))
            await page.goto(out.as_uri(), timeout=TIMEOUT_S * 1000)
            await shot(page, "report", full_page=True)
            found = await page.evaluate(
                """() => ({
                    sections: [...document.querySelectorAll('section')].map(s => s.id),
                    charts: document.querySelectorAll('section.performer svg').length,
                    lines: document.querySelectorAll('polyline').length,
                    marks: [...document.querySelectorAll('.marklabel')].map(t => t.textContent),
                    scatters: document.querySelectorAll('#takes figure').length,
                    height: document.body.scrollHeight,
                })"""
            )
            return page.errors, requests, found

    errors, requests, found = asyncio.run(look())
    assert errors == []
    assert requests == [out.as_uri()]  # nothing from anywhere else
    assert found["sections"] == ["legend", "take-0", "take-1", "separability", "takes"]
    assert found["charts"] == 2 * 3 and found["scatters"] == 2
    assert found["lines"] >= 2 * 3  # q_I, q_C and distance of each take
    assert found["marks"] == 2 * 3 * CATEGORIES
    assert found["height"] > 900


def png_size(path: Path) -> tuple[int, int]:
    """A PNG file's width and height, pixels, from its signature and IHDR chunk."""
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and data[12:16] == b"IHDR", "not a PNG file"
    return int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")


def test_the_png_report_draws_the_html_reports_numbers(
    takes: tuple[Path, list[Path]], tmp_path: Path
) -> None:
    pytest.importorskip("matplotlib")
    from matplotlib.table import Table
    from matplotlib.text import Text
    from mocap_stream.recording.report import StreamTake, report_html, report_model
    from mocap_stream.recording.report_plot import report_figure, segment_rows, separability_rows

    archive, recordings = takes
    out, page_path = tmp_path / "report.png", tmp_path / "report.html"
    for path in (out, page_path):
        made = run("report", *map(str, recordings), "--archive", str(archive), "--out", str(path))
        assert made.returncode == 0, made.stderr
    width, height = png_size(out)
    assert 800 <= width <= 2000 and 1000 <= height <= 8000  # 12 in wide; two takes' charts
    # one model: built from watch's points, its numbers are the page's and the figure's
    made_takes = []
    for k, recording in enumerate(recordings):
        points, marks = watch_take(archive, recording)
        stream = f"take{k + 1}"
        made_takes.append(StreamTake(
            recording.name, stream, np.array([p["t_s"] for p in points]),
            np.array([[p["q_I"], p["q_C"]] for p in points]),
            np.array([p["nearest_category"] for p in points]),
            np.array([p["distance"] for p in points]),
            tuple(sorted((m["times_s"].get(stream, -math.inf), m["label"]) for m in marks)),
            (), (points[0]["t_s"] - WINDOW_S, points[-1]["t_s"]),
        ))  # fmt: skip
    model = report_model(made_takes, CATEGORIES, window_s=WINDOW_S, hop_s=HOP_S,
                         archive=str(archive))  # fmt: skip
    shown_page = Tables()
    shown_page.feed(page_path.read_text())
    for k in range(len(recordings)):
        in_page = [(label, values) for section, table, label, values in shown_page.rows
                   if section == f"take-{k}" and table == "segments" and label]  # fmt: skip
        in_model = [
            (s.label, [float(s.n_points), s.q_I_median, s.q_C_median,
                       *(s.nearest_s.get(c, 0.0) for c in CATEGORIES)])
            for s in model.segments[k]
        ]  # fmt: skip
        assert in_page == in_model
    scores = model.separability
    assert scores.db_index is not None
    assert f'data-value="{scores.db_index!r}"' in page_path.read_text()
    assert report_html(model).count("<tr") == page_path.read_text().count("<tr")
    # the figure writes the model's numbers, as the page shows them
    figure = report_figure(model)
    texts = {text.get_text() for text in figure.findobj(Text)} | {
        cell.get_text().get_text()
        for table in figure.findobj(Table)
        for cell in table.get_celld().values()
    }
    for k in range(len(recordings)):
        header, rows = segment_rows(model, k)
        assert set(header) | {cell for row in rows for cell in row} <= texts
        assert [row[4] for row in rows] == [f"{s.q_I_median:.3f}" for s in model.segments[k]]
    assert {cell for row in separability_rows(model) for cell in row} - {""} <= texts
    assert f"{scores.db_index:.3f}" in texts


def test_the_png_report_without_matplotlib_names_the_extra(
    takes: tuple[Path, list[Path]], tmp_path: Path
) -> None:
    archive, recordings = takes
    script = (
        "import sys; sys.modules['matplotlib'] = None  # import matplotlib now fails\n"
        "from mocap_stream.cli.main import main\n"
        f"sys.exit(main(['report', {str(recordings[0])!r}, '--archive', {str(archive)!r}, "
        "'--out', 'r.png']))\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", script], cwd=tmp_path, capture_output=True, text=True,
        timeout=TIMEOUT_S,
    )  # fmt: skip
    assert done.returncode == 1
    assert "plotting needs matplotlib, the optional extra 'plot'" in done.stderr
    assert "in the mocap-stream folder, .venv/bin/pip install '.[plot]'" in done.stderr
    assert not (tmp_path / "r.png").exists()
