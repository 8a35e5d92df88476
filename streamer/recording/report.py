"""The rehearsal report (``mocap-stream report``): takes' live points, marks and gaps in, one
self-contained HTML page out (inline SVG and CSS; no script, no file or font from anywhere
else). Pure: values in, text out.

Per take and performer: q_I and q_C over time, the nearest category as a coloured band with its
distance, the gaps (the stream was stale), the marks; per segment between marks (each mark starts
one, up to the stream's next mark; the points before the first mark form one more, ``(before the
first mark)``): the median q_I and q_C, and the seconds spent nearest each category (points times
the hop); and the separability of the segments' labels from each other, over their windows:
the DB index (raw axes) and the 1-NN accuracy, each window matched with its nearest window that
shares none of its frames (another time or another take). Takes side by side share the axes.
Every number shown carries its exact value in a ``data-value`` attribute.
"""

from __future__ import annotations

import html
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from mocap_stream.archive.evaluate import davies_bouldin

BEFORE_FIRST_MARK = "(before the first mark)"
# Okabe & Ito's colour-blind-safe set on a light page, then Paul Tol's "muted" scheme.
PALETTE = (
    "#E69F00", "#56B4E9", "#009E73", "#0072B2", "#D55E00", "#CC79A7", "#000000", "#332288",
    "#88CCEE", "#44AA99", "#117733", "#999933", "#DDCC77", "#CC6677", "#882255", "#AA4499",
)  # fmt: skip
WIDTH, HEIGHT, LEFT, RIGHT, TOP, BOTTOM = 960, 120, 56, 32, 18, 22  # a chart's pixels


@dataclass(frozen=True, eq=False)
class StreamTake:
    """One performer's stream in one take.

    Attributes
    ----------
    take : str
        The recording's name.
    stream : str
    t_s : ndarray, (n_points,)
        Each point's window end, seconds on the sender's clock.
    q : ndarray, (n_points, 2)
        (q_I, q_C) of each point.
    nearest : ndarray of str, (n_points,)
        Each point's nearest category.
    distance : ndarray, (n_points,)
        Its distance to that category's nearest cloud point.
    marks : tuple of (float, str)
        The marks that apply to the stream: its time of each (-inf: before its first frame),
        and the label, in order of time.
    gaps : tuple of (float, float)
        Sender seconds from the last frame before each gap to the first after it.
    span_s : (float, float)
        Its first and last frame times, seconds.
    """

    take: str
    stream: str
    t_s: np.ndarray
    q: np.ndarray
    nearest: np.ndarray
    distance: np.ndarray
    marks: tuple[tuple[float, str], ...]
    gaps: tuple[tuple[float, float], ...]
    span_s: tuple[float, float]


@dataclass(frozen=True)
class SegmentStats:
    """A segment's numbers: its points have ``start_s <= t_s < end_s``.

    ``nearest_s`` is the seconds spent nearest each category (its points times ``hop_s``);
    ``q_I_median`` and ``q_C_median`` are NaN for a segment without a point.
    """

    take: str
    stream: str
    label: str
    start_s: float
    end_s: float
    n_points: int
    q_I_median: float  # noqa: N815 (the paper's symbols)
    q_C_median: float  # noqa: N815
    nearest_s: dict[str, float] = field(default_factory=dict)


def segment_bounds(take: StreamTake) -> list[tuple[str, float, float]]:
    """(label, start_s, end_s) of each segment of a stream (module docstring)."""
    bounds = []
    starts = [t_s for t_s, _ in take.marks]
    if not take.marks or (take.t_s.size and take.t_s[0] < take.marks[0][0]):
        bounds.append((BEFORE_FIRST_MARK, -math.inf, starts[0] if starts else math.inf))
    ends = [*starts[1:], math.inf] if starts else []
    bounds += [(label, t_s, end) for (t_s, label), end in zip(take.marks, ends, strict=True)]
    return bounds


