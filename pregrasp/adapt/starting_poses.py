"""Preshape starting poses (paper §4.3, Fig. 3): retargeting a template hand pose to a new object.

A preshape stores, in the *shoulder-aligned* frame of its example object, the tuple
(x_s, f, d, r, w) of eq. (4): the surface position x_s where the palm meets the object, the
free-space offset f of the starting pose from it, the example's bounding-box dimensions d, and
the hand orientation as a roll axis r (the palm normal, pointing out of the palm) and a yaw axis
w (from the wrist toward the fingers).

Shoulder-aligned frame A: the object frame (origin at the bounding-box centre, z up) with its x
and y axes negated where needed so that the acting shoulder has positive coordinates
(Fig. 3b). A = O · S, S = diag(s_x, s_y, 1), s = sign of the shoulder's coordinates in O. A
reflection mirrors positions and the axes r, w; the hand frame is then rebuilt from the
mirrored r, w as a proper rotation, so the same template serves a right and a left hand and
either side of the object.

Retargeting (Fig. 3b): each of the three coordinates of x_s keeps either its *relative* position
(x_k / d_k · D_k: scales with the object) or its *absolute* distance to the positive or the
negative side (D_k/2 − (d_k/2 − x_k) or −D_k/2 + (x_k + d_k/2): does not scale), D being the new
object's dimensions. All 3 × 3 × 3 = 27 combinations (1 all relative + 6 one absolute + 12 two
absolute + 8 three absolute) are starting positions; the template's own choice comes first.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pregrasp.world.kinematics import Pose
from pregrasp.world.scene import TablePose, yaw_rotation

RELATIVE, ABSOLUTE_POSITIVE, ABSOLUTE_NEGATIVE = "relative", "absolute+", "absolute-"
MODES = (RELATIVE, ABSOLUTE_POSITIVE, ABSOLUTE_NEGATIVE)


@dataclass(frozen=True)
class StartingPoseTemplate:
    """The tuple (x_s, f, d, r, w) of eq. (4) with the template's retargeting mode per axis.

    `modes[k]` is "relative" or "absolute"; for "absolute" the side (positive or negative) is
    the one x_s[k] is nearer to in the example.
    """

    surface_position: tuple[float, float, float]  # x_s, m, shoulder-aligned example frame
    offset: tuple[float, float, float]  # f, m
    example_dims: tuple[float, float, float]  # d, m
    roll_axis: tuple[float, float, float]  # r: palm normal (out of the palm)
    yaw_axis: tuple[float, float, float]  # w: wrist -> fingers
    modes: tuple[str, str, str] = (RELATIVE, RELATIVE, RELATIVE)

    def preferred_modes(self) -> tuple[str, str, str]:
        out = []
        for k, mode in enumerate(self.modes):
            if mode == RELATIVE:
                out.append(RELATIVE)
            else:
                out.append(ABSOLUTE_POSITIVE if self.surface_position[k] >= 0 else ABSOLUTE_NEGATIVE)
        return tuple(out)  # type: ignore[return-value]


@dataclass(frozen=True)
class StartingPose:
    """One retargeted starting pose of a preshape, in the world frame.

    `contact` is the palm pose at the surface position (the hand "reaches into the object",
    §4.4); `start` is the free-space pose `offset` away from it, where the approach begins.
    """

    modes: tuple[str, str, str]
    contact: Pose
    start: Pose


def shoulder_signs(shoulder_world: np.ndarray, object_pose: TablePose) -> np.ndarray:
    """S = diag(s_x, s_y, 1): the axis flips that give the shoulder positive x, y in the object frame."""
    rot = yaw_rotation(object_pose.yaw)
    local = rot.T @ (np.asarray(shoulder_world, dtype=float)[:3] - np.array([object_pose.x, object_pose.y, 0.0]))
    return np.array([1.0 if local[0] >= 0 else -1.0, 1.0 if local[1] >= 0 else -1.0, 1.0])


def retarget_coordinate(x: float, d: float, new_d: float, mode: str) -> float:
    """One coordinate of x_s retargeted from an example side length d to new_d (module docstring)."""
    if mode == RELATIVE:
        return x / d * new_d if d > 0 else 0.0
    if mode == ABSOLUTE_POSITIVE:
        return new_d / 2 - (d / 2 - x)
    if mode == ABSOLUTE_NEGATIVE:
        return -new_d / 2 + (x + d / 2)
    raise ValueError(f"unknown retargeting mode '{mode}' (known: {', '.join(MODES)})")


def retargeted_positions(template: StartingPoseTemplate, new_dims: Sequence[float]) -> list[tuple[tuple[str, str, str], np.ndarray]]:
    """The 27 retargeted surface positions (shoulder-aligned frame), the template's modes first."""
    preferred = template.preferred_modes()
    combos = [preferred] + [c for c in itertools.product(MODES, repeat=3) if c != preferred]
    out = []
    for combo in combos:
        pos = np.array(
            [retarget_coordinate(template.surface_position[k], template.example_dims[k], float(new_dims[k]), combo[k]) for k in range(3)]
        )
        out.append((combo, pos))
    return out


def hand_rotation(roll_axis: np.ndarray, yaw_axis: np.ndarray) -> np.ndarray:
    """Palm-frame rotation from the palm normal r and the finger direction w.

    Palm frame (pregrasp.world.kinematics): z = w (toward the fingers), y = −r (the palm faces
    −y), x = y × z. w is first made orthogonal to r (Gram–Schmidt)."""
    r = np.asarray(roll_axis, dtype=float)
    r = r / np.linalg.norm(r)
    w = np.asarray(yaw_axis, dtype=float)
    w = w - np.dot(w, r) * r
    norm = np.linalg.norm(w)
    if norm < 1e-9:
        raise ValueError("the roll and yaw axes must not be parallel")
    z = w / norm
    y = -r
    return np.column_stack([np.cross(y, z), y, z])


def object_frame(object_pose: TablePose, centre_height: float) -> Pose:
    """The object frame in the world: origin at the bounding-box centre, z up, turned by yaw."""
    return Pose(np.array([object_pose.x, object_pose.y, centre_height]), yaw_rotation(object_pose.yaw))


def starting_poses(
    template: StartingPoseTemplate,
    new_dims: Sequence[float],
    object_pose: TablePose,
    centre_height: float,
    shoulder_world: np.ndarray,
) -> list[StartingPose]:
    """The 27 starting poses of a preshape for an object of `new_dims` at `object_pose`."""
    signs = shoulder_signs(shoulder_world, object_pose)
    frame = object_frame(object_pose, centre_height)
    rot = hand_rotation(signs * np.asarray(template.roll_axis), signs * np.asarray(template.yaw_axis))
    world_rot = frame.rot @ rot
    offset = frame.rot @ (signs * np.asarray(template.offset, dtype=float))
    poses = []
    for modes, position in retargeted_positions(template, new_dims):
        contact = frame.pos + frame.rot @ (signs * position)
        poses.append(StartingPose(modes=modes, contact=Pose(contact, world_rot), start=Pose(contact + offset, world_rot)))
    return poses


def turn_about_z(pose: Pose, angle: float, centre: np.ndarray) -> Pose:
    """A pose turned by `angle` about the vertical axis through `centre` (test helper for invariance)."""
    rot = yaw_rotation(angle)
    return Pose(centre + rot @ (pose.pos - centre), rot @ pose.rot)

