"""Final regions F (§4.1.2): where on the table an object is slid to, and their size (eq. 7).

A region is stored symbolically, relative to the table's near edge and the robot's shoulders,
and resolved to an axis-aligned rectangle of *object-centre positions* on the table top (world
x forward, y left) once the scene is known. Resolution is a pure function of numbers:

* `rectangle`: x from `table_near_edge_x + x_range[0]` to `table_near_edge_x + x_range[1]`
  (positive = onto the table, away from the robot);
* `edge_band`: the object overhangs the near edge toward the robot by a fraction of its depth
  D (its extent along world x) in `overhang_fraction` = [phi_min, phi_max]: the centre lies at
  x = edge + (1/2 - phi) D, i.e. from edge + (1/2 - phi_max) D to edge + (1/2 - phi_min) D.
  Enough overhang for a thumb below, enough support to rest safely (a CD pinched at 40 %
  overhang held in physics, DESIGN.md);
* y, for both kinds: centred at `anchor + y_offset` with total `width`, where the anchor is
  `right_shoulder`, `left_shoulder` or `body_centre` (the y of the robot's torso centre).

size(F) in eq. (7) is the region's area divided by a reference area (the §6.1 region of
1.2 m x 0.6 m = 0.72 m^2 by default, stored with the rating weights).
"""

from __future__ import annotations

from dataclasses import dataclass

REGION_KINDS: tuple[str, ...] = ("rectangle", "edge_band")
Y_ANCHORS: tuple[str, ...] = ("right_shoulder", "left_shoulder", "body_centre")


@dataclass(frozen=True)
class SceneAnchors:
    """The scene numbers regions are defined against (world frame, metres)."""

    table_near_edge_x: float
    right_shoulder_y: float
    left_shoulder_y: float
    body_centre_y: float = 0.0

    def y_of(self, anchor: str) -> float:
        if anchor == "right_shoulder":
            return self.right_shoulder_y
        if anchor == "left_shoulder":
            return self.left_shoulder_y
        if anchor == "body_centre":
            return self.body_centre_y
        raise ValueError(f"unknown y anchor {anchor!r} (known: {', '.join(Y_ANCHORS)})")


@dataclass(frozen=True)
class FinalRegion:
    """A final region F, symbolic (see the module docstring)."""

    name: str
    kind: str
    description: str
    y_anchor: str
    y_offset: float
    width: float
    x_range: tuple[float, float] | None = None
    overhang_fraction: tuple[float, float] | None = None


@dataclass(frozen=True)
class RegionBounds:
    """A resolved region: object-centre positions x_min <= x <= x_max, y_min <= y <= y_max."""

    x_min: float
    x_max: float
    y_min: float
    y_max: float

    @property
    def area(self) -> float:
        return max(0.0, self.x_max - self.x_min) * max(0.0, self.y_max - self.y_min)

    def contains(self, x: float, y: float) -> bool:
        return self.x_min <= x <= self.x_max and self.y_min <= y <= self.y_max

    def intersection_area(self, other: "RegionBounds") -> float:
        dx = min(self.x_max, other.x_max) - max(self.x_min, other.x_min)
        dy = min(self.y_max, other.y_max) - max(self.y_min, other.y_min)
        return max(0.0, dx) * max(0.0, dy)

    def distance(self, x: float, y: float) -> float:
        """Euclidean distance of a point to the region (0 inside), for d(p_f, F) in eq. (8)."""
        dx = max(self.x_min - x, 0.0, x - self.x_max)
        dy = max(self.y_min - y, 0.0, y - self.y_max)
        return (dx * dx + dy * dy) ** 0.5


def resolve_region(region: FinalRegion, scene: SceneAnchors, object_depth: float | None = None) -> RegionBounds:
    """The rectangle of object-centre positions of `region` in `scene`.

    `object_depth` (the object's extent along world x, m) is needed for an `edge_band`.
    """
    y_centre = scene.y_of(region.y_anchor) + region.y_offset
    y_min, y_max = y_centre - region.width / 2, y_centre + region.width / 2
    edge = scene.table_near_edge_x
    if region.kind == "rectangle":
        assert region.x_range is not None
        return RegionBounds(edge + region.x_range[0], edge + region.x_range[1], y_min, y_max)
    if region.kind == "edge_band":
        assert region.overhang_fraction is not None
        if object_depth is None or not object_depth > 0:
            raise ValueError(f"region {region.name!r} is an edge band: give the object's depth (> 0 m)")
        lo, hi = region.overhang_fraction
        return RegionBounds(edge + (0.5 - hi) * object_depth, edge + (0.5 - lo) * object_depth, y_min, y_max)
    raise ValueError(f"unknown region kind {region.kind!r} (known: {', '.join(REGION_KINDS)})")


def region_area(region: FinalRegion, scene: SceneAnchors, object_depth: float | None = None) -> float:
    """Area of the resolved region (m^2)."""
    return resolve_region(region, scene, object_depth).area


def relative_size(
    region: FinalRegion, scene: SceneAnchors, reference_area: float, object_depth: float | None = None
) -> float:
    """size(F) of eq. (7): the region's area over `reference_area`."""
    if not reference_area > 0:
        raise ValueError("reference area must be positive")
    return region_area(region, scene, object_depth) / reference_area
