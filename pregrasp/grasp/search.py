"""Final grasp search (paper §4.6, §5.4): adapt template grasps to the object where it lies.

A grasp template gives, per hand, a hand configuration c_g and the object side the hand comes
from. Candidate palm poses put the template's *grasp centre* (where its thumb and fingers meet,
by forward kinematics of c_g) at points of the object near that side — on a grid over the side
centred on the object's centre of mass (along its own axes from above), at fractions of the
object's own chord there (its collision parts, so a thin handle is not taken for the hull's
cone); at an edge (near or far side), with the digits that end below the plate at shares of the
object's overhang beyond the table edge in from its rim — with hand orientations sampled around
it (the palm normal tilted from facing the side toward facing down or up, and turned about
itself), the most natural first: fingers pointing away from the shoulder. Along the closing axis
the hand then moves so that the open thumb clears the object and the closed one reaches it: a
thumb that stays put while the fingers close (top_grasp) waits at the object's side, whatever
the object's width. A power grasp (`palm_hold`) instead puts the object's middle under the palm
at that palm-frame point and moves the hand along the palm normal until the palm rests on the
object, when it can: from a side, the side must be at least as tall as the palm is wide
(else the digits hold it, as without `palm_hold`). For each candidate:

1. the arm IK must reach the palm pose and the approach pose `clearance` back along the palm
   normal, with the arm, palm and (at the approach) the whole hand free of collisions;
2. the fingers start from the template's open configuration (default: a copy of c_g with the
   flexion scaled by `open_fraction`) and close
   along the template's direction until they touch (`pregrasp.grasp.closing`);
3. the grasp holds the object with the template's digits (`holds_with`: e.g. a pinch's thumb
   touches it), and it is stable when the Ferrari–Canny epsilon of the contacts (real finger and object
   geometry, `pregrasp.grasp.contacts`) exceeds `min_epsilon` and the contact forces can carry
   the object's weight, with nothing but the hand's contacts touching the object.

When a pass over the samples finds no stable grasp, the sampling is refined (twice as many
positions and angles) up to `refinements` times (§5.4: "denser sampling").
"""

from __future__ import annotations

import hashlib
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import mujoco
import numpy as np

from pregrasp.adapt.preshapes import HAND_FRICTION  # the hand's friction μ the grasps are rated with
from pregrasp.adapt.starting_poses import object_frame
from pregrasp.grasp.closing import close_fingers
from pregrasp.knowledge.schema import GraspType
from pregrasp.grasp.contacts import GraspContact, carries_weight, grasp_contacts, grasp_epsilon
from pregrasp.grasp.hand_shell import HandShell, ObstacleShell, face_planes
from pregrasp.world.kinematics import Pose, SceneQuery, arm_ik, finger_chains, set_hand
from pregrasp.world.scene import OBJECT_BODY, TablePose, yaw_rotation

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
    # a power grasp: the palm rests on the object, whose middle lies under the palm at (x, z) of
    # the palm frame (m); None: the object is held between the thumb's and fingers' pads
    palm_hold: tuple[float, float] | None = None
    # the digits it holds with: on every hand, for each group one of its parts touches (`held_with`)
    holds_with: tuple[tuple[str, ...], ...] = ()


@dataclass(frozen=True)
class GraspSearchConfig:
    min_epsilon: float = 0.01
    contact_tolerance: float = 2e-3
    clearance: float = 0.06
    open_fraction: float = 0.3
    inward: tuple[float, ...] = (0.1, 0.5)  # grasp centre this fraction of the object's local chord inside the approached side
    # near/far side: the digits below the plate (thumb or fingers) reach this share of the object's
    # overhang beyond the table edge in from its rim, the deepest first
    edge_reach: tuple[float, ...] = (0.4, 0.25)
    edge_turns: int = 16  # turns about the palm normal at an edge (it samples no vertical offsets: a plate is thin)
    edge_clearance: float = 0.006  # m: the digits below stay this far beyond the table edge
    edge_depth_weight: float = 0.1  # ordering: weight of the reach share against the orientation's naturalness
    table_clearance: float = 0.004  # m: a hand at a side face is raised until its lowest point is this far above the table
    palm_gap: float = 0.001  # m: a squeezing palm's open hand this far from the object (within `contact_tolerance`: it counts as a contact)
    tilts_deg: tuple[float, ...] = (0.0, 45.0, 90.0, -45.0, -90.0)
    curled: float = 1.2  # rad of J2 flexion: a finger curled this far takes no part in the grasp
    turns: int = 8
    opposition_weight: float = 1.5  # ordering: weight of the closing axis' alignment with the spanned extent
    grid: int = 3
    refinements: int = 1
    reach_radius: float = 1.10
    lead_solutions: int = 3  # two hands: arm poses of the lead hand tried when the other arm has none beside it (`_evaluate`)
    ik_restarts: int = 4  # seeded random restarts of the arm IK from home (a local solver: from home the elbow of a low side grasp ends in the torso)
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
    object_pose: TablePose | None = None  # where the object lay for the search that found the grasp


@dataclass
class _FailedPrefix:
    """The first `count` candidates of a search's sequence, each found unstable by kinematics
    alone (or unreachable, or in collision), and what evaluating them left behind: each arm's last
    collision-free grasp pose (`GraspSearch._placed`, the next candidate's IK seed) and the
    rejections they added. Evaluation is deterministic, so a search of the same sequence skips them."""

    count: int
    placed: dict[str, tuple[np.ndarray, ...]]
    rejections: dict[str, int]


