"""One minute of half the full load (`benchmarks/load.py --minutes 1 --streams 16 --pages 100`,
in its own processes): 16 performers at 120 Hz into `mocap-stream serve`, 100 connected pages.
The full load (32 and 200) is the benchmark's; half of it leaves this shared 2-core machine a
factor of two to spare. No frame is lost, every
page stays connected and gets points in every 10 s, and resident memory does not grow after
the warm-up by more than RSS_GROWTH_MB. The latency figures are printed, not asserted (the
machine is shared); docs/reliability.md has the ten-minute run's."""

from __future__ import annotations

import json
import subprocess
import sys

from conftest import REPO

RSS_GROWTH_MB = 4.0  # after the first quarter; the ten-minute run's is in docs/reliability.md
PAGES, STREAMS = 100, 16  # half of benchmarks/load.py's defaults


def test_a_minute_of_16_performers_and_100_pages_loses_nothing() -> None:
    done = subprocess.run(
        [sys.executable, str(REPO / "benchmarks" / "load.py"), "--minutes", "1",
         "--every-s", "10", "--pages", str(PAGES), "--streams", str(STREAMS)],
        capture_output=True, text=True, timeout=300, check=True, cwd=REPO,
    )  # fmt: skip
    print(done.stdout)
    lines = [json.loads(line) for line in done.stdout.splitlines() if not line.startswith("#")]
    assert len(lines) == 6 and lines[-1]["final"]
    for line in lines:  # every 10 s: all pages open, each with points, nothing lost
        assert line["pages_open"] == PAGES, line
        assert line["points_per_page"][0] > 0, line
        assert line["lost"] == {"late_duplicate_dropped": [0, 0, 0], "kernel_drops": 0}, line
    final = lines[-1]
    assert final["streams_in_summary"] == STREAMS
    assert final["frames_sent_total"] > STREAMS * 120 * 55, final  # about a minute of each
    assert final["frames_taken_total"] == final["frames_sent_total"], final
    assert final["frames_lost_most_in_a_stream"] == 0
    assert final["late_duplicate_dropped_total"] == [0, 0, 0]
    assert final["invalid"] == ["none"]
    assert final["pages_open_least"] == PAGES
    assert final["rss_growth_mb"] < RSS_GROWTH_MB, final["rss_mb_after_warmup"]
    assert final["exit_code"] == 130
