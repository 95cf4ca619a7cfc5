"""Object features for the category classifier (paper §5.1): dimensions, weight and curvature.

All features are computed from the triangle mesh in the object frame (z is the known upright
axis, §5) and the object's mass, and are invariant to the object's yaw about z and to how finely
the surface is meshed.

Dimensions
    `height` is the extent along z. `length` >= `width` are the sides of the minimum-area
    rectangle that contains the object's footprint (the convex hull of the vertices projected on
    the xy-plane). For an object whose sides are aligned with the x and y axes this is the
    bounding box in the object frame; for a yawed mesh it is the yaw-free bounding box.

Curvature (the "fourfold side-normal dispersion" of the convex hull)
    Take the convex hull of the mesh and, for each hull facet i, its area A_i and unit normal
    n_i. The horizontal part of n_i has length h_i = |(n_x, n_y)| and direction theta_i. With
    weights w_i = A_i h_i (the facet's area seen from the side),

        R = | sum_i w_i exp(4 j theta_i) | / sum_i w_i,      curvature = 1 - R.

    The factor 4 maps the four side directions of any rectangle (theta, theta + 90°, ...) onto
    one, so a box at any yaw has R = 1 and curvature 0. The side normals of a cylinder, cone or
    sphere spread evenly over the circle and cancel: curvature 1, for any regular n-gon section
    with n >= 5 (not only in the limit), which makes it stable under remeshing. A box with
    rounded vertical edges gets the fraction of its side area that is rounded. A cylinder lying
    on its side (a bat, a bottle) has all side normals horizontal only along +-y: curvature 0,
    like a box, which is how the paper categorises the baseball bat (Table 2, O1). Top and bottom
    faces do not count (h_i = 0). Using the hull makes the measure indifferent to holes,
    duplicate or inner faces and concavities, and damps scan noise (only extreme points form
    hull facets).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh
from scipy.spatial import ConvexHull, QhullError

from pregrasp.errors import MeshError, PregraspInputError

#: Order of the feature vector used by the classifier.
FEATURE_NAMES: tuple[str, ...] = ("length", "width", "height", "mass", "curvature")
#: Units of the features, for printing.
FEATURE_UNITS: dict[str, str] = {"length": "m", "width": "m", "height": "m", "mass": "kg", "curvature": ""}

# Plausible range of an object's extent (m): outside it the mesh is almost surely in other units.
_MAX_EXTENT = 5.0
_MIN_EXTENT = 1e-4


@dataclass(frozen=True)
class ObjectFeatures:
    """Features of one object (§5.1). Lengths in m, mass in kg, curvature in [0, 1]."""

    length: float
    width: float
    height: float
    mass: float
    curvature: float

    def as_array(self) -> np.ndarray:
        return np.array([getattr(self, name) for name in FEATURE_NAMES], dtype=float)

    def as_dict(self) -> dict[str, float]:
        return {name: float(getattr(self, name)) for name in FEATURE_NAMES}


def check_mass(mass: float, name: str = "object") -> float:
    """The mass as a float; a `PregraspInputError` if it is not a finite positive number of kg."""
    try:
        value = float(mass)
    except (TypeError, ValueError):
        raise PregraspInputError(f"mass of {name} must be a number in kg, got {mass!r}") from None
    if not np.isfinite(value) or value <= 0.0:
        raise PregraspInputError(f"mass of {name} must be a finite positive number of kg, got {mass!r}")
    return value


def _mesh_points(mesh: trimesh.Trimesh, name: str) -> np.ndarray:
    """Vertices used by at least one face, checked for finiteness."""
    vertices = np.asarray(mesh.vertices, dtype=float)
    faces = np.asarray(mesh.faces)
    if faces.size == 0 or vertices.size == 0:
        raise MeshError(f"mesh of {name} has no faces; give a closed triangle mesh")
    if faces.ndim != 2 or faces.shape[1] != 3 or faces.min() < 0 or faces.max() >= len(vertices):
        raise MeshError(f"mesh of {name} has faces that index missing vertices")
    points = vertices[np.unique(faces)]
    if not np.all(np.isfinite(points)):
        raise MeshError(f"mesh of {name} has NaN or infinite vertex coordinates")
    return points


def _min_area_rectangle(xy: np.ndarray) -> tuple[float, float]:
    """Sides (long, short) of the minimum-area rectangle around 2-D points.

    Rotating calipers, vectorised: one side of the optimal rectangle lies on a hull edge; for each
    edge the extreme vertices along the edge, against it and across it are found by a binary
    search on the (monotone) outward-normal angles of the counter-clockwise hull.
    """
    hull = ConvexHull(xy)
    ring = xy[hull.vertices]  # counter-clockwise for 2-D input
    edges = np.roll(ring, -1, axis=0) - ring
    keep = np.linalg.norm(edges, axis=1) > 0
    ring, edges = ring[keep], edges[keep]
    count = len(ring)
    phi = np.unwrap(np.arctan2(edges[:, 1], edges[:, 0]))  # increasing, spans 2 pi
    psi = phi - np.pi / 2  # outward normal angle of edge k; vertex k is extreme for [psi[k-1], psi[k]]

    def extreme(alpha: np.ndarray) -> np.ndarray:
        shifted = psi[0] + np.mod(alpha - psi[0], 2 * np.pi)
        return np.searchsorted(psi, shifted) % count

    u = edges / np.linalg.norm(edges, axis=1)[:, None]
    n = np.stack([u[:, 1], -u[:, 0]], axis=1)  # outward normal (right of a CCW edge)
    front, back, across = extreme(phi), extreme(phi + np.pi), extreme(phi + np.pi / 2)
    side_a = np.einsum("ij,ij->i", ring[front] - ring[back], u)
    side_b = np.einsum("ij,ij->i", ring - ring[across], n)
    best = int(np.argmin(side_a * side_b))
    a, b = float(side_a[best]), float(side_b[best])
    return max(a, b), min(a, b)


def hull_curvature(points: np.ndarray) -> float:
    """Fourfold side-normal dispersion of the convex hull of `points` (see the module docstring)."""
    hull = ConvexHull(points, qhull_options="QJ")  # joggle: fast on co-circular input, deterministic
    tri = points[hull.simplices]
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    area2 = np.linalg.norm(cross, axis=1)  # twice the facet areas
    normals = hull.equations[:, :3]  # outward unit normals
    horizontal = np.hypot(normals[:, 0], normals[:, 1])
    weights = area2 * horizontal
    total = float(weights.sum())
    if total <= 0.0:
        return 0.0
    theta = np.arctan2(normals[:, 1], normals[:, 0])
    resultant = np.abs(np.sum(weights * np.exp(4j * theta))) / total
    return float(np.clip(1.0 - resultant, 0.0, 1.0))


def compute_features(mesh: trimesh.Trimesh, mass: float, name: str = "mesh") -> ObjectFeatures:
    """Features (§5.1) of a mesh given in the object frame (metres, z upright) and its mass (kg).

    Raises `MeshError` for non-finite vertices, a mesh without faces, or one without volume
    (all points on a plane or a line), and `PregraspInputError` for a bad mass. Meshes with
    holes, duplicate or inconsistent faces are accepted: the features only need the hull.
    """
    mass = check_mass(mass, name)
    points = _mesh_points(mesh, name)
    extent = points.max(axis=0) - points.min(axis=0)
    if np.any(extent > _MAX_EXTENT):
        raise MeshError(
            f"mesh of {name} is {extent.max():.4g} m across, more than {_MAX_EXTENT} m: "
            "is it in millimetres? give its units (--units mm)"
        )
    if np.any(extent < _MIN_EXTENT):
        axis = "xyz"[int(np.argmin(extent))]
        raise MeshError(
            f"mesh of {name} has no volume: its extent along {axis} is {extent.min():.3g} m; "
            "the features need a solid with thickness in x, y and z"
        )
    try:
        length, width = _min_area_rectangle(points[:, :2])
        curvature = hull_curvature(points)
    except QhullError:
        raise MeshError(
            f"mesh of {name} has no volume (its vertices lie on a plane); the features need a solid"
        ) from None
    return ObjectFeatures(
        length=length, width=width, height=float(extent[2]), mass=mass, curvature=curvature
    )
