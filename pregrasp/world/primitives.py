"""Closed meshes built from primitives, with their convex decompositions.

Used by the object library (`pregrasp.world.objects`). Round sections are polygons; a polygon
with `CIRCLE_SECTIONS` sides deviates from its circle by the sagitta r (1 - cos(pi / n)), which
is 0.12 mm at r = 100 mm (the largest library radius), well under the 0.5 mm chord budget.
All lengths are metres; every function is deterministic.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import trimesh

CIRCLE_SECTIONS = 64
"""Sides of a round section; a multiple of 4, so polygon extents equal the circle's diameter."""

Station = tuple[float, np.ndarray]
"""A loft station: height z and a convex (k, 2) ring, counter-clockwise seen from +z."""


def sagitta(radius: float, angle: float) -> float:
    """Largest gap between an arc of `angle` radians and its chord: r (1 - cos(angle / 2))."""
    return radius * (1.0 - math.cos(angle / 2.0))


def convex_hull(points: np.ndarray) -> trimesh.Trimesh:
    """The convex hull of `points` as a closed, outward-facing mesh (qhull)."""
    return trimesh.Trimesh(vertices=np.asarray(points, dtype=float), process=False).convex_hull


def circle_ring(radius: float, sections: int = CIRCLE_SECTIONS) -> np.ndarray:
    """(sections, 2) points on a circle, the first at angle 0, counter-clockwise."""
    angles = 2.0 * np.pi * np.arange(sections) / sections
    return radius * np.column_stack((np.cos(angles), np.sin(angles)))


def _ray_to_rounded_rect(direction: np.ndarray, half: np.ndarray, corner_radius: float) -> float:
    """Distance from the centre along unit `direction` (first quadrant) to a rounded rectangle."""
    dx, dy = direction
    t_side = min(half[0] / dx if dx > 1e-12 else math.inf, half[1] / dy if dy > 1e-12 else math.inf)
    hit = t_side * direction
    corner = half - corner_radius
    if hit[0] <= corner[0] + 1e-12 or hit[1] <= corner[1] + 1e-12:
        return t_side
    along = float(direction @ corner)
    return along + math.sqrt(max(along**2 - float(corner @ corner) + corner_radius**2, 0.0))


def polar_rounded_rect_ring(half_x: float, half_y: float, corner_radius: float, sections: int) -> np.ndarray:
    """(sections, 2) points of a rounded rectangle at evenly spaced polar angles.

    Sampling by angle makes rings of different shapes correspond vertex for vertex, so a loft
    can blend a rounded square into a circle. `sections` should be a multiple of 4.
    """
    half = np.array([half_x, half_y])
    angles = 2.0 * np.pi * np.arange(sections) / sections
    points = []
    for angle in angles:
        direction = np.array([math.cos(angle), math.sin(angle)])
        distance = _ray_to_rounded_rect(np.abs(direction), half, corner_radius)
        points.append(distance * direction)
    return np.array(points)


def rounded_rect_ring(half_x: float, half_y: float, corner_radius: float, max_chord_error: float) -> np.ndarray:
    """Counter-clockwise outline of a rounded rectangle; each corner arc split so its sagitta < bound."""
    if corner_radius <= 0.0:
        return np.array([[half_x, -half_y], [half_x, half_y], [-half_x, half_y], [-half_x, -half_y]])
    segments = 1
    while sagitta(corner_radius, (math.pi / 2) / segments) >= max_chord_error:
        segments += 1
    centres = [(half_x - corner_radius, half_y - corner_radius), (-half_x + corner_radius, half_y - corner_radius),
               (-half_x + corner_radius, -half_y + corner_radius), (half_x - corner_radius, -half_y + corner_radius)]
    points = []
    for quadrant, (cx, cy) in enumerate(centres):
        for step in range(segments + 1):
            angle = quadrant * math.pi / 2 + step * (math.pi / 2) / segments
            points.append((cx + corner_radius * math.cos(angle), cy + corner_radius * math.sin(angle)))
    return np.array(points)


def loft(stations: Sequence[Station]) -> trimesh.Trimesh:
    """Closed mesh through rings at increasing heights, matched vertex for vertex, capped at both ends."""
    rings = [np.column_stack((ring, np.full(len(ring), z))) for z, ring in stations]
    count = len(rings[0])
    vertices = np.vstack(rings + [[0.0, 0.0, stations[0][0]], [0.0, 0.0, stations[-1][0]]])
    bottom, top = len(vertices) - 2, len(vertices) - 1
    faces = []
    for level in range(len(rings) - 1):
        low, high = level * count, (level + 1) * count
        for i in range(count):
            j = (i + 1) % count
            faces += [(low + i, low + j, high + j), (low + i, high + j, high + i)]
    last = (len(rings) - 1) * count
    for i in range(count):
        j = (i + 1) % count
        faces += [(bottom, j, i), (top, last + i, last + j)]
    return trimesh.Trimesh(vertices=vertices, faces=np.array(faces), process=True)


