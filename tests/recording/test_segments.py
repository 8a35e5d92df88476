"""References from takes: `archive build --segments` and `--segments-from-marks` score each
segment exactly as a clip of its own frames, so a segment of a BVH file equals that span cut
out and built the usual way, and a segment of a recording equals it too; short segments and
categories that lose their cloud are named; bad tables name the file and the line."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
from mocap_stream.archive.format import load_archive
from mocap_stream.cli.main import main
from mocap_stream.errors import ArchiveError
from mocap_stream.method.bvh import read_bvh
from mocap_stream.method.windows import WindowConfig
from mocap_stream.recording.export import read_contents
from mocap_stream.recording.segments import segments_from_marks

from recording_helpers import record_take
from synthetic import cut_bvh_text, sections_bvh_text

RATE_HZ = 60.0
SECTIONS = {"arms": 5.0, "legs": 5.0, "chest": 5.0}
MARKS = {30: "arms", 330: "legs", 630: "chest"}  # counter -> label: a mark before that frame


@pytest.fixture
def take(tmp_path: Path) -> Path:
    path = tmp_path / "take.bvh"
    path.write_text(sections_bvh_text(SECTIONS, rate_hz=RATE_HZ))
    return path


def build(tmp_path: Path, name: str, *args: str) -> dict[str, dict[str, object]]:
    """``archive build ARGS --out name.json``: its clips by category."""
    out = tmp_path / f"{name}.json"
    assert main(["archive", "build", *args, "--out", str(out), "--jobs", "1"]) == 0
    data = json.loads(out.read_text())
    load_archive(out)  # it reads back, checked
    return {clip["category"]: clip for clip in data["clips"]}


MEASURED = ("n_frames", "lead_in_frames", "trim_range", "n_samples")
NUMBERS = ("fs_hz", "height", "q_I", "q_C")


def same_clip(got: dict[str, object], want: dict[str, object], *, rtol: float = 0.0) -> None:
    assert {k: got[k] for k in MEASURED} == {k: want[k] for k in MEASURED}
    for key in NUMBERS:
        assert got[key] == pytest.approx(want[key], rel=rtol, abs=0), key
    assert len(got["cloud"]) == len(want["cloud"]) > 0  # type: ignore[arg-type]
    np.testing.assert_allclose(got["cloud"], want["cloud"], rtol=rtol, atol=0)  # type: ignore[arg-type]
    np.testing.assert_allclose(got["cloud_t_s"], want["cloud_t_s"], rtol=rtol, atol=0)  # type: ignore[arg-type]


def spans_of_marks(recording: Path) -> dict[str, tuple[float, float]]:
    return {s.category: (s.start_s, s.end_s) for s in segments_from_marks(recording)}


def cut_folder(tmp_path: Path, take: Path, spans: dict[str, tuple[float, float]]) -> Path:
    """Each span of ``take`` cut out as a BVH file of its own, in its category's folder."""
    folder = tmp_path / "cut"
    bvh = read_bvh(take)
    times_s = np.arange(bvh.motion.shape[0]) * bvh.frame_time_s  # frame n at n dt_s
    for category, (start_s, end_s) in spans.items():
        keep = np.flatnonzero((times_s >= start_s) & (times_s < end_s))
        (folder / category).mkdir(parents=True)
        frames = range(int(keep[0]), int(keep[-1]) + 1)
        (folder / category / f"{category}.bvh").write_text(cut_bvh_text(take.read_text(), frames))
    return folder


def test_a_bvh_segment_equals_its_frames_cut_out_and_built_as_a_clip(
    take: Path, tmp_path: Path
) -> None:
    spans = {"arms": (0.5, 5.5), "legs": (5.5, 10.5), "chest": (10.5, 15.0)}
    table = tmp_path / "segments.tsv"
    rows = [f"take.bvh\t\t{a!r}\t{b!r}\t{c}" for c, (a, b) in spans.items()]
    table.write_text("path\tstream\tstart_s\tend_s\tcategory\n" + "\n".join(rows) + "\n")
    segments = build(tmp_path, "segments", "--segments", str(table))
    cut = build(tmp_path, "cut", str(cut_folder(tmp_path, take, spans)))
    assert set(segments) == set(spans)
    for category in spans:
        same_clip(segments[category], cut[category])  # the same floats
        assert segments[category]["segment"] == {
            "stream": None, "start_s": spans[category][0], "end_s": spans[category][1]
        }  # fmt: skip


