"""``mocap-stream report``: recordings replayed through the live engine (as ``watch --json
--source recording:FILE?speed=max`` replays them, so the numbers are watch's), then written as
one self-contained HTML page (:mod:`mocap_stream.recording.report`) or one PNG image of the same
report (:mod:`mocap_stream.recording.report_plot`, the ``plot`` extra).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np
from mocap_stream.archive.format import default_archive_path, load_archive
from mocap_stream.cli.live import engine_reference
from mocap_stream.live.frames import Mark
from mocap_stream.live.results import Result, StreamStatus
from mocap_stream.live.sinks import Sink
from mocap_stream.method.windows import MAX_GAP_S


def add_report_command(commands: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    report = commands.add_parser(
        "report",
        help="one HTML page (or PNG image) of takes: points over time, marks, segments, "
        "separability",
    )
    report.add_argument("files", nargs="+", type=Path, metavar="REC.mrec", help="recordings")
    report.add_argument(
        "--archive", type=Path, metavar="FILE",
        help="reference archive (default: the shipped one)",
    )  # fmt: skip
    report.add_argument("--window-s", type=float, help="window length, seconds (archive's)")
    report.add_argument(
        "--max-gap-s", type=float, default=MAX_GAP_S,
        help=f"a longer silence is a gap, seconds (default {MAX_GAP_S:g})",
    )  # fmt: skip
    report.add_argument(
        "--out", type=Path, required=True, metavar="FILE.html|FILE.png",
        help="the report: an HTML page, or a PNG image (the 'plot' extra: matplotlib)",
    )  # fmt: skip


class _Collect(Sink):
    """Every point and mark of one replay, as watch would print them."""

    def __init__(self) -> None:
        self.points: list[Result] = []
        self.marks: list[Mark] = []

    def put(self, item: Result | StreamStatus) -> None:
        if isinstance(item, Result):
            self.points.append(item)

    def mark(self, mark: Mark) -> None:
        self.marks.append(mark)

    async def close(self) -> None:
        pass


def run_report(args: argparse.Namespace) -> int:
    """Write the report; 0, or 1 when a recording holds no point."""
    import asyncio

    from mocap_stream.adapters import open_source
    from mocap_stream.live.engine import Engine
    from mocap_stream.recording.export import read_contents, summary
    from mocap_stream.recording.report import StreamTake, report_html, report_model

    if args.out.suffix not in (".html", ".png"):
        print(
            f"mocap-stream: error: --out {args.out}: the name must end in .html or .png",
            file=sys.stderr,
        )
        return 2
    if args.out.suffix == ".png":
        from mocap_stream.archive.comparison_plot import pyplot

        pyplot()  # the extra is there, before the takes are replayed
    archive_path = args.archive or default_archive_path()
    archive = load_archive(archive_path)
    reference = engine_reference(archive, args)
    takes, notes = [], []
    for path in args.files:
        contents = read_contents(path)
        info = summary(contents, max_gap_s=args.max_gap_s)
        if contents.reader.damage is not None and contents.reader.damage.reason != "cut off":
            notes.append(f"{contents.reader.damage.detail}; everything before it is shown")
        engine, sink = Engine(reference), _Collect()
        asyncio.run(engine.run([open_source(f"recording:{path}?speed=max")], [sink]))
        for stream, counts in info["streams"].items():
            points = [p for p in sink.points if p.stream == stream]
            marks = [
                ((mark.times_s or {}).get(stream, -math.inf), mark.label)
                for mark in sink.marks
                if mark.stream in (None, stream)
            ]
            takes.append(
                StreamTake(
                    path.name, stream, np.array([p.t_s for p in points]),
                    np.array([[p.q_I, p.q_C] for p in points]).reshape(-1, 2),
                    np.array([p.nearest_category for p in points], dtype=str),
                    np.array([p.distance for p in points]),
                    tuple(sorted(marks, key=lambda m: m[0])),
                    tuple((g["from_s"], g["to_s"]) for g in counts["gaps"]),
                    (counts["first_t_s"], counts["last_t_s"]),
                )
            )  # fmt: skip
    categories = list(dict.fromkeys(c.category for c in archive.clips))
    without = sorted(set(categories) - set(reference.labels.tolist()))
    if without:
        notes.append(
            f"categories with no cloud point under {reference.config.window_s:g} s windows "
            f"(never nearest): {', '.join(without)}"
        )
    report = report_model(
        takes, categories, window_s=reference.config.window_s, hop_s=reference.config.hop_s,
        archive=str(archive_path), notes=notes,
    )  # fmt: skip
    if args.out.suffix == ".png":
        from mocap_stream.recording.report_plot import report_png

        report_png(report, args.out)
    else:
        args.out.write_text(report_html(report), encoding="utf-8")
    n_points = sum(t.t_s.size for t in takes)
    print(f"{args.out}: {len(takes)} performers' takes, {n_points} points")
    return 0 if n_points else 1
