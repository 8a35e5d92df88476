"""Small self-made BVH texts with known motion, and a labelled folder of them, for tests (no
third-party data). Test modules share helpers through this module and conftest only."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

# Two joints and an End Site, two frames: the smallest complete file.
TWO_JOINTS = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation
  JOINT mixamorig:Spine
  {
    OFFSET 1.5e1 0 0
    CHANNELS 3 Zrotation Yrotation Xrotation
    End Site
    {
      OFFSET 0 2 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.0333333
1 2 3 90 0 0 0 0 90
1 2 3 0 0 0 0 0 0
"""


# (name, parent, offset) of a Perfume-like skeleton: every role of the method, rotations only.
_LIMBS = {
    "Left": ((12.0, 0.0, 0.0), (-8.0, 0.0, 0.0)),
    "Right": ((-12.0, 0.0, 0.0), (8.0, 0.0, 0.0)),
}


def skeleton() -> list[tuple[str, str | None, tuple[float, float, float]]]:
    """Joints as (name, parent name, OFFSET in cm); End Sites are named ``<parent>/End``."""
    joints: list[tuple[str, str | None, tuple[float, float, float]]] = [
        ("Hips", None, (0.0, 0.0, 0.0)),
        ("Chest", "Hips", (0.0, 30.0, 0.0)),
        ("Neck", "Chest", (0.0, 25.0, 0.0)),
        ("Head", "Neck", (0.0, 10.0, 0.0)),
        ("Head/End", "Head", (0.0, 15.0, 0.0)),
    ]
    for side, (shoulder, hip) in _LIMBS.items():
        joints += [
            (f"{side}Shoulder", "Chest", (shoulder[0], 22.0, 0.0)),
            (f"{side}Elbow", f"{side}Shoulder", (np.sign(shoulder[0]) * 28.0, 0.0, 0.0)),
            (f"{side}Wrist", f"{side}Elbow", (np.sign(shoulder[0]) * 25.0, 0.0, 0.0)),
            (f"{side}Wrist/End", f"{side}Wrist", (np.sign(shoulder[0]) * 8.0, 0.0, 0.0)),
            (f"{side}Hip", "Hips", (hip[0], -5.0, 0.0)),
            (f"{side}Knee", f"{side}Hip", (0.0, -42.0, 0.0)),
            (f"{side}Ankle", f"{side}Knee", (0.0, -40.0, 0.0)),
            (f"{side}Toe", f"{side}Ankle", (0.0, -6.0, 12.0)),
            (f"{side}Toe/End", f"{side}Toe", (0.0, 0.0, 5.0)),
        ]
    return joints


def bvh_text(
    *,
    n_frames: int = 240,
    frame_time_s: float = 1 / 60,
    freq_hz: float = 1.5,
    amplitude_deg: float = 20.0,
    seed: int = 0,
    moving: frozenset[str] | None = None,
) -> str:
    """A BVH of the skeleton above swinging every joint at ``freq_hz`` with random phases; with
    ``moving``, only the joints so named (the others keep their rest pose).

    The root also translates forward at 50 cm/s and yaws slowly, so world and pelvis frames differ.
    """
    joints = skeleton()
    rng = np.random.default_rng(seed)
    children: dict[str | None, list[int]] = {}
    for i, (_, parent, _) in enumerate(joints):
        children.setdefault(parent, []).append(i)
    lines = ["HIERARCHY"]
    channel_joints: list[int] = []

    def emit(i: int, depth: int) -> None:
        name, parent, offset = joints[i]
        pad = "  " * depth
        if name.endswith("/End"):
            lines.extend(
                [
                    f"{pad}End Site",
                    f"{pad}{{",
                    f"{pad}  OFFSET {offset[0]} {offset[1]} {offset[2]}",
                    f"{pad}}}",
                ]
            )
            return
        lines.append(f"{pad}{'ROOT' if parent is None else 'JOINT'} {name}")
        lines.append(f"{pad}{{")
        lines.append(f"{pad}  OFFSET {offset[0]:.6f} {offset[1]:.6f} {offset[2]:.6f}")
        channels = "Xposition Yposition Zposition " if parent is None else ""
        count = 6 if parent is None else 3
        lines.append(f"{pad}  CHANNELS {count} {channels}Zrotation Xrotation Yrotation")
        channel_joints.append(i)
        for child in children.get(name, []):
            emit(child, depth + 1)
        lines.append(f"{pad}}}")

    emit(0, 0)
    t = np.arange(n_frames) * frame_time_s
    columns = [50.0 * t, 95.0 + 2.0 * np.sin(2 * np.pi * 2 * freq_hz * t), np.zeros_like(t)]
    for i in channel_joints:
        phases = rng.uniform(0, 2 * np.pi, 3)
        scale = 0.2 if i == 0 else 1.0
        if moving is not None and i != 0 and joints[i][0] not in moving:
            scale = 0.0
        for axis in range(3):
            columns.append(scale * amplitude_deg * np.sin(2 * np.pi * freq_hz * t + phases[axis]))
    columns[3] = columns[3] + 10.0 * t  # slow yaw of the root
    motion = np.stack(columns, axis=1)
    lines += ["MOTION", f"Frames: {n_frames}", f"Frame Time: {frame_time_s!r}"]
    lines += [" ".join(f"{value:.6f}" for value in row) for row in motion]
    return "\n".join(lines) + "\n"