def segment_stats(take: StreamTake, hop_s: float) -> list[SegmentStats]:
    """Each segment's numbers, in order."""
    found = []
    for label, start_s, end_s in segment_bounds(take):
        inside = (take.t_s >= start_s) & (take.t_s < end_s)
        q, nearest = take.q[inside], take.nearest[inside]
        names, counts = np.unique(nearest, return_counts=True)
        found.append(
            SegmentStats(
                take.take, take.stream, label, start_s, end_s, int(inside.sum()),
                float(np.median(q[:, 0])) if q.size else math.nan,
                float(np.median(q[:, 1])) if q.size else math.nan,
                {str(n): int(c) * hop_s for n, c in zip(names, counts, strict=True)},
            )
        )  # fmt: skip
    return found


@dataclass(frozen=True)
class Separability:
    """How far the segments' labels are apart, over their windows.

    ``db_index`` is None, and ``reason`` says why, with fewer than two labels; ``accuracy`` is
    each label's 1-NN accuracy (its windows whose nearest frame-disjoint window shares it).
    """

    labels: tuple[str, ...]
    n_windows: dict[str, int]
    db_index: float | None
    accuracy: dict[str, float]
    overall: float | None
    reason: str = ""


def separability(takes: Sequence[StreamTake], window_s: float) -> Separability:
    """The separability of every segment label of ``takes`` (the points before the first mark
    left out); windows closer than ``window_s`` in one stream of one take share frames."""
    rows = []  # (take index, t_s, q_I, q_C, label)
    for k, take in enumerate(takes):
        for label, start_s, end_s in segment_bounds(take):
            if label == BEFORE_FIRST_MARK:
                continue
            inside = np.flatnonzero((take.t_s >= start_s) & (take.t_s < end_s))
            rows += [(k, take.t_s[i], *take.q[i], label) for i in inside]
    labels = np.array([r[4] for r in rows], dtype=str)
    names, counts = np.unique(labels, return_counts=True)
    n_windows = {str(n): int(c) for n, c in zip(names, counts, strict=True)}
    if names.size < 2:
        reason = f"{names.size} segment label(s) with windows; the scores need at least 2"
        return Separability(tuple(map(str, names)), n_windows, None, {}, None, reason)
    points = np.array([[r[2], r[3]] for r in rows], dtype=np.float64)
    groups = np.array([r[0] for r in rows])
    times = np.array([r[1] for r in rows], dtype=np.float64)
    db_index, _ = davies_bouldin(points, labels)
    distances = np.linalg.norm(points[:, None] - points[None], axis=-1)
    shares = (groups[:, None] == groups[None]) & (np.abs(times[:, None] - times[None]) < window_s)
    distances[shares] = np.inf  # itself, and every window that shares frames with it
    matchable = np.isfinite(distances).any(axis=1)
    hits = labels[distances.argmin(axis=1)] == labels
    accuracy = {
        str(n): float(hits[(labels == n) & matchable].mean())
        for n in names
        if ((labels == n) & matchable).any()
    }
    overall = float(hits[matchable].mean()) if matchable.any() else None
    return Separability(tuple(map(str, names)), n_windows, db_index, accuracy, overall)


def shown(value: float, digits: int = 3) -> str:
    """A number as the report writes it (both renderers): ``digits`` decimals, ``–`` for none."""
    return "–" if not math.isfinite(value) else f"{value:.{digits}f}"


def _number(value: float, digits: int = 3) -> str:
    return f'<td class="n" data-value="{value!r}">{shown(value, digits)}</td>'


def _text(value: object) -> str:
    return html.escape(str(value))


def seconds(t_s: float) -> str:
    """A segment's bound as the report writes it: ``start`` and ``end`` for the open ones."""
    return f"{t_s:.2f}" if math.isfinite(t_s) else ("start" if t_s < 0 else "end")


def gap_runs(take: StreamTake) -> list[np.ndarray]:
    """The indices of the take's points, (n_run,) each, split at its gaps: a line breaks there."""
    cuts = np.searchsorted(take.t_s, [end for _, end in take.gaps])
    return np.split(np.arange(take.t_s.size), cuts)


