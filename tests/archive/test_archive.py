"""Building, writing, loading and scoring archives; the shipped archive rebuilt from the clips."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mocap_stream.archive.build import build_archive, dataset_clips, unlisted_clips
from mocap_stream.archive.format import (
    CLIP_FIELDS,
    default_archive_path,
    live_record,
    load_archive,
    params_record,
    write_archive,
)
from mocap_stream.errors import ArchiveError
from mocap_stream.method.features import FeatureParams
from mocap_stream.method.windows import WindowConfig

from conftest import require_shared
from synthetic import as_version_1, as_version_2, bvh_text, make_dataset

REPO = Path(__file__).resolve().parents[2]


def test_build_from_sub_folders(tmp_path: Path) -> None:
    root = make_dataset(tmp_path / "data")
    seen: list[int] = []
    archive = build_archive(root, FeatureParams(), live=WindowConfig(), notice="made here", jobs=2,
                            progress=lambda done, total, source: seen.append(done))  # fmt: skip
    assert seen == list(range(1, 8))
    assert [c["id"] for c in archive["clips"]] == [
        "fast/clip0", "fast/clip1", "fast/clip2", "slow/clip0", "slow/clip1", "slow/clip2",
    ]  # fmt: skip
    assert archive["failed"][0]["source"] == "fast/broken.bvh"
    assert "broken.bvh:" in archive["failed"][0]["error"]
    assert (
        archive["params"] == params_record(FeatureParams())
        and archive["attribution"] == "made here"
    )
    assert all(set(c) == set(CLIP_FIELDS) for c in archive["clips"])
    fast = [c["q_I"] for c in archive["clips"] if c["category"] == "fast"]
    slow = [c["q_I"] for c in archive["clips"] if c["category"] == "slow"]
    assert min(fast) > max(slow)  # faster swings, more intensity


def test_write_load_round_trip(tmp_path: Path) -> None:
    root = make_dataset(tmp_path / "data")
    live = WindowConfig(window_s=2.5, hop_s=0.25, grid_hz=40, k1=0, k2=0, height_s=1)
    archive = build_archive(root, FeatureParams(k1=0, k2=0), live=live, jobs=1)
    path = tmp_path / "a.json"
    write_archive(archive, path)
    loaded = load_archive(path)
    assert loaded.data == archive and loaded.version == 2
    assert loaded.params == FeatureParams(k1=0, k2=0) and loaded.live == live
    assert loaded.points.shape == (6, 2)
    assert loaded.labels.tolist() == ["fast"] * 3 + ["slow"] * 3
    assert [clip.as_dict() for clip in loaded.clips] == archive["clips"]
    # fast/clip0: 200 frames at 60 Hz, no lead-in, so grid samples j = 0 .. 132 at 40 Hz; windows
    # of 100 samples every 10 end at j = 99, 109, 119, 129
    first = loaded.clips[0]
    assert first.id == "fast/clip0" and first.lead_in_frames == 0
    assert first.cloud_t_s == (99 / 40, 109 / 40, 119 / 40, 129 / 40)
    assert first.cloud_points.shape == (4, 2) and len(first.cloud or ()) == 4


def test_manifest_labels_and_licenses(tmp_path: Path) -> None:
    root = make_dataset(tmp_path / "data")
    (root / "MANIFEST.tsv").write_text("path\tcategory\tlicense\nslow/clip0.bvh\tgentle\tMIT\n")
    clips = dataset_clips(root)
    assert [(c.source, c.category, c.license) for c in clips] == [
        ("slow/clip0.bvh", "gentle", "MIT")
    ]
    (root / "MANIFEST.tsv").write_text("file\tcategory\n")
    with pytest.raises(ArchiveError, match=r"MANIFEST\.tsv:1: header lacks column\(s\) \['path'\]"):
        dataset_clips(root)


def test_dataset_errors(tmp_path: Path) -> None:
    with pytest.raises(ArchiveError, match="not a folder"):
        dataset_clips(tmp_path / "nothing")
    with pytest.raises(ArchiveError, match="no labelled BVH clips"):
        dataset_clips(tmp_path)


@pytest.mark.parametrize(("edit", "match"), [
    (lambda a: a.update(format="other"), "field 'format' must be 'mocap-stream-archive'"),
    (lambda a: a.update(version=99), "field 'version' is 99; this reader reads 1 and 2"),
    (lambda a: a.update(version=True), "field 'version' is True; this reader reads 1 and 2"),
    (lambda a: a["params"].update(k1=-2), "field 'params' is invalid: k1=-2"),
    (lambda a: a["clips"][0].pop("q_C"), r"clips\[0\] lacks field\(s\) \['q_C'\]"),
    (lambda a: a["clips"][1].update(q_I="high"), r"\[1\]\.q_I must be a finite number, got 'high'"),
    (lambda a: a["clips"][1].update(q_C=math.nan), r"\[1\]\.q_C must be a finite number, got nan"),
    (lambda a: a["clips"][1].update(q_C=True), r"\[1\]\.q_C must be a finite number, got True"),
    (lambda a: a["clips"][2].update(category=None), r"\[2\]\.category must be a string, got None"),
    (lambda a: a["clips"][0].update(trim_range="no"),
     r"clips\[0\]\.trim_range must be null or \[n1, n2\]"),
    (lambda a: a["clips"][0].update(trim_range=[3, -1]), r"\[0\]\.trim_range must be null or"),
    (lambda a: a["clips"][0].pop("cloud"), r"clips\[0\] lacks field\(s\) \['cloud'\]"),
    (lambda a: a["clips"][0].update(cloud=[[1.0, "x"]]),
     r"\[0\]\.cloud must be a list of \[q_I, q_C\] pairs of finite numbers, got \[\[1\.0, 'x'\]\]"),
    (lambda a: a["clips"][0].update(cloud=[[1.0, 2.0, 3.0]]), r"\[0\]\.cloud must be a list of"),
    (lambda a: a["clips"][0].update(cloud=[[1.0, 2.0]] * 98 + [[1.0, None]]),
     r"clips\[0\]\.cloud must be .*, got \[\[1\.0, 2\.0\], \[1\.0, 2\.0\], .{20,40}\.\.\.$"),
    (lambda a: a["clips"][0].update(cloud_t_s=[math.inf]),
     r"clips\[0\]\.cloud_t_s must be a list of finite numbers, got \[inf\]"),
    (lambda a: a["clips"][0]["cloud_t_s"].pop(),
     r"clips\[0\]\.cloud has \d+ points but cloud_t_s has \d+ times"),
    (lambda a: a["clips"].__setitem__(3, ["x"]), r"clips\[3\] must be an object"),
    (lambda a: a.pop("live"), "field 'live' must be an object"),
    (lambda a: a["live"].pop("hop_s"), r"field 'live' lacks \['hop_s'\]"),
    (lambda a: a["live"].update(window_s=0.01), "field 'live' is invalid: window_s=0.01 at fs_hz"),
    (lambda a: a["live"].update(fs_hz=0), "'live' is invalid: fs_hz=0 must be a finite number"),
    (lambda a: a["live"].update(fs_hz=2e4), "'live' is invalid: fs_hz=20000.0 must be a rate"),
    (lambda a: a["live"].update(every=2), "field 'live' is invalid: .*'every'"),
    (lambda a: a["params"].update(trim="no"), "field 'params' is invalid: trim='no'"),
    (lambda a: a.pop("attribution"), "field 'attribution' must be a string"),
    (lambda a: a.update(failed=None), "field 'failed' must be a list"),
    (lambda a: a["clips"][0].update(n_frames=True), r"\[0\]\.n_frames must be a whole number"),
    (lambda a: a.update(dataset=3), "field 'dataset' must be a string"),
    (lambda a: a.update(params={}), r"'params' lacks \['k1', 'k2', 'sigma_s', 'trim', 'fs_hz'\]"),
    (lambda a: a["params"].pop("fs_hz"), r"field 'params' lacks \['fs_hz'\]"),
    (lambda a: a["params"].update(fs_hz=0), "field 'params' is invalid: fs_hz=0 must be a rate"),
    (lambda a: a.update(params=[2, 1]), "field 'params' must be an object"),
    (lambda a: a["params"].update(window=3), "field 'params' is invalid: .*'window'"),
    (lambda a: a["clips"].append(dict(a["clips"][5])), r"clips\[146\]\.id '.+' repeats clips\[5\]"),
    (lambda a: a.update(failed=["x"]), r"failed\[0\] must be an object with string \('source', 'e"),
    (lambda a: a.update(failed=[{"source": "a.bvh"}]), r"failed\[0\] must be an object"),
])  # fmt: skip
def test_load_names_the_bad_field(tmp_path: Path, edit: Any, match: str) -> None:
    data = as_version_2(json.loads(default_archive_path().read_text()))
    edit(data)
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data))
    with pytest.raises(ArchiveError, match=match):
        load_archive(path)


def test_max_gap_s_is_not_recorded_and_any_matches_the_clouds() -> None:
    archive = load_archive(default_archive_path())
    assert archive.live is not None and archive.live.max_gap_s == WindowConfig().max_gap_s
    patient = dataclasses.replace(archive.live, max_gap_s=1.5)
    assert live_record(patient) == archive.data["live"][0]  # the file's, without max_gap_s
    points, _ = archive.live_reference(patient)
    assert points.tolist() == archive.live_reference(archive.live)[0].tolist()
    with pytest.raises(ArchiveError, match="none of them window_s=3 hop_s=0.5 fs_hz=30 "):
        # the grid rate does count
        archive.live_reference(dataclasses.replace(patient, grid_hz=30.0))


def test_load_reports_broken_json_line(tmp_path: Path) -> None:
    path = tmp_path / "bad.json"
    path.write_text('{\n "format": \n}')
    with pytest.raises(ArchiveError, match=r"bad\.json:3: archive is not valid JSON"):
        load_archive(path)


def test_shipped_archive_carries_attributions() -> None:
    data = load_archive(default_archive_path()).data
    assert "mocap.cs.cmu.edu" in data["attribution"] and "NSF EIA-0196217" in data["attribution"]
    assert "CC BY-NC 4.0" in data["attribution"] and "arXiv:2306.08861" in data["attribution"]
    assert "Perfume Dev Team" in data["attribution"]


def _same(a: Any, b: Any) -> bool:
    """Equal, floats to 1e-9 relative (another numpy build may round sums differently)."""
    if isinstance(a, float) and isinstance(b, float):
        return math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12)
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    return type(a) is type(b) and a == b


# The shipped archive's live configurations, as the README's command builds them (`--window-s
# 3,2,4,6 --height-s 2,1.5,2,2`): the default 3 s first, the live commands' without --window-s.
SHIPPED_CONFIGS = (
    WindowConfig(),
    WindowConfig(window_s=2.0, height_s=1.5),
    WindowConfig(window_s=4.0),
    WindowConfig(window_s=6.0),
)


def test_shipped_archive_has_four_windows_the_default_first() -> None:
    shipped = load_archive(default_archive_path())
    assert shipped.version == 3 and shipped.configs == SHIPPED_CONFIGS
    assert shipped.live == WindowConfig() and shipped.params == FeatureParams()
    assert all(c.height_s < c.window_s for c in shipped.configs)
    assert shipped.data["built_from"] == {"folder": True, "segments": [],
                                          "segments_from_marks": []}  # fmt: skip
    for window_s, height_s in ((3.0, 2.0), (2.0, 1.5), (4.0, 2.0), (6.0, 2.0)):
        config = shipped.config_for(window_s=window_s, max_gap_s=1.0)
        assert (config.window_s, config.height_s, config.max_gap_s) == (window_s, height_s, 1.0)
        assert config in shipped.configs
    assert shipped.config_for() == WindowConfig()  # nothing given: the first
    assert shipped.config_for(window_s=5.0) == WindowConfig(window_s=5.0)  # none: refused later
    # a window no longer than the live height gets a height the build accepts
    assert shipped.config_for(window_s=1.5) == WindowConfig(window_s=1.5, height_s=1.125)


@pytest.mark.slow
def test_shipped_archive_rebuilds_from_the_shared_clips() -> None:
    shared_mocap = require_shared()
    shipped = load_archive(default_archive_path())
    # The build names the dataset after its folder; a copy of shared/ may sit anywhere.
    assert shipped.params == FeatureParams() and shipped.configs == SHIPPED_CONFIGS
    rebuilt = build_archive(
        shared_mocap,
        shipped.params,
        live=SHIPPED_CONFIGS,
        notice=(REPO / "docs" / "reference-notice.txt").read_text(encoding="utf-8"),
    )
    rebuilt["dataset"] = shipped.data["dataset"]
    assert len(rebuilt["clips"]) == 146 and rebuilt["failed"] == []
    n_points = [sum(len(c["clouds"][k]["cloud"]) for c in rebuilt["clips"]) for k in range(4)]
    assert n_points == [1078, 1341, 871, 575]  # every configuration's clouds are compared
    assert _same(rebuilt, shipped.data)


def test_same_helper_detects_differences() -> None:
    assert not _same({"a": 1.0}, {"a": 1.0 + 1e-6})
    assert not _same([1, 2], [1, 2, 3])
    assert not _same({"a": "x"}, {"a": "y"})
    assert _same({"a": [1.0, "s"]}, {"a": [1.0 + 1e-12, "s"]})


def test_loose_files_beside_category_folders_are_reported(tmp_path: Path) -> None:
    root = make_dataset(tmp_path / "data")
    (root / "stray.bvh").write_text(bvh_text())
    archive = build_archive(root, FeatureParams(), live=WindowConfig(), jobs=1)
    assert [f["source"] for f in archive["failed"]] == ["fast/broken.bvh", "stray.bvh"]
    assert "stray.bvh: not in a category folder" in archive["failed"][1]["error"]


def test_an_archive_without_clips_is_refused(tmp_path: Path) -> None:
    data = json.loads(default_archive_path().read_text())
    data["clips"] = []
    path = tmp_path / "empty.json"
    path.write_text(json.dumps(data))
    with pytest.raises(ArchiveError, match="field 'clips' must be a non-empty list"):
        load_archive(path)


def test_an_internal_error_in_one_clip_is_recorded(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # A planted bug (no real input is known to reach one): the clip lands in `failed`.
    import mocap_stream.archive.build as archive_module
    from mocap_stream.archive.build import DatasetClip, _record_or_error

    def broken(*args: object) -> dict[str, object]:
        raise ZeroDivisionError("planted")

    monkeypatch.setattr(archive_module, "clip_record", broken)
    clip = DatasetClip("a/b.bvh", "a", None)
    record = _record_or_error(tmp_path, clip, FeatureParams(), WindowConfig())
    assert record == {
        "source": "a/b.bvh",
        "error": f"{tmp_path / 'a/b.bvh'}: internal error: ZeroDivisionError('planted')",
    }


def test_manifest_duplicates_and_byte_order_mark(tmp_path: Path) -> None:
    root = make_dataset(tmp_path / "data")
    manifest = root / "MANIFEST.tsv"
    manifest.write_text("\ufeffpath\tcategory\nslow/clip0.bvh\ta\nslow/clip1.bvh\ta\n")
    assert [c.category for c in dataset_clips(root)] == ["a", "a"]
    manifest.write_text("path\tcategory\nslow/clip0.bvh\ta\nslow/clip0.bvh\tb\n")
    with pytest.raises(ArchiveError, match=r"MANIFEST\.tsv:3: slow/clip0\.bvh is listed again"):
        dataset_clips(root)
    manifest.write_bytes(b"path\tcategory\n\xff\ta\n")
    with pytest.raises(ArchiveError, match=r"MANIFEST\.tsv: not UTF-8 text"):
        dataset_clips(root)


@pytest.mark.parametrize(("content", "match"), [
    (b"[" * 100000 + b"]" * 100000, "archive is not UTF-8 JSON of sane depth"),
    (b'{"format": "\xff"}', "archive is not UTF-8 JSON of sane depth"),
])  # fmt: skip
def test_load_refuses_undecodable_files(tmp_path: Path, content: bytes, match: str) -> None:
    path = tmp_path / "odd.json"
    path.write_bytes(content)
    with pytest.raises(ArchiveError, match=match):
        load_archive(path)


def test_unlisted_clips_are_those_the_manifest_leaves_out(tmp_path: Path) -> None:
    root = make_dataset(tmp_path / "data")
    assert unlisted_clips(root) == []  # no manifest: every category folder is built
    (root / "stray.bvh").write_text("")
    (root / "MANIFEST.tsv").write_text(
        "path\tcategory\n./slow/clip0.bvh\ta\nfast/../fast/clip1.bvh\tb\nslow/clip2.bvh\ta\n"
    )
    assert unlisted_clips(root) == [
        "fast/broken.bvh", "fast/clip0.bvh", "fast/clip2.bvh", "slow/clip1.bvh", "stray.bvh",
    ]  # fmt: skip


def test_clip_fields_are_the_record_and_its_checks() -> None:
    from mocap_stream.archive.format import _CLIP_CHECKS, ArchiveClip

    assert tuple(_CLIP_CHECKS) == CLIP_FIELDS
    # and version 3's clouds, one per configuration, checked cloud by cloud as cloud_t_s, cloud
    assert (*CLIP_FIELDS, "clouds") == tuple(ArchiveClip.__dataclass_fields__)


def test_clouds_equal_the_window_rule_after_a_lead_in(tmp_path: Path) -> None:
    from mocap_stream.archive.build import DatasetClip, clip_record
    from mocap_stream.method.bvh import read_bvh
    from mocap_stream.method.kinematics import forward_kinematics
    from mocap_stream.method.skeleton import PELVIS, map_roles
    from mocap_stream.method.windows import file_window_points

    lines = bvh_text(n_frames=300, freq_hz=1.2, seed=4).splitlines()
    start = lines.index("MOTION") + 3
    values = lines[start].split()
    lines[start] = " ".join(values[:3] + ["0.0"] * (len(values) - 3))  # a rest pose first
    (tmp_path / "a").mkdir()
    (tmp_path / "a" / "clip.bvh").write_text("\n".join(lines) + "\n")
    config = WindowConfig(window_s=2.0, hop_s=0.3, grid_hz=50.0, height_s=1.5)
    record = clip_record(tmp_path, DatasetClip("a/clip.bvh", "a", None), FeatureParams(), config)

    bvh = read_bvh(tmp_path / "a" / "clip.bvh")
    roles = map_roles(bvh.joint_names)
    positions, rotations = forward_kinematics(bvh, rotations_of=[roles.indices[PELVIS]])
    expected, lead_in = file_window_points(
        positions[:, roles.indices], bvh.frame_time_s, config, pelvis_rotation=rotations[:, 0]
    )
    assert lead_in == record.lead_in_frames == 1
    # 299 frames kept, 4.97 s: grid j = 0 .. 248 at 50 Hz; 100-sample windows end at 99 + 15 m
    assert record.cloud_t_s == tuple(expected.t_s.tolist()) and len(expected.t_s) == 10
    assert record.cloud_t_s[0] == 1 / 60 + 99 / 50  # the grid starts at the first kept frame
    np.testing.assert_array_equal(record.cloud_points, expected.q)


def test_a_clip_shorter_than_one_window_has_an_empty_cloud(tmp_path: Path) -> None:
    root = make_dataset(tmp_path / "data")
    (root / "slow" / "short.bvh").write_text(bvh_text(n_frames=170, freq_hz=0.7))  # 2.8 s
    config = WindowConfig()  # 3 s windows of 180 samples at 60 Hz
    archive = build_archive(root, FeatureParams(), live=config, jobs=1)
    path = tmp_path / "a.json"
    write_archive(archive, path)
    short = next(c for c in load_archive(path).clips if c.id == "slow/short")
    assert short.cloud == () and short.cloud_t_s == () and short.cloud_points.shape == (0, 2)
    assert '"cloud": []' in path.read_text()
    points, labels = load_archive(path).live_reference(config)
    sizes = [len(c["cloud"]) for c in archive["clips"]]
    assert points.shape == (sum(sizes), 2) and sizes.count(0) == 1
    assert labels.tolist() == [c["category"] for c in archive["clips"] for _ in c["cloud"]]
    np.testing.assert_array_equal(points, [p for c in archive["clips"] for p in c["cloud"]])


def test_live_reference_refuses_other_configurations_with_a_rebuild_command(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from mocap_stream.cli.main import main

    root = make_dataset(tmp_path / "data")
    path = tmp_path / "a.json"
    built = WindowConfig(window_s=2.0, grid_hz=30.0)
    write_archive(build_archive(root, FeatureParams(resample_hz=30), live=built, jobs=1), path)
    engine = WindowConfig(window_s=2.5, hop_s=0.25, k1=1.0)
    with pytest.raises(ArchiveError) as info:
        load_archive(path).live_reference(engine)
    message = str(info.value)
    assert message.startswith(
        f"{path}: its live reference clouds were made with window_s=2.0, hop_s=0.5, fs_hz=30.0, "
        "k1=2.0, but the live configuration is window_s=2.5, hop_s=0.25, fs_hz=60.0, k1=1.0; "
    )
    command = message.split("rebuild it: ")[1]
    assert command == (
        f"mocap-stream archive build DIR --out {path} --force --k1 1.0 --window-s 2.5 "
        "--hop-s 0.25 --resample-hz 30.0 (DIR: the folder of the 'data' clips)"
    )
    # the command does what it says
    argv = command.split(" (DIR")[0].replace("DIR", str(root)).split()[1:]
    assert main(argv) == 1  # the damaged clip fails again
    capsys.readouterr()
    rebuilt = load_archive(path)
    points, labels = rebuilt.live_reference(engine)
    assert (
        rebuilt.params == FeatureParams(k1=1.0, resample_hz=30)
        and points.shape[0] == labels.size > 0
    )
    assert load_archive(path).live_reference(engine)[0].tolist() == points.tolist()


def test_a_version_1_archive_reads_for_the_offline_commands_only(tmp_path: Path) -> None:
    shipped = load_archive(default_archive_path())
    path = tmp_path / "v1.json"
    path.write_text(json.dumps(as_version_1(shipped.data)))
    old = load_archive(path)
    assert old.version == 1 and old.live is None and old.params == shipped.params
    np.testing.assert_array_equal(old.points, shipped.points)
    assert [c.trim_range for c in old.clips] == [c.trim_range for c in shipped.clips]
    assert all(c.cloud is None and c.cloud_t_s is None for c in old.clips)
    with pytest.raises(ArchiveError) as info:
        old.live_reference(WindowConfig())
    assert str(info.value) == (
        f"{path}: a version-1 archive has no live reference clouds; rebuild it: mocap-stream "
        f"archive build DIR --out {path} --force --notice NOTICE.txt (DIR: the folder of the "
        "'mocap' clips, NOTICE.txt: their attribution)"
    )


@pytest.mark.parametrize(("edit", "match"), [
    (lambda c: c.update(trim="no"), r"clips\[0\]\.trim must be null or \[n1, n2\], got 'no'"),
    (lambda c: c.pop("trim"), r"clips\[0\] lacks field\(s\) \['trim'\]"),
    (lambda c: c.update(q_I=None), r"clips\[0\]\.q_I must be a finite number, got None"),
])  # fmt: skip
def test_load_names_the_bad_field_of_a_version_1_archive(
    tmp_path: Path, edit: Any, match: str
) -> None:
    data = as_version_1(json.loads(default_archive_path().read_text()))
    edit(data["clips"][0])
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(data))
    with pytest.raises(ArchiveError, match=match):
        load_archive(path)


def test_an_archive_without_any_cloud_point_is_no_live_reference(tmp_path: Path) -> None:
    data = as_version_2(json.loads(default_archive_path().read_text()))
    for clip in data["clips"]:
        clip["cloud"], clip["cloud_t_s"] = [], []
    path = tmp_path / "none.json"
    path.write_text(json.dumps(data))
    with pytest.raises(ArchiveError, match=r"no clip is as long as one 3\.0 s window"):
        load_archive(path).live_reference(WindowConfig())
