"""Starting poses of §4.3: 27 retargeted positions, scale and rotation invariance, mirroring."""

from __future__ import annotations

import numpy as np
import pytest

from pregrasp.adapt.starting_poses import (
    ABSOLUTE_NEGATIVE,
    ABSOLUTE_POSITIVE,
    BOTH,
    RELATIVE,
    StartingPoseTemplate,
    hand_rotation,
    retarget_coordinate,
    retargeted_positions,
    shoulder_signs,
    starting_poses,
    turn_about_z,
)
from pregrasp.world.scene import TablePose

TEMPLATE = StartingPoseTemplate(
    surface_position=(0.06, -0.02, 0.015),
    offset=(0.0, 0.0, 0.08),
    example_dims=(0.20, 0.10, 0.03),
    roll_axis=(0.0, 0.0, -1.0),  # palm facing down
    yaw_axis=(-1.0, 0.0, 0.0),  # fingers toward -x
    modes=(BOTH, BOTH, BOTH),
)
SHOULDER = np.array([0.0, -0.25, 1.08])


def test_retarget_coordinate_by_hand():
    # 6 cm from the centre of a 20 cm side: 4 cm from its positive end, 16 cm from the negative one.
    assert retarget_coordinate(0.06, 0.20, 0.30, RELATIVE) == pytest.approx(0.09)
    assert retarget_coordinate(0.06, 0.20, 0.30, ABSOLUTE_POSITIVE) == pytest.approx(0.11)
    assert retarget_coordinate(0.06, 0.20, 0.30, ABSOLUTE_NEGATIVE) == pytest.approx(0.01)
    with pytest.raises(ValueError, match="unknown retargeting mode"):
        retarget_coordinate(0.0, 1.0, 1.0, "sideways")


def test_27_positions_relative_first():
    positions = retargeted_positions(TEMPLATE, (0.3, 0.15, 0.045))
    assert len(positions) == 27
    assert len({modes for modes, _ in positions}) == 27
    modes, first = positions[0]
    assert modes == (RELATIVE, RELATIVE, RELATIVE)
    np.testing.assert_allclose(first, [0.09, -0.03, 0.0225], atol=1e-12)
    # x_s lies toward +x and +z, toward -y: those absolute sides come first
    assert positions[1][0] == (RELATIVE, RELATIVE, ABSOLUTE_POSITIVE)
    assert dict(positions)[(ABSOLUTE_POSITIVE, ABSOLUTE_NEGATIVE, ABSOLUTE_POSITIVE)] == pytest.approx([0.15 - 0.04, -0.075 + 0.03, 0.0225])
    # counts by number of absolute sides: 1 + 6 + 12 + 8
    counts = np.bincount([sum(m != RELATIVE for m in modes) for modes, _ in positions])
    assert counts.tolist() == [1, 6, 12, 8]


def test_allowed_modes_set_the_count():
    only_relative = StartingPoseTemplate((0.0, 0.0, 0.0), (0.0, 0.0, 0.05), (0.1, 0.1, 0.1), (0, 0, -1), (1, 0, 0),
                                         modes=(("relative",), ("relative",), ("absolute",)))
    assert len(retargeted_positions(only_relative, (0.2, 0.2, 0.2))) == 2
    bad = StartingPoseTemplate((0.0, 0.0, 0.0), (0.0, 0.0, 0.05), (0.1, 0.1, 0.1), (0, 0, -1), (1, 0, 0),
                               modes=(("sideways",), BOTH, BOTH))
    with pytest.raises(ValueError, match="axis x"):
        retargeted_positions(bad, (0.2, 0.2, 0.2))


def test_same_size_object_reproduces_the_template():
    modes, pos = retargeted_positions(TEMPLATE, TEMPLATE.example_dims)[0]
    np.testing.assert_allclose(pos, TEMPLATE.surface_position, atol=1e-12)


def test_scale_invariance_relative_scales_absolute_does_not():
    base = dict(retargeted_positions(TEMPLATE, TEMPLATE.example_dims))
    scaled = dict(retargeted_positions(TEMPLATE, tuple(1.5 * np.array(TEMPLATE.example_dims))))
    half = np.array(TEMPLATE.example_dims) / 2
    for modes, pos in scaled.items():
        for k, mode in enumerate(modes):
            if mode == RELATIVE:
                assert pos[k] == pytest.approx(1.5 * base[modes][k])
            elif mode == ABSOLUTE_POSITIVE:  # same distance to the positive side
                assert 1.5 * half[k] - pos[k] == pytest.approx(half[k] - base[modes][k])
            else:
                assert pos[k] + 1.5 * half[k] == pytest.approx(base[modes][k] + half[k])