def test_a_recordings_segments_from_its_marks_equal_the_same_frames_as_clips(
    take: Path, tmp_path: Path
) -> None:
    """A take recorded with marks, cut at them: each segment equals the BVH file of its frames
    (the recording's times are n dt_s, so its even step is dt_s to within a rounding: 1e-9)."""
    recording = record_take(take, tmp_path / "take.mrec", MARKS)
    spans = spans_of_marks(recording)
    last_s = float(read_contents(recording).streams["take"].t_s[-1])
    assert spans == {
        "arms": (29 / RATE_HZ, 329 / RATE_HZ), "legs": (329 / RATE_HZ, 629 / RATE_HZ),
        "chest": (629 / RATE_HZ, math.inf),
    }  # fmt: skip
    marked = build(tmp_path, "marks", "--segments-from-marks", str(recording))
    cut = build(
        tmp_path,
        "cut",
        str(cut_folder(tmp_path, take, {**spans, "chest": (629 / RATE_HZ, last_s + 1)})),
    )
    for category in SECTIONS:
        same_clip(marked[category], cut[category], rtol=1e-9)
        assert marked[category]["source"] == "take.mrec"
        assert marked[category]["layout"] == "recording"
    assert marked["chest"]["segment"] == {"stream": "take", "start_s": 629 / RATE_HZ, "end_s": None}


