"""Preshape starting poses (paper §4.3, Fig. 3): retargeting a template hand pose to a new object.

A preshape stores, in the *shoulder-aligned* frame of its example object, the tuple
(x_s, f, d, r, w) of eq. (4): the surface position x_s (the centroid of the intended contacts),
the free-space offset f of the palm from it (the palm is at x_s + f with the hand in its
template configuration c), the example's bounding-box dimensions d, and the hand orientation as
a roll axis r (the palm normal, pointing out of the palm) and a yaw axis w (from the wrist
toward the fingers).

Shoulder-aligned frame A: the object frame (origin at the bounding-box centre, z up) with its x
and y axes negated where needed so that the acting shoulder has positive coordinates
(Fig. 3b). A = O · S, S = diag(s_x, s_y, 1), s = sign of the shoulder's coordinates in O. A
reflection mirrors positions and the axes r, w; the hand frame is then rebuilt from the
mirrored r, w as a proper rotation, so the same template serves a right and a left hand and
either side of the object.

Retargeting (Fig. 3b): each of the three coordinates of x_s keeps either its *relative* position
(x_k / d_k · D_k: scales with the object) or its *absolute* distance to the positive or the
negative side (D_k/2 − (d_k/2 − x_k) or −D_k/2 + (x_k + d_k/2): does not scale), D being the new
object's dimensions. Each side allows relative, absolute or both; with both on every side the
3 × 3 × 3 = 27 combinations (1 all relative + 6 one absolute + 12 two absolute + 8 three
absolute) are the starting positions.

Each starting position gives three palm poses along the offset direction f̂: the nominal pose
x_s + f, the *contact* pose moved `reach_in` toward the object (the hand "reaches into the
object" before the fingers are adapted, §4.4) and the *start* pose `clearance` back in free
space, where the approach begins.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pregrasp.knowledge.schema import palm_rotation, shoulder_alignment
from pregrasp.world.kinematics import Pose
from pregrasp.world.scene import TablePose, yaw_rotation

RELATIVE, ABSOLUTE_POSITIVE, ABSOLUTE_NEGATIVE = "relative", "absolute+", "absolute-"
MODES = (RELATIVE, ABSOLUTE_POSITIVE, ABSOLUTE_NEGATIVE)
BOTH = ("relative", "absolute")


@dataclass(frozen=True)
class StartingPoseTemplate:
    """The tuple (x_s, f, d, r, w) of eq. (4) with the retargeting modes each side allows.

    `modes[k]` lists "relative" and/or "absolute" for axis k; "absolute" stands for both the
    distance to the positive and to the negative side.
    """

    surface_position: tuple[float, float, float]  # x_s, m, shoulder-aligned example frame
    offset: tuple[float, float, float]  # f, m: palm position relative to x_s
    example_dims: tuple[float, float, float]  # d, m
    roll_axis: tuple[float, float, float]  # r: palm normal (out of the palm)
    yaw_axis: tuple[float, float, float]  # w: wrist -> fingers
    modes: tuple[tuple[str, ...], tuple[str, ...], tuple[str, ...]] = (BOTH, BOTH, BOTH)

    def axis_modes(self, axis: int) -> tuple[str, ...]:
        """The concrete modes of one axis: relative, absolute+ (the side x_s is nearer first), absolute-."""
        allowed = self.modes[axis]
        unknown = set(allowed) - set(BOTH)
        if unknown or not allowed:
            raise ValueError(f"axis {'xyz'[axis]}: retargeting modes must be among {BOTH}, not {allowed}")
        out = [RELATIVE] if RELATIVE in allowed else []
        if "absolute" in allowed:
            near_positive = self.surface_position[axis] >= 0
            out += [ABSOLUTE_POSITIVE, ABSOLUTE_NEGATIVE] if near_positive else [ABSOLUTE_NEGATIVE, ABSOLUTE_POSITIVE]
        return tuple(out)


@dataclass(frozen=True)
class StartingPose:
    """One retargeted starting pose of a preshape, in the world frame.

    `nominal` is the palm at x_s + f, `contact` the palm moved into the object (§4.4) and
    `start` the free-space pose where the approach begins (module docstring).
    """

    modes: tuple[str, str, str]
    nominal: Pose
    contact: Pose
    start: Pose


def shoulder_signs(shoulder_world: np.ndarray, object_pose: TablePose) -> np.ndarray:
    """S = diag(s_x, s_y, 1): the axis flips that give the shoulder positive x, y in the object frame."""
    rot = yaw_rotation(object_pose.yaw)
    local = rot.T @ (np.asarray(shoulder_world, dtype=float)[:3] - np.array([object_pose.x, object_pose.y, 0.0]))
    return shoulder_alignment(local)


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
    """The retargeted surface positions (shoulder-aligned frame): every combination of the
    modes each axis allows, relative ones first."""
    combos = list(itertools.product(*(template.axis_modes(k) for k in range(3))))
    out = []
    for combo in combos:
        pos = np.array(
            [retarget_coordinate(template.surface_position[k], template.example_dims[k], float(new_dims[k]), combo[k]) for k in range(3)]
        )
        out.append((combo, pos))
    return out


def hand_rotation(roll_axis: np.ndarray, yaw_axis: np.ndarray) -> np.ndarray:
    """Palm-frame rotation from the palm normal r and the finger direction w: z = w, y = −r made
    orthogonal to z, x = y × z (`pregrasp.knowledge.schema.palm_rotation`)."""
    if np.linalg.norm(np.cross(roll_axis, yaw_axis)) < 1e-9 * np.linalg.norm(roll_axis) * np.linalg.norm(yaw_axis):
        raise ValueError("the roll and yaw axes must not be parallel")
    return palm_rotation(roll_axis, yaw_axis)


def object_frame(object_pose: TablePose, centre_height: float) -> Pose:
    """The object frame in the world: origin at the bounding-box centre, z up, turned by yaw."""
    return Pose(np.array([object_pose.x, object_pose.y, centre_height]), yaw_rotation(object_pose.yaw))


def starting_poses(
    template: StartingPoseTemplate,
    new_dims: Sequence[float],
    object_pose: TablePose,
    centre_height: float,
    shoulder_world: np.ndarray,
    reach_in: float = 0.01,
    clearance: float = 0.06,
) -> list[StartingPose]:
    """The starting poses of a preshape for an object of `new_dims` at `object_pose` (27 when
    every side allows both modes)."""
    signs = shoulder_signs(shoulder_world, object_pose)
    frame = object_frame(object_pose, centre_height)
    rot = hand_rotation(signs * np.asarray(template.roll_axis), signs * np.asarray(template.yaw_axis))
    world_rot = frame.rot @ rot
    offset = frame.rot @ (signs * np.asarray(template.offset, dtype=float))
    norm = float(np.linalg.norm(offset))
    # the palm reaches in against the offset; without an offset, along the palm normal
    direction = offset / norm if norm > 1e-9 else world_rot[:, 1]
    poses = []
    for modes, position in retargeted_positions(template, new_dims):
        nominal = frame.pos + frame.rot @ (signs * position) + offset
        poses.append(
            StartingPose(
                modes=modes,
                nominal=Pose(nominal, world_rot),
                contact=Pose(nominal - reach_in * direction, world_rot),
                start=Pose(nominal + clearance * direction, world_rot),
            )
        )
    return poses


def turn_about_z(pose: Pose, angle: float, centre: np.ndarray) -> Pose:
    """A pose turned by `angle` about the vertical axis through `centre` (test helper for invariance)."""
    rot = yaw_rotation(angle)
    return Pose(centre + rot @ (pose.pos - centre), rot @ pose.rot)