@pytest.mark.parametrize("turn", [0.3, -0.2, 2.5])
def test_rotation_invariance(turn):
    """Turning the object and the shoulder together about the object turns every pose with them."""
    dims = (0.3, 0.15, 0.045)
    pose = TablePose(0.7, -0.3, 0.1)
    turned = TablePose(pose.x, pose.y, pose.yaw + turn)
    centre = np.array([pose.x, pose.y, 0.76])
    c, s = np.cos(turn), np.sin(turn)
    rel = SHOULDER[:2] - centre[:2]
    turned_shoulder = np.array([centre[0] + c * rel[0] - s * rel[1], centre[1] + s * rel[0] + c * rel[1], SHOULDER[2]])
    np.testing.assert_array_equal(shoulder_signs(SHOULDER, pose), shoulder_signs(turned_shoulder, turned))
    a = starting_poses(TEMPLATE, dims, pose, 0.76, SHOULDER)
    b = starting_poses(TEMPLATE, dims, turned, 0.76, turned_shoulder)
    for pa, pb in zip(a, b):
        for pose_a, pose_b in ((pa.nominal, pb.nominal), (pa.contact, pb.contact), (pa.start, pb.start)):
            expected = turn_about_z(pose_a, turn, centre)
            np.testing.assert_allclose(pose_b.pos, expected.pos, atol=1e-12)
            np.testing.assert_allclose(pose_b.rot, expected.rot, atol=1e-12)


def test_shoulder_quadrant_sets_the_aligned_frame():
    pose = TablePose(0.7, -0.3, 0.0)
    np.testing.assert_array_equal(shoulder_signs(SHOULDER, pose), [-1.0, 1.0, 1.0])
    np.testing.assert_array_equal(shoulder_signs(SHOULDER, TablePose(0.7, -0.3, np.pi)), [1.0, -1.0, 1.0])


def test_shoulder_aligned_frame_mirrors_for_the_other_shoulder():
    """A left shoulder (y mirrored) and a mirrored object pose give mirrored starting poses."""
    dims = (0.3, 0.15, 0.045)
    right = starting_poses(TEMPLATE, dims, TablePose(0.7, -0.3, 0.0), 0.76, SHOULDER)
    left = starting_poses(TEMPLATE, dims, TablePose(0.7, 0.3, 0.0), 0.76, SHOULDER * np.array([1, -1, 1]))
    mirror = np.diag([1.0, -1.0, 1.0])
    for r, l in zip(right, left):
        np.testing.assert_allclose(l.contact.pos, mirror @ r.contact.pos, atol=1e-12)
        # palm normal (−y of the palm) and finger direction (z) mirror; the frame stays a rotation
        np.testing.assert_allclose(l.contact.rot[:, 1], mirror @ r.contact.rot[:, 1], atol=1e-12)
        np.testing.assert_allclose(l.contact.rot[:, 2], mirror @ r.contact.rot[:, 2], atol=1e-12)
        assert np.linalg.det(l.contact.rot) == pytest.approx(1.0)


def test_nominal_contact_and_start_poses_lie_along_the_offset():
    poses = starting_poses(TEMPLATE, (0.3, 0.15, 0.045), TablePose(0.7, -0.3, 0.0), 0.76, SHOULDER, reach_in=0.01, clearance=0.06)
    relative = poses[0]
    # x_s retargeted relatively: (0.09, -0.03, 0.0225) in the aligned frame; the shoulder is at -x of the object
    np.testing.assert_allclose(relative.nominal.pos, [0.7 - 0.09, -0.3 - 0.03, 0.76 + 0.0225 + 0.08], atol=1e-12)
    for p in poses:
        np.testing.assert_allclose(p.nominal.pos - p.contact.pos, [0.0, 0.0, 0.01], atol=1e-12)
        np.testing.assert_allclose(p.start.pos - p.nominal.pos, [0.0, 0.0, 0.06], atol=1e-12)


def test_hand_rotation():
    rot = hand_rotation(np.array([0.0, 0.0, -1.0]), np.array([1.0, 0.0, 0.2]))
    np.testing.assert_allclose(rot.T @ rot, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(rot[:, 2], np.array([1, 0, 0.2]) / np.linalg.norm([1, 0, 0.2]), atol=1e-12)  # fingers along w
    assert rot[2, 1] > 0.95  # the palm faces down: y = −r made orthogonal to w
    with pytest.raises(ValueError, match="parallel"):
        hand_rotation(np.array([0, 0, 1.0]), np.array([0, 0, 2.0]))