def test_short_segments_and_categories_without_a_cloud_point_are_named(
    take: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    table = tmp_path / "segments.tsv"
    table.write_text(
        "path\tstream\tstart_s\tend_s\tcategory\tlicense\n"
        "take.bvh\t\t0.5\t5.5\tarms\tCC-BY-4.0\n"
        "take.bvh\t\t6\t7\tturn\t\n"
        "take.bvh\t\t20\t25\tafter the end\t\n"
    )
    out = tmp_path / "short.json"
    assert main(["archive", "build", "--segments", str(table), "--out", str(out)]) == 1
    said = capsys.readouterr()
    assert (
        "1 of 2 clips is shorter than one window: no cloud point for take:6.000-7.000" in said.out
    )
    assert (
        "category 'turn' has no cloud point (every clip of it is shorter than one 3 s window): "
        "live points are never placed in it" in said.out
    )
    assert f"skipped: {table}:4: 0 frames in the segment; at least 4 are needed" in said.err
    clips = json.loads(out.read_text())["clips"]
    assert [c["license"] for c in clips] == ["CC-BY-4.0", None]


@pytest.mark.parametrize(
    ("table", "message"),
    [
        ("path\tstart_s\tend_s\tcategory\n",
         r"segments.tsv:1: header lacks column\(s\) \['stream'\]"),
        ("path\tstream\tstart_s\tend_s\tcategory\ntake.bvh\t\t1\tx\tarms\n",
         r"segments.tsv:2: end_s 'x' must be a number of seconds"),
        ("path\tstream\tstart_s\tend_s\tcategory\ntake.bvh\t\t5\t1\tarms\n",
         r"segments.tsv:2: start_s 5 must be before end_s 1"),
        ("path\tstream\tstart_s\tend_s\tcategory\ntake.bvh\t\t1\t5\tarms\ntake.bvh\t\t1\t5\tlegs\n",
         r"segments.tsv:3: the same span as .*segments.tsv:2"),
    ],
)  # fmt: skip
def test_a_bad_table_is_named_by_file_and_line(
    take: Path, tmp_path: Path, table: str, message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "segments.tsv"
    path.write_text(table)
    assert (
        main(["archive", "build", "--segments", str(path), "--out", str(tmp_path / "a.json")]) == 1
    )
    assert re.search(message, capsys.readouterr().err)


def test_a_recording_without_marks_or_a_missing_stream_is_said(
    take: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    plain = record_take(take, tmp_path / "plain.mrec", {})
    with pytest.raises(Exception, match="the recording has no marks to cut it at"):
        segments_from_marks(plain)
    table = tmp_path / "segments.tsv"
    table.write_text("path\tstream\tstart_s\tend_s\tcategory\nplain.mrec\tnobody\t1\t5\tarms\n")
    out = tmp_path / "a.json"
    assert main(["archive", "build", "--segments", str(table), "--out", str(out)]) == 1
    assert f"{table}:2: no stream 'nobody' in {plain} (it has ['take'])" in capsys.readouterr().err


@pytest.mark.parametrize("kind", ["--segments", "--segments-from-marks"])
def test_the_rebuild_advice_of_an_archive_of_segments_gives_its_own_inputs(
    take: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, kind: str,
    capsys: pytest.CaptureFixture[str],
) -> None:  # fmt: skip
    monkeypatch.chdir(tmp_path)  # the inputs named as a user in their folder names them
    if kind == "--segments":
        Path("segments.tsv").write_text(
            "path\tstream\tstart_s\tend_s\tcategory\n"
            "take.bvh\t\t0.5\t5.5\tarms\ntake.bvh\t\t5.5\t10.5\tlegs\n"
        )
        given = "segments.tsv"
    else:
        record_take(take, tmp_path / "take.mrec", MARKS)
        given = "take.mrec"
    assert main(["archive", "build", kind, given, "--out", "sections.json", "--jobs", "1"]) == 0
    built = load_archive("sections.json")
    key = kind.removeprefix("--").replace("-", "_")
    assert built.data["built_from"] == {
        "folder": False, "segments": [], "segments_from_marks": [], key: [given]
    }  # fmt: skip
    asked = WindowConfig(window_s=2.5)
    with pytest.raises(ArchiveError) as info:
        built.live_reference(asked)
    command = str(info.value).split("rebuild it: ")[1]
    assert command == (
        f"mocap-stream archive build {kind} {given} --out sections.json --force --window-s 2.5 "
        "(the segment files' paths as given to its build)"
    )
    # the command does what it says: the same segments, under the window asked for
    assert main([*command.split(" (")[0].split()[1:], "--jobs", "1"]) == 0
    capsys.readouterr()
    rebuilt = load_archive("sections.json")
    assert rebuilt.live == asked and rebuilt.data["built_from"] == built.data["built_from"]
    assert [(c.id, c.q_I, c.q_C) for c in rebuilt.clips] == [
        (c.id, c.q_I, c.q_C) for c in built.clips
    ]
    assert rebuilt.live_reference(asked)[0].size > 0


def test_the_rebuild_advice_of_a_folder_and_segments_and_of_an_archive_that_does_not_say(
    take: Path, tmp_path: Path
) -> None:
    table = tmp_path / "my segments.tsv"
    table.write_text("path\tstream\tstart_s\tend_s\tcategory\ntake.bvh\t\t0.5\t5.5\tarms\n")
    folder = cut_folder(tmp_path, take, {"legs": (5.5, 10.5), "chest": (10.5, 15.0)})
    build(tmp_path, "both", str(folder), "--segments", str(table))
    both = load_archive(tmp_path / "both.json")
    advice = both.rebuild_advice(WindowConfig(window_s=2.5))
    assert advice == (
        f"rebuild it: mocap-stream archive build DIR --segments '{table}' --out "
        f"{tmp_path / 'both.json'} --force --window-s 2.5 (DIR: the folder of the 'cut' clips, "
        "the segment files' paths as given to its build)"
    )
    # an archive of segments from before `built_from` was recorded: no folder is made up
    data = json.loads((tmp_path / "both.json").read_text())
    del data["built_from"]
    old = tmp_path / "old.json"
    old.write_text(json.dumps(data))
    assert load_archive(old).rebuild_advice(WindowConfig(window_s=2.5)) == (
        f"rebuild it: mocap-stream archive build DIR SEGMENTS --out {old} --force --window-s 2.5 "
        "(DIR: the folder of the 'cut' clips, SEGMENTS: the --segments FILE.tsv and "
        "--segments-from-marks REC.mrec it was built from, which this archive does not record)"
    )
    data["clips"] = [c for c in data["clips"] if "segment" in c]  # segments only
    old.write_text(json.dumps(data))
    advice = load_archive(old).rebuild_advice(WindowConfig(window_s=2.5))
    assert advice.startswith(
        f"rebuild it: mocap-stream archive build SEGMENTS --out {old} --force --window-s 2.5 "
        "(SEGMENTS: "
    )
    data["built_from"] = {"folder": "yes"}
    old.write_text(json.dumps(data))
    with pytest.raises(ArchiveError, match="field 'built_from' must be an object of 'folder'"):
        load_archive(old)