@dataclass(frozen=True)
class PreferredGrasp:
    """A grasp tried before any candidate of its type: its palm poses in the object's table frame
    (origin at the object's x, y on z = 0, turned by its yaw). The closed loop passes the grasp of
    the plan it executes, so that a re-plan where the object lies a few mm from the plan's
    prediction checks that grasp first instead of searching anew (a search there may find none:
    Table 2, a dictionary 0.2 mm from its predicted landing was slid again)."""

    grasp_type: str
    palms: Mapping[str, Pose]
    planned: Mapping[str, Pose] | None = None  # the palms in the world as planned, tried second

    @staticmethod
    def from_world(grasp_type: str, palms: Mapping[str, Pose], object_pose: TablePose, keep_planned: bool = False) -> PreferredGrasp:
        """From palms in the world for the object at `object_pose`; `keep_planned` also tries
        the palms where they are (a plan checks in physics the grasp found at a slide's goal
        where the slide leaves the object, without moving it along)."""
        to_object = object_frame(object_pose, 0.0).inverse()
        return PreferredGrasp(grasp_type, {s: to_object.compose(p) for s, p in palms.items()}, dict(palms) if keep_planned else None)

    def at(self, object_pose: TablePose) -> dict[str, Pose]:
        """The palm poses in the world for the object at `object_pose`."""
        frame = object_frame(object_pose, 0.0)
        return {s: frame.compose(p) for s, p in self.palms.items()}

    def tries(self, object_pose: TablePose) -> list[dict[str, Pose]]:
        """The palm poses to try, in order: moved with the object to `object_pose`, then as planned."""
        return [self.at(object_pose), *([dict(self.planned)] if self.planned is not None else [])]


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


