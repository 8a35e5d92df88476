"""Joint names -> the method's roles (pelvis, hips and the 16 principal joints). Pure.

The roles, in the column order every role-ordered array uses (``n_roles`` = 19)::

    0 pelvis   1 hip_l   2 hip_r
    3 shoulder_l  4 shoulder_r  5 elbow_l  6 elbow_r  7 wrist_l  8 wrist_r  9 finger_l  10 finger_r
    11 knee_l  12 knee_r  13 ankle_l  14 ankle_r  15 toe_l  16 toe_r  17 neck  18 head

Columns 3..18 are the 16 principal joints of the speed v(n). A layout lists candidate joint
names per role; the first present one fills it. Names are matched exactly, or after dropping a
namespace prefix such as ``mixamorig:``. Anything else takes a joint-map file (JSON, role ->
joint name).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import SkeletonError
from .jsonfile import read_json

ROLES = (
    "pelvis", "hip_l", "hip_r",
    "shoulder_l", "shoulder_r", "elbow_l", "elbow_r", "wrist_l", "wrist_r", "finger_l", "finger_r",
    "knee_l", "knee_r", "ankle_l", "ankle_r", "toe_l", "toe_r", "neck", "head",
)  # fmt: skip
PRINCIPAL = slice(3, 19)  # the 16 principal joints within ROLES
PELVIS, HIP_L, HIP_R, NECK, HEAD = 0, 1, 2, 17, 18
KNEES, ANKLES = (11, 12), (13, 14)

Candidates = tuple[str, ...]


def _sided(
    pelvis: str, neck: str, head: str, **limbs: tuple[Candidates, Candidates]
) -> dict[str, Candidates]:
    """A layout from its left and right candidates per limb role (``hip=(left, right)``)."""
    roles: dict[str, Candidates] = {"pelvis": (pelvis,), "neck": (neck,), "head": (head,)}
    for limb, (left, right) in limbs.items():
        roles[f"{limb}_l"], roles[f"{limb}_r"] = left, right
    return {role: roles[role] for role in ROLES}


def _sub(pattern: str, left: str, right: str, *fallbacks: str) -> tuple[Candidates, Candidates]:
    """Candidates for both sides from patterns with ``{s}`` for the side's word."""
    l_side, r_side = (
        tuple(p.format(s=side) for p in (pattern, *fallbacks)) for side in (left, right)
    )
    return l_side, r_side


def _lr(pattern: str, *fallbacks: str) -> tuple[Candidates, Candidates]:
    return _sub(pattern, "Left", "Right", *fallbacks)