def make_dataset(root: Path) -> Path:
    """Two categories of synthetic clips (slow and fast swings) and one damaged file."""
    for category, freq in (("slow", 0.7), ("fast", 2.5)):
        (root / category).mkdir(parents=True)
        for seed in range(3):
            text = bvh_text(freq_hz=freq, seed=seed, n_frames=200 + 20 * seed)
            (root / category / f"clip{seed}.bvh").write_text(text)
    (root / "fast" / "broken.bvh").write_text(bvh_text()[:3000])
    return root


Joint = tuple[str, str | None, tuple[float, float, float]]


def hierarchy_text(
    joints: list[Joint],
    *,
    positions: dict[str, tuple[float, float, float]] | None = None,
    n_frames: int = 4,
    frame_time_s: float = 1 / 30,
) -> str:
    """A still BVH of ``joints``: (name, parent name or None, OFFSET), parents first; a joint
    named ``<parent>/End`` is that parent's End Site.

    Every joint turns by ``Zrotation Xrotation Yrotation`` (all zero). Roots, and the joints in
    ``positions``, also carry ``Xposition Yposition Zposition`` first, holding ``positions[name]``
    in every frame (a root without an entry stands at (0, 95, 0)).
    """
    positions = positions or {}
    children: dict[str | None, list[Joint]] = {}
    for joint in joints:
        children.setdefault(joint[1], []).append(joint)
    lines = ["HIERARCHY"]
    row: list[float] = []

    def emit(joint: Joint, depth: int) -> None:
        name, parent, offset = joint
        pad, where = "  " * depth, " ".join(f"{value:g}" for value in offset)
        if name == f"{parent}/End":
            lines.extend([f"{pad}End Site", f"{pad}{{", f"{pad}  OFFSET {where}", f"{pad}}}"])
            return
        lines.extend([f"{pad}{'ROOT' if parent is None else 'JOINT'} {name}", f"{pad}{{"])
        lines.append(f"{pad}  OFFSET {where}")
        if parent is None or name in positions:
            lines.append(f"{pad}  CHANNELS 6 Xposition Yposition Zposition {_TURNS}")
            row.extend(positions.get(name, (0.0, 95.0, 0.0)))
        else:
            lines.append(f"{pad}  CHANNELS 3 {_TURNS}")
        row.extend([0.0, 0.0, 0.0])
        for child in children.get(name, []):
            emit(child, depth + 1)
        lines.append(f"{pad}}}")

    for root in children[None]:
        emit(root, 0)
    lines += ["MOTION", f"Frames: {n_frames}", f"Frame Time: {frame_time_s!r}"]
    lines += [" ".join(f"{value:g}" for value in row)] * n_frames
    return "\n".join(lines) + "\n"


_TURNS = "Zrotation Xrotation Yrotation"


def as_version_2(data: dict[str, Any]) -> dict[str, Any]:
    """A version-3 archive's object (the shipped one's) as version 2 writes it: its first live
    configuration and that configuration's clouds only; a version-2 object as it is."""
    if data["version"] == 2:
        return data
    clips = []
    for clip in data["clips"]:
        first = clip["clouds"][0]
        clips.append({**{k: v for k, v in clip.items() if k != "clouds"},
                      "cloud_t_s": first["cloud_t_s"], "cloud": first["cloud"]})  # fmt: skip
    return {**data, "version": 2, "live": data["live"][0], "clips": clips}


def as_version_1(data: dict[str, Any]) -> dict[str, Any]:
    """A version-2 or 3 archive's object as version 1 wrote it: no live configuration or clouds,
    nothing of how it was built, and the trimmed range named `trim`."""
    data = as_version_2(data)
    old = {key: value for key, value in data.items() if key not in ("live", "built_from")}
    old["version"] = 1
    old["clips"] = [
        {("trim" if key == "trim_range" else key): value for key, value in clip.items()
         if key not in ("cloud_t_s", "cloud")}
        for clip in data["clips"]
    ]  # fmt: skip
    return old


