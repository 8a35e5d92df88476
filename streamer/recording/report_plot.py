"""The rehearsal report as one PNG image (``mocap-stream report ... --out REPORT.png``): the
same :class:`~mocap_stream.recording.report.Report` the HTML page draws, drawn with matplotlib.

Per take and performer: q_I, q_C and the nearest category's distance over time (the nearest
category as a coloured band along the top, the gaps shaded, the marks as dashed lines), and the
segment table; then the separability table and each take's points in the (q_I, q_C) plane. Every
number is written as the page writes it (:func:`~mocap_stream.recording.report.shown`).

Writes one image file; needs matplotlib, the optional extra ``plot``
(``.venv/bin/pip install '.[plot]'``).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
from mocap_stream.archive.comparison_plot import pyplot
from mocap_stream.recording.report import (
    Report,
    StreamTake,
    gap_runs,
    seconds,
    segment_bounds,
    shown,
)

WIDTH_IN, CHART_IN, ROW_IN, SCATTER_IN = 12.0, 1.5, 0.24, 3.6  # the figure's inches
DPI = 80


def segment_rows(report: Report, k: int) -> tuple[list[str], list[list[str]]]:
    """Take ``k``'s segment table as text: the header, and one row per segment (the page's)."""
    header = ["segment", "from (s)", "to (s)", "points", "median q_I", "median q_C",
              *(f"{c} (s)" for c in report.categories)]  # fmt: skip
    rows = [
        [s.label, seconds(s.start_s), seconds(s.end_s), str(s.n_points), shown(s.q_I_median),
         shown(s.q_C_median), *(shown(s.nearest_s.get(c, 0.0), 1) for c in report.categories)]
        for s in report.segments[k]
    ]  # fmt: skip
    return header, rows


def separability_rows(report: Report) -> list[list[str]]:
    """The separability table as text: DB index, 1-NN accuracy, then windows and 1-NN per
    label; one row saying why for fewer than two labels."""
    scores = report.separability
    if scores.db_index is None:
        return [["no scores", scores.reason]]
    return [
        ["DB index", shown(scores.db_index), ""],
        ["1-NN accuracy", shown(scores.overall or math.nan), ""],
        ["label", "windows", "1-NN accuracy"],
        *([label, str(scores.n_windows[label]), shown(scores.accuracy.get(label, math.nan))]
          for label in scores.labels),
    ]  # fmt: skip


def _table(axes: Any, rows: list[list[str]], header: list[str] | None = None) -> None:
    axes.set_axis_off()
    table = axes.table(cellText=rows, colLabels=header, loc="upper left", cellLoc="left")
    table.auto_set_font_size(False)
    table.set_fontsize(8)
    table.scale(1, 1.1)


def _timeline(axes: Any, take: StreamTake, values: np.ndarray, low_high: tuple[float, float],
              title: str, colour: str) -> None:  # fmt: skip
    """``values`` (n_points,) over the take's time, broken at the gaps, with gaps and marks."""
    for run in gap_runs(take):
        if run.size:
            axes.plot(take.t_s[run], values[run], color=colour, linewidth=1.2)
    for start_s, end_s in take.gaps:
        axes.axvspan(start_s, end_s, color="black", alpha=0.12, linewidth=0)
    for t_s, label in take.marks:
        at = t_s if math.isfinite(t_s) else take.span_s[0]
        axes.axvline(at, color="#cc0000", linestyle="--", linewidth=0.9)
        axes.annotate(label, (at, 1.0), xycoords=("data", "axes fraction"), xytext=(3, -22),
                      textcoords="offset points", color="#cc0000", fontsize=8)  # fmt: skip
    if take.span_s[1] > take.span_s[0]:
        axes.set_xlim(*take.span_s)
    axes.set_ylim(*low_high)
    axes.set_title(title, fontsize=9, loc="left")
    axes.tick_params(labelsize=7)