@dataclass(frozen=True)
class _Axes:
    """A chart's sender-time axis and value axis, to pixels."""

    t0_s: float
    t1_s: float
    low: float
    high: float

    def x(self, t_s: float) -> float:
        span = self.t1_s - self.t0_s or 1.0
        return (
            LEFT + (WIDTH - LEFT - RIGHT) * (min(max(t_s, self.t0_s), self.t1_s) - self.t0_s) / span
        )

    def y(self, value: float) -> float:
        span = self.high - self.low or 1.0
        return TOP + (HEIGHT - TOP - BOTTOM) * (self.high - value) / span


def _range(values: Sequence[np.ndarray]) -> tuple[float, float]:
    joined = np.concatenate([v[np.isfinite(v)] for v in values]) if values else np.empty(0)
    if joined.size == 0:
        return 0.0, 1.0
    low, high = float(joined.min()), float(joined.max())
    pad = 0.05 * (high - low) or 0.5
    return low - pad, high + pad


def _frame(axes: _Axes, title: str, take: StreamTake) -> list[str]:
    """A chart's box, its title, its ticks, the gaps and the marks."""
    parts = [
        f'<rect x="{LEFT}" y="{TOP}" width="{WIDTH - LEFT - RIGHT}" '
        f'height="{HEIGHT - TOP - BOTTOM}" class="box"/>',
        f'<text x="4" y="{TOP - 5}" class="title">{_text(title)}</text>',
    ]
    for value in (axes.low, axes.high):
        parts.append(f'<text x="{LEFT - 4}" y="{axes.y(value) + 4:.1f}" class="tick" '
                     f'text-anchor="end">{value:.2f}</text>')  # fmt: skip
    for k in range(6):
        t_s = axes.t0_s + k * (axes.t1_s - axes.t0_s) / 5
        parts.append(f'<text x="{axes.x(t_s):.1f}" y="{HEIGHT - 6}" class="tick" '
                     f'text-anchor="middle">{t_s:.1f} s</text>')  # fmt: skip
    for start_s, end_s in take.gaps:
        x0, x1 = axes.x(start_s), axes.x(end_s)
        parts.append(f'<rect x="{x0:.1f}" y="{TOP}" width="{max(x1 - x0, 1):.1f}" '
                     f'height="{HEIGHT - TOP - BOTTOM}" class="gap"><title>gap (stale) '
                     f"{start_s:.2f} to {end_s:.2f} s</title></rect>")  # fmt: skip
    for t_s, label in take.marks:
        x = axes.x(t_s if math.isfinite(t_s) else axes.t0_s)
        parts.append(f'<line x1="{x:.1f}" x2="{x:.1f}" y1="{TOP}" y2="{HEIGHT - BOTTOM}" '
                     f'class="mark"/><text x="{x + 3:.1f}" y="{TOP + 10}" class="marklabel">'
                     f"{_text(label)}</text>")  # fmt: skip
    return parts


def _line_chart(take: StreamTake, values: np.ndarray, axes: _Axes, title: str, css: str) -> str:
    return _svg(_frame(axes, title, take) + _lines(take, values, axes, css))


def _lines(take: StreamTake, values: np.ndarray, axes: _Axes, css: str) -> list[str]:
    """``values`` (n_points,) over time; a gap breaks the line: a polyline per run between gaps."""
    parts = []
    for run in gap_runs(take):
        if run.size:
            xy = " ".join(f"{axes.x(take.t_s[i]):.1f},{axes.y(values[i]):.1f}" for i in run)
            parts.append(f'<polyline points="{xy}" class="{css}"/>')
    return parts


