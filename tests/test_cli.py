"""The ``mocap-stream`` command through ``main(argv)``, and once as a real console script."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from mocap_stream.archive import default_archive_path, load_archive
from mocap_stream.cli import main

from conftest import TIMEOUT_S
from synthetic import bvh_text
from test_archive import make_dataset


@pytest.fixture
def clips(tmp_path: Path) -> list[Path]:
    paths = []
    for i, freq in enumerate((0.8, 2.0)):
        path = tmp_path / f"swing{i}.bvh"
        path.write_text(bvh_text(freq_hz=freq, seed=i))
        paths.append(path)
    return paths


def test_features_json(clips: list[Path], capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["features", "--json", *map(str, clips)]) == 0
    records = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert [r["path"] for r in records] == [str(p) for p in clips]
    for record in records:
        assert {"path", "q_I", "q_C", "fs_hz", "n_frames", "trim", "height", "layout"} <= set(
            record
        )
        assert record["layout"] == "perfume" and record["n_frames"] == 240
        assert record["fs_hz"] == pytest.approx(60.0)
        assert 0 <= record["trim"][0] <= record["trim"][1] < 239
    assert records[1]["q_I"] > records[0]["q_I"]


def test_features_options_reach_the_method(
    clips: list[Path], capsys: pytest.CaptureFixture[str]
) -> None:
    main(["features", "--json", str(clips[0])])
    default = json.loads(capsys.readouterr().out)
    main(["features", "--json", "--k1", "0", "--k2", "0", "--no-trim", "--fs-hz", "30",
          "--sigma-s", "0.05", str(clips[0])])  # fmt: skip
    changed = json.loads(capsys.readouterr().out)
    assert changed["trim"] is None and changed["fs_hz"] == 30.0
    assert changed["q_I"] != default["q_I"] and changed["q_C"] != default["q_C"]


def test_a_failing_file_does_not_stop_the_others(
    clips: list[Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    broken = tmp_path / "broken.bvh"
    broken.write_text(bvh_text().replace("Frames: 240", "Frames: 241"))
    assert main(["features", str(broken), str(clips[0])]) == 1
    out, err = capsys.readouterr()
    assert f"{broken}:" in err and "'Frames: 241' but the motion block has 240 lines" in err
    assert out.startswith(f"{clips[0]}: q_I=")


def test_features_with_joint_map(
    clips: list[Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    text = clips[0].read_text().replace("LeftToe", "FootTip_L")
    renamed = tmp_path / "renamed.bvh"
    renamed.write_text(text)
    assert main(["features", str(renamed)]) == 1
    assert "cannot fill toe_l" in capsys.readouterr().err
    from mocap_stream.skeleton import LAYOUTS

    joint_map = {role: names[0] for role, names in LAYOUTS["perfume"].items()}
    joint_map["toe_l"] = "FootTip_L"
    map_path = tmp_path / "map.json"
    map_path.write_text(json.dumps(joint_map))
    assert main(["features", "--json", "--joint-map", str(map_path), str(renamed)]) == 0
    assert json.loads(capsys.readouterr().out)["layout"] == "joint-map"


def test_archive_build_eval_classify(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    root = make_dataset(tmp_path / "data")
    out = tmp_path / "archive.json"
    notice = tmp_path / "notice.txt"
    notice.write_text("clips made by the tests")
    assert main(["archive", "build", str(root), "--out", str(out), "--notice", str(notice),
                 "--jobs", "2", "--k1", "0"]) == 1  # fmt: skip
    captured = capsys.readouterr()
    assert "skipped:" in captured.err and "broken.bvh" in captured.err
    assert "6 clips, 1 failed" in captured.out
    archive = load_archive(out)
    assert archive.params.k1 == 0.0 and archive.data["attribution"] == "clips made by the tests"

    assert main(["archive", "eval", str(out), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["n_clips"] == 6 and report["n_categories"] == 2
    assert report["accuracy"] == 1.0
    assert set(report["per_category"]) == {"fast", "slow"}
    assert report["db_index"]["raw"] > 0 and report["db_index"]["zscored"] > 0

    probe = tmp_path / "probe.bvh"
    probe.write_text(bvh_text(freq_hz=2.4, seed=9))
    assert main(["archive", "classify", str(out), str(probe), "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["category"] == "fast" and result["nearest_id"].startswith("fast/")
    assert result["distance"] >= 0


def test_eval_defaults_to_the_shipped_archive(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["archive", "eval"]) == 0
    out = capsys.readouterr().out
    assert f"{default_archive_path()}: 146 clips, 12 categories" in out
    assert "DB index (lower is better): raw " in out and "salsa" in out


def test_bad_archive_is_a_clear_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["archive", "eval", str(tmp_path / "none.json")]) == 1
    assert "none.json: cannot read archive" in capsys.readouterr().err


def test_console_script_and_sys_info() -> None:
    result = subprocess.run(
        [sys.executable, "-m", "mocap_stream", "sys-info"],
        capture_output=True, text=True, timeout=TIMEOUT_S, check=True,
    )  # fmt: skip
    assert result.stdout.startswith("mocap-stream ") and "numpy " in result.stdout