def report_figure(report: Report) -> Any:
    """The report as a matplotlib Figure (closed: only for saving and reading back)."""
    plt = pyplot()
    seg_rows = [len(report.segments[k]) + 1 for k in range(len(report.takes))]
    ratios = [0.5]  # the heading
    for n in seg_rows:
        ratios += [CHART_IN, CHART_IN, CHART_IN, ROW_IN * n + 0.3]
    ratios += [ROW_IN * (len(separability_rows(report)) + 1) + 0.3, SCATTER_IN]
    figure = plt.figure(figsize=(WIDTH_IN, sum(ratios)), layout="constrained")
    grid = figure.add_gridspec(len(ratios), 1, height_ratios=ratios)
    heading = figure.add_subplot(grid[0])
    heading.set_axis_off()
    heading.text(0, 1, "Rehearsal report", fontsize=14, va="top", weight="bold")
    heading.text(
        0, 0.35, f"Takes: {', '.join(report.take_names)}. Archive: {report.archive}; windows "
        f"of {report.window_s:g} s every {report.hop_s:g} s. Times are each performer's own "
        "clock, seconds.\n" + "\n".join(report.notes), fontsize=8, va="top",
    )  # fmt: skip
    row = 1
    for k, take in enumerate(report.takes):
        name = f"{take.take}: {take.stream}"
        _timeline(figure.add_subplot(grid[row]), take, take.q[:, 0], report.q_I_range,
                  f"{name}: q_I (intensity)", "#0072B2")  # fmt: skip
        _timeline(figure.add_subplot(grid[row + 1]), take, take.q[:, 1], report.q_C_range,
                  f"{name}: q_C (complexity)", "#D55E00")  # fmt: skip
        band = figure.add_subplot(grid[row + 2])
        _timeline(band, take, take.distance, report.distance_range,
                  f"{name}: nearest category and its distance", "#444444")  # fmt: skip
        for t_s, category in zip(take.t_s, take.nearest, strict=True):
            band.axvspan(t_s - report.hop_s, t_s, ymin=0.85, ymax=1.0, linewidth=0,
                         color=report.colours.get(str(category), "#777777"))  # fmt: skip
        header, rows = segment_rows(report, k)
        _table(figure.add_subplot(grid[row + 3]), rows, header)
        row += 4
    scores = figure.add_subplot(grid[row])
    _table(scores, separability_rows(report))
    scores.set_title("Separability of the segments", fontsize=9, loc="left")
    _scatters(figure, grid[row + 1], report)
    plt.close(figure)
    return figure


def _scatters(figure: Any, cell: Any, report: Report) -> None:
    """Each take's points in the (q_I, q_C) plane, coloured by segment, on shared axes."""
    names = report.take_names
    panels = cell.subgridspec(1, max(len(names), 1) + 1)
    for i, name in enumerate(names):
        axes = figure.add_subplot(panels[i])
        for take in (t for t in report.takes if t.take == name):
            for label, start_s, end_s in segment_bounds(take):
                inside = (take.t_s >= start_s) & (take.t_s < end_s)
                axes.scatter(*take.q[inside].T, s=6, color=report.colours.get(label, "#777777"))
        axes.set_xlim(*report.q_I_range)
        axes.set_ylim(*report.q_C_range)
        axes.set_xlabel("q_I", fontsize=8)
        axes.set_ylabel("q_C", fontsize=8)
        axes.set_title(name, fontsize=9)
        axes.tick_params(labelsize=7)
    legend = figure.add_subplot(panels[-1])
    legend.set_axis_off()
    for label in report.labels:
        legend.scatter([], [], color=report.colours[label], label=label)
    if report.labels:
        legend.legend(loc="center left", fontsize=8, title="segment")


def report_png(report: Report, path: Path) -> None:
    """Write the report to ``path`` as a PNG image."""
    report_figure(report).savefig(path, dpi=DPI, format="png")