def _band_chart(take: StreamTake, colours: dict[str, str], axes: _Axes, hop_s: float) -> str:
    """The nearest category as a coloured band along the top, its distance as a line below."""
    parts = _frame(axes, "nearest category and its distance", take)
    for i in range(take.t_s.size):
        x0, x1 = axes.x(take.t_s[i] - hop_s), axes.x(take.t_s[i])
        category = str(take.nearest[i])
        parts.append(
            f'<rect x="{x0:.1f}" y="{TOP}" width="{max(x1 - x0, 0.5):.2f}" height="14" '
            f'fill="{colours.get(category, "#777777")}"><title>{_text(category)} at '
            f"{take.t_s[i]:.2f} s, distance {take.distance[i]:.3f}</title></rect>"
        )
    return _svg(parts + _lines(take, take.distance, axes, "distance"))


def _svg(parts: list[str]) -> str:
    inner = "".join(parts)
    return f'<svg viewBox="0 0 {WIDTH} {HEIGHT}" width="{WIDTH}" height="{HEIGHT}">{inner}</svg>'


def _scatter(take_name: str, takes: Sequence[StreamTake], colours: dict[str, str],
             q_i: tuple[float, float], q_c: tuple[float, float]) -> str:  # fmt: skip
    """One take's points in the (q_I, q_C) plane, coloured by segment label, on shared axes."""
    size, pad = 300, 36
    parts = [f'<rect x="{pad}" y="8" width="{size - pad - 8}" height="{size - pad - 8}" '
             f'class="box"/><text x="{pad}" y="{size - 6}" class="tick">q_I {q_i[0]:.2f} to '
             f'{q_i[1]:.2f}</text><text x="4" y="16" class="tick">q_C</text>']  # fmt: skip

    def at(value: float, low: float, high: float) -> float:
        return (value - low) / ((high - low) or 1.0) * (size - pad - 8)

    for take in takes:
        for label, start_s, end_s in segment_bounds(take):
            inside = (take.t_s >= start_s) & (take.t_s < end_s)
            for q_I, q_C in take.q[inside]:  # noqa: N806
                x, y = pad + at(q_I, *q_i), size - pad - at(q_C, *q_c)
                parts.append(f'<circle cx="{x:.1f}" cy="{y:.1f}" r="2.2" '
                             f'fill="{colours.get(label, "#777777")}"/>')  # fmt: skip
    title = f"<figcaption>{_text(take_name)}</figcaption>"
    return f'<figure>{title}<svg viewBox="0 0 {size} {size}" width="{size}" height="{size}">' \
        f'{"".join(parts)}</svg></figure>'  # fmt: skip


STYLE = """
body { font: 14px/1.4 system-ui, sans-serif; margin: 24px; color: #222; background: #fff; }
h1 { font-size: 22px; } h2 { font-size: 18px; margin-top: 32px; } h3 { font-size: 15px; }
table { border-collapse: collapse; margin: 8px 0 16px; }
td, th { border: 1px solid #ccc; padding: 3px 8px; } td.n { text-align: right; }
.box { fill: #fafafa; stroke: #bbb; } .title { font-size: 12px; fill: #333; }
.tick { font-size: 10px; fill: #666; } .gap { fill: #000; opacity: 0.12; }
.mark { stroke: #c00; stroke-dasharray: 4 3; } .marklabel { font-size: 11px; fill: #c00; }
.qi { fill: none; stroke: #0072B2; stroke-width: 1.4; }
.qc { fill: none; stroke: #D55E00; stroke-width: 1.4; }
.distance { fill: none; stroke: #444; stroke-width: 1; }
.swatch { display: inline-block; width: 12px; height: 12px; margin: 0 4px 0 12px; }
figure { display: inline-block; margin: 0 16px 0 0; } .side { display: flex; flex-wrap: wrap; }
"""


