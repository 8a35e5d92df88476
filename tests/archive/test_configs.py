"""Several live configurations in one archive (version 3): `archive build --window-s 2,3,4,6`
stores a cloud per window length, each equal to a build with that length alone; the file round-
trips; the live commands take the one --window-s names and refuse others, naming those it has;
a category that loses its cloud under a configuration is named at build, in eval and at the
start of a live command; each window can have a height of its own, which the live side finds."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from mocap_stream.archive.format import load_archive, write_archive
from mocap_stream.cli.main import main
from mocap_stream.errors import ArchiveError

from recording_helpers import points, run
from synthetic import bvh_text, make_separable_dataset

LENGTHS = (3.0, 2.5, 4.0, 4.5)  # the clips are 5 to 5.5 s long; heights over 2 s


@pytest.fixture(scope="module")
def built(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, dict[float, Path]]:
    """The dataset (with a category of 3 s clips only), its version-3 archive of LENGTHS, and a
    version-2 archive of each length alone."""
    tmp = tmp_path_factory.mktemp("configs")
    root = make_separable_dataset(tmp / "clips", n_clips=2)
    (root / "turn").mkdir()
    for i in range(2):  # 3 s: cloud points under 2.5 and 3 s windows only
        (root / "turn" / f"turn{i}.bvh").write_text(bvh_text(n_frames=180, seed=5 + i))
    several = tmp / "several.json"
    lengths = ",".join(f"{w:g}" for w in LENGTHS)
    made = run("archive", "build", str(root), "--out", str(several), "--window-s", lengths,
               "--jobs", "2")  # fmt: skip
    assert made.returncode == 0, made.stderr
    for w in (4, 4.5):
        assert (
            f"category 'turn' has no cloud point (every clip of it is shorter than one {w:g} s "
            "window): live points are never placed in it" in made.stdout
        )
    for w in (2.5, 3):
        assert (
            f"category 'turn' has no cloud point (every clip of it is shorter than one {w:g} s"
            not in (made.stdout)
        )
    alone = {}
    for w in LENGTHS:
        alone[w] = tmp / f"alone-{w:g}.json"
        assert main(["archive", "build", str(root), "--out", str(alone[w]), "--window-s",
                     f"{w:g}", "--jobs", "2"]) == 0  # fmt: skip
    return root, several, alone


def test_each_configurations_clouds_equal_a_build_of_it_alone(
    built: tuple[Path, Path, dict[float, Path]],
) -> None:
    _, several, alone = built
    archive = load_archive(several)
    assert archive.version == 3 and archive.data["version"] == 3
    assert [c.window_s for c in archive.configs] == list(LENGTHS)
    assert archive.live == archive.configs[0]
    for config in archive.configs:
        single = load_archive(alone[config.window_s])
        assert single.version == 2 and single.live == config
        chosen = archive.select(config)
        assert [(c.id, c.q_I, c.q_C, c.cloud_t_s, c.cloud) for c in chosen.clips] == [
            (c.id, c.q_I, c.q_C, c.cloud_t_s, c.cloud) for c in single.clips
        ]
        for got, want in zip(archive.live_reference(config), single.live_reference(config),
                             strict=True):  # fmt: skip
            assert got.tolist() == want.tolist()


def test_a_version_3_archive_round_trips_and_is_checked(
    built: tuple[Path, Path, dict[float, Path]], tmp_path: Path
) -> None:
    _, several, _ = built
    data = json.loads(several.read_text())
    again = tmp_path / "again.json"
    archive = load_archive(several)
    write_archive({**data, "clips": [c.as_dict() for c in archive.clips]}, again)
    assert again.read_text() == several.read_text()
    broken = {**data, "clips": [{**data["clips"][0], "clouds": data["clips"][0]["clouds"][:3]}]}
    write_archive(broken, again)
    with pytest.raises(ArchiveError, match=r"clips\[0\].clouds must be a list of 4 clouds"):
        load_archive(again)
    write_archive({**data, "live": [data["live"][0], data["live"][0]]}, again)
    with pytest.raises(ArchiveError, match="field 'live' repeats a configuration"):
        load_archive(again)


def test_live_commands_take_the_configuration_window_s_names(
    built: tuple[Path, Path, dict[float, Path]], tmp_path: Path
) -> None:
    root, several, alone = built
    clip = root / "legs" / "legs1.bvh"
    for w in (4.0, 3.0):
        option = [] if w == LENGTHS[0] else ["--window-s", f"{w:g}"]  # the first by default
        chosen = run("watch", "--json", "--archive", str(several), *option,
                     "--source", f"bvh:{clip}?speed=max")  # fmt: skip
        single = run("watch", "--json", "--archive", str(alone[w]),
                     "--source", f"bvh:{clip}?speed=max")  # fmt: skip
        assert chosen.returncode == single.returncode == 0, chosen.stderr
        assert points(chosen.stdout) == points(single.stdout) and points(chosen.stdout)
        assert {p["window_s"] for p in points(chosen.stdout)} == {w}
        warning = f"category 'turn' has no cloud point (every clip of it is shorter than one {w:g}"
        assert chosen.stderr.count(warning) == (1 if w == 4.0 else 0)
    refused = run("watch", "--archive", str(several), "--window-s", "5", "--source", f"bvh:{clip}")
    assert refused.returncode == 1
    assert "it has live reference clouds under 4 configurations (window_s=3 hop_s=0.5" in (
        refused.stderr
    )
    assert (
        "none of them window_s=5 hop_s=0.5 fs_hz=60 height_s=2; give --window-s" in refused.stderr
    )
    # the rebuild keeps every window the archive has, the one asked for after them
    command = refused.stderr.split("rebuild it: ")[1].split(" (DIR")[0]
    assert command == (
        f"mocap-stream archive build DIR --out {several} --force --window-s 3.0,2.5,4.0,4.5,5.0"
    )
    rebuilt = tmp_path / "rebuilt.json"
    argv = command.replace("DIR", str(root)).replace(str(several), str(rebuilt)).split()[1:]
    assert main([*argv, "--jobs", "2"]) == 0
    assert [c.window_s for c in load_archive(rebuilt).configs] == [*LENGTHS, 5.0]


def test_eval_scores_every_configuration_and_names_the_categories_without_cloud(
    built: tuple[Path, Path, dict[float, Path]], capsys: pytest.CaptureFixture[str]
) -> None:
    _, several, _ = built
    assert main(["archive", "eval", str(several)]) == 0
    out = capsys.readouterr().out
    for w in LENGTHS:
        assert f"live clouds (window_s={w:g} hop_s=0.5 fs_hz=60 height_s=2): " in out
    assert out.count("category 'turn' has no cloud point") == 2
    assert main(["archive", "eval", str(several), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["categories_without_cloud"] == []  # under the first, 3 s
    assert [c["config"]["window_s"] for c in report["configs"]] == list(LENGTHS)
    assert report["live"] == report["configs"][0]
    assert report["configs"][1]["config"]["window_s"] == 2.5


@pytest.mark.slow
def test_each_window_takes_its_own_height_and_the_live_side_finds_it(tmp_path: Path) -> None:
    root = make_separable_dataset(tmp_path / "clips", n_clips=2)
    several, alone = tmp_path / "several.json", tmp_path / "alone.json"
    made = run("archive", "build", str(root), "--out", str(several), "--window-s", "3,2",
               "--height-s", "2,1.5", "--jobs", "2")  # fmt: skip
    assert made.returncode == 0, made.stderr
    assert "live reference clouds (window_s=2 hop_s=0.5 fs_hz=60 height_s=1.5): " in made.stdout
    archive = load_archive(several)
    assert [(c.window_s, c.height_s) for c in archive.configs] == [(3.0, 2.0), (2.0, 1.5)]
    assert main(["archive", "build", str(root), "--out", str(alone), "--window-s", "2",
                 "--height-s", "1.5", "--jobs", "2"]) == 0  # fmt: skip
    clip = root / "legs" / "legs1.bvh"
    chosen = run("watch", "--json", "--archive", str(several), "--window-s", "2",
                 "--source", f"bvh:{clip}?speed=max")  # fmt: skip
    single = run("watch", "--json", "--archive", str(alone), "--source", f"bvh:{clip}?speed=max")
    assert chosen.returncode == single.returncode == 0, chosen.stderr
    assert points(chosen.stdout) == points(single.stdout) and points(chosen.stdout)
    # one height for every window, or one per window: any other count is refused
    wrong = run("archive", "build", str(root), "--out", str(tmp_path / "x.json"), "--window-s",
                "3,4", "--height-s", "1,1.5,2")  # fmt: skip
    assert wrong.returncode == 2
    assert "--height-s gives 3 heights for 2 --window-s lengths: give one for them all" in (
        wrong.stderr
    )
    low = run("archive", "build", str(root), "--out", str(tmp_path / "x.json"), "--window-s",
              "3,2", "--height-s", "2")  # fmt: skip
    assert low.returncode == 2 and "--height-s 2 must be below --window-s 2" in low.stderr
    assert not (tmp_path / "x.json").exists()
