"""Forward kinematics of a parsed BVH, vectorised over all frames. Pure: arrays in, arrays out.

Shapes: n_frames and n_joints as in :mod:`mocap_stream.bvh` (End Sites included).
Conventions (METHOD.md): a joint's local rotation is the product of its rotation channels in the
order listed, intrinsic, degrees (``Zrotation Yrotation Xrotation`` means Rz @ Ry @ Rx); its local
translation is OFFSET plus its position channels, except that on a non-root joint whose position
channels average to its OFFSET (within 20 % of |OFFSET|) the channels replace the OFFSET.
"""

from __future__ import annotations

import numpy as np

from .bvh import Bvh

REPLACE_TOLERANCE = 0.2  # fraction of |OFFSET|, the METHOD.md rule for position channels

_AXIS = {"X": 0, "Y": 1, "Z": 2}


def axis_rotation(axis: str, angle_deg: np.ndarray) -> np.ndarray:
    """Right-handed rotation matrices about one axis.

    Parameters
    ----------
    axis : {"X", "Y", "Z"}
    angle_deg : ndarray, (n,)
        Angles in degrees.

    Returns
    -------
    ndarray, (n, 3, 3)
    """
    a = np.deg2rad(angle_deg)
    c, s = np.cos(a), np.sin(a)
    i = _AXIS[axis]
    j, k = (i + 1) % 3, (i + 2) % 3
    out = np.zeros((a.shape[0], 3, 3))
    out[:, i, i] = 1.0
    out[:, j, j] = c
    out[:, k, k] = c
    out[:, j, k] = -s
    out[:, k, j] = s
    return out


def local_transforms(bvh: Bvh) -> tuple[np.ndarray, np.ndarray]:
    """Every joint's local rotation and translation.

    Returns
    -------
    rotations : ndarray, (n_frames, n_joints, 3, 3)
    translations : ndarray, (n_frames, n_joints, 3)
        In the file's length unit.
    """
    n_frames, n_joints = bvh.n_frames, len(bvh.joint_names)
    rotations = np.broadcast_to(np.eye(3), (n_frames, n_joints, 3, 3)).copy()
    translations = np.broadcast_to(bvh.offsets, (n_frames, n_joints, 3)).copy()
    for joint, channels in enumerate(bvh.channels):
        start = int(bvh.channel_start[joint])
        shift = np.zeros((n_frames, 3))
        has_position = False
        for column, name in enumerate(channels, start=start):
            values = bvh.motion[:, column]
            if name.endswith("rotation"):
                rotations[:, joint] = rotations[:, joint] @ axis_rotation(name[0], values)
            else:
                shift[:, _AXIS[name[0]]] = values
                has_position = True
        if not has_position:
            continue
        offset = bvh.offsets[joint]
        replaces = bvh.parents[joint] >= 0 and bool(
            np.linalg.norm(shift.mean(axis=0) - offset)
            <= REPLACE_TOLERANCE * np.linalg.norm(offset)
        )
        translations[:, joint] = shift if replaces else offset + shift
    return rotations, translations


def forward_kinematics(bvh: Bvh) -> tuple[np.ndarray, np.ndarray]:
    """Global joint positions and rotations for all frames.

    Returns
    -------
    positions : ndarray, (n_frames, n_joints, 3)
        In the file's length unit and world frame.
    rotations : ndarray, (n_frames, n_joints, 3, 3)
        Global rotation of each joint (an End Site carries its parent's).
    """
    rotations, translations = local_transforms(bvh)
    positions = np.empty_like(translations)
    for joint, parent in enumerate(bvh.parents):
        if parent < 0:
            positions[:, joint] = translations[:, joint]
            continue
        parent_rotation = rotations[:, parent]
        positions[:, joint] = positions[:, parent] + np.einsum(
            "fij,fj->fi", parent_rotation, translations[:, joint]
        )
        rotations[:, joint] = parent_rotation @ rotations[:, joint]
    return positions, rotations
