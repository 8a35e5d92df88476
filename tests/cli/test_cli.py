"""The ``mocap-stream`` command through ``main(argv)``, and once as a real console script."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mocap_stream.archive.evaluate import window_separation
from mocap_stream.archive.format import default_archive_path, live_record, load_archive
from mocap_stream.cli.archive import _progress_bar
from mocap_stream.cli.main import main
from mocap_stream.method.clips import ClipFailure, bvh_features, try_clip
from mocap_stream.method.features import FeatureParams
from mocap_stream.method.windows import WindowConfig
from sklearn.neighbors import NearestNeighbors

from conftest import TIMEOUT_S
from synthetic import as_version_1, as_version_2, bvh_text, make_dataset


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
        assert {"path", "q_I", "q_C", "fs_hz", "n_frames", "trim_range", "height", "layout"} <= set(
            record
        )
        assert record["layout"] == "perfume" and record["n_frames"] == 240
        assert record["fs_hz"] == pytest.approx(60.0)
        assert 0 <= record["trim_range"][0] <= record["trim_range"][1] < 239
    assert records[1]["q_I"] > records[0]["q_I"]


@pytest.mark.parametrize(
    ("flags", "params"),
    [
        (["--k1", "0.5"], FeatureParams(k1=0.5)),
        (["--k2", "3"], FeatureParams(k2=3.0)),
        (["--sigma-s", "0.05"], FeatureParams(sigma_s=0.05)),
        (["--no-trim"], FeatureParams(trim=False)),
        (["--resample-hz", "30"], FeatureParams(resample_hz=30.0)),
    ],
)
def test_each_feature_option_reaches_the_method(
    flags: list[str], params: FeatureParams, clips: list[Path], capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["features", "--json", *flags, str(clips[0])]) == 0
    record = json.loads(capsys.readouterr().out)
    assert record.pop("substituted_roles") == ["finger_l", "finger_r"]  # not an archive field
    expected = bvh_features(clips[0], params).as_dict()
    assert record == expected
    assert record != bvh_features(clips[0], FeatureParams()).as_dict()


def test_the_old_fs_hz_option_still_resamples_and_is_warned_about_once(
    clips: list[Path], capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["features", "--json", "--resample-hz", "30", str(clips[0])]) == 0
    new = capsys.readouterr()
    assert main(["features", "--json", "--fs-hz", "40", "--fs-hz", "30", str(clips[0])]) == 0
    old = capsys.readouterr()
    assert old.out == new.out and new.err == ""
    assert old.err == (
        "mocap-stream: warning: --fs-hz is the old name of --resample-hz and goes in the next "
        "release; use --resample-hz\n"
    )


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
    from mocap_stream.method.skeleton import LAYOUTS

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
    (root / "slow" / "short.bvh").write_text(bvh_text(n_frames=100, freq_hz=0.7))  # 1.65 s
    assert main(["archive", "build", str(root), "--out", str(out), "--notice", str(notice),
                 "--jobs", "2", "--k1", "0", "--window-s", "2", "--hop-s", "0.2",
                 "--live-fs-hz", "50", "--height-s", "1.5"]) == 1  # fmt: skip
    captured = capsys.readouterr()
    assert "skipped:" in captured.err and "broken.bvh" in captured.err
    assert "7 clips, 1 failed" in captured.out
    # 200, 220, 240 frames at 60 Hz: grid j up to 165, 182, 199 at 50 Hz; 100-sample windows end
    # at j = 99 + 10 m: 7, 9 and 11 windows, twice
    assert "(window_s=2 hop_s=0.2 fs_hz=50 height_s=1.5): 54 points from 6 clips\n" in captured.out
    assert (
        "1 of 7 clips is shorter than one window: no cloud point for slow/short\n" in captured.out
    )
    archive = load_archive(out)
    assert archive.params.k1 == 0.0 and archive.data["attribution"] == "clips made by the tests"
    assert archive.live == WindowConfig(window_s=2, hop_s=0.2, grid_hz=50, k1=0, height_s=1.5)

    assert main(["archive", "eval", str(out), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["n_clips"] == 7 and report["n_categories"] == 2
    assert report["accuracy"] == 1.0
    assert set(report["per_category"]) == {"fast", "slow"}
    scores = window_separation([c.cloud_points for c in archive.clips], archive.labels)
    assert report["live"] == {"config": live_record(archive.live), **scores.as_dict()}
    assert report["live"]["n_clips_without_cloud"] == 1 and report["live"]["n_windows"] == 54
    assert report["db_index"]["raw"] > 0 and report["db_index"]["zscored"] > 0
    fast_q_i = [c.q_I for c in archive.clips if c.category == "fast"]
    assert report["per_category"]["fast"]["q_I_mean"] == pytest.approx(sum(fast_q_i) / 3)
    assert report["per_category"]["fast"]["q_I_sd"] == pytest.approx(float(np.std(fast_q_i)))
    slow_q_c = [c.q_C for c in archive.clips if c.category == "slow"]
    assert report["per_category"]["slow"]["q_C_mean"] == pytest.approx(float(np.mean(slow_q_c)))
    assert report["per_category"]["slow"]["q_C_sd"] == pytest.approx(float(np.std(slow_q_c)))

    probe = tmp_path / "probe.bvh"
    probe.write_text(bvh_text(freq_hz=2.4, seed=9))
    assert main(["archive", "classify", "--archive", str(out), str(probe), "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["category"] == "fast" and result["nearest_id"].startswith("fast/")
    assert result["distance"] >= 0


def test_eval_defaults_to_the_shipped_archive(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["archive", "eval"]) == 0
    out = capsys.readouterr().out
    assert f"{default_archive_path()}: 146 clips, 12 categories" in out
    assert "DB index (lower is better): raw " in out and "salsa" in out
    scores = window_separation(
        [c.cloud_points for c in load_archive(default_archive_path()).clips],
        load_archive(default_archive_path()).labels,
    )
    assert (
        "live clouds (window_s=3 hop_s=0.5 fs_hz=60 height_s=2): "
        f"{scores.n_windows} windows of {scores.n_clips} clips ({scores.n_clips_without_cloud} "
        "clips shorter than one window left out)\n"
        f"  median cloud points: DB raw {scores.db_index_raw:.3f}, z-scored "
        f"{scores.db_index_zscored:.3f}; 1-NN accuracy {scores.accuracy:.3f}\n"
        f"  windows, each clip's own left out: 1-NN accuracy {scores.window_accuracy:.3f}\n"
    ) in out


def test_eval_and_classify_read_a_version_1_archive(
    clips: list[Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "v1.json"
    path.write_text(json.dumps(as_version_1(json.loads(default_archive_path().read_text()))))
    assert main(["archive", "eval", str(path), "--json"]) == 0
    old = json.loads(capsys.readouterr().out)
    assert main(["archive", "eval", "--json"]) == 0
    new = json.loads(capsys.readouterr().out)
    assert old["live"] is None and new["live"]["n_windows"] > 0
    assert "configs" not in old and len(new["configs"]) == 4  # the shipped: four window lengths
    del old["live"], new["live"], new["configs"], old["archive"], new["archive"]
    assert old == new  # the whole-clip figures
    assert main(["archive", "eval", str(path)]) == 0
    assert "live clouds: none (a version-1 archive; rebuild to add them)" in capsys.readouterr().out
    assert main(["archive", "classify", "--archive", str(path), str(clips[0]), "--json"]) == 0
    old = json.loads(capsys.readouterr().out)
    assert (
        main(
            [
                "archive",
                "classify",
                "--archive",
                str(default_archive_path()),
                str(clips[0]),
                "--json",
            ]
        )
        == 0
    )
    assert old == json.loads(capsys.readouterr().out)


def test_bad_archive_is_a_clear_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["archive", "eval", str(tmp_path / "none.json")]) == 1
    assert "none.json: cannot read archive" in capsys.readouterr().err


def test_eval_of_one_category_names_the_archive(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    data = json.loads(default_archive_path().read_text())
    data["clips"] = [c for c in data["clips"] if c["category"] == "salsa"]
    path = tmp_path / "salsa_only.json"
    path.write_text(json.dumps(data))
    assert main(["archive", "eval", str(path)]) == 1
    message = f"{path}: field 'clips' holds one category ('salsa'); the DB index needs at least 2"
    assert message in capsys.readouterr().err


@pytest.mark.slow
def test_console_script_and_sys_info() -> None:
    result = subprocess.run(
        [sys.executable, "-m", "mocap_stream", "sys-info"],
        capture_output=True, text=True, timeout=TIMEOUT_S, check=True,
    )  # fmt: skip
    assert result.stdout.startswith("mocap-stream ") and "numpy " in result.stdout


def test_version_and_usage_errors(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        main(["--version"])
    assert info.value.code == 0 and capsys.readouterr().out.startswith("mocap-stream ")
    for jobs in ("0", "abc", "2.5"):
        with pytest.raises(SystemExit) as info:
            main(["archive", "build", "x", "--out", "y.json", "--jobs", jobs])
        message = f"argument --jobs: '{jobs}' must be a whole number from 1 to 256"
        assert info.value.code == 2 and message in capsys.readouterr().err


def test_build_checks_files_before_computing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    root = make_dataset(tmp_path / "data")
    out = tmp_path / "no" / "archive.json"
    assert main(["archive", "build", str(root), "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert f"--out {out}: not a file in an existing, writable folder" in err
    assert main(["archive", "build", str(root), "--out", str(tmp_path)]) == 1
    assert "not a file in an existing, writable folder" in capsys.readouterr().err
    assert main(["archive", "build", str(root), "--out", "a.json", "--notice", "none.txt"]) == 1
    message = "mocap-stream: error: --notice none.txt: cannot read: No such file or directory\n"
    assert capsys.readouterr().err == message


def test_classify_with_joint_map(
    clips: list[Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from mocap_stream.method.skeleton import LAYOUTS

    renamed = tmp_path / "renamed.bvh"
    renamed.write_text(clips[1].read_text().replace("LeftToe", "FootTip_L"))
    joint_map = {role: names[0] for role, names in LAYOUTS["perfume"].items()}
    joint_map["toe_l"] = "FootTip_L"
    map_path = tmp_path / "map.json"
    map_path.write_text(json.dumps(joint_map))
    assert main(["archive", "classify", "--joint-map", str(map_path), str(renamed)]) == 0
    assert capsys.readouterr().out.startswith(f"{renamed}: ")


@pytest.mark.slow
def test_a_closed_pipe_ends_quietly(tmp_path: Path) -> None:
    paths = []
    for i in range(30):
        path = tmp_path / f"c{i}.bvh"
        path.write_text(bvh_text(seed=i))
        paths.append(str(path))
    with subprocess.Popen(
        [sys.executable, "-m", "mocap_stream", "features", *paths],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    ) as process:  # fmt: skip
        assert process.stdout is not None and process.stderr is not None
        assert process.stdout.readline().startswith(paths[0])
        process.stdout.close()  # like `| head -1`
        err = process.stderr.read()
        assert process.wait(timeout=TIMEOUT_S) == 1
    assert err == ""  # no traceback, no "Exception ignored" at exit


def test_an_internal_error_in_one_file_spares_the_others(
    clips: list[Path], monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    # No real input is known to reach a bug any more, so one is planted for the first file.
    import mocap_stream.cli.options as cli_options

    def flaky(path: Path, *args: object, **kwargs: object) -> object:
        if path == clips[0]:
            raise RuntimeError("planted")
        return bvh_features(path, *args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(cli_options, "bvh_features", flaky)
    assert main(["features", str(clips[0]), str(clips[1])]) == 1
    out, err = capsys.readouterr()
    assert f"{clips[0]}: internal error: RuntimeError('planted')" in err
    assert out.startswith(f"{clips[1]}: q_I=")


def test_a_build_where_every_clip_fails_writes_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "data" / "only").mkdir(parents=True)
    (tmp_path / "data" / "only" / "broken.bvh").write_text("HIERARCHY\n")
    out = tmp_path / "a.json"
    assert main(["archive", "build", str(tmp_path / "data"), "--out", str(out)]) == 1
    assert "no clip could be computed; nothing written" in capsys.readouterr().err
    assert not out.exists()


def test_huge_frequency_weight_is_a_clear_error(
    clips: list[Path], capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["features", "--json", "--k1", "1000", str(clips[0])]) == 1
    captured = capsys.readouterr()
    assert "intensity sum overflows" in captured.err and captured.out == ""


@pytest.mark.slow
@pytest.mark.parametrize(
    "command", [["archive", "eval"], ["archive", "eval", "--json"], ["sys-info"]]
)
def test_output_into_a_closed_pipe_ends_quietly(command: list[str]) -> None:
    with subprocess.Popen(
        [sys.executable, "-m", "mocap_stream", *command],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env={**os.environ, "PYTHONUNBUFFERED": ""},  # buffered, as in a user's shell
    ) as process:  # fmt: skip
        assert process.stdout is not None and process.stderr is not None
        process.stdout.close()  # like `| true`
        err = process.stderr.read()
        process.wait(timeout=TIMEOUT_S)
    assert err == ""


def _expected_placement(archive_path: Path, record: dict[str, Any]) -> dict[str, Any]:
    """What classify should say of ``record``'s point, computed here with scikit-learn."""
    archive = load_archive(archive_path)
    point = np.array([[record["q_I"], record["q_C"]]], dtype=float)
    model = NearestNeighbors(n_neighbors=1).fit(archive.points)
    distance, index = model.kneighbors(point)
    own, _ = model.kneighbors()  # each archive clip's nearest other clip
    lengths = [c.n_samples for c in archive.clips]
    match = archive.clips[int(index[0, 0])]
    return {
        "category": match.category,
        "nearest_id": match.id,
        "distance": pytest.approx(distance[0, 0], rel=1e-12),
        "distance_percentile": pytest.approx(100 * np.mean(own[:, 0] <= distance[0, 0])),
        "far_from_categories": bool(distance[0, 0] > own.max()),
        "length_outside_archive": not min(lengths) <= record["n_samples"] <= max(lengths),
    }


