"""`mocap-stream watch` as a user runs it (real subprocesses, real files and ports), and its
printer, which must never hold the engine up."""

from __future__ import annotations

import asyncio
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from mocap_stream.archive.format import default_archive_path, load_archive
from mocap_stream.live.results import Result, State, StreamStatus
from mocap_stream.live.sinks import BACKLOG_LINES, LineSink
from mocap_stream.method.clips import read_role_positions
from mocap_stream.method.windows import file_window_points
from mocap_stream.viewer.protocol import point_message, stream_message

from conftest import TIMEOUT_S
from synthetic import as_version_1, bvh_text


def watch(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "mocap_stream", "watch", *args],
        capture_output=True, text=True, timeout=TIMEOUT_S * 2,
    )  # fmt: skip


@pytest.fixture
def clip(tmp_path: Path) -> Path:
    path = tmp_path / "swing.bvh"
    path.write_text(bvh_text(n_frames=600, freq_hz=1.3))  # 10 s at 60 Hz
    return path


@pytest.mark.slow
def test_watch_json_prints_every_point_of_a_replay_and_a_summary(clip: Path) -> None:
    done = watch("--source", f"bvh:{clip}?speed=max", "--json")
    assert done.returncode == 0, done.stderr
    records = [json.loads(line) for line in done.stdout.splitlines()]
    points = [r for r in records if r["type"] == "point"]
    archive = load_archive(default_archive_path())
    assert archive.live is not None
    motion = read_role_positions(clip)
    cloud, _ = file_window_points(
        motion.positions, motion.dt_s, archive.live, pelvis_rotation=motion.pelvis_rotation
    )
    assert [p["t_s"] for p in points] == cloud.t_s.tolist()
    np.testing.assert_allclose([[p["q_I"], p["q_C"]] for p in points], cloud.q, rtol=1e-9)
    assert {p["nearest_category"] for p in points} <= set(archive.labels.tolist())
    assert [r["state"] for r in records if r["type"] == "stream"][:2] == ["new", "live"]
    assert done.stderr.splitlines() == [
        f"mocap-stream: bvh:{clip}: open, 600 frames (10.0 s at 60 Hz) as stream 'swing'",
        f"mocap-stream: swing: 600 frames, {len(points)} points; late 0, duplicate 0, "
        "dropped 0; invalid: none",
    ]


@pytest.mark.slow
def test_watch_text_lines_name_the_stream_and_category(clip: Path) -> None:
    done = watch("--source", f"bvh:{clip}?speed=max")
    assert done.returncode == 0
    line = next(line for line in done.stdout.splitlines() if " q_I=" in line)
    assert line.startswith("swing t=") and " Hz fill 1.00 " in line


@pytest.mark.slow
def test_a_source_that_cannot_start_is_one_line_and_exit_1(tmp_path: Path, clip: Path) -> None:
    missing = tmp_path / "gone.bvh"
    done = watch("--source", f"bvh:{missing}")
    assert done.returncode == 1
    assert done.stderr.startswith(f"mocap-stream: error: bvh:{missing}: ")
    assert len(done.stderr.strip().splitlines()) == 1 and "Traceback" not in done.stderr
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:
        taken.bind(("127.0.0.1", 0))
        port = taken.getsockname()[1]
        done = watch("--source", f"bvh:{clip}?speed=max", "--source", f"osc://127.0.0.1:{port}")
    assert done.returncode == 1
    assert f"osc://127.0.0.1:{port}: port in use" in done.stderr
    done = watch("--source", "ftp://example")  # a URL that breaks its rule: a usage error
    assert done.returncode == 2 and "ftp://example" in done.stderr


@pytest.mark.slow
def test_an_archive_of_another_configuration_is_refused_with_the_rebuild(
    tmp_path: Path, clip: Path
) -> None:
    done = watch("--source", f"bvh:{clip}?speed=max", "--window-s", "5")
    assert done.returncode == 1
    assert (
        "it has live reference clouds under 4 configurations (window_s=3 hop_s=0.5 fs_hz=60 "
        "height_s=2; window_s=2 hop_s=0.5 fs_hz=60 height_s=1.5; window_s=4 "
    ) in done.stderr
    assert "none of them window_s=5 hop_s=0.5 fs_hz=60 height_s=2; give --window-s" in done.stderr
    # the shipped archive is part of the installed package: build one of your own instead
    assert (
        "or build an archive of your own (the shipped one belongs to the installed package): "
        "mocap-stream archive build DIR --out my-archive.json --notice NOTICE.txt --window-s "
        "3.0,2.0,4.0,6.0,5.0 --height-s 2.0,1.5,2.0,2.0,2.0 (DIR: the folder of the 'mocap' "
        "clips, NOTICE.txt: their attribution), then add "
        "--archive my-archive.json to this command\n"
    ) in done.stderr
    assert str(default_archive_path()) not in done.stderr.split("or build")[1]
    old = tmp_path / "v1.json"
    old.write_text(json.dumps(as_version_1(load_archive(default_archive_path()).data)))
    done = watch("--source", f"bvh:{clip}?speed=max", "--archive", str(old))
    assert (
        done.returncode == 1 and "a version-1 archive has no live reference clouds" in done.stderr
    )


@pytest.mark.slow
@pytest.mark.parametrize(("signum", "status"), [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_signal_stops_watch_with_the_summary(clip: Path, signum: int, status: int) -> None:
    process = subprocess.Popen(
        [sys.executable, "-m", "mocap_stream", "watch", "--source", f"bvh:{clip}?loop=1"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        assert process.stdout is not None
        line = process.stdout.readline()  # the stream is up
        assert line.startswith("swing: new")
        process.send_signal(signum)
        _, stderr = process.communicate(timeout=TIMEOUT_S)
    finally:
        process.kill()
        process.wait()
    assert process.returncode == status
    assert "Traceback" not in stderr
    assert stderr.strip().splitlines()[-1].startswith("mocap-stream: swing: ")


def test_the_printer_never_waits_for_a_reader_and_keeps_the_newest() -> None:
    read_end, write_end = os.pipe()
    out = os.fdopen(write_end, "w")
    sink = LineSink(out)
    n = 20 * BACKLOG_LINES
    start = time.monotonic()
    for i in range(n):  # nobody reads: the pipe fills and the writer thread blocks
        sink.put(StreamStatus(f"s{i}", State.NEW, "x" * 200))
    assert time.monotonic() - start < TIMEOUT_S / 10
    assert sink.skipped > 0
    lines: list[str] = []
    with os.fdopen(read_end) as reader:
        thread = threading.Thread(target=lambda: lines.extend(reader.read().splitlines()))
        thread.start()
        asyncio.run(sink.close())
        out.close()
        thread.join(TIMEOUT_S)
    assert lines[-1].startswith(f"s{n - 1}: new")  # the newest survives
    assert len(lines) + sink.skipped == n


def test_watch_json_lines_are_the_viewers_messages(clip: Path) -> None:
    done = watch("--source", f"bvh:{clip}?speed=max", "--json")
    assert done.returncode == 0, done.stderr
    records = [json.loads(line) for line in done.stdout.splitlines()]
    assert records and all(r["v"] == 1 for r in records)
    point = next(r for r in records if r["type"] == "point")
    status = next(r for r in records if r["type"] == "stream")
    result = Result(**{k: v for k, v in point.items() if k not in ("type", "v")},
                    speed=np.zeros(3), psd=np.zeros(3))  # fmt: skip
    assert point == point_message(result)  # the same object, version and fields
    assert status == stream_message(
        StreamStatus(status["stream"], status["state"], status["reason"])
    )