# Tried in order; the first layout that fills every role wins.
LAYOUTS: dict[str, dict[str, Candidates]] = {
    "cmu-mb": _sided(
        "Hips",
        "Neck1",
        "Head",
        hip=_lr("{s}UpLeg"),
        shoulder=_lr("{s}Arm"),
        elbow=_lr("{s}ForeArm"),
        wrist=_lr("{s}Hand"),
        finger=_lr("{s}HandIndex1"),
        knee=_lr("{s}Leg"),
        ankle=_lr("{s}Foot"),
        toe=_lr("{s}ToeBase"),
    ),
    "cmu-sl-daz": _sided(
        "hip",
        "neck",
        "head",
        hip=_sub("{s}Thigh", "l", "r"),
        shoulder=_sub("{s}Shldr", "l", "r"),
        elbow=_sub("{s}ForeArm", "l", "r"),
        wrist=_sub("{s}Hand", "l", "r"),
        finger=_sub("{s}Index1", "l", "r"),
        knee=_sub("{s}Shin", "l", "r"),
        ankle=_sub("{s}Foot", "l", "r"),
        toe=_sub("{s}Foot/End", "l", "r"),
    ),
    "iclone-cc3": _sided(
        "CC_Base_Hip",
        "CC_Base_NeckTwist01",
        "CC_Base_Head",
        hip=_sub("CC_Base_{s}_Thigh", "L", "R"),
        shoulder=_sub("CC_Base_{s}_Upperarm", "L", "R"),
        elbow=_sub("CC_Base_{s}_Forearm", "L", "R"),
        wrist=_sub("CC_Base_{s}_Hand", "L", "R"),
        finger=_sub("CC_Base_{s}_Index1", "L", "R"),
        knee=_sub("CC_Base_{s}_Calf", "L", "R"),
        ankle=_sub("CC_Base_{s}_Foot", "L", "R"),
        toe=_sub("CC_Base_{s}_ToeBase", "L", "R"),
    ),
    "bandai-namco": _sided(
        "Hips",
        "Neck",
        "Head",
        hip=_sub("UpperLeg_{s}", "L", "R"),
        shoulder=_sub("UpperArm_{s}", "L", "R"),
        elbow=_sub("LowerArm_{s}", "L", "R"),
        wrist=_sub("Hand_{s}", "L", "R"),
        finger=_sub("Hand_{s}/End", "L", "R"),
        knee=_sub("LowerLeg_{s}", "L", "R"),
        ankle=_sub("Foot_{s}", "L", "R"),
        toe=_sub("Toes_{s}", "L", "R"),
    ),
    "perfume": _sided(
        "Hips",
        "Neck",
        "Head",
        hip=_lr("{s}Hip"),
        shoulder=_lr("{s}Shoulder"),
        elbow=_lr("{s}Elbow"),
        wrist=_lr("{s}Wrist"),
        finger=_lr("{s}Wrist/End"),
        knee=_lr("{s}Knee"),
        ankle=_lr("{s}Ankle"),
        toe=_lr("{s}Toe"),
    ),
    # Unity HumanBodyBones (VMC); PROTOCOLS.md: the index finger falls back to the hand.
    "unity": _sided(
        "Hips",
        "Neck",
        "Head",
        hip=_lr("{s}UpperLeg"),
        shoulder=_lr("{s}UpperArm"),
        elbow=_lr("{s}LowerArm"),
        wrist=_lr("{s}Hand"),
        finger=_lr("{s}IndexProximal", "{s}Hand"),
        knee=_lr("{s}LowerLeg"),
        ankle=_lr("{s}Foot"),
        toe=_lr("{s}Toes"),
    ),
    "kinect-v2": _sided(
        "SpineBase",
        "Neck",
        "Head",
        hip=_sub("Hip{s}", "Left", "Right"),
        shoulder=_sub("Shoulder{s}", "Left", "Right"),
        elbow=_sub("Elbow{s}", "Left", "Right"),
        wrist=_sub("Wrist{s}", "Left", "Right"),
        finger=_sub("HandTip{s}", "Left", "Right", "Hand{s}"),
        knee=_sub("Knee{s}", "Left", "Right"),
        ankle=_sub("Ankle{s}", "Left", "Right"),
        toe=_sub("Foot{s}", "Left", "Right"),
    ),
    # OpenNI / OSCeleton tracks 15 points: no pelvis (torso stands in), and the hand and foot
    # points stand in for wrist/finger and ankle/toe, so those points count twice in v(n).
    "openni": _sided(
        "torso",
        "neck",
        "head",
        hip=_sub("{s}_hip", "l", "r"),
        shoulder=_sub("{s}_shoulder", "l", "r"),
        elbow=_sub("{s}_elbow", "l", "r"),
        wrist=_sub("{s}_wrist", "l", "r", "{s}_hand"),
        finger=_sub("{s}_fingertip", "l", "r", "{s}_hand"),
        knee=_sub("{s}_knee", "l", "r"),
        ankle=_sub("{s}_ankle", "l", "r", "{s}_foot"),
        toe=_sub("{s}_foot", "l", "r"),
    ),
}


# Mixamo names its joints as cmu-mb does but has no Neck1; it comes after cmu-mb, whose files have
# both Neck and Neck1 (the method uses Neck1).
LAYOUTS["mixamo"] = {**LAYOUTS["cmu-mb"], "neck": ("Neck",)}