def test_classify_defaults_to_the_shipped_archive(
    clips: list[Path], capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["archive", "classify", "--json", *map(str, clips)]) == 0
    records = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    params = load_archive(default_archive_path()).params
    for path, record in zip(clips, records, strict=True):
        computed = bvh_features(path, params).point
        assert record["path"] == str(path) and record["n_samples"] == computed.n_samples
        assert (record["q_I"], record["q_C"]) == (computed.q_I, computed.q_C)
        expected = _expected_placement(default_archive_path(), record)
        assert {k: record[k] for k in expected} == expected


def test_classify_flags_far_and_odd_length_clips(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    root = make_dataset(tmp_path / "data")
    archive = tmp_path / "archive.json"
    assert main(["archive", "build", str(root), "--out", str(archive), "--jobs", "1"]) == 1
    copy, far, long = tmp_path / "copy.bvh", tmp_path / "far.bvh", tmp_path / "long.bvh"
    copy.write_text((root / "slow" / "clip0.bvh").read_text())
    far.write_text(bvh_text(freq_hz=2.5, amplitude_deg=60.0, seed=5, n_frames=220))
    long.write_text(bvh_text(freq_hz=0.7, seed=5, n_frames=2000))
    probes = [str(p) for p in (copy, far, long)]
    capsys.readouterr()
    assert main(["archive", "classify", "--archive", str(archive), "--json", *probes]) == 0
    records = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    for record in records:
        expected = _expected_placement(archive, record)
        assert {k: record[k] for k in expected} == expected
    flags = [(r["far_from_categories"], r["length_outside_archive"]) for r in records]
    assert flags[:2] == [(False, False), (True, False)] and flags[2][1]
    assert records[0]["nearest_id"] == "slow/clip0" and records[0]["distance"] == 0.0

    assert main(["archive", "classify", "--archive", str(archive), *probes]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith(f"{copy}: slow (nearest slow/clip0 at 0.0000, percentile 0 of ")
    assert lines[1].startswith(f"{far}: fast (nearest fast/")
    assert lines[2].startswith("  warning: far from every category: farther than any archive ")
    assert lines[3].startswith(f"{long}: ")
    lengths = [c.n_samples for c in load_archive(archive).clips]
    assert lines[-1] == (
        f"  warning: {records[2]['n_samples']} speed samples, outside the archive's "
        f"{min(lengths)} to {max(lengths)}; q_C grows with record length"
    )
    assert len(lines) == 5 + flags[2][0]


def test_classify_needs_two_archive_clips(
    clips: list[Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    data = json.loads(default_archive_path().read_text())
    data["clips"] = data["clips"][:1]
    path = tmp_path / "one.json"
    path.write_text(json.dumps(data))
    assert main(["archive", "classify", "--archive", str(path), str(clips[0])]) == 1
    assert f"{path}: field 'clips' holds 1 clip; classify compares" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("command", "message"),
    [
        (["features", "--k1", "-1"], "argument --k1: k1=-1 must be a finite number >= 0"),
        (["features", "--k2", "nan"], "argument --k2: k2=nan must be a finite number >= 0"),
        (["features", "--k2", "1e999"], "argument --k2: k2=inf must be a finite number >= 0"),
        (["features", "--k1", "two"], "argument --k1: 'two' is not a number"),
        (
            ["features", "--sigma-s", "2"],
            "argument --sigma-s: sigma_s=2 must be a finite number of seconds from 0 to 1",
        ),
        (
            ["features", "--resample-hz", "0"],
            "argument --resample-hz: resample_hz=0 must be a rate in Hz above 0 and at most 10000",
        ),
        (
            ["features", "--resample-hz", "2e4"],
            "argument --resample-hz: resample_hz=20000.0 must be a rate in Hz above 0 and at "
            "most 10000",
        ),
        (
            ["archive", "build", "d", "--out", "a.json", "--k1", "-3"],
            "argument --k1: k1=-3 must be a finite number >= 0",
        ),
        (
            ["archive", "build", "d", "--out", "a.json", "--jobs", "0"],
            "argument --jobs: '0' must be a whole number from 1 to 256",
        ),
    ],
)
def test_a_bad_option_value_is_a_usage_error(
    command: list[str], message: str, clips: list[Path], capsys: pytest.CaptureFixture[str]
) -> None:
    subcommand = " ".join(command[: 2 if command[0] == "archive" else 1])
    with pytest.raises(SystemExit) as info:
        main([*command, str(clips[0])] if command[0] == "features" else command)
    err = capsys.readouterr().err
    assert info.value.code == 2
    assert err.startswith(f"usage: mocap-stream {subcommand} [-h] ")
    assert err.endswith(f"\nmocap-stream {subcommand}: error: {message}\n")
    assert "or None" not in err and "to inf" not in err


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (b"", "file is empty"),
        ("HIERARCHY\n".encode("utf-16"), "file is UTF-16; save it as UTF-8 or ASCII"),
        (bvh_text(n_frames=3).encode(), "3 frames; at least 4 are needed"),
        (
            bvh_text(n_frames=20).replace("Frame Time: ", "Time: ").encode(),
            "expected 'Frame Time: <seconds>' after 'Frames: 20', found 'Time:'",
        ),
    ],
)
def test_input_messages_in_the_users_words(
    content: bytes,
    message: str,
    clips: list[Path],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    path = tmp_path / "odd.bvh"
    path.write_bytes(content)
    assert main(["features", str(path), str(clips[0])]) == 1
    out, err = capsys.readouterr()
    assert err.startswith(f"mocap-stream: {path}") and err.endswith(f": {message}\n")
    assert err.count("\n") == 1 and out.startswith(f"{clips[0]}: q_I=")


def test_build_warns_of_unlisted_clips_and_of_no_notice(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    root = make_dataset(tmp_path / "data")
    (root / "MANIFEST.tsv").write_text(
        "path\tcategory\nslow/clip0.bvh\tgentle\nfast/clip1.bvh\tbrisk\n"
    )
    out = tmp_path / "a.json"
    assert main(["archive", "build", str(root), "--out", str(out), "--jobs", "1"]) == 0
    err = capsys.readouterr().err.splitlines()
    assert err[:2] == [
        "mocap-stream: warning: no --notice FILE: the archive will carry no attribution "
        "(licences, citations)",
        f"mocap-stream: warning: 5 BVH files not listed in {root / 'MANIFEST.tsv'}, so not "
        "built: fast/broken.bvh, fast/clip0.bvh, fast/clip2.bvh, slow/clip1.bvh, slow/clip2.bvh",
    ]
    assert [c.id for c in load_archive(out).clips] == ["fast/clip1", "slow/clip0"]

    notice = tmp_path / "notice.txt"
    notice.write_text("made by the tests")
    listed = "".join(f"{c}/clip{i}.bvh\t{c}\n" for c in ("fast", "slow") for i in range(3))
    (root / "MANIFEST.tsv").write_text(f"path\tcategory\n{listed}")
    (root / "fast" / "broken.bvh").unlink()
    build = ["archive", "build", str(root), "--out", str(out), "--notice", str(notice)]
    assert main([*build, "--force"]) == 0  # over the first archive
    assert "warning" not in capsys.readouterr().err


def test_progress_off_a_terminal_is_a_line_per_quarter(capsys: pytest.CaptureFixture[str]) -> None:
    for done in range(1, 9):
        _progress_bar(done, 8, f"c{done}.bvh")
    assert capsys.readouterr().err.splitlines() == [
        "2/8 clips (c2.bvh)", "4/8 clips (c4.bvh)", "6/8 clips (c6.bvh)", "8/8 clips (c8.bvh)",
    ]  # fmt: skip


def test_try_clip_reports_failures_and_lets_interrupts_pass() -> None:
    assert try_clip("a.bvh", lambda: 7) == 7
    failure = try_clip("a.bvh", lambda: bvh_features("none.bvh", FeatureParams()))
    assert failure == ClipFailure("a.bvh", "none.bvh: cannot read: No such file or directory")
    assert try_clip("a.bvh", lambda: 1 / 0) == ClipFailure(
        "a.bvh", "a.bvh: internal error: ZeroDivisionError('division by zero')"
    )

    def interrupted() -> None:
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        try_clip("a.bvh", interrupted)


def test_eval_says_why_clouds_of_one_category_have_no_scores(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    data = as_version_2(json.loads(default_archive_path().read_text()))
    for clip in data["clips"]:
        if clip["category"] != "salsa":
            clip["cloud"], clip["cloud_t_s"] = [], []
    path = tmp_path / "salsa_clouds.json"
    path.write_text(json.dumps(data))
    assert main(["archive", "eval", str(path), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["live"] is None
    assert main(["archive", "eval", str(path)]) == 0
    assert (
        "live clouds (window_s=3 hop_s=0.5 fs_hz=60 height_s=2): no scores: the cloud points come "
        "from 10 clips of 1 category; the scores need at least 2 categories\n"
    ) in capsys.readouterr().out
