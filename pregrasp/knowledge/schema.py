"""The context knowledge of the pre-grasp strategy as immutable values (paper §4.1).

    object category   O = (S, M)             eq. (1)   `ObjectCategory`
    preshape          S = (c, P, C_S, G, M)  eq. (2)   `Preshape` (+ one `HandPreshape` per hand)
    starting pose     (x_s, f, d, r, w)      eq. (4)   `StartingPose`
    manipulation      M = (a, C_M, F)        §4.1.2    `Manipulation`
    grasp type        hands, c, approach, F  §4.6      `GraspType`
    final region      F                      §4.1.2    `FinalRegion` (regions.py)

Conventions (SI units; quaternions are not used here):

* Object frame: origin at the bounding-box centre, z the upright axis. Starting poses are
  stored in the *shoulder-aligned object frame* of the hand that acts (§4.3, Fig. 3(b)): the
  object frame with its x and/or y axis negated so that this hand's shoulder has non-negative
  x and y coordinates (z is up in both). So +x and +y point from the object toward the acting
  shoulder: for an object in front of the robot, +y (or +x) is its near side. Each hand of a
  two-handed preshape uses its own shoulder, which makes the entries of a symmetric two-handed
  push identical. `shoulder_alignment` gives the axis signs, `hand_pose_in_object` applies them.
* Hand orientation: r is the *roll axis* = the palm normal, pointing out of the palm (toward
  what the palm touches); w is the *yaw axis* = the finger direction, from the wrist toward the
  middle fingertip of the straight hand. Both unit vectors, orthogonal. In the Shadow Hand's
  `palm` body frame, w = +z and r = -y (fingers flex toward -y), so the palm frame is
  z_p = w, y_p = -r, x_p = y_p x z_p (`palm_rotation`). The cross product is taken in the real
  object frame, after the alignment is undone: the frame is always right-handed, so the same
  template gives a proper hand orientation for either hand and either shoulder side (§4.3).
  For the right hand x_p points to the thumb side; the left hand is a mirror model whose thumb
  lies toward -x_p.
* Hand position: the origin of the hand's `palm` body (on the WRJ0 axis, 34 mm from the wrist
  body) is at x_s + f. x_s is a point of the example object's surface (the centroid of the
  intended contacts, `contacts`), f the free-space offset of the palm from it (metres,
  aligned frame). `authoring.offset_from_contacts` derives f from c by forward kinematics.
* Retargeting (§4.3, Fig. 3): for each side (axis) x, y, z the distance of x_s to the object's
  sides is kept either *relative* (x_s[i] / d[i] is preserved: one position) or *absolute*
  (the distance to the + side, or to the - side, is preserved: two positions). A side may
  allow both; with all three allowing both there are 3^3 = 27 = 1 + 6 + 12 + 8 positions.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Mapping, Sequence

import numpy as np

from pregrasp.knowledge.regions import FinalRegion, SceneAnchors

#: Hands of the robot.
HANDS: tuple[str, ...] = ("right", "left")
#: Values of `GraspType.hands` and the hands they use.
HAND_SETS: Mapping[str, tuple[str, ...]] = MappingProxyType(
    {"right": ("right",), "left": ("left",), "both": ("right", "left")}
)
#: The three related object sides (axes) of a starting pose.
SIDES: tuple[str, ...] = ("x", "y", "z")
RETARGET_MODES: tuple[str, ...] = ("relative", "absolute")
#: Pre-grasp actions (§4.1.2); only sliding is planned so far.
ACTIONS: tuple[str, ...] = ("sliding", "rotation", "toppling")
IMPLEMENTED_ACTIONS: tuple[str, ...] = ("sliding",)
#: Hand parts a preshape means to put on the object.
CONTACT_PARTS: tuple[str, ...] = ("ff", "mf", "rf", "lf", "th", "palm")
#: Object sides a grasp approaches, named from the robot at the object's final pose:
#: near = facing the robot, far, left (+y world), right (-y world), top, bottom, lateral = any
#: vertical side (round objects).
APPROACH_SIDES: tuple[str, ...] = ("top", "bottom", "near", "far", "left", "right", "lateral")
#: Category ids of the paper (Table 1).
PAPER_IDS: tuple[str, ...] = ("O0", "O1", "O2", "O3")
#: Database variants (§7.1, §7.2).
VARIANTS: tuple[str, ...] = ("categories", "single_class", "misclassified")

Vector3 = tuple[float, float, float]


@dataclass(frozen=True)
class Constraint:
    """One constraint of C_S or C_M: a name from the vocabulary and its value."""

    name: str
    value: bool | int | float


def constraint_value(constraints: tuple[Constraint, ...], name: str, default: bool | int | float | None = None) -> bool | int | float | None:
    """The value of the constraint called `name`, or `default` when there is none."""
    for item in constraints:
        if item.name == name:
            return item.value
    return default


@dataclass(frozen=True)
class StartingPose:
    """The starting-pose tuple (x_s, f, d, r, w) of eq. (4) with the retargeting modes of §4.3."""

    x_s: Vector3
    f: Vector3
    d: Vector3
    r: Vector3
    w: Vector3
    retarget: Mapping[str, tuple[str, ...]]
    normal: Vector3
    contacts: tuple[str, ...]

    def position_count(self) -> int:
        """Starting positions when all allowed modes are combined (27 when every side allows both)."""
        count = 1
        for side in SIDES:
            modes = self.retarget[side]
            count *= ("relative" in modes) + 2 * ("absolute" in modes)
        return count


@dataclass(frozen=True)
class HandPreshape:
    """One hand of a preshape: the configuration c (the 22 finger joints) and its starting pose."""

    hand: str
    c: Mapping[str, float]
    pose: StartingPose


@dataclass(frozen=True)
class Preshape:
    """S = (c, P, C_S, G, M), eq. (2); c and P per hand (`hands`), the rest shared."""

    name: str
    category: str
    example_object: str
    source: str
    description: str
    hands: tuple[HandPreshape, ...]
    constraints: tuple[Constraint, ...]
    grasp_types: tuple[str, ...]
    manipulations: tuple[str, ...]

    @property
    def c(self) -> Mapping[str, float]:
        """Configuration of the first (leading) hand."""
        return self.hands[0].c

    @property
    def pose(self) -> StartingPose:
        """Starting pose of the first (leading) hand."""
        return self.hands[0].pose

    @property
    def hand_names(self) -> tuple[str, ...]:
        return tuple(h.hand for h in self.hands)

    def constraint(self, name: str, default: bool | int | float | None = None) -> bool | int | float | None:
        return constraint_value(self.constraints, name, default)


@dataclass(frozen=True)
class Manipulation:
    """A pre-grasp manipulation M: action a, constraints C_M and final region F (§4.1.2)."""

    name: str
    action: str
    constraints: tuple[Constraint, ...]
    final_region: str
    description: str

    def constraint(self, name: str, default: bool | int | float | None = None) -> bool | int | float | None:
        return constraint_value(self.constraints, name, default)


@dataclass(frozen=True)
class GraspType:
    """A final grasp template (§4.6, §6.1): hand(s), configuration(s), approach, valid regions."""

    name: str
    description: str
    hands: str
    configurations: Mapping[str, Mapping[str, float]]
    approach: Mapping[str, str]
    regions: tuple[str, ...]
    aperture: tuple[float, float]
    source: str
    # hand -> the configuration the fingers open to before closing; hands not given open c by
    # the search's open fraction
    open_configurations: Mapping[str, Mapping[str, float]] = field(default_factory=dict)
    # a power grasp (palm opposition): the palm rests on the object, whose middle lies under the
    # palm at (x, z) of the palm frame (m); None: held between the digits' pads
    palm_hold: tuple[float, float] | None = None
    # the digits the grasp holds with: on every hand, for each group one of its parts
    # (CONTACT_PARTS) touches the object, e.g. a pinch's (("th",), ("ff", "mf")); () checks none
    holds_with: tuple[tuple[str, ...], ...] = ()

    @property
    def hand_names(self) -> tuple[str, ...]:
        return HAND_SETS[self.hands]

    def valid_in(self, region: str) -> bool:
        """The g in F test of eq. (6)."""
        return region in self.regions


@dataclass(frozen=True)
class ObjectCategory:
    """O = (S, M), eq. (1): the preshapes and manipulations of one category, and its examples."""

    name: str
    paper_id: str
    description: str
    examples: tuple[str, ...]
    preshapes: tuple[Preshape, ...]
    manipulations: tuple[str, ...]

    def preshape(self, name: str) -> Preshape:
        for p in self.preshapes:
            if p.name == name:
                return p
        raise KeyError(name)


@dataclass(frozen=True)
class RatingWeights:
    """Weights of Q_p, eq. (7), and Q_m, eq. (8), and the Q_p threshold (§4.4, §5.2)."""

    alpha: tuple[float, float, float, float]
    beta: tuple[float, float, float]
    qp_threshold: float
    size_reference_area: float


@dataclass(frozen=True)
class TemplateDatabase:
    """The whole context knowledge, loaded and validated (`loader.load_database`)."""

    source: str
    variant: str
    hand_model: str
    categories: Mapping[str, ObjectCategory]
    grasp_types: Mapping[str, GraspType]
    manipulations: Mapping[str, Manipulation]
    regions: Mapping[str, FinalRegion]
    rating: RatingWeights
    reference_scene: SceneAnchors
    reference_object_depth: float
    held_out: tuple[str, ...]
    #: classifier output -> database category (identity, the §7.2 swap, or all -> single class)
    assignment: Mapping[str, str] = field(default_factory=dict)

    def category_for(self, classified: str) -> ObjectCategory:
        """The category whose templates are used for an object classified as `classified`."""
        name = self.assignment.get(classified, classified)
        if name not in self.categories:
            from pregrasp.errors import TemplateError

            raise TemplateError(
                f"{self.source}: no category for classification {classified!r} "
                f"(known: {', '.join(sorted(self.assignment) or sorted(self.categories))})"
            )
        return self.categories[name]

    @property
    def preshapes(self) -> Mapping[str, Preshape]:
        return MappingProxyType({p.name: p for cat in self.categories.values() for p in cat.preshapes})

    def final_manipulations(self, category: ObjectCategory, preshape: Preshape) -> tuple[Manipulation, ...]:
        """M_f = O.M ∩ S.M, eq. (5), in the preshape's order."""
        allowed = set(category.manipulations)
        return tuple(self.manipulations[m] for m in preshape.manipulations if m in allowed)

    def final_grasp_types(self, preshape: Preshape, region: str) -> tuple[GraspType, ...]:
        """G_f = S.G ∩ (g ∈ F), eq. (6), in the preshape's order."""
        return tuple(self.grasp_types[g] for g in preshape.grasp_types if self.grasp_types[g].valid_in(region))

    def entry(self, name: str) -> object:
        """Any named entry (category, preshape, grasp type, manipulation or region)."""
        for table in (self.categories, self.preshapes, self.grasp_types, self.manipulations, self.regions):
            if name in table:
                return table[name]
        raise KeyError(name)

    def names(self) -> dict[str, tuple[str, ...]]:
        return {
            "categories": tuple(self.categories),
            "preshapes": tuple(self.preshapes),
            "grasp_types": tuple(self.grasp_types),
            "manipulations": tuple(self.manipulations),
            "regions": tuple(self.regions),
        }


