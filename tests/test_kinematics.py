"""Forward kinematics on hand-made skeletons whose joint positions are known by hand."""

from __future__ import annotations

import numpy as np
import pytest
from mocap_stream.bvh import parse_bvh
from mocap_stream.kinematics import forward_kinematics

from test_bvh import TWO_JOINTS


def test_two_joint_positions_by_hand() -> None:
    # Frame 0: root at (1, 2, 3) turned 90 deg about Z; child (offset 15 x) turned 90 deg about X.
    positions, rotations = forward_kinematics(parse_bvh(TWO_JOINTS))
    np.testing.assert_allclose(positions[0, 0], [1, 2, 3], atol=1e-12)
    # Rz90 (15, 0, 0) = (0, 15, 0)
    np.testing.assert_allclose(positions[0, 1], [1, 17, 3], atol=1e-12)
    # End Site (0, 2, 0) through Rz90 Rx90: Rx90 (0, 2, 0) = (0, 0, 2); Rz90 keeps it.
    np.testing.assert_allclose(positions[0, 2], [1, 17, 5], atol=1e-12)
    # Frame 1: all angles zero, offsets add up along x and y.
    np.testing.assert_allclose(positions[1], [[1, 2, 3], [16, 2, 3], [16, 4, 3]], atol=1e-12)
    np.testing.assert_allclose(rotations[0, 2], rotations[0, 1])  # End Site carries its parent's


def test_rotation_channels_compose_in_listed_order() -> None:
    text = (
        TWO_JOINTS.replace(
            "CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation",
            "CHANNELS 5 Xposition Yposition Zposition Xrotation Yrotation",
        )
        .replace("1 2 3 90 0 0 0 0 90", "0 0 0 90 90 0 0 0")
        .replace("1 2 3 0 0 0 0 0 0", "0 0 0 0 0 0 0 0")
    )
    positions, _ = forward_kinematics(parse_bvh(text))
    # Rx90 @ Ry90 @ (15, 0, 0): Ry90 gives (0, 0, -15), Rx90 then gives (0, 15, 0).
    np.testing.assert_allclose(positions[0, 1], [0, 15, 0], atol=1e-12)


ONE_AXIS = """HIERARCHY
ROOT A
{
  OFFSET 0 0 0
  CHANNELS 1 %srotation
  End Site
  {
    OFFSET %s
  }
}
MOTION
Frames: 1
Frame Time: 0.1
90
"""


@pytest.mark.parametrize(
    ("axis", "offset", "expected"),
    [("X", "0 1 0", [0, 0, 1]), ("Y", "0 0 1", [1, 0, 0]), ("Z", "1 0 0", [0, 1, 0])],
)
def test_rotations_are_right_handed(axis: str, offset: str, expected: list[int]) -> None:
    positions, rotations = forward_kinematics(parse_bvh(ONE_AXIS % (axis, offset)))
    np.testing.assert_allclose(positions[0, 1], expected, atol=1e-15)
    np.testing.assert_allclose(rotations[0, 0] @ rotations[0, 0].T, np.eye(3), atol=1e-15)


CHILD_WITH_POSITION = """HIERARCHY
ROOT Hips
{
  OFFSET 0 100 0
  CHANNELS 3 Xposition Yposition Zposition
  JOINT Leg
  {
    OFFSET 0 -40 0
    CHANNELS 3 Xposition Yposition Zposition
    End Site
    {
      OFFSET 0 -40 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.1
0 5 0 %s
0 5 0 %s
"""


def test_position_channels_that_match_offset_replace_it() -> None:
    # Bandai Namco style: the channels hold the whole local translation (about the OFFSET).
    positions, _ = forward_kinematics(parse_bvh(CHILD_WITH_POSITION % ("0 -40 0", "1 -38 0")))
    np.testing.assert_allclose(
        positions[:, 0], [[0, 105, 0], [0, 105, 0]]
    )  # root: OFFSET + channels
    np.testing.assert_allclose(positions[:, 1], [[0, 65, 0], [1, 67, 0]])


def test_root_position_channels_always_add_to_offset() -> None:
    # The replace rule is for non-root joints: a root's channels equal to its OFFSET still add.
    text = CHILD_WITH_POSITION.replace("0 5 0 %s", "0 100 0 %s") % ("0 -40 0", "0 -40 0")
    positions, _ = forward_kinematics(parse_bvh(text))
    np.testing.assert_allclose(positions[:, 0], [[0, 200, 0], [0, 200, 0]])


def test_small_position_channels_add_to_offset() -> None:
    # iClone style: small displacements on top of the OFFSET.
    positions, _ = forward_kinematics(parse_bvh(CHILD_WITH_POSITION % ("0 1 0", "2 0 0")))
    np.testing.assert_allclose(positions[:, 1], [[0, 66, 0], [2, 65, 0]])


@pytest.mark.parametrize("mean_y", [-40 * 0.79, -40 * 1.21])
def test_replace_rule_boundary(mean_y: float) -> None:
    # Outside 20 % of |OFFSET| the channels are displacements again.
    text = CHILD_WITH_POSITION % (f"0 {mean_y} 0", f"0 {mean_y} 0")
    positions, _ = forward_kinematics(parse_bvh(text))
    np.testing.assert_allclose(positions[0, 1], [0, 105 - 40 + mean_y, 0])