def _orthonormal(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    helper = np.array([0.0, 0.0, 1.0]) if abs(a[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    e1 = helper - np.dot(helper, a) * a
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(a, e1)


def palm_squeeze(template: GraspTemplate) -> bool:
    """Whether the template's palms squeeze the object between them: with two hands the plan
    presses the palms toward each other along their normals (`Planner._press_palms`), so each
    lies flat on its side (untilted, the two normals opposed) with the open hand at the object."""
    return len(template.hands) > 1


ARMS_CANNOT_LIFT = "cannot lift (IK)"  # a validation's verdict on the arm poses by kinematics alone (`GraspSearch._evaluate`)
CHECKS_USED_UP = "physics check budget used up"  # a validation that can check no more grasps: the search ends (`GraspSearch.search`)
NO_FREE_APPROACH = "no free approach"  # the opened hands at their approach poses collide
NOT_HELD_WITH = "a digit it holds with is not in contact"  # `held_with` fails
KEPT_FAILURE_PREFIXES = 64  # searches whose kinematic failures a search keeps (`GraspSearch._FailedPrefix`)
KEPT_CANDIDATE_LISTS = 64  # candidate lists a search keeps (`GraspSearch._kept_candidates`): the poses of a plan and the next
PROUD_SQUEEZE_RANK = 100.0  # added to the rank of a squeezing palm whose wrist or thenar touches first (`_squeeze_palms`): after all others


def held_with(template: GraspTemplate, contacts: Sequence[GraspContact]) -> bool:
    """Whether the contacts hold the object with the template's digits: on every hand, for each
    group of `template.holds_with` one of the group's parts touches. A fingertip pressing a thin
    object's narrow side can give force closure on paper and push the object away in physics;
    a pinch must have its thumb on a face."""
    for side in template.hands:
        parts = {c.part for c in contacts if c.side == side}
        if not all(parts.intersection(group) for group in template.holds_with):
            return False
    return True


def _distinct(poses: Sequence[Pose]) -> list[Pose]:
    """The poses in order without repeats (to 0.1 mm and 1e-4 in rotation), e.g. grid heights
    that a rise above the table brought to the same place."""
    seen, out = set(), []
    for p in poses:
        key = (*np.round(p.pos, 4), *np.round(p.rot.ravel(), 4))
        if key not in seen:
            seen.add(key)
            out.append(p)
    return out


def palm_rotation(normal: np.ndarray, finger_direction: np.ndarray) -> np.ndarray:
    """Palm frame with palm normal r = `normal` (y = −r) and fingers along z = `finger_direction`."""
    y = -normal / np.linalg.norm(normal)
    z = finger_direction - np.dot(finger_direction, y) * y
    z /= np.linalg.norm(z)
    return np.column_stack([np.cross(y, z), y, z])


@dataclass(frozen=True)
class _Polytopes:
    """Convex polytopes {x : A x + b ≤ 0} (rows of A unit normals), their face rows stacked:
    polytope k owns the rows from `starts[k]` to the next start."""

    planes: np.ndarray  # (faces, 4): A | b
    starts: np.ndarray  # (polytopes,)


def _part_planes(parts: Sequence, rot: np.ndarray, centre: np.ndarray) -> _Polytopes:
    """Each convex collision part's faces in the world, for the object turned by `rot` about `centre`."""
    equations = [face_planes(np.asarray(part.vertices) @ rot.T + centre) for part in parts]
    return _Polytopes(np.concatenate(equations), np.cumsum([0] + [len(e) for e in equations[:-1]]))


def _line_intervals(parts: _Polytopes, points: np.ndarray, d: np.ndarray, radii: np.ndarray | float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Where the lines p + t·d (one per row of `points`) run inside each polytope grown by
    `radii`: A(p + t d) + b ≤ r for every face, an interval [lo, hi] of t per line and polytope,
    arrays (points, polytopes) (lo > hi: the line misses it). With s = A p + b − r and a = A d
    (one per face, the lines share d): t ≤ −s/a on the faces the lines leave through (a > 0),
    t ≥ −s/a on those they enter through (a < 0), and s ≤ 0 on the faces parallel to them.
    Every bound is one product: −s/a = [p, 1, r] · [−A/a, −b/a, 1/a], with the faces' columns
    ordered leaving first, then entering, each by polytope (a jug's 3 parts of 1146 faces: 5.4×
    faster than masking every face, hits the same and bounds within 2e-14 on 316 calls)."""
    normals, offsets = parts.planes[:, :3], parts.planes[:, 3]
    count = len(parts.starts)
    owner = np.repeat(np.arange(count), np.diff(np.append(parts.starts, len(normals))))
    a = normals @ d
    leave, enter = np.flatnonzero(a > 1e-12), np.flatnonzero(a < -1e-12)
    faces = np.concatenate([leave, enter])
    slope = -1.0 / a[faces]
    bounds = np.concatenate([normals[faces] * slope[:, None], (offsets[faces] * slope)[:, None], -slope[:, None]], axis=1)
    r = np.broadcast_to(np.asarray(radii, dtype=float), (len(points),))
    t = np.concatenate([points, np.ones((len(points), 1)), r[:, None]], axis=1) @ bounds.T  # (points, faces) of −s/a
    hi = _reduce_by_part(np.minimum, t[:, :len(leave)], owner[leave], count, math.inf)
    lo = _reduce_by_part(np.maximum, t[:, len(leave):], owner[enter], count, -math.inf)
    parallel = np.flatnonzero(np.abs(a) <= 1e-12)
    if len(parallel):
        s = points @ normals[parallel].T + (offsets[parallel][None, :] - r[:, None])
        outside = _reduce_by_part(np.maximum, s, owner[parallel], count, -math.inf) > 0.0
        lo, hi = np.where(outside, math.inf, lo), np.where(outside, -math.inf, hi)
    return lo, hi


def _reduce_by_part(ufunc: np.ufunc, values: np.ndarray, owners: np.ndarray, count: int, empty: float) -> np.ndarray:
    """`ufunc` over each polytope's columns of `values` (columns grouped by `owners`, ascending):
    (rows, count), `empty` for a polytope with no column (no face bounds it that way)."""
    out = np.full((len(values), count), empty)
    present = np.unique(owners)
    if len(present):
        out[:, present] = ufunc.reduceat(values, np.searchsorted(owners, present), axis=1)
    return out


def _chords(parts: _Polytopes, centre: np.ndarray, n: np.ndarray, lateral: Sequence[tuple[np.ndarray, tuple[float, float]]]) -> dict[tuple[float, float], tuple[float, float]]:
    """Where the line through each lateral point (about `centre`) along the side normal `n` enters
    and leaves the object's collision parts (`_part_planes`): {key: (entry, exit)} as coordinates
    along n from the centre, entry the larger; points that miss the object are left out (a grasp
    centre there would close on air). The parts, not the hull: a tapered handle is thinner than
    the hull's cone from knob to barrel."""
    points = centre + np.array([p for p, _ in lateral]).reshape(-1, 3)
    lo, hi = _line_intervals(parts, points, n)
    hit = lo <= hi
    entry = np.where(hit, hi, -math.inf).max(axis=1)
    leave = np.where(hit, lo, math.inf).min(axis=1)
    return {key: (float(entry[k]), float(leave[k])) for k, (_, key) in enumerate(lateral) if entry[k] > -math.inf}


def _exit_shift(parts: _Polytopes, points: np.ndarray, radii: np.ndarray, u: np.ndarray) -> float:
    """The least shift δ such that every sphere (centres `points`, `radii`) moved by −δ·u lies
    outside every collision part: the upper end, over spheres and parts, of the interval of δ in
    which the line p − δu runs inside the part grown by the radius; −inf when none meets a part."""
    return float(_exit_shifts(parts, np.asarray(points)[None], radii, u)[0])


def _inside_shifts(parts: _Polytopes, points: np.ndarray, radii: np.ndarray, u: np.ndarray) -> np.ndarray:
    """For each placement of spheres (`points` (placements, spheres, 3)), the least shift δ ≥ 0
    back along −u that takes the spheres now inside a collision part out of it (0 when none is
    inside; spheres beyond or before the object along u are not moved)."""
    count, spheres = points.shape[:2]
    lo, hi = _line_intervals(parts, points.reshape(-1, 3), -u, np.tile(np.asarray(radii, dtype=float), count))
    inside = (lo <= 0.0) & (hi >= 0.0)
    return np.where(inside, hi, 0.0).reshape(count, -1).max(axis=1)


def _exit_shifts(parts: _Polytopes, points: np.ndarray, radii: np.ndarray, u: np.ndarray) -> np.ndarray:
    """`_exit_shift` for each of several placements of the same spheres: `points` (placements,
    spheres, 3) → (placements,)."""
    count, spheres = points.shape[:2]
    lo, hi = _line_intervals(parts, points.reshape(-1, 3), -u, np.tile(np.asarray(radii, dtype=float), count))
    return np.where(lo <= hi, hi, -math.inf).reshape(count, -1).max(axis=1)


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
        self._thumbs: dict[tuple[str, str], tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]] = {}
        self._palm_faces: dict[str, np.ndarray] = {}
        self.seeds: dict[str, tuple[np.ndarray, ...]] = {}  # extra IK seeds per arm, tried before home
        # a last check of a kinematically stable grasp (e.g. the planner's physics check): the
        # reason it fails, or None when it passes
        self.validate: Callable[[tuple[HandGrasp, ...], TablePose], str | None] | None = None
        self._object_pose: TablePose | None = None
        self._shells: dict[tuple, HandShell] = {}
        self._obstacles = ObstacleShell(query)
        normals = np.asarray(self.scene.object.mesh.convex_hull.face_normals)
        vertical = normals[np.abs(normals[:, 2]) < 0.1] * np.array([1.0, 1.0, 0.0])
        self._vertical_faces = vertical / np.linalg.norm(vertical, axis=1, keepdims=True) if len(vertical) else vertical
        self._placed: dict[str, tuple[np.ndarray, ...]] = {}  # per arm, its last collision-free grasp pose in this search
        self._candidate_lists: dict[tuple, tuple[Pose, ...]] = {}  # `_kept_candidates`, oldest first
        self.preferred: PreferredGrasp | None = None  # tried first by `search` for its grasp type
        self._failed_prefixes: dict[bytes, _FailedPrefix] = {}  # `_prefix_key`, oldest first

    def _reject(self, why: str) -> None:
        self.rejections[why] = self.rejections.get(why, 0) + 1

    # -- candidate palm poses ---------------------------------------------------------------
    def _side_normals(self, approach: str, object_pose: TablePose) -> list[np.ndarray]:
        """Outward normals of the approached side at `object_pose`: eight horizontal directions for
        `lateral`; for `left` and `right` the object's own vertical hull face that faces that way
        most (a box turned on the table is squeezed on its faces, not on its corners); the world
        direction otherwise (an edge is measured along the table's edge)."""
        rot = yaw_rotation(object_pose.yaw)
        if approach == "lateral":
            return [rot @ np.array([math.cos(a), math.sin(a), 0.0]) for a in np.linspace(0, 2 * math.pi, 8, endpoint=False)]
        if approach in ("left", "right") and len(self._vertical_faces):
            faces = self._vertical_faces @ rot.T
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

    def palm_contact(self, side: str) -> np.ndarray:
        """The middle of the palm's contact face (`palm_face`) in the palm frame: what a squeezing
        palm presses on the object."""
        face = self.palm_face(side)
        return np.array([0.5 * (face[:, 0].min() + face[:, 0].max()), face[:, 1].min(), 0.5 * (face[:, 2].min() + face[:, 2].max())])

    def thumb_spheres(self, side: str, template: GraspTemplate) -> tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]:
        """The thumb's collision capsules as chains of spheres (centres in the palm frame, radii;
        spaced at most a radius apart along each axis), in the template's open and closed hand."""
        key = (side, template.name)
        if key not in self._thumbs:
            model, data = self.query.model, self.query.data
            thumb = [c for c in self._chains[side] if c.name == "th"]
            saved = self.query.configuration()
            out = []
            for values in self._open_hand(side, template):
                self._set_hand(side, values)
                palm = self.query.palm_pose(side)
                centres, radii = [], []
                for geom in (g for c in thumb for g in c.geoms if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE):
                    radius, half = float(model.geom_size[geom][0]), float(model.geom_size[geom][1])
                    axis = data.geom_xmat[geom].reshape(3, 3)[:, 2]
                    for t in np.linspace(-half, half, int(math.ceil(2.0 * half / radius)) + 1):
                        centres.append(palm.rot.T @ (data.geom_xpos[geom] + t * axis - palm.pos))
                        radii.append(radius)
                out.append((np.array(centres).reshape(-1, 3), np.array(radii)))
            self.query.set_configuration(saved)
            self._thumbs[key] = (out[0], out[1])
        return self._thumbs[key]

    def palm_face(self, side: str) -> np.ndarray:
        """Points (palm frame, 5 x 5 per box) on the palm side of the palm's collision boxes: the
        face a power grasp rests on the object."""
        if side not in self._palm_faces:
            model, data = self.query.model, self.query.data
            palm_body = model.body(self.robot.palm_body(side)).id
            palm = self.query.palm_pose(side)
            points = []
            for geom in self._hand_geoms[side]:
                if model.geom_bodyid[geom] != palm_body or model.geom_type[geom] != mujoco.mjtGeom.mjGEOM_BOX:
                    continue
                rot = palm.rot.T @ data.geom_xmat[geom].reshape(3, 3)  # box axes in the palm frame
                half = model.geom_size[geom]
                k = int(np.argmax(np.abs(rot[1, :])))  # the box axis along the palm's y (−normal)
                sign = -np.sign(rot[1, k])  # its end toward −y: the palm side
                a, b = [i for i in range(3) if i != k]
                centre = palm.rot.T @ (data.geom_xpos[geom] - palm.pos)
                for u in np.linspace(-1.0, 1.0, 5):
                    for v in np.linspace(-1.0, 1.0, 5):
                        points.append(centre + rot @ (sign * half[k] * np.eye(3)[k] + u * half[a] * np.eye(3)[a] + v * half[b] * np.eye(3)[b]))
            self._palm_faces[side] = np.array(points).reshape(-1, 3)
        return self._palm_faces[side]

    def palm_width(self, side: str) -> float:
        """The palm face's smaller extent (m, across or along the fingers, `palm_face`)."""
        face = self.palm_face(side)
        return float(min(np.ptp(face[:, 0]), np.ptp(face[:, 2])))

    def closing_axis(self, side: str, template: GraspTemplate) -> np.ndarray:
        """Unit vector from the thumb tip to the fingers' mean tip in the palm frame (zero without
        a thumb): the line along which the template squeezes."""
        self.grasp_centre(side, template)
        return self._centres[(side, template.name)][1]

    def thumb_tip(self, side: str, template: GraspTemplate) -> np.ndarray:
        """The thumb tip of the closed template in the palm frame (the grasp centre without a thumb)."""
        self.grasp_centre(side, template)
        return self._centres[(side, template.name)][2]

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
        grasp_centre = self.grasp_centre(side, template)
        closing = self.closing_axis(side, template)
        squeeze = self._squeeze_axis(approach, object_pose)
        edge = approach in ("near", "far")  # the squeeze is vertical, across an overhang
        thumb_tip = self.thumb_tip(side, template)
        grid = cfg.grid * density
        turns = (cfg.edge_turns if edge else cfg.turns) * density
        down = np.array([0.0, 0.0, -1.0])
        poses: list[tuple[float, Pose]] = []
        hull = np.asarray(obj.mesh.convex_hull.vertices) @ rot.T  # object points about the centre, world axes
        parts = _part_planes(obj.convex_parts, rot, centre)
        (open_thumb, open_radii), (closed_thumb, closed_radii) = self.thumb_spheres(side, template)
        palm_face = self.palm_face(side)
        span = self.open_span(side, template)
        pads = self._pad_radii(side)
        # the hand's shells open and closed: what must clear the table at a side face
        shells = [self._hand_shell(side, values) for values in self._open_hand(side, template)]
        hand_points, hand_radii = np.concatenate([h.points for h in shells]), np.concatenate([h.radii for h in shells])
        # two palms squeezing the object (`palm_squeeze`) lie flat on its faces (`_squeeze_palms`);
        # other grasps put their grasp centre inside it
        squeezing = palm_squeeze(template)
        top = self.scene.table.top_z + ext[2]
        palm_hold = template.palm_hold
        if palm_hold is not None and approach not in ("top", "bottom") and ext[2] < self.palm_width(side):
            palm_hold = None  # a side lower than the palm is wide: the palm cannot rest on it, the digits hold the object
        # the centre of mass about the centre, world axes: the lateral grid is centred on it, as
        # gravity's torque about a grasp is m g times its distance from it (a bat's lies 18 cm
        # from its middle, toward the barrel)
        com = rot @ self.query.model.body_ipos[self.query.model.body(OBJECT_BODY).id]
        for n in self._side_normals(approach, object_pose):
            # from above or below, the grid runs along the object's own axes (over a turned long
            # object a grid along the world's axes mostly misses it)
            e1, e2 = _orthonormal(n) if abs(n[2]) < 0.5 else (rot[:, 0], rot[:, 1])
            # the object's support along e1, e2: exact for any shape (a disc turned by 45° is
            # still 6 cm wide, its bounding box is not)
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
            if not edge:
                c1, c2 = float(com @ e1), float(com @ e2)
                chords = _chords(parts, centre, n, [((c1 + o1 * span1) * e1 + (c2 + o2 * span2) * e2, (o1, o2)) for o1 in offsets for o2 in offsets])
            side_face = abs(n[2]) < 0.5
            for tilt in (cfg.tilts_deg if side_face and not squeezing else (0.0,)):
                t = math.radians(tilt)
                # palm normal from facing the side (tilt 0) toward facing down (+90°) or up (−90°)
                r = -n * math.cos(t) + down * math.sin(t) if side_face else -n
                r /= np.linalg.norm(r)
                # from above or below, the turns start at the object's own x axis, so that the
                # fingers run along and across it whatever its yaw
                f1, f2 = _orthonormal(r) if side_face else (e1, np.cross(r, e1))
                for a in np.linspace(0, 2 * math.pi, turns, endpoint=False):
                    w = math.cos(a) * f1 + math.sin(a) * f2
                    palm_rot = palm_rotation(r, w)
                    # natural: fingers pointing away from the shoulder and, from a side, into the object
                    natural = float(np.dot(w, reach_dir)) + 0.3 * float(-w[2]) + (0.5 * float(np.dot(w, -n)) if side_face else 0.0)
                    if squeeze is not None:
                        # thumb and fingers close across the extent the grasp spans (a pinch of a
                        # disc's edge: one below, the other above, not both on its rim); in a power
                        # grasp the fingers curl across it from the palm
                        along = float(np.dot(w if palm_hold is not None else palm_rot @ closing, squeeze))
                        natural += cfg.opposition_weight * abs(along)
                        # a pinch's open thumb and fingertips must pass around what they close on (a
                        # power grasp's digits swing round from the palm resting on the object)
                        if edge and not self._straddles(palm_rot @ span, along, squeeze, hull, pads):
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
                    if squeezing:
                        poses += [(-natural + 0.01 * (abs(o1) + abs(o2)) + (0.0 if palm_first else PROUD_SQUEEZE_RANK), Pose(palm, palm_rot))
                                  for (o1, o2), palm, palm_first in self._squeeze_palms(side, parts, centre, com, n, e1, e2, span1, span2,
                                                                                        offsets, palm_rot, (hand_points, hand_radii),
                                                                                        shells[0], top, ext[2])]
                        continue
                    # a power grasp holds the object's middle under the palm; other grasps close
                    # at fractions of its depth, `inward` of the object's own chord along n at each
                    # lateral point (a tapered handle is thinner than the barrel that sets the support)
                    inwards = (0.5,) if palm_hold is not None else cfg.inward
                    keys = [(inward, o1, o2) for inward in inwards for (o1, o2) in chords]
                    if not keys:
                        continue
                    targets = np.array([centre + (c1 + o1 * span1) * e1 + (c2 + o2 * span2) * e2 + (near - inward * (near - far)) * n
                                        for inward in inwards for (o1, o2), (near, far) in chords.items()])
                    if palm_hold is not None:
                        # the object's middle under the palm at palm_hold, and the palm moved along
                        # its normal until it rests on the object (not over it: no candidate)
                        hold_x, hold_z = palm_hold
                        palms = targets - palm_rot @ np.array([hold_x, 0.0, hold_z])
                        direction = -palm_rot[:, 1]
                        shifts = _exit_shifts(parts, palms[:, None, :] + (palm_face @ palm_rot.T)[None], np.zeros(len(palm_face)), direction)
                        keep = np.isfinite(shifts)
                        if side_face:
                            # on a standing object's side (as tall as the palm is wide) the open
                            # thumb, in front of the palm, would lie inside the object: the hand
                            # stays back until the thumb rests on it (from above, a lying object
                            # narrower than the palm leaves the thumb room beside it)
                            rested = palms - np.where(keep, shifts, 0.0)[:, None] * direction
                            shifts = shifts + _inside_shifts(parts, rested[:, None, :] + (open_thumb @ palm_rot.T)[None], open_radii, direction)
                    else:
                        palms = targets - palm_rot @ grasp_centre
                        # along the closing axis, the open thumb must clear the object and the closed
                        # thumb reach it: a thumb that does not open (it waits at the object's side
                        # while the fingers close) goes to the local surface
                        direction = palm_rot @ closing
                        cleared = _exit_shifts(parts, palms[:, None, :] + (open_thumb @ palm_rot.T)[None], open_radii, direction)
                        reached = _exit_shifts(parts, palms[:, None, :] + (closed_thumb @ palm_rot.T)[None], closed_radii, direction)
                        shifts = np.maximum(cleared, np.minimum(0.0, reached))
                        keep = self._straddle_mask(parts, targets, palm_rot @ span, pads) if squeeze is not None else np.ones(len(keys), dtype=bool)
                    palms = palms - np.where(np.isfinite(shifts), shifts, 0.0)[:, None] * direction
                    # a hand at a side face of a low object reaches below its top: raised until it
                    # clears the table, while the grasp centre stays at the side (all at once)
                    rises = self._table_rise(palms, hand_points @ palm_rot.T, hand_radii) if side_face else None
                    for k, ((inward, o1, o2), palm, ok) in enumerate(zip(keys, palms, keep)):
                        if not ok:
                            continue
                        if rises is not None:
                            rise = rises[k]
                            if palm[2] + float((palm_rot @ grasp_centre)[2]) + rise > top:
                                continue
                            palm = palm + np.array([0.0, 0.0, rise])
                        elif palm[2] < self.scene.table.top_z + 0.01 and not self._beyond_table_edge(palm):
                            continue  # the palm would be inside the table
                        poses.append((-natural + 0.01 * (abs(o1) + abs(o2)) + 0.02 * inward, Pose(palm, palm_rot)))
        poses.sort(key=lambda item: item[0])
        return _distinct([p for _, p in poses])

    def _squeeze_palms(self, side: str, parts: _Polytopes, centre: np.ndarray, com: np.ndarray, n: np.ndarray, e1: np.ndarray,
                       e2: np.ndarray, span1: float, span2: float, offsets: np.ndarray, palm_rot: np.ndarray,
                       hand: tuple[np.ndarray, np.ndarray], opened: HandShell, top: float, height: float) -> list[tuple[tuple[float, float], np.ndarray]]:
        """Palm positions of a squeezing palm (`palm_squeeze`) facing the side with outward normal
        `n` (e1 up, e2 along the side): the middle of its contact face (`palm_contact`) at heights
        about the centre of mass, and along the side from the palm flush with one end of it to
        flush with the other (a palm flush with the end nearer the wrist keeps the wrist, thicker
        than the palm, beyond the object); raised until the hand (`hand`: open and closed, palm
        frame) clears the table, where the palm must still cover the side's lower half; then moved
        along n until the open hand touches the object, `palm_gap` short of it. The palm should be
        what touches (`palm_first`): fingers curled toward the object or a wrist beside it hold it
        off. On a side larger than the hand no placement clears the wrist and the thenar
        capsules (the Shadow Hand's stand 1.4-1.6 cm proud of the palm's face: a 16 x 9 cm side
        had no palm-first placement), and those touch first and take the squeeze: such
        placements are kept too, ranked after every palm-first one (`PROUD_SQUEEZE_RANK`).
        [((o1, o2), palm position, palm_first)]."""
        cfg = self.config
        reference = palm_rot @ self.palm_contact(side)
        face = self.palm_face(side) @ palm_rot.T  # about the palm origin, world axes
        along = (face - reference) @ e2
        first, last = -span2 - float(along.min()), span2 - float(along.max())
        lateral = [(float(o2), first + (o2 + 0.5) * (last - first)) for o2 in offsets] if last > first else [(0.0, 0.0)]
        keys = [(float(o1), o2) for o1 in offsets for o2, _ in lateral]
        palms = np.array([centre + (float(com @ e1) + o1 * span1) * e1 + s * e2 for o1 in offsets for _, s in lateral]) - reference
        points, radii = hand
        palms = palms + np.outer(self._table_rise(palms, points @ palm_rot.T, radii), [0.0, 0.0, 1.0])
        covers = palms[:, 2] + float(face[:, 2].min()) <= top - 0.5 * height
        r = -palm_rot[:, 1]  # the palm normal, into the object
        touch = _exit_shifts(parts, palms[:, None, :] + (opened.points @ palm_rot.T)[None], opened.radii, r)
        palm_touch = _exit_shifts(parts, palms[:, None, :] + face[None], np.zeros(len(face)), r)
        palm_first = touch <= palm_touch + cfg.contact_tolerance
        keep = covers & np.isfinite(palm_touch) & np.isfinite(touch)
        return [(key, palm - (t + cfg.palm_gap) * r, bool(first)) for key, palm, t, first, ok in zip(keys, palms, touch, palm_first, keep) if ok]

    def _table_rise(self, palms: np.ndarray, points: np.ndarray, radii: np.ndarray) -> np.ndarray:
        """How far hands at `palms` (m, 3) must rise so that every ball of their shell (`points`
        turned into world axes about the palm, `radii`) that lies over the table top is
        `table_clearance` above it; 0 where they already are. (m,)"""
        t = self.scene.table
        world = palms[:, None, :] + points[None]
        over = ((world[..., 0] >= t.near_edge_x - radii) & (world[..., 0] <= t.far_edge_x + radii)
                & (world[..., 1] >= t.right_edge_y - radii) & (world[..., 1] <= t.left_edge_y + radii))
        need = np.where(over, t.top_z + self.config.table_clearance - (world[..., 2] - radii), 0.0)
        return np.maximum(0.0, need.max(axis=1))

    def _pad_radii(self, side: str) -> float:
        """The thumb's distal pad radius plus the mean of the fingers' (m): how much wider than an
        object the open thumb and fingertips must be apart to pass around it."""
        m = self.query.model
        radius = {c.name: float(m.geom_size[c.distal_geom][0]) for c in self._chains[side]}
        fingers = [r for f, r in radius.items() if f != "th"]
        return radius.get("th", 0.0) + (float(np.mean(fingers)) if fingers else 0.0)

    @staticmethod
    def _straddles(span: np.ndarray, along: float, squeeze: np.ndarray, hull: np.ndarray, pads: float) -> bool:
        """At an edge: whether the open thumb and fingertips, `span` apart (world), lie on either
        side of the plate across its thickness (the vertical squeeze axis), on the same sides as
        when closed (`along`: the closed closing axis along the squeeze), farther apart than the
        thickness plus the pads. A pair that cannot pass around the object cannot close on it."""
        gap = float(np.dot(span, squeeze))
        return gap * along > 0.0 and abs(gap) >= float(np.ptp(hull @ squeeze)) + pads

    @staticmethod
    def _straddle_mask(parts: _Polytopes, targets: np.ndarray, span: np.ndarray, pads: float) -> np.ndarray:
        """From above: for each grasp target, whether the open thumb and fingertips (`span` apart,
        world) are horizontally farther apart than the object's own chord (its collision parts)
        along their line through the target, plus the pads (a 17.5 cm book does not pass between
        digits 11 cm apart; a bat's 3 cm handle does where its 6.6 cm barrel would not)."""
        level = np.array([span[0], span[1], 0.0])
        width = float(np.linalg.norm(level))
        if width < 1e-9:
            return np.zeros(len(targets), dtype=bool)
        lo, hi = _line_intervals(parts, targets, level / width)
        hit = lo <= hi
        chord = np.where(hit, hi, -math.inf).max(axis=1) - np.where(hit, lo, math.inf).min(axis=1)
        return ~hit.any(axis=1) | (width >= chord + pads)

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

    def _place_hand(self, side: str, palm: Pose, opened: Mapping[str, float],
                    exclude: Sequence[np.ndarray] = ()) -> tuple[np.ndarray, np.ndarray, Pose] | None:
        """Collision-free arm poses of `side` with its palm at `palm` and at the approach (the
        grasp's arm pose none of `exclude`: solutions already tried), or None."""
        cfg = self.config
        if np.linalg.norm(palm.pos - self.query.shoulder_position(side)) > cfg.reach_radius or not self._ik[side].reaches(palm.pos):
            self._reject("out of reach")
            return None
        approach = Pose(palm.pos + palm.rot[:, 1] * cfg.clearance, palm.rot)  # back along -r = +y_palm
        # before any IK: the opened hand alone must not lie in the table or the object there
        # (a lower bound of the checks below; the IK tolerance of ~0.5 mm is allowed for)
        shell = self._hand_shell(side, opened)
        if self._obstacles.penetration(shell.world_points(palm), shell.radii) > cfg.contact_tolerance + 1e-3:
            self._reject("no collision-free arm pose")
            return None
        if self._obstacles.penetration(shell.world_points(approach), shell.radii) > 1e-3:
            self._reject(NO_FREE_APPROACH)
            return None
        ik = self._ik[side]
        self._set_hand(side, opened)

        def free_at_palm(q: np.ndarray) -> bool:
            # the opened hand at the grasp pose touches nothing yet (the pre-grasp pose)
            if any(np.max(np.abs(q - other)) < 1e-2 for other in exclude):
                return False
            self.query.set_arm(side, q)
            return not self.query.in_collision(tolerance=self.config.contact_tolerance)

        grasp = None
        # the caller's seeds (e.g. where the hand just was), the arm pose of the last placed candidate
        # of this search (its neighbours come next: a local solver finds their arm poses from there),
        # then home with seeded random restarts
        for seed in [*self.seeds.get(side, ()), *self._placed.get(side, ()), None]:
            grasp = ik.solve(palm, seed=seed, restarts=0 if seed is not None else cfg.ik_restarts * (1 + len(exclude)), rng=np.random.default_rng(0), accept=free_at_palm)
            if grasp.success:
                break
        if not grasp.success:
            self._reject("no collision-free arm pose")
            return None
        self._placed[side] = (grasp.q,)

        def free_at_approach(q: np.ndarray) -> bool:
            self.query.set_arm(side, q)
            return not self.query.in_collision()

        back = ik.solve(approach, seed=grasp.q, accept=free_at_approach)
        if not back.success:
            self._reject(NO_FREE_APPROACH)
            return None
        self.query.set_arm(side, grasp.q)
        return grasp.q, back.q, approach

    def _place_hands(self, template: GraspTemplate, palms: Mapping[str, Pose], tried: dict[str, list[np.ndarray]]) -> dict | None:
        """Each hand's arm placed in turn (`_place_hand`), the later ones beside the arms placed
        before. The IK is local: the lead arm's first collision-free pose may leave the other arm
        none (two palms on a box in front of the body: the right elbow swung inward where the
        left arm must pass), so up to `lead_solutions` of the lead's arm poses are tried, each
        found from the next IK seed. {side: ((arm q, approach q, approach pose), opened, closed)}."""
        lead = template.hands[0]
        home = self.scene.home_configuration()
        for attempt in range(self._arm_tries(template)):
            if attempt:
                self.query.set_configuration(home)  # the other arms back at home for the lead's next pose
            placed = {}
            for side in template.hands:
                opened, closed = self._open_hand(side, template)
                placement = self._place_hand(side, palms[side], opened, exclude=tried[side])
                if placement is None:
                    break
                placed[side] = (placement, opened, closed)
            if len(placed) == len(template.hands):
                return placed
            if lead not in placed:
                return None  # the lead has no (further) collision-free arm pose
            tried[lead].append(placed[lead][0][0])
        return None

    def _hand_shell(self, side: str, opened: Mapping[str, float]) -> HandShell:
        key = (side, *sorted(opened.items()))
        if key not in self._shells:
            self._shells[key] = HandShell(self.query, side, opened)
        return self._shells[key]

    def _evaluate(self, template: GraspTemplate, palms: Mapping[str, Pose]) -> tuple[float, tuple[GraspContact, ...], list[HandGrasp]] | str | None:
        """The grasp of `template` with the palms at `palms`, rated, or None (`CHECKS_USED_UP`
        when the validation can check no more). With two hands,
        when the validation rules out the arm poses by kinematics alone (`ARMS_CANNOT_LIFT`:
        e.g. the elbow of the arm placed last meets the other arm's shoulder as they lift), the
        last arm's next pose is tried, up to `lead_solutions` times."""
        tried: dict[str, list[np.ndarray]] = {side: [] for side in template.hands}
        for _ in range(self._arm_tries(template)):
            result = self._evaluate_placed(template, palms, tried)
            if result != ARMS_CANNOT_LIFT:
                return result
            self.query.set_configuration(self.scene.home_configuration())
        return None

    def _arm_tries(self, template: GraspTemplate) -> int:
        """How many arm poses a grasp's placement may try (`lead_solutions` with two hands)."""
        return self.config.lead_solutions if len(template.hands) > 1 else 1

    def _evaluate_placed(self, template: GraspTemplate, palms: Mapping[str, Pose],
                         tried: dict[str, list[np.ndarray]]) -> tuple[float, tuple[GraspContact, ...], list[HandGrasp]] | str | None:
        """`_evaluate` with arm poses none of `tried`; `ARMS_CANNOT_LIFT` when the validation
        says so (the last arm's pose is then added to `tried`)."""
        placed = self._place_hands(template, palms, tried)
        if placed is None:
            return None
        hands = []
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
        if not held_with(template, contacts):
            self._reject(NOT_HELD_WITH)
            return None
        eps = grasp_epsilon(self.query, contacts, template.hand_friction, floor=self.config.min_epsilon)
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
                if why == CHECKS_USED_UP:
                    return CHECKS_USED_UP
                if why != ARMS_CANNOT_LIFT:
                    return None
                tried[template.hands[-1]].append(np.asarray(placed[template.hands[-1]][0][0]))
                return ARMS_CANNOT_LIFT
        return eps, contacts, hands

    def search(self, template: GraspTemplate, object_pose: TablePose, started: float | None = None, limit: int | None = None) -> GraspResult:
        """The first stable grasp of `template` for the object at `object_pose` (module docstring),
        trying at most `limit` candidates (default: the configuration's `max_candidates`).

        Candidates that an earlier search of the same sequence (`_prefix_key`) found unstable by
        kinematics alone are counted, not evaluated again (`_FailedPrefix`): the planner searches
        a slide's goal by kinematics, then the same goal with each stable candidate checked in
        physics, and the candidates before the first stable one fail the same way both times."""
        limit = self.config.max_candidates if limit is None else min(limit, self.config.max_candidates)
        started = time.perf_counter() if started is None else started
        self.query.set_object(object_pose)
        self._object_pose = object_pose
        self._placed = {}
        home = self.scene.home_configuration()
        tried = 0
        lead = template.hands[0]
        preferred = self.preferred
        prefers = preferred is not None and preferred.grasp_type == template.name and set(preferred.palms) == set(template.hands)
        preferred_tries = preferred.tries(object_pose) if prefers else []
        key = self._prefix_key(template, object_pose, preferred_tries)
        known = self._failed_prefixes.pop(key, None)
        prefix = known if known is not None else _FailedPrefix(0, {}, {})
        self._failed_prefixes[key] = prefix  # the most recently used last
        if len(self._failed_prefixes) > KEPT_FAILURE_PREFIXES:
            self._failed_prefixes.pop(next(iter(self._failed_prefixes)))
        counted = dict(self.rejections)

        def evaluate(palms: Mapping[str, Pose]):
            index = tried - 1
            if index < prefix.count:  # known to fail by kinematics: its arm poses and rejections as then
                if index == prefix.count - 1:
                    self._placed = dict(prefix.placed)
                    for why, n in prefix.rejections.items():
                        self.rejections[why] = self.rejections.get(why, 0) + n
                return None
            result = self._evaluate(template, palms)
            if result is None and self.validate is None and index == prefix.count:
                # one more candidate that kinematics rules out, right after the known ones
                prefix.count += 1
                prefix.placed = dict(self._placed)
                prefix.rejections = {why: n - counted.get(why, 0) for why, n in self.rejections.items() if n != counted.get(why, 0)}
            return result

        if prefers:
            for palms in preferred_tries[:limit]:
                tried += 1
                self.query.set_configuration(home)
                ended = self._ended(template, evaluate(palms), tried, started, object_pose)
                if ended is not None:
                    return ended
        mirror = self._side_normals(template.approach[lead], object_pose)[0]  # the lead's side: what the hands are mirrored across
        for density in range(1, self.config.refinements + 2):
            per_hand = {side: self._kept_candidates(side, template, object_pose, density) for side in template.hands}
            if not all(per_hand.values()):
                continue  # a hand without a palm pose at this density: no grasp of the template
            for i, palm in enumerate(per_hand[lead]):
                if tried >= limit:
                    return GraspResult(False, template.name, (), (), 0.0, tried, f"no stable grasp among {tried} candidates (candidate limit)", time.perf_counter() - started)
                if time.perf_counter() - started > self.config.time_limit_s:
                    return GraspResult(False, template.name, (), (), 0.0, tried, f"no stable grasp among {tried} candidates (time limit)", time.perf_counter() - started)
                tried += 1
                self.query.set_configuration(home)
                palms = {lead: palm}
                for other in template.hands[1:]:
                    # the other hand mirrors the lead's palm through the object's vertical plane
                    palms[other] = self._mirror_palm(palm, object_pose, mirror) if i < len(per_hand[other]) else per_hand[other][0]
                ended = self._ended(template, evaluate(palms), tried, started, object_pose)
                if ended is not None:
                    return ended
        return GraspResult(False, template.name, (), (), 0.0, tried, f"no stable grasp among {tried} candidates", time.perf_counter() - started)

    def _prefix_key(self, template: GraspTemplate, object_pose: TablePose, preferred_tries: Sequence[Mapping[str, Pose]]) -> bytes:
        """What decides a search's candidates and their evaluation by kinematics: the template,
        the object's pose, the configuration, the extra IK seeds and the preferred palms tried
        first (the scene and robot are the search's own)."""
        h = hashlib.sha256(repr((template, object_pose, self.config)).encode())
        for side in sorted(self.seeds):
            h.update(side.encode())
            for q in self.seeds[side]:
                h.update(np.asarray(q, dtype=float).tobytes())
        for palms in preferred_tries:
            for side in sorted(palms):
                h.update(side.encode() + palms[side].pos.tobytes() + palms[side].rot.tobytes())
        return h.digest()

    @staticmethod
    def _ended(template: GraspTemplate, result, tried: int, started: float, object_pose: TablePose) -> GraspResult | None:
        """The search's result once a candidate's evaluation (`_evaluate`) ends it: the grasp
        found, or the physics checks used up (no grasp found from here on could be confirmed);
        None to go on with the next candidate."""
        if result == CHECKS_USED_UP:
            return GraspResult(False, template.name, (), (), 0.0, tried, f"no stable grasp among {tried} candidates ({CHECKS_USED_UP})", time.perf_counter() - started)
        if result is None:
            return None
        eps, contacts, hands = result
        return GraspResult(True, template.name, tuple(hands), contacts, eps, tried, "", time.perf_counter() - started, object_pose)

    def _kept_candidates(self, side: str, template: GraspTemplate, object_pose: TablePose, density: int) -> tuple[Pose, ...]:
        """`candidates`, kept for the last `KEPT_CANDIDATE_LISTS` (side, template name, object pose,
        density): they are pure geometry, and a planner searches the same pose more than once (by
        kinematics alone at a slide's goal, then with physics checks once the slide has been
        played; a jug's 26 candidate lists took 39 s of a 70 s plan)."""
        key = (side, template.name, object_pose, density, self.config)
        kept = self._candidate_lists.pop(key, None)
        if kept is None:
            kept = tuple(self.candidates(side, template, object_pose, density))
        self._candidate_lists[key] = kept  # the most recently used last
        if len(self._candidate_lists) > KEPT_CANDIDATE_LISTS:
            self._candidate_lists.pop(next(iter(self._candidate_lists)))
        return kept

    def _mirror_palm(self, palm: Pose, object_pose: TablePose, normal: np.ndarray) -> Pose:
        """The other hand's palm pose, mirrored through the vertical plane through the object's
        centre with horizontal normal `normal` (the squeezed sides' normal). The other hand is the
        mirror model (reflected through its palm's x = 0 plane, D), so its palm rotation is M R D
        with M = I − 2 n nᵀ the world mirror: its points M(p + R g) = p' + R' D g."""
        n = np.array([normal[0], normal[1], 0.0]) / np.linalg.norm(normal[:2])
        world_mirror = np.eye(3) - 2.0 * np.outer(n, n)
        palm_mirror = np.diag([-1.0, 1.0, 1.0])
        centre = np.array([object_pose.x, object_pose.y, palm.pos[2]])
        return Pose(centre + world_mirror @ (palm.pos - centre), world_mirror @ palm.rot @ palm_mirror)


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
        palm_hold=grasp_type.palm_hold,
        holds_with=grasp_type.holds_with,
    )