def _unit(v: Sequence[float]) -> np.ndarray:
    a = np.asarray(v, dtype=float)
    return a / np.linalg.norm(a)


def palm_rotation(r: Sequence[float], w: Sequence[float]) -> np.ndarray:
    """Rotation matrix whose columns are the palm frame axes (x_p, y_p, z_p) for roll axis r and
    yaw axis w given in one frame: z_p = w, y_p = -r, x_p = y_p x z_p (right-handed)."""
    z = _unit(w)
    y = -_unit(r)
    y = _unit(y - np.dot(y, z) * z)
    x = np.cross(y, z)
    return np.column_stack([x, y, z])


def shoulder_alignment(shoulder_in_object: Sequence[float]) -> np.ndarray:
    """Axis signs (s_x, s_y, 1) that take the object frame to the shoulder-aligned frame (§4.3).

    `shoulder_in_object` is the acting shoulder's position in the object frame; an axis is
    negated when the shoulder lies on its negative side. The map is its own inverse.
    """
    p = np.asarray(shoulder_in_object, dtype=float)
    return np.array([1.0 if p[0] >= 0 else -1.0, 1.0 if p[1] >= 0 else -1.0, 1.0])


def hand_pose_in_object(pose: StartingPose, shoulder_in_object: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    """Palm origin and palm rotation in the object frame for the example pose, not retargeted.

    Undoes the shoulder alignment (negating the flipped axes of x_s + f, r and w), then builds
    the right-handed palm frame (`palm_rotation`). Retargeting x_s to a new object (§4.3) is
    the adaptation phase's job; it applies the same map to the retargeted position.
    """
    s = shoulder_alignment(shoulder_in_object)
    position = s * (np.asarray(pose.x_s) + np.asarray(pose.f))
    rotation = palm_rotation(s * np.asarray(pose.r), s * np.asarray(pose.w))
    return position, rotation