@dataclass(frozen=True)
class Report:
    """Everything the report shows, computed once by :func:`report_model`; :func:`report_html`
    and :func:`mocap_stream.recording.report_plot.report_png` only draw it.

    Attributes
    ----------
    takes : tuple of StreamTake
    categories : tuple of str
        The archive's, in its order.
    window_s, hop_s : float
        The live configuration's window length and hop, seconds.
    archive : str
        The archive's path, as shown.
    notes : tuple of str
        Lines said at the top (a damaged recording, a category without cloud points).
    segments : tuple of tuple of SegmentStats
        Each take's segments (:func:`segment_stats`), in the order of ``takes``.
    separability : Separability
        Of every take's segments together.
    colours : dict of str to str
        Each category's colour, then each segment label no category has (``#RRGGBB``).
    q_I_range, q_C_range, distance_range : (float, float)
        The axes every take shares: low and high.
    """

    takes: tuple[StreamTake, ...]
    categories: tuple[str, ...]
    window_s: float
    hop_s: float
    archive: str
    notes: tuple[str, ...]
    segments: tuple[tuple[SegmentStats, ...], ...]
    separability: Separability
    colours: dict[str, str]
    q_I_range: tuple[float, float]  # noqa: N815 (the paper's symbols)
    q_C_range: tuple[float, float]  # noqa: N815
    distance_range: tuple[float, float]

    @property
    def stats(self) -> list[SegmentStats]:
        """Every take's segments, take by take."""
        return [s for segments in self.segments for s in segments]

    @property
    def labels(self) -> list[str]:
        """The segment labels, in order of first appearance."""
        return list(dict.fromkeys(s.label for s in self.stats))

    @property
    def take_names(self) -> list[str]:
        """The recordings' names, each once, in order."""
        return list(dict.fromkeys(t.take for t in self.takes))


def report_model(
    takes: Sequence[StreamTake],
    categories: Sequence[str],
    *,
    window_s: float,
    hop_s: float,
    archive: str,
    notes: Sequence[str] = (),
) -> Report:
    """The report's numbers and colours. ``categories``: the archive's, in its order (their
    colours); ``notes``: lines said at the top."""
    segments = tuple(tuple(segment_stats(take, hop_s)) for take in takes)
    colours = {c: PALETTE[i % len(PALETTE)] for i, c in enumerate(categories)}
    labels = dict.fromkeys(s.label for stats in segments for s in stats)
    others = [label for label in labels if label not in colours]  # labels no category has
    colours |= {o: PALETTE[(len(categories) + i) % len(PALETTE)] for i, o in enumerate(others)}
    return Report(
        tuple(takes), tuple(categories), window_s, hop_s, archive, tuple(notes), segments,
        separability(takes, window_s), colours,
        _range([t.q[:, 0] for t in takes]), _range([t.q[:, 1] for t in takes]),
        _range([t.distance for t in takes]),
    )  # fmt: skip


def report_html(report: Report) -> str:
    """The whole page."""
    takes, categories, hop_s = report.takes, report.categories, report.hop_s
    colours = {c: report.colours[c] for c in categories}
    label_colours, labels = report.colours, report.labels
    q_i, q_c, distance = report.q_I_range, report.q_C_range, report.distance_range
    window_s, archive, notes = report.window_s, report.archive, report.notes
    out = [
        "<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
        "<title>mocap-stream rehearsal report</title>", f"<style>{STYLE}</style></head><body>",
        "<h1>Rehearsal report</h1>",
        f"<p>Takes: {_text(', '.join(report.take_names))}. Archive: "
        f"{_text(archive)}; windows of {window_s:g} s every {hop_s:g} s. Times are each "
        "performer's own clock, seconds.</p>",
        *(f'<p class="note">{_text(note)}</p>' for note in notes),
        '<section id="legend"><h2>Categories</h2><p>',
        *(f'<span class="swatch" style="background:{colours[c]}"></span>{_text(c)}'
          for c in categories),
        "</p></section>",
    ]  # fmt: skip
    for k, take in enumerate(takes):
        axes_t = (take.span_s[0], take.span_s[1])
        out += [
            f'<section class="performer" id="take-{k}"><h2>{_text(take.take)}: '
            f"{_text(take.stream)}</h2>",
            _line_chart(take, take.q[:, 0], _Axes(*axes_t, *q_i), "q_I (intensity)", "qi"),
            _line_chart(take, take.q[:, 1], _Axes(*axes_t, *q_c), "q_C (complexity)", "qc"),
            _band_chart(take, colours, _Axes(*axes_t, *distance), hop_s),
            _segment_table(report.segments[k], categories),
            "</section>",
        ]
    out += _separability_section(report.separability)
    out += ['<section id="takes"><h2>Takes side by side</h2>',
            "<p>Each take's points in the (q_I, q_C) plane, on the same axes, coloured by the "
            "segment they fall in: ",
            *(f'<span class="swatch" style="background:{label_colours[label]}"></span>'
              f"{_text(label)}" for label in labels),
            '</p><div class="side">']  # fmt: skip
    for name in report.take_names:
        same = [t for t in takes if t.take == name]
        out.append(_scatter(name, same, label_colours, q_i, q_c))
    out += ["</div>", _takes_table(report.stats), "</section></body></html>"]
    return "\n".join(out) + "\n"


