"""Role mapping on every shared layout, the other layouts users bring, and joint-map files."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest
from mocap_stream.bvh import read_bvh
from mocap_stream.errors import SkeletonError
from mocap_stream.skeleton import LAYOUTS, ROLES, load_joint_map, map_roles

from conftest import require_shared


def test_roles_are_pelvis_hips_and_sixteen_principal_joints() -> None:
    assert len(ROLES) == 19 and ROLES[:3] == ("pelvis", "hip_l", "hip_r")
    assert len(set(ROLES)) == 19


def test_every_shared_clip_maps_to_its_manifest_layout() -> None:
    shared_mocap = require_shared()
    with (shared_mocap / "MANIFEST.tsv").open(newline="", encoding="utf-8") as handle:
        rows = list(csv.DictReader(handle, delimiter="\t"))
    seen = set()
    for row in rows:
        bvh = read_bvh(shared_mocap / row["path"])
        roles = map_roles(bvh.joint_names)
        assert row["skeleton"].startswith(roles.layout), row["path"]
        assert [bvh.joint_names[i] for i in roles.indices] == list(roles.names)
        seen.add(roles.layout)
    assert seen == {"cmu-mb", "cmu-sl-daz", "iclone-cc3", "bandai-namco", "perfume"}


def test_shared_layout_names_match_method_table() -> None:
    shared_mocap = require_shared()
    bvh = read_bvh(shared_mocap / "salsa" / "cmu_60_01.bvh")
    roles = dict(zip(ROLES, map_roles(bvh.joint_names).names, strict=True))
    assert roles["pelvis"] == "hip" and roles["toe_l"] == "lFoot/End" and roles["neck"] == "neck"


def _names(layout: str) -> list[str]:
    return [candidates[0] for candidates in LAYOUTS[layout].values()]


def test_mixamo_with_namespace_prefix() -> None:
    names = ["mixamorig:" + n for n in _names("mixamo")] + [
        "mixamorig:Spine",
        "mixamorig:HeadTop_End",
    ]
    roles = map_roles(names)
    assert roles.layout == "mixamo"
    assert roles.names[ROLES.index("neck")] == "mixamorig:Neck"


def test_unity_humanbodybones_finger_falls_back_to_hand() -> None:
    names = [n for n in _names("unity") if "IndexProximal" not in n] + ["Spine", "Chest"]
    roles = map_roles(names)
    assert roles.layout == "unity"
    assert roles.names[ROLES.index("finger_l")] == "LeftHand"


def test_kinect_v2_and_openni_names() -> None:
    assert map_roles(_names("kinect-v2")).layout == "kinect-v2"
    openni = ["head", "neck", "torso", "l_shoulder", "r_shoulder", "l_elbow", "r_elbow", "l_hand",
              "r_hand", "l_hip", "r_hip", "l_knee", "r_knee", "l_foot", "r_foot"]  # fmt: skip
    roles = map_roles(openni)
    assert roles.layout == "openni"
    assert roles.names[ROLES.index("wrist_l")] == roles.names[ROLES.index("finger_l")] == "l_hand"


def test_unknown_layout_lists_missing_roles_and_the_joint_map_remedy() -> None:
    names = [n for n in _names("bandai-namco") if n not in ("Toes_L", "Toes_R", "Neck")]
    with pytest.raises(SkeletonError) as info:
        map_roles(names, source="odd.bvh")
    message = str(info.value)
    assert message.startswith("odd.bvh: unknown skeleton layout; closest is 'bandai-namco'")
    assert "cannot fill toe_l, toe_r, neck" in message
    assert "--joint-map" in message


def test_joint_map_file(tmp_path: Path) -> None:
    names = [f"j{i}" for i in range(19)]
    path = tmp_path / "map.json"
    path.write_text(json.dumps({role: f"j{i}" for i, role in enumerate(ROLES)}))
    roles = map_roles(names, joint_map=load_joint_map(path))
    assert roles.layout == "joint-map" and roles.indices.tolist() == list(range(19))


def test_joint_map_errors(tmp_path: Path) -> None:
    names = [f"j{i}" for i in range(19)]
    partial = {role: f"j{i}" for i, role in enumerate(ROLES) if role != "head"}
    with pytest.raises(SkeletonError, match=r"x\.bvh: joint map leaves roles unfilled: head$"):
        map_roles(names, joint_map=partial, source="x.bvh")
    with pytest.raises(SkeletonError, match=r"neck \('nope' not in the skeleton\)"):
        map_roles(names, joint_map={**partial, "head": "j18", "neck": "nope"})
    with pytest.raises(SkeletonError, match=r"unknown roles \['tail'\]"):
        map_roles(names, joint_map={**partial, "tail": "j1"})
    bad = tmp_path / "bad.json"
    bad.write_text('{"pelvis": "a",\n "head": }')
    with pytest.raises(SkeletonError, match=r"bad\.json:2: joint map is not valid JSON"):
        load_joint_map(bad)
    bad.write_text('["pelvis"]')
    with pytest.raises(SkeletonError, match="must be a JSON object of role -> joint name strings"):
        load_joint_map(bad)


def test_deep_joint_map_is_a_clear_error(tmp_path: Path) -> None:
    path = tmp_path / "deep.json"
    path.write_text("[" * 100000 + "]" * 100000)
    with pytest.raises(SkeletonError, match=r"deep\.json: joint map is not UTF-8 JSON of sane"):
        load_joint_map(path)
