"""Forward kinematics of a parsed BVH, vectorised over all frames. Pure: arrays in, arrays out.

Shapes: n_frames and n_joints as in :mod:`mocap_stream.bvh` (End Sites included). Inside, every
matrix entry is its own contiguous (n_joints, n_frames) array ("structure of arrays"), which makes
the 3 x 3 products plain elementwise numpy; the results are returned as time-first views.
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


def forward_kinematics(bvh: Bvh) -> tuple[np.ndarray, np.ndarray]:
    """Global joint positions and rotations for all frames.

    Returns
    -------
    positions : ndarray, (n_frames, n_joints, 3)
        In the file's length unit and world frame.
    rotations : ndarray, (n_frames, n_joints, 3, 3)
        Global rotation of each joint (an End Site carries its parent's).
    """
    rotations = _local_rotations(bvh)  # (3, 3, n_joints, n_frames)
    positions = _local_translations(bvh)  # (3, n_joints, n_frames); roots' are global already
    depth = np.zeros(len(bvh.parents), dtype=np.intp)
    for joint, parent in enumerate(bvh.parents):
        depth[joint] = depth[parent] + 1 if parent >= 0 else 0
    # All joints of one depth at once: their parents, one level up, are final by then.
    for level in range(1, int(depth.max()) + 1):
        joints = np.flatnonzero(depth == level)
        parents = bvh.parents[joints]
        parent_rotation, local = rotations[:, :, parents], positions[:, joints]
        positions[:, joints] = positions[:, parents] + _rotate(parent_rotation, local)
        rotations[:, :, joints] = _compose(parent_rotation, rotations[:, :, joints])
    return positions.transpose(2, 1, 0), rotations.transpose(3, 2, 0, 1)


def _compose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Matrix products a @ b of (3, 3, ...) stacks."""
    return a[:, 0, None] * b[None, 0] + a[:, 1, None] * b[None, 1] + a[:, 2, None] * b[None, 2]


def _rotate(a: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Matrix-vector products a @ v of a (3, 3, ...) and a (3, ...) stack."""
    return a[:, 0] * v[0] + a[:, 1] * v[1] + a[:, 2] * v[2]


def _local_rotations(bvh: Bvh) -> np.ndarray:
    """Each joint's rotation channels multiplied in order listed: (3, 3, n_joints, n_frames)."""
    n_joints = len(bvh.joint_names)
    rotations = np.zeros((3, 3, n_joints, bvh.n_frames))
    for i in range(3):
        rotations[i, i] = 1.0
    # Joints that list the same rotation axes in the same order are rotated together.
    groups: dict[str, tuple[list[int], list[list[int]]]] = {}
    for joint, channels in enumerate(bvh.channels):
        start = int(bvh.channel_start[joint])
        rotation = [(n[0], start + i) for i, n in enumerate(channels) if n.endswith("rotation")]
        if rotation:
            members, columns = groups.setdefault("".join(axis for axis, _ in rotation), ([], []))
            members.append(joint)
            columns.append([column for _, column in rotation])
    by_channel = np.ascontiguousarray(bvh.motion.T)  # (n_channels, n_frames)
    for axes, (members, columns) in groups.items():
        angles = np.deg2rad(by_channel[np.array(columns).T])  # (len(axes), n_members, n_frames)
        combined = _axis_rotation(axes[0], angles[0])
        for axis, angle in zip(axes[1:], angles[1:], strict=True):
            _turn(combined, axis, np.cos(angle), np.sin(angle))
        rotations[:, :, members] = combined
    return rotations


def _axis_rotation(axis: str, angle: np.ndarray) -> np.ndarray:
    """Right-handed rotations about one axis, shape (3, 3, *angle.shape); angle in radians."""
    i = _AXIS[axis]
    j, k = (i + 1) % 3, (i + 2) % 3
    cos, sin = np.cos(angle), np.sin(angle)
    out = np.zeros((3, 3, *angle.shape))
    out[i, i] = 1.0
    out[j, j], out[j, k] = cos, -sin
    out[k, j], out[k, k] = sin, cos
    return out


def _turn(r: np.ndarray, axis: str, cos: np.ndarray, sin: np.ndarray) -> None:
    """r <- r @ R_axis(angle) in place: only two columns of r change."""
    i = _AXIS[axis]
    j, k = (i + 1) % 3, (i + 2) % 3
    column_j, column_k = r[:, j].copy(), r[:, k]
    r[:, j] = column_j * cos + column_k * sin
    r[:, k] = column_k * cos - column_j * sin


def _local_translations(bvh: Bvh) -> np.ndarray:
    """OFFSET plus position channels, or the channels alone where they replace it (METHOD.md).

    Returns
    -------
    ndarray, (3, n_joints, n_frames)
    """
    translations = np.repeat(bvh.offsets.T[:, :, None], bvh.n_frames, axis=2)
    for joint, channels in enumerate(bvh.channels):
        start = int(bvh.channel_start[joint])
        axes = [(_AXIS[n[0]], start + i) for i, n in enumerate(channels) if n.endswith("position")]
        if not axes:
            continue
        shift = np.zeros((3, bvh.n_frames))
        for axis, column in axes:
            shift[axis] = bvh.motion[:, column]
        offset = bvh.offsets[joint]
        replaces = bvh.parents[joint] >= 0 and bool(
            np.linalg.norm(shift.mean(axis=1) - offset)
            <= REPLACE_TOLERANCE * np.linalg.norm(offset)
        )
        translations[:, joint] = shift if replaces else offset[:, None] + shift
    return translations