def with_reference_pose(text: str) -> str:
    """``text`` (a :func:`bvh_text`) with its first frame turned into a reference pose (every
    joint turned 60 degrees), which the lead-in rule drops."""
    lines = text.splitlines()
    first = lines.index("MOTION") + 3
    values = lines[first].split()
    lines[first] = " ".join(values[:3] + ["60"] * (len(values) - 3))
    return "\n".join(lines) + "\n"


# Three categories apart by construction: each moves its own joints with its own phases (so the
# pose methods see principal directions in other coordinates), at its own frequency and amplitude
# (so the speed's level, spectrum and phase-plane loop differ). Within one, only the length and a
# few per cent of frequency vary.
SEPARABLE = {
    "arms": (0.6, 12.0, frozenset({"LeftShoulder", "LeftElbow", "RightShoulder", "RightElbow"})),
    "legs": (1.5, 15.0, frozenset({"LeftHip", "LeftKnee", "RightHip", "RightKnee"})),
    "chest": (3.5, 20.0, frozenset({"Chest"})),
}


def make_separable_dataset(root: Path, *, n_clips: int = 3) -> Path:
    """``n_clips`` clips per category of :data:`SEPARABLE`, 5 s and longer at 60 Hz."""
    for seed, (category, (freq, amplitude, moving)) in enumerate(SEPARABLE.items()):
        (root / category).mkdir(parents=True)
        for i in range(n_clips):
            text = bvh_text(
                n_frames=300 + 30 * i, freq_hz=freq * (1 + 0.03 * i), amplitude_deg=amplitude,
                seed=seed, moving=moving,
            )  # fmt: skip
            (root / category / f"{category}{i}.bvh").write_text(text)
    return root


def make_separable_archive(root: Path, *, n_clips: int = 3) -> Path:
    """The archive of :func:`make_separable_dataset` in ``root / "clips"``, written beside that
    folder as ``root / "separable.json"`` (the clips' default place for the comparison)."""
    from mocap_stream.archive.build import build_archive
    from mocap_stream.archive.format import write_archive
    from mocap_stream.method.features import FeatureParams
    from mocap_stream.method.windows import WindowConfig

    folder = make_separable_dataset(root / "clips", n_clips=n_clips)
    path = root / "separable.json"
    write_archive(build_archive(folder, FeatureParams(), live=WindowConfig(), jobs=1), path)
    return path


def changing_bvh_text(*, calm_s: float = 4.0, brisk_s: float = 4.0, rate_hz: float = 60.0) -> str:
    """A :func:`bvh_text` that swings gently (0.5 Hz, 5 degrees) for ``calm_s`` seconds, then
    briskly (3 Hz, 35 degrees) for ``brisk_s``: its live point moves far across the scatter."""
    n_calm, n_brisk = round(calm_s * rate_hz), round(brisk_s * rate_hz)
    calm = bvh_text(n_frames=n_calm, frame_time_s=1 / rate_hz, freq_hz=0.5, amplitude_deg=5.0)
    brisk = bvh_text(n_frames=n_brisk, frame_time_s=1 / rate_hz, freq_hz=3.0, amplitude_deg=35.0)
    lines, brisk_lines = calm.splitlines(), brisk.splitlines()
    lines[lines.index("MOTION") + 1] = f"Frames: {n_calm + n_brisk}"
    return "\n".join(lines + brisk_lines[brisk_lines.index("MOTION") + 3 :]) + "\n"


def sections_bvh_text(seconds: dict[str, float], *, rate_hz: float = 60.0, seed: int = 0) -> str:
    """A take of sections danced one after the other, each moving as the :data:`SEPARABLE`
    category of its name for its seconds, from the reference pose at the first frame."""
    texts = []
    for category, section_s in seconds.items():
        freq, amplitude, moving = SEPARABLE[category]
        texts.append(
            bvh_text(
                n_frames=round(section_s * rate_hz), frame_time_s=1 / rate_hz, freq_hz=freq,
                amplitude_deg=amplitude, seed=seed, moving=moving,
            )
        )  # fmt: skip
    lines = texts[0].splitlines()
    start = lines.index("MOTION") + 3
    motion = [line for text in texts for line in text.splitlines()[start:]]
    lines[start - 2] = f"Frames: {len(motion)}"
    return with_reference_pose("\n".join(lines[:start] + motion) + "\n")


def cut_bvh_text(text: str, frames: range) -> str:
    """``text`` with only the motion lines of ``frames`` (0-based), its frame time as written:
    the simplest export of a span of a BVH file."""
    lines = text.splitlines()
    start = lines.index("MOTION") + 3
    motion = lines[start:][frames.start : frames.stop]
    lines[start - 2] = f"Frames: {len(motion)}"
    return "\n".join(lines[:start] + motion) + "\n"
