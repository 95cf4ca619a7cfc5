"""Final grasp search (paper §4.6, §5.4): adapt template grasps to the object where it lies.

A grasp template gives, per hand, a hand configuration c_g and the object side the hand comes
from. Candidate palm poses put the template's *grasp centre* (where its thumb and fingers meet,
by forward kinematics of c_g) at points of the object near that side — on a grid over the side,
at fractions of the depth inside it; at an edge (near or far side), with the digits that end
below the plate at shares of the object's overhang beyond the table edge in from its rim — with
hand orientations sampled around it (the palm normal tilted from facing the side toward facing
down or up, and turned about itself), the most natural first: fingers pointing away from the
shoulder. Geometry prunes and places the candidates:

* where the grasp spans an extent (an edge's thickness, a box's width from above), the open
  thumb and fingertips must lie on either side of it, farther apart than it plus the pads;
* a hand at a side face is raised until it clears the table (the palm of a side grasp of a
  6 cm box lies partly above it);
* two palms squeezing the object (`palm_squeeze`) lie flat on the object's own faces
  (untilted, mirrored through its mid-plane), from flush with one end of the face to flush
  with the other, moved in until the open hand touches; the palm must be what touches.

For each candidate:

1. the arm IK must reach the palm pose and the approach pose `clearance` back along the palm
   normal, with the arm, palm and (at the approach) the whole hand free of collisions;
2. the fingers start from the template's open configuration (default: a copy of c_g with the
   flexion scaled by `open_fraction`) and close
   along the template's direction until they touch (`pregrasp.grasp.closing`);
3. the grasp is stable when the Ferrari–Canny epsilon of the contacts (real finger and object
   geometry, `pregrasp.grasp.contacts`) exceeds `min_epsilon` and the contact forces can carry
   the object's weight, with nothing but the hand's contacts touching the object.

When a pass over the samples finds no stable grasp, the sampling is refined (twice as many
positions and angles) up to `refinements` times (§5.4: "denser sampling").
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from pregrasp.grasp.closing import close_fingers
from pregrasp.knowledge.schema import GraspType
from pregrasp.grasp.contacts import GraspContact, carries_weight, grasp_contacts, grasp_epsilon
from pregrasp.world.kinematics import Pose, SceneQuery, arm_ik, finger_chains, set_hand
from pregrasp.world.scene import TablePose, yaw_rotation

HAND_FRICTION = 1.0  # the hand's friction coefficient μ the grasps are rated with (the physics contact model's, `pregrasp.sim.physics`)
SIDE_NORMALS = {  # outward normals of the object's sides, in the world frame at the final pose
    "near": np.array([-1.0, 0.0, 0.0]),
    "far": np.array([1.0, 0.0, 0.0]),
    "left": np.array([0.0, 1.0, 0.0]),
    "right": np.array([0.0, -1.0, 0.0]),
    "top": np.array([0.0, 0.0, 1.0]),
    "bottom": np.array([0.0, 0.0, -1.0]),
}


@dataclass(frozen=True)
class GraspTemplate:
    """What the search needs of a grasp type: hands, configuration and approach side per hand."""

    name: str
    hands: tuple[str, ...]
    configurations: Mapping[str, Mapping[str, float]]  # hand -> hand-local joint values c_g
    approach: Mapping[str, str]  # hand -> object side ("top", "near", ..., "lateral")
    hand_friction: float = HAND_FRICTION
    # hand -> the configuration the fingers open to before closing (default: c_g scaled open)
    open_configurations: Mapping[str, Mapping[str, float]] = field(default_factory=dict)


@dataclass(frozen=True)
class GraspSearchConfig:
    min_epsilon: float = 0.01
    contact_tolerance: float = 2e-3
    clearance: float = 0.06
    open_fraction: float = 0.3
    inward: tuple[float, ...] = (0.1, 0.5)  # grasp centre this fraction of the depth inside the approached side
    # near/far side: the digits below the plate (thumb or fingers) reach this share of the object's
    # overhang beyond the table edge in from its rim, the deepest first
    edge_reach: tuple[float, ...] = (0.4, 0.25)
    edge_turns: int = 16  # turns about the palm normal at an edge (it samples no vertical offsets: a plate is thin)
    edge_clearance: float = 0.006  # m: the digits below stay this far beyond the table edge
    edge_depth_weight: float = 0.1  # ordering: weight of the reach share against the orientation's naturalness
    table_clearance: float = 0.004  # m: a hand at a side face is raised until its lowest point is this far above the table
    palm_gap: float = 0.001  # m: a squeezing palm's contact face this far from the object (within `contact_tolerance`: it counts as a contact)
    tilts_deg: tuple[float, ...] = (0.0, 45.0, 90.0, -45.0, -90.0)
    curled: float = 1.2  # rad of J2 flexion: a finger curled this far takes no part in the grasp
    turns: int = 8
    opposition_weight: float = 1.5  # ordering: weight of the closing axis' alignment with the spanned extent
    grid: int = 3
    refinements: int = 1
    reach_radius: float = 1.10
    ik_restarts: int = 4  # seeded random restarts of the arm IK after home (a local solver: from home an elbow may end in the torso)
    max_candidates: int = 600  # per grasp type and refinement pass: the budget (a count, so that plans do not depend on machine speed)
    time_limit_s: float = 60.0  # a safety net only: a search cut by wall-clock time is not repeatable


@dataclass(frozen=True)
class HandGrasp:
    side: str
    palm_pose: Pose
    approach_pose: Pose
    arm_q: tuple[float, ...]
    approach_arm_q: tuple[float, ...]
    open_hand_q: Mapping[str, float]
    hand_q: Mapping[str, float]


@dataclass(frozen=True)
class GraspResult:
    """A stable grasp found (or why none was), with the search statistics."""

    success: bool
    grasp_type: str
    hands: tuple[HandGrasp, ...]
    contacts: tuple[GraspContact, ...]
    epsilon: float
    candidates: int
    reason: str
    elapsed_s: float


class _RimProfile:
    """A convex outline's extent along a direction n at each lateral position s along e (both
    horizontal unit vectors): the farthest point of the outline along n on the line at s."""

    def __init__(self, points: np.ndarray, n: np.ndarray, e: np.ndarray):
        along, lateral = points @ n, points @ e
        i, j = np.triu_indices(len(points), 1)  # every chord of a convex set lies inside it
        keep = np.abs(lateral[i] - lateral[j]) > 1e-9
        self._a, self._b = (along[i[keep]], lateral[i[keep]]), (along[j[keep]], lateral[j[keep]])
        self._vertices = (along, lateral)
        self.lateral_min, self.lateral_max = float(lateral.min()), float(lateral.max())

    def __call__(self, s: float) -> float:
        (a0, l0), (a1, l1) = self._a, self._b
        t = (s - l0) / (l1 - l0)
        inside = (t >= 0.0) & (t <= 1.0)
        best = float(np.max(a0[inside] + t[inside] * (a1[inside] - a0[inside]))) if inside.any() else -math.inf
        at = np.abs(self._vertices[1] - s) <= 1e-9
        return max(best, float(self._vertices[0][at].max())) if at.any() else best


def palm_squeeze(template: GraspTemplate) -> bool:
    """Whether the template's palms squeeze the object between them: with two hands the plan
    presses the palms toward each other along their normals (`Planner._press_palms`), so each
    lies flat on its side (untilted, the two normals opposed) with its contact face at the object."""
    return len(template.hands) > 1


def _distinct(poses: Sequence[Pose]) -> list[Pose]:
    """The poses in order without repeats (to 0.1 mm and 1e-4 in rotation), e.g. grid points
    that a rise above the table brought to the same place."""
    seen, out = set(), []
    for p in poses:
        key = (*np.round(p.pos, 4), *np.round(p.rot.ravel(), 4))
        if key not in seen:
            seen.add(key)
            out.append(p)
    return out


def _orthonormal(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    helper = np.array([0.0, 0.0, 1.0]) if abs(a[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    e1 = helper - np.dot(helper, a) * a
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(a, e1)


def palm_rotation(normal: np.ndarray, finger_direction: np.ndarray) -> np.ndarray:
    """Palm frame with palm normal r = `normal` (y = −r) and fingers along z = `finger_direction`."""
    y = -normal / np.linalg.norm(normal)
    z = finger_direction - np.dot(finger_direction, y) * y
    z /= np.linalg.norm(z)
    return np.column_stack([np.cross(y, z), y, z])


class GraspSearch:
    """Grasp search on one scene; IK solvers, finger chains and the query are built once."""

    def __init__(self, query: SceneQuery, config: GraspSearchConfig = GraspSearchConfig()):
        self.query = query
        self.scene = query.scene
        self.config = config
        self.robot = self.scene.robot
        self._chains = {s: finger_chains(self.scene, s) for s in self.robot.sides}
        self._ik = {s: arm_ik(self.robot, s) for s in self.robot.sides}
        self._finger_geoms = {s: frozenset(g for c in self._chains[s] for g in c.geoms) for s in self.robot.sides}
        self._hand_geoms = {s: query.hand_geoms(s) for s in self.robot.sides}
        self.rejections: dict[str, int] = {}
        self._centres: dict[tuple[str, str], tuple[np.ndarray, ...]] = {}
        self._shapes: dict[tuple[str, str], tuple[tuple[np.ndarray, np.ndarray], ...]] = {}
        self._palm_contacts: dict[str, np.ndarray] = {}
        normals = np.asarray(self.scene.object.mesh.convex_hull.face_normals)
        vertical = normals[np.abs(normals[:, 2]) < 0.1] * np.array([1.0, 1.0, 0.0])
        self._vertical_faces = vertical / np.linalg.norm(vertical, axis=1, keepdims=True) if len(vertical) else vertical
        self.seeds: dict[str, tuple[np.ndarray, ...]] = {}  # extra IK seeds per arm, tried before home
        # a last check of a kinematically stable grasp (e.g. the planner's physics check): the
        # reason it fails, or None when it passes
        self.validate: Callable[[tuple[HandGrasp, ...], TablePose], str | None] | None = None
        self._object_pose: TablePose | None = None
        self._placed: dict[str, tuple[np.ndarray, ...]] = {}  # per arm, its last collision-free grasp pose in this search

    def _reject(self, why: str) -> None:
        self.rejections[why] = self.rejections.get(why, 0) + 1

    # -- candidate palm poses ---------------------------------------------------------------
    def _side_normals(self, approach: str, object_pose: TablePose) -> list[np.ndarray]:
        """Outward normals of the approached side at `object_pose`: eight horizontal directions for
        `lateral`; for `left` and `right` the object's own vertical face that faces that way most
        (a box turned on the table is squeezed on its faces, not on its corners); the world
        direction otherwise (an edge is measured along the table's edge)."""
        rot = yaw_rotation(object_pose.yaw)
        if approach == "lateral":
            return [rot @ np.array([math.cos(a), math.sin(a), 0.0]) for a in np.linspace(0, 2 * math.pi, 8, endpoint=False)]
        if approach in ("left", "right"):
            faces = self._vertical_faces @ rot.T
            if len(faces):
                return [faces[int(np.argmax(faces @ SIDE_NORMALS[approach]))]]
        return [SIDE_NORMALS[approach]]

    def _digit_tips(self, side: str, template: GraspTemplate, values: Mapping[str, float]) -> tuple[np.ndarray | None, np.ndarray]:
        """The thumb tip (None without a thumb) and the mean tip of the fingers that take part
        (closed flexion below `curled`) with the hand at `values`, in the palm frame, by FK."""
        _, closed = self._open_hand(side, template)
        saved = self.query.configuration()
        self._set_hand(side, values)
        palm = self.query.palm_pose(side)
        tips = {f: palm.rot.T @ (p - palm.pos) for f, p in self.query.fingertip_positions(side).items()}
        self.query.set_configuration(saved)
        robot = self.robot
        taking_part = []
        for finger in robot.finger_names():
            if finger == "th":
                continue
            flexion = [closed[j] for j in robot.finger_joints(side, finger) if robot.hand_local_name(side, j)[-2:] == "J2"]
            if not flexion or flexion[0] < self.config.curled:
                taking_part.append(tips[finger])
        fingers = np.mean(taking_part, axis=0) if taking_part else np.mean([t for f, t in tips.items() if f != "th"], axis=0)
        return tips.get("th"), fingers

    def grasp_centre(self, side: str, template: GraspTemplate) -> np.ndarray:
        """Where the template closes, in the palm frame: the midpoint between the thumb tip and
        the mean tip of the fingers that take part (closed flexion below `curled`), by FK."""
        key = (side, template.name)
        if key not in self._centres:
            opened, closed = self._open_hand(side, template)
            thumb, fingers = self._digit_tips(side, template, closed)
            centre = fingers if thumb is None else 0.5 * (thumb + fingers)
            axis = np.zeros(3) if thumb is None else fingers - thumb
            norm = float(np.linalg.norm(axis))
            open_thumb, open_fingers = self._digit_tips(side, template, opened)
            span = np.zeros(3) if open_thumb is None else open_fingers - open_thumb
            self._centres[key] = (centre, axis / norm if norm > 1e-6 else np.zeros(3), centre if thumb is None else thumb, span)
        return self._centres[key][0]

    def open_span(self, side: str, template: GraspTemplate) -> np.ndarray:
        """From the thumb tip to the fingers' mean tip of the open hand, in the palm frame (zero
        without a thumb): what the open digits straddle."""
        self.grasp_centre(side, template)
        return self._centres[(side, template.name)][3]

    def closing_axis(self, side: str, template: GraspTemplate) -> np.ndarray:
        """Unit vector from the thumb tip to the fingers' mean tip in the palm frame (zero without
        a thumb): the line along which the template squeezes."""
        self.grasp_centre(side, template)
        return self._centres[(side, template.name)][1]

    def thumb_tip(self, side: str, template: GraspTemplate) -> np.ndarray:
        """The thumb tip of the closed template in the palm frame (the grasp centre without a thumb)."""
        self.grasp_centre(side, template)
        return self._centres[(side, template.name)][2]

    def palm_contact(self, side: str) -> np.ndarray:
        """The centre of the palm's contact face in the palm frame (`SceneQuery.palm_contact`)."""
        if side not in self._palm_contacts:
            self._palm_contacts[side] = self.query.palm_contact(side)
        return self._palm_contacts[side]

    def hand_shape(self, side: str, template: GraspTemplate, opened: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """The hand's collision geometry in the palm frame (`SceneQuery.hand_shape`): open and
        closed together, or the open hand only."""
        key = (side, template.name)
        if key not in self._shapes:
            saved = self.query.configuration()
            shapes = []
            for values in self._open_hand(side, template):
                self._set_hand(side, values)
                shapes.append(self.query.hand_shape(side))
            self.query.set_configuration(saved)
            self._shapes[key] = (shapes[0], (np.concatenate([p for p, _ in shapes]), np.concatenate([r for _, r in shapes])))
        return self._shapes[key][0 if opened else 1]

    def _squeeze_axis(self, approach: str, object_pose: TablePose) -> np.ndarray | None:
        """The object extent the grasp spans (the one `Planner._fits` compares with the aperture),
        as a world direction: its thickness (z) from the near or far side or from below, its
        narrower horizontal extent from above; None from a lateral side (wraps close round it)."""
        if approach in ("near", "far", "bottom"):
            return np.array([0.0, 0.0, 1.0])
        if approach == "top":
            ext = np.asarray(self.scene.object.extents, dtype=float)
            local = np.array([1.0, 0.0, 0.0]) if ext[0] <= ext[1] else np.array([0.0, 1.0, 0.0])
            return yaw_rotation(object_pose.yaw) @ local
        return None

    def candidates(self, side: str, template: GraspTemplate, object_pose: TablePose, density: int) -> list[Pose]:
        """Palm poses that put the template's grasp centre at points of the object near its
        `approach` side, in sampled orientations, most natural first (module docstring)."""
        cfg = self.config
        approach = template.approach[side]
        obj = self.scene.object
        ext = np.asarray(obj.extents, dtype=float)
        rot = yaw_rotation(object_pose.yaw)
        centre = np.array([object_pose.x, object_pose.y, self.scene.table.top_z + ext[2] / 2])
        # natural finger directions point away from the acting shoulders (their midpoint for two
        # hands: straight ahead of the body, so that the hands do not reach across each other)
        shoulder = np.mean([self.query.shoulder_position(s) for s in template.hands], axis=0)
        reach_dir = centre - shoulder
        reach_dir[2] = 0.0
        reach_dir /= max(np.linalg.norm(reach_dir), 1e-9)
        # two palms squeezing the object (`palm_squeeze`) lie flat on their sides, their contact
        # faces on the object; other grasps put their grasp centre inside it
        squeezing = palm_squeeze(template)
        grasp_centre = self.grasp_centre(side, template)
        reference = self.palm_contact(side) if squeezing else grasp_centre
        # the palm's corners about the reference (`SceneQuery.palm_extent`)
        palm_corners = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], dtype=float)
        lo_palm, hi_palm = self.query.palm_extent(side)
        palm_box = lo_palm + palm_corners * (hi_palm - lo_palm)  # palm frame
        palm_corners = palm_box - reference
        top = self.scene.table.top_z + ext[2]
        closing = self.closing_axis(side, template)
        squeeze = self._squeeze_axis(approach, object_pose)
        edge = approach in ("near", "far")  # the squeeze is vertical, across an overhang
        thumb_tip = self.thumb_tip(side, template)
        span = self.open_span(side, template)
        pads = self._pad_radii(side)
        hand_points, hand_radii = self.hand_shape(side, template)
        open_points, open_radii = self.hand_shape(side, template, opened=True)
        grid = cfg.grid * density
        turns = (cfg.edge_turns if edge else cfg.turns) * density
        down = np.array([0.0, 0.0, -1.0])
        poses: list[tuple[float, Pose]] = []
        hull = np.asarray(obj.mesh.convex_hull.vertices) @ rot.T  # object points about the centre, world axes
        faces = self._hull_planes(rot)
        for n in self._side_normals(approach, object_pose):
            e1, e2 = _orthonormal(n)
            # the object's support along n, e1, e2: exact for any shape (a disc turned by 45° is
            # still 6 cm deep, its bounding box is not)
            depth = float(np.max(hull @ n))
            span1 = float(np.max(np.abs(hull @ e1)))
            span2 = float(np.max(np.abs(hull @ e2)))
            offsets = np.linspace(-0.5, 0.5, grid) if grid > 1 else np.zeros(1)
            if edge:
                # a plate's thickness leaves nothing to sample vertically (e1 is vertical for a
                # horizontal n): lateral positions (along e2) span the part of the rim that overhangs
                # (its middle and both ends)
                rim = _RimProfile(hull[:, :2], n[:2], e2[:2])
                lo, hi = self._overhang_interval(rim, centre, n, e2)
                if hi < lo:
                    continue  # nothing overhangs far enough to reach under
            side_face = abs(n[2]) < 0.5
            for tilt in (cfg.tilts_deg if side_face and not squeezing else (0.0,)):
                t = math.radians(tilt)
                # palm normal from facing the side (tilt 0) toward facing down (+90°) or up (−90°)
                r = -n * math.cos(t) + down * math.sin(t) if side_face else -n
                r /= np.linalg.norm(r)
                f1, f2 = _orthonormal(r)
                for a in np.linspace(0, 2 * math.pi, turns, endpoint=False):
                    w = math.cos(a) * f1 + math.sin(a) * f2
                    palm_rot = palm_rotation(r, w)
                    # natural: fingers pointing away from the shoulder and, from a side, into the object
                    natural = float(np.dot(w, reach_dir)) + 0.3 * float(-w[2]) + (0.5 * float(np.dot(w, -n)) if side_face else 0.0)
                    if squeeze is not None:
                        # thumb and fingers close across the extent the grasp spans (a pinch of a
                        # disc's edge: one below, the other above, not both on its rim)
                        along = float(np.dot(palm_rot @ closing, squeeze))
                        natural += cfg.opposition_weight * abs(along)
                        if not self._straddles(palm_rot @ span, along, squeeze, hull, pads):
                            continue
                    # at an edge, the digits below the plate (the thumb when the fingers close
                    # down onto it, else the fingers) reach under the overhang
                    under = thumb_tip if squeeze is None or along >= 0.0 else 2.0 * grasp_centre - thumb_tip
                    if edge:
                        for o2 in offsets:
                            for share in cfg.edge_reach:
                                target = centre + (0.5 * (lo + hi) + o2 * (hi - lo)) * e2
                                palm = self._edge_palm(rim, centre, target, n, e2, palm_rot, grasp_centre, under, share)
                                if palm is not None:
                                    poses.append((-natural + 0.01 * abs(o2) - cfg.edge_depth_weight * share, Pose(palm, palm_rot)))
                        continue
                    hand = (hand_points @ palm_rot.T, hand_radii) if side_face else None
                    open_hand = (open_points @ palm_rot.T, open_radii)
                    # along n: the palm's contact face `palm_gap` outside the object, or the grasp
                    # centre these fractions of the depth inside the approached side
                    levels = [depth] if squeezing else [depth * (1.0 - 2.0 * inward) for inward in cfg.inward]
                    lateral = [(o2, o2 * span2) for o2 in offsets]
                    if squeezing:
                        # along the side, from the palm flush with one end of it to flush with the
                        # other: a palm flush with the end nearer the wrist keeps the wrist and the
                        # arm's flange, thicker than the palm, beyond the object
                        along = (palm_corners @ palm_rot.T) @ e2
                        first, last = -span2 - float(along.min()), span2 - float(along.max())
                        lateral = [(o2, first + (o2 + 0.5) * (last - first)) for o2 in offsets] if last > first else [(0.0, 0.0)]
                    for inward, level in zip(cfg.inward, levels):
                        for o1 in offsets:
                            for o2, along_side in lateral:
                                target = centre + level * n + o1 * span1 * e1 + along_side * e2
                                palm = target - palm_rot @ reference
                                if hand is not None:
                                    # a hand at a side face of a low object reaches below its top: raised
                                    # until it clears the table (the palm of a side grasp of a 6 cm box lies
                                    # partly above it), while what it grasps with stays at the side
                                    rise = self._table_rise(palm, *hand)
                                    if squeezing:
                                        # a squeezing palm must still cover the lower half of the side
                                        # (a palm wider than a 4.5 cm box lies on all of it)
                                        low = palm[2] + rise + float(np.min((palm_box @ palm_rot.T)[:, 2]))
                                        if low > top - 0.5 * ext[2]:
                                            continue
                                    elif target[2] + rise > top:
                                        continue  # the grasp centre would be above the object
                                    palm = palm + np.array([0.0, 0.0, rise])
                                    if squeezing:
                                        # then moved along n until the open hand touches the object, `palm_gap`
                                        # short of it; the palm must be what touches (a wrist thicker than the
                                        # palm, beside the side, would hold it off)
                                        touch = self._first_contact(palm - centre, *open_hand, faces, n)
                                        palm_touch = self._first_contact(palm - centre, palm_box @ palm_rot.T, np.zeros(len(palm_box)), faces, n)
                                        if touch > palm_touch + cfg.contact_tolerance:
                                            continue
                                        palm = palm + (touch + cfg.palm_gap) * n
                                elif palm[2] < self.scene.table.top_z + 0.01 and not self._beyond_table_edge(palm):
                                    continue  # the palm would be inside the table
                                poses.append((-natural + 0.01 * (abs(o1) + abs(o2)) + 0.02 * inward, Pose(palm, palm_rot)))
        poses.sort(key=lambda item: item[0])
        return _distinct([p for _, p in poses])

    def _hull_planes(self, rot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The object's convex hull as half-spaces a_k · x ≤ b_k about its centre, world axes."""
        hull = self.scene.object.mesh.convex_hull
        normals = np.asarray(hull.face_normals) @ rot.T
        offsets = np.einsum("ij,ij->i", normals, np.asarray(hull.vertices)[np.asarray(hull.faces)[:, 0]] @ rot.T)
        return normals, offsets

    @staticmethod
    def _first_contact(palm: np.ndarray, points: np.ndarray, radii: np.ndarray, planes: tuple[np.ndarray, np.ndarray],
                       n: np.ndarray) -> float:
        """How far along `n` from `palm` (about the object's centre) a hand coming in along −n
        first touches the object: the largest t at which one of its balls (centre c = palm + p_i
        + t n, radius r_i) meets the hull a_k · x ≤ b_k, i.e. a_k · c − b_k < r_i for every k
        (the planes pushed out by r_i: exact on faces, early by up to r_i(√2 − 1) at edges).
        Per ball the blocked t form the interval where all k hold; −inf when no ball is ever
        blocked."""
        normals, offsets = planes
        rate = normals @ n  # (k,)
        level = (palm + points) @ normals.T - offsets - radii[:, None]  # (i, k): a_k·c_i − b_k − r_i at t = 0
        with np.errstate(divide="ignore", invalid="ignore"):
            bound = -level / rate  # where each term crosses zero
        upper = np.where(rate > 1e-12, bound, np.inf).min(axis=1)
        lower = np.where(rate < -1e-12, bound, -np.inf).max(axis=1)
        parallel_free = ((np.abs(rate) <= 1e-12) & (level >= 0.0)).any(axis=1)
        blocked = (lower < upper) & ~parallel_free
        return float(upper[blocked].max()) if blocked.any() else -math.inf

    def _pad_radii(self, side: str) -> float:
        """The thumb's distal pad radius plus the mean of the fingers' (m): how much wider than an
        object the open thumb and fingertips must be apart to pass around it."""
        m = self.query.model
        radius = {c.name: float(m.geom_size[c.distal_geom][0]) for c in self._chains[side]}
        fingers = [r for f, r in radius.items() if f != "th"]
        return radius.get("th", 0.0) + (float(np.mean(fingers)) if fingers else 0.0)

    @staticmethod
    def _straddles(span: np.ndarray, along: float, squeeze: np.ndarray, hull: np.ndarray, pads: float) -> bool:
        """Whether the open thumb and fingertips, `span` apart (world), lie on either side of the
        object across the extent the grasp spans: vertically (the squeeze axis), on the same sides
        as when closed (`along`: the closed closing axis along the squeeze), farther apart than its
        thickness plus the pads; from above, horizontally, farther apart than the object is wide
        along their line. A pair that cannot pass around the object cannot close on its far side."""
        if abs(squeeze[2]) > 0.5:
            gap = float(np.dot(span, squeeze))
            thickness = float(np.ptp(hull @ squeeze))
            return gap * along > 0.0 and abs(gap) >= thickness + pads
        level = span - np.dot(span, [0.0, 0.0, 1.0]) * np.array([0.0, 0.0, 1.0])
        width = float(np.linalg.norm(level))
        if width < 1e-9:
            return False
        return width >= float(np.ptp(hull @ (level / width))) + pads

    def _table_rise(self, palm: np.ndarray, points: np.ndarray, radii: np.ndarray) -> float:
        """How far a hand at `palm` must rise so that every ball of its shape (`hand_shape`, `points`
        turned into world axes about the palm) that lies over the table top is `table_clearance`
        above it; 0 when it is already."""
        t = self.scene.table
        world = palm + points
        over = ((world[:, 0] >= t.near_edge_x - radii) & (world[:, 0] <= t.far_edge_x + radii)
                & (world[:, 1] >= t.right_edge_y - radii) & (world[:, 1] <= t.left_edge_y + radii))
        if not over.any():
            return 0.0
        return max(0.0, float(np.max(t.top_z + self.config.table_clearance - (world[over, 2] - radii[over]))))

    def _beyond_table_edge(self, point: np.ndarray) -> bool:
        return not bool(self.scene.table.contains(point[:2])[0])

    def _table_exit(self, point: np.ndarray, n: np.ndarray) -> float:
        """How far from `point` along the horizontal direction `n` the table top ends."""
        t = self.scene.table
        exits = []
        if abs(n[0]) > 1e-9:
            exits.append(((t.far_edge_x if n[0] > 0 else t.near_edge_x) - point[0]) / n[0])
        if abs(n[1]) > 1e-9:
            exits.append(((t.left_edge_y if n[1] > 0 else t.right_edge_y) - point[1]) / n[1])
        return float(min(exits)) if exits else math.inf

    def _overhang(self, rim: _RimProfile, centre: np.ndarray, n: np.ndarray, e: np.ndarray, s: float) -> float:
        """The object's overhang beyond the table edge along `n` at lateral position `s` (along
        `e`, from the object's centre); -inf off the object."""
        return rim(s) - self._table_exit(centre + s * e, n)

    def _reaches_under(self, overhang: float) -> bool:
        """Whether digits below the plate fit under an overhang this long: `edge_clearance` from the
        table edge and at least half that in from the rim."""
        return overhang > 1.5 * self.config.edge_clearance

    def _overhang_interval(self, rim: _RimProfile, centre: np.ndarray, n: np.ndarray, e: np.ndarray) -> tuple[float, float]:
        """The lateral positions where the digits below can reach under the object (lo > hi: nowhere)."""
        ok = [float(v) for v in np.linspace(rim.lateral_min, rim.lateral_max, 41)
              if self._reaches_under(self._overhang(rim, centre, n, e, float(v)))]
        return (min(ok), max(ok)) if ok else (0.0, -1.0)

    def _edge_palm(self, rim: _RimProfile, centre: np.ndarray, target: np.ndarray, n: np.ndarray, e: np.ndarray,
                   palm_rot: np.ndarray, grasp_centre: np.ndarray, under: np.ndarray, share: float) -> np.ndarray | None:
        """The palm position that puts the grasp centre at `target` (the plate's mid-plane) shifted
        along `n` until the digits below the plate are `share` of the local overhang in from the
        rim, with `edge_clearance` from the table edge; None where the overhang is too small."""
        palm = target - palm_rot @ grasp_centre
        below = palm + palm_rot @ under
        s = float(np.dot(below - centre, e))  # the lateral position of the digits below
        overhang = self._overhang(rim, centre, n, e, s)
        if not self._reaches_under(overhang):
            return None
        inset = min(share * overhang, overhang - self.config.edge_clearance)
        return palm + (rim(s) - inset - float(np.dot(below - centre, n))) * n

    # -- evaluation -----------------------------------------------------------------------------
    def _open_hand(self, side: str, template: GraspTemplate) -> tuple[dict[str, float], dict[str, float]]:
        closed = {j: 0.0 for j in self.robot.finger_joints(side)}
        for local, value in template.configurations[side].items():
            closed[self.robot.hand_joint(side, local)] = float(value)
        if side in template.open_configurations:  # the template's own open hand
            opened = dict.fromkeys(closed, 0.0)
            for local, value in template.open_configurations[side].items():
                opened[self.robot.hand_joint(side, local)] = float(value)
            return opened, closed
        opened = {}
        for joint, value in closed.items():
            local = self.robot.hand_local_name(side, joint)
            # flexion opens (fingers J2–J0, thumb J3–J0); spread (J3, LFJ4) and thumb rotation (THJ4) stay
            flexion = local[-2:] in ("J2", "J1", "J0") or (local.startswith("TH") and local != "THJ4")
            opened[joint] = value * self.config.open_fraction if flexion else value
        return opened, closed

    def _set_hand(self, side: str, values: Mapping[str, float]) -> None:
        set_hand(self.query, self._chains[side], values)

    def _place_hand(self, side: str, palm: Pose, opened: Mapping[str, float]) -> tuple[np.ndarray, np.ndarray, Pose] | None:
        cfg = self.config
        if np.linalg.norm(palm.pos - self.query.shoulder_position(side)) > cfg.reach_radius:
            self._reject("out of reach")
            return None
        ik = self._ik[side]
        self._set_hand(side, opened)

        def free_at_palm(q: np.ndarray) -> bool:
            # the opened hand at the grasp pose touches nothing yet (the pre-grasp pose)
            self.query.set_arm(side, q)
            return not self.query.in_collision(tolerance=self.config.contact_tolerance)

        grasp = None
        # the caller's seeds (e.g. where the hand just was), the arm pose of the last placed candidate
        # of this search (its neighbours come next: a local solver finds their arm poses from there),
        # then home with seeded random restarts
        for seed in [*self.seeds.get(side, ()), *self._placed.get(side, ()), None]:
            grasp = ik.solve(palm, seed=seed, restarts=0 if seed is not None else cfg.ik_restarts, rng=np.random.default_rng(0), accept=free_at_palm)
            if grasp.success:
                break
        if not grasp.success:
            self._reject("no collision-free arm pose")
            return None
        self._placed[side] = (grasp.q,)
        approach = Pose(palm.pos + palm.rot[:, 1] * cfg.clearance, palm.rot)  # back along -r = +y_palm

        def free_at_approach(q: np.ndarray) -> bool:
            self.query.set_arm(side, q)
            return not self.query.in_collision()

        back = ik.solve(approach, seed=grasp.q, accept=free_at_approach)
        if not back.success:
            self._reject("no free approach")
            return None
        self.query.set_arm(side, grasp.q)
        return grasp.q, back.q, approach

    def _evaluate(self, template: GraspTemplate, palms: Mapping[str, Pose]) -> tuple[float, tuple[GraspContact, ...], list[HandGrasp]] | None:
        hands = []
        placed = {}
        for side in template.hands:
            opened, closed = self._open_hand(side, template)
            placement = self._place_hand(side, palms[side], opened)
            if placement is None:
                return None
            placed[side] = (placement, opened, closed)
        for side in template.hands:  # both arms are placed: now close the fingers
            (arm_q, _, _), _, _ = placed[side]
            self.query.set_arm(side, arm_q)
        for side in template.hands:
            (arm_q, back_q, approach), opened, closed = placed[side]
            hand = close_fingers(self.query, self._chains[side], opened, closed, tolerance=self.config.contact_tolerance * 0.5)
            hands.append(HandGrasp(side, palms[side], approach, tuple(map(float, arm_q)), tuple(map(float, back_q)),
                                   dict(opened), dict(hand.joint_values)))
        allowed = frozenset().union(*(self._hand_geoms[s] for s in template.hands))
        # the closed hand may press into the object a little, but must not touch the table
        if self.query.in_collision(allow_object=allowed, object_tolerance=self.config.contact_tolerance):
            self._reject("closed hand collides")
            return None
        contacts = grasp_contacts(self.query, template.hands, self.config.contact_tolerance)
        if len(contacts) < 2:
            self._reject("fewer than 2 contacts")
            return None
        eps = grasp_epsilon(self.query, contacts, template.hand_friction)
        if eps < self.config.min_epsilon:
            self._reject("no force closure")
            return None
        if not carries_weight(self.query, contacts, template.hand_friction):
            self._reject("cannot carry the weight")
            return None
        if self.validate is not None and self._object_pose is not None:
            why = self.validate(tuple(hands), self._object_pose)
            self.query.set_object(self._object_pose)
            if why is not None:
                self._reject(why)
                return None
        return eps, contacts, hands

    def search(self, template: GraspTemplate, object_pose: TablePose, started: float | None = None, limit: int | None = None) -> GraspResult:
        """The first stable grasp of `template` for the object at `object_pose` (module docstring),
        trying at most `limit` candidates (default: the configuration's `max_candidates`)."""
        limit = self.config.max_candidates if limit is None else min(limit, self.config.max_candidates)
        started = time.perf_counter() if started is None else started
        self.query.set_object(object_pose)
        self._object_pose = object_pose
        self._placed = {}
        home = self.scene.home_configuration()
        tried = 0
        for density in range(1, self.config.refinements + 2):
            per_hand = {side: self.candidates(side, template, object_pose, density) for side in template.hands}
            lead = template.hands[0]
            mirror = self._side_normals(template.approach[lead], object_pose)[0]  # the lead's side: what the hands are mirrored across
            for i, palm in enumerate(per_hand[lead]):
                if tried >= limit or time.perf_counter() - started > self.config.time_limit_s:
                    return GraspResult(False, template.name, (), (), 0.0, tried, f"no stable grasp among {tried} candidates (budget)", time.perf_counter() - started)
                tried += 1
                self.query.set_configuration(home)
                palms = {lead: palm}
                for other in template.hands[1:]:
                    # the other hand mirrors the lead's palm through the object's vertical plane
                    palms[other] = self._mirror_palm(palm, object_pose, mirror) if i < len(per_hand[other]) else per_hand[other][0]
                result = self._evaluate(template, palms)
                if result is not None:
                    eps, contacts, hands = result
                    return GraspResult(True, template.name, tuple(hands), contacts, eps, tried, "", time.perf_counter() - started)
        return GraspResult(False, template.name, (), (), 0.0, tried, f"no stable grasp among {tried} candidates", time.perf_counter() - started)

    def _mirror_palm(self, palm: Pose, object_pose: TablePose, normal: np.ndarray) -> Pose:
        """The other hand's palm pose, mirrored through the vertical plane through the object's
        centre with horizontal normal `normal` (the squeezed sides' normal). The other hand is the
        mirror model (reflected through its palm's x = 0 plane, D), so its palm rotation is M R D
        with M = I − 2 n nᵀ the world mirror: its points M(p + R g) = p' + R' D g."""
        n = np.array([normal[0], normal[1], 0.0]) / np.linalg.norm(normal[:2])
        world_mirror = np.eye(3) - 2.0 * np.outer(n, n)
        palm_mirror = np.diag([-1.0, 1.0, 1.0])
        centre = np.array([object_pose.x, object_pose.y, palm.pos[2]])
        pos = centre + world_mirror @ (palm.pos - centre)
        return Pose(pos, world_mirror @ palm.rot @ palm_mirror)


def search_grasps(
    query: SceneQuery,
    templates: Sequence[GraspTemplate],
    object_pose: TablePose,
    config: GraspSearchConfig = GraspSearchConfig(),
) -> GraspResult:
    """Try grasp templates in order; the first stable grasp wins (§4.6)."""
    started = time.perf_counter()
    search = GraspSearch(query, config)
    last = GraspResult(False, "", (), (), 0.0, 0, "no grasp types to try", 0.0)
    total = 0
    for template in templates:
        result = search.search(template, object_pose, started)
        total += result.candidates
        if result.success:
            return result
        last = result
    return GraspResult(False, last.grasp_type, (), (), 0.0, total, last.reason, time.perf_counter() - started)


def template_from_grasp_type(grasp_type: GraspType, hand_friction: float = HAND_FRICTION) -> GraspTemplate:
    """A database grasp type (`pregrasp.knowledge.schema.GraspType`) as a search template."""
    return GraspTemplate(
        name=grasp_type.name,
        hands=grasp_type.hand_names,
        configurations={hand: dict(values) for hand, values in grasp_type.configurations.items()},
        approach=dict(grasp_type.approach),
        hand_friction=hand_friction,
        open_configurations={hand: dict(values) for hand, values in grasp_type.open_configurations.items()},
    )