@dataclass(frozen=True)
class RoleMap:
    """Which joint fills each role.

    Attributes
    ----------
    layout : str
        A key of :data:`LAYOUTS`, or ``"joint-map"``.
    names : tuple of str, (n_roles,)
        Joint name per role, in :data:`ROLES` order.
    indices : ndarray of int, (n_roles,)
        Column of each role's joint in the source's joint list.
    """

    layout: str
    names: tuple[str, ...]
    indices: np.ndarray


def _name_index(joint_names: tuple[str, ...] | list[str]) -> dict[str, int]:
    """Exact names first, then names without a ``namespace:`` prefix (first one wins)."""
    index: dict[str, int] = {}
    for i, name in enumerate(joint_names):
        index.setdefault(name.rsplit(":", 1)[-1], i)
    for i, name in enumerate(joint_names):
        index[name] = i
    return index


def _fill(
    layout: dict[str, Candidates], index: dict[str, int]
) -> tuple[list[int | None], list[str]]:
    found = [next((index[c] for c in layout[role] if c in index), None) for role in ROLES]
    missing = [role for role, i in zip(ROLES, found, strict=True) if i is None]
    return found, missing


def map_roles(
    joint_names: tuple[str, ...] | list[str],
    *,
    joint_map: dict[str, str] | None = None,
    source: str = "<skeleton>",
) -> RoleMap:
    """Fill every role from a known layout, or from ``joint_map`` when one is given.

    Parameters
    ----------
    joint_names : sequence of str, (n_joints,)
    joint_map : dict, optional
        role -> joint name for all 19 :data:`ROLES`; replaces layout detection.
    source : str
        Where the names came from, for error messages.

    Raises
    ------
    SkeletonError
        Listing the roles that could not be filled and how to pass a joint map.
    """
    index = _name_index(joint_names)
    if joint_map is not None:
        unknown = sorted(set(joint_map) - set(ROLES))
        if unknown:
            raise SkeletonError(
                f"{source}: joint map names unknown roles {unknown}; roles are {ROLES}"
            )
        chosen: dict[str, Candidates] = {
            r: (joint_map[r],) if r in joint_map else () for r in ROLES
        }
        found, missing = _fill(chosen, index)
        if missing:
            detail = ", ".join(
                f"{role} ({joint_map[role]!r} not in the skeleton)" if role in joint_map else role
                for role in missing
            )
            raise SkeletonError(f"{source}: joint map leaves roles unfilled: {detail}")
        return _role_map("joint-map", found, joint_names)
    best: tuple[str, list[str]] | None = None
    for name, layout in LAYOUTS.items():
        found, missing = _fill(layout, index)
        if not missing:
            return _role_map(name, found, joint_names)
        if best is None or len(missing) < len(best[1]):
            best = (name, missing)
    assert best is not None
    layout_name, missing = best
    raise SkeletonError(
        f"{source}: unknown skeleton layout; closest is {layout_name!r}, which cannot fill "
        f"{', '.join(missing)} (wanted {', '.join(LAYOUTS[layout_name][r][0] for r in missing)}). "
        'Pass a joint map: a JSON file {"role": "joint name", ...} for the roles '
        f"{', '.join(ROLES)}, e.g. `--joint-map map.json`"
    )


def _role_map(
    layout: str, found: list[int | None], joint_names: tuple[str, ...] | list[str]
) -> RoleMap:
    indices = np.array(found, dtype=np.intp)
    return RoleMap(layout, tuple(joint_names[i] for i in indices), indices)


def load_joint_map(path: str | Path) -> dict[str, str]:
    """Read a joint-map JSON file (role -> joint name)."""
    data = read_json(path, "joint map", SkeletonError)
    if not isinstance(data, dict) or not all(
        isinstance(k, str) and isinstance(v, str) for k, v in data.items()
    ):
        raise SkeletonError(
            f"{path}: joint map must be a JSON object of role -> joint name strings"
        )
    return data
