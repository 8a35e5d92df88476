"""The report's pure parts on takes made here: segments between marks (and before the first),
time nearest each category, separability with frame-sharing windows left out, and a page that
says why it has no scores, breaks its lines at gaps and carries nothing from elsewhere."""

from __future__ import annotations

import math

import numpy as np
from mocap_stream.recording.report import (
    BEFORE_FIRST_MARK,
    StreamTake,
    report_html,
    report_model,
    segment_stats,
    separability,
)


def take(
    name: str, marks: tuple[tuple[float, str], ...], *, gaps: tuple[tuple[float, float], ...] = ()
) -> StreamTake:
    """Points every 0.5 s from 3 to 12 s: q_I = t, q_C = -t; nearest "a" before 7 s, "b" after."""
    t_s = np.arange(3.0, 12.0, 0.5)
    return StreamTake(
        name, "dancer", t_s, np.stack([t_s, -t_s], axis=1),
        np.where(t_s < 7, "a", "b"), np.full(t_s.size, 0.25), marks, gaps, (0.0, 12.0),
    )  # fmt: skip


def test_segments_between_marks_and_before_the_first() -> None:
    stats = segment_stats(take("t", ((5.0, "A"), (9.0, "B"))), hop_s=0.5)
    assert [(s.label, s.start_s, s.end_s, s.n_points) for s in stats] == [
        (BEFORE_FIRST_MARK, -math.inf, 5.0, 4), ("A", 5.0, 9.0, 8), ("B", 9.0, math.inf, 6)
    ]  # fmt: skip
    assert stats[1].q_I_median == float(np.median(np.arange(5.0, 9.0, 0.5)))
    assert stats[1].nearest_s == {"a": 2.0, "b": 2.0}  # 4 points each, 0.5 s apart
    unmarked = segment_stats(take("t", ()), hop_s=0.5)
    assert [(s.label, s.n_points) for s in unmarked] == [(BEFORE_FIRST_MARK, 18)]
    early = segment_stats(take("t", ((-math.inf, "A"),)), hop_s=0.5)  # before the first frame
    assert [(s.label, s.n_points) for s in early] == [("A", 18)]


def test_separability_leaves_out_the_windows_that_share_frames() -> None:
    one = take("one", ((3.0, "A"), (7.5, "B")))
    scores = separability([one], window_s=3.0)
    assert scores.n_windows == {"A": 9, "B": 9} and scores.db_index is not None
    # on a line, a window's nearest frame-disjoint windows are 3 s before and after it (a tie
    # goes to the earlier): A's at 4.5, 5 and 5.5 s find B's; B's up to 10 s find A's
    assert scores.accuracy == {"A": 6 / 9, "B": 3 / 9}
    both = separability([one, take("two", ((3.0, "A"), (7.5, "B")))], window_s=3.0)
    assert both.accuracy == {"A": 1.0, "B": 1.0}  # the other take's same windows are nearest
    single = separability([take("t", ((3.0, "A"),))], window_s=3.0)
    assert single.db_index is None and "1 segment label(s)" in single.reason


def test_the_page_says_why_it_has_no_scores_and_breaks_lines_at_gaps() -> None:
    gapped = take("t", (), gaps=((6.0, 8.0),))
    page = report_html(report_model([gapped], ["a", "b"], window_s=3.0, hop_s=0.5,
                                    archive="x.json"))  # fmt: skip
    assert "No scores: 0 segment label(s) with windows; the scores need at least 2." in page
    assert page.count('class="qi"') == 2  # the q_I line, in two runs around the gap
    assert page.count('class="gap"') == 3  # shaded on each of the three charts
    assert "<script" not in page and "http" not in page.replace("http-equiv", "")