def _segment_table(stats: Sequence[SegmentStats], categories: Sequence[str]) -> str:
    head = "".join(f"<th>{_text(c)} (s)</th>" for c in categories)
    rows = [
        f'<table class="segments"><tr><th>segment</th><th>from (s)</th><th>to (s)</th>'
        f"<th>points</th><th>median q_I</th><th>median q_C</th>{head}</tr>"
    ]
    for s in stats:
        nearest = "".join(_number(s.nearest_s.get(c, 0.0), 1) for c in categories)
        rows.append(
            f'<tr data-label="{_text(s.label)}"><td>{_text(s.label)}</td>'
            f"<td>{seconds(s.start_s)}</td><td>{seconds(s.end_s)}</td>"
            f'<td class="n" data-value="{s.n_points}">{s.n_points}</td>'
            f"{_number(s.q_I_median)}{_number(s.q_C_median)}{nearest}</tr>"
        )
    return "".join(rows) + "</table>"


def _separability_section(scores: Separability) -> list[str]:
    out = ['<section id="separability"><h2>Separability of the segments</h2>',
           "<p>Do the marked sections differ in q_I and q_C? Over their windows: the DB index "
           "(lower: further apart) and the 1-NN accuracy (each window's nearest window that "
           "shares none of its frames has its label).</p>"]  # fmt: skip
    if scores.db_index is None:
        return [*out, f"<p>No scores: {_text(scores.reason)}.</p></section>"]
    out.append(
        f"<table><tr><th>DB index</th>{_number(scores.db_index)}</tr>"
        f"<tr><th>1-NN accuracy</th>{_number(scores.overall or math.nan)}</tr></table>"
        "<table><tr><th>label</th><th>windows</th><th>1-NN accuracy</th></tr>"
    )
    for label in scores.labels:
        out.append(
            f'<tr data-label="{_text(label)}"><td>{_text(label)}</td>'
            f'<td class="n" data-value="{scores.n_windows[label]}">{scores.n_windows[label]}</td>'
            f"{_number(scores.accuracy.get(label, math.nan))}</tr>"
        )
    return [*out, "</table></section>"]


def _takes_table(stats: list[SegmentStats]) -> str:
    takes = list(dict.fromkeys((s.take, s.stream) for s in stats))
    labels = list(dict.fromkeys(s.label for s in stats))
    head = "".join(f"<th>{_text(t)}: {_text(p)}</th>" for t, p in takes)
    rows = [f'<table class="compare"><tr><th>segment: median q_I, q_C</th>{head}</tr>']
    for label in labels:
        cells = []
        for key in takes:
            found = [s for s in stats if (s.take, s.stream) == key and s.label == label]
            cells.append(
                "<td>" + "; ".join(f"{s.q_I_median:.3f}, {s.q_C_median:.3f}" for s in found)
                + "</td>"
            )  # fmt: skip
        rows.append(f"<tr><td>{_text(label)}</td>{''.join(cells)}</tr>")
    return "".join(rows) + "</table>"