def _station_points(stations: Sequence[Station], first: int, last: int) -> np.ndarray:
    return np.vstack([np.column_stack((ring, np.full(len(ring), z))) for z, ring in stations[first:last + 1]])


def loft_convex_parts(stations: Sequence[Station], rel_tol: float = 2e-3) -> tuple[trimesh.Trimesh, ...]:
    """Exact convex decomposition of a loft of convex rings.

    Each segment between consecutive stations is convex (the hull of two convex sections).
    Neighbouring segments are merged while the merged hull is no larger than the sum of the
    segment hulls by more than `rel_tol` (i.e. while the profile stays concave).
    """
    segment_volumes = [convex_hull(_station_points(stations, i, i + 1)).volume for i in range(len(stations) - 1)]
    parts, start, end = [], 0, 1
    while end < len(stations):
        if end + 1 < len(stations):
            merged = convex_hull(_station_points(stations, start, end + 1))
            if merged.volume <= (1.0 + rel_tol) * sum(segment_volumes[start:end + 1]):
                end += 1
                continue
        parts.append(convex_hull(_station_points(stations, start, end)))
        start, end = end, end + 1
    return tuple(parts)


def extrude_star(outline: np.ndarray, centre: Sequence[float], thickness: float) -> trimesh.Trimesh:
    """Closed prism of a polygon that is star-shaped about `centre`, z from -t/2 to +t/2.

    `outline` is counter-clockwise (n, 2); the cap is a triangle fan from `centre`, which
    must see every outline vertex.
    """
    outline = np.asarray(outline, dtype=float)
    count = len(outline)
    vertices = np.vstack((outline, np.asarray(centre, dtype=float)[None, :]))
    faces = np.array([(count, i, (i + 1) % count) for i in range(count)])
    mesh = trimesh.creation.extrude_triangulation(vertices, faces, thickness)
    mesh.apply_translation((0.0, 0.0, -thickness / 2.0))
    return mesh


def prism_hull(polygon: np.ndarray, thickness: float) -> trimesh.Trimesh:
    """Convex prism over a convex polygon, z from -t/2 to +t/2."""
    polygon = np.asarray(polygon, dtype=float)
    low = np.column_stack((polygon, np.full(len(polygon), -thickness / 2.0)))
    high = np.column_stack((polygon, np.full(len(polygon), thickness / 2.0)))
    return convex_hull(np.vstack((low, high)))


def annulus(inner_radius: float, outer_radius: float, thickness: float,
            sections: int = CIRCLE_SECTIONS) -> trimesh.Trimesh:
    """A flat ring (disc with a centre hole), z from -t/2 to +t/2, vertices at angles 2 pi k / sections."""
    return trimesh.creation.annulus(r_min=inner_radius, r_max=outer_radius, height=thickness, sections=sections)


def sectors_for_chord_error(inner_radius: float, max_chord_error: float, sections: int = CIRCLE_SECTIONS) -> int:
    """Fewest ring sectors (a divisor of `sections`) whose inner chords stay within the bound.

    The hull of a ring sector replaces its inner arc (angle 2 pi / n) by a chord; that fills
    the hole by at most the sagitta r_in (1 - cos(pi / n)).
    """
    for count in range(1, sections + 1):
        if sections % count == 0 and sagitta(inner_radius, 2.0 * math.pi / count) < max_chord_error:
            return count
    raise ValueError(f"no sector count up to {sections} keeps the chord error below {max_chord_error} m")


def annulus_sectors(inner_radius: float, outer_radius: float, thickness: float, count: int,
                    sections: int = CIRCLE_SECTIONS) -> tuple[trimesh.Trimesh, ...]:
    """Convex decomposition of `annulus(...)` into `count` ring sectors (hulls of its own vertices)."""
    per_sector = sections // count
    parts = []
    for sector in range(count):
        angles = 2.0 * np.pi * (sector * per_sector + np.arange(per_sector + 1)) / sections
        circle = np.column_stack((np.cos(angles), np.sin(angles)))
        ring = np.vstack((inner_radius * circle, outer_radius * circle))
        parts.append(prism_hull(ring, thickness))
    return tuple(parts)
