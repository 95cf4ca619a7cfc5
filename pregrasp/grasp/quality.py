"""Grasp quality: the Ferrari–Canny epsilon (L1 / Q1) of a set of frictional point contacts.

Convention (DESIGN.md): each contact's Coulomb cone is linearised with `edges` unit-normal
edges f_ij = n_i + μ (cos θ_j t1_i + sin θ_j t2_i), θ_j = 2πj/edges, where n_i is the inward
contact normal (pointing into the object) and t1_i, t2_i span its tangent plane. Each edge gives
the wrench w_ij = (f_ij, (p_i − c) × f_ij / L), with c the object's reference point (its centre)
and L the characteristic length that turns torques into forces (we use the radius of the
object's bounding sphere about c unless told otherwise). The grasp wrench space is
conv{w_ij}; epsilon is the radius of the largest origin-centred ball inside it, and 0 when the
origin is not in its interior (no force closure).

Reference values (tests): the 6-D cross-polytope ±e_i gives 1/√6; a cube of half-width 0.05 m
with one contact at each face centre, μ = 0.5, L = 0.05, gives 1/√6 with 8 edges and
1/(2√3) with 4; two antipodal point contacts give 0.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import ConvexHull, QhullError


def tangent_basis(normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors completing `normal` to a right-handed orthonormal frame (deterministic)."""
    n = normal / np.linalg.norm(normal)
    helper = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    t1 = np.cross(n, helper)
    t1 /= np.linalg.norm(t1)
    return t1, np.cross(n, t1)


def contact_wrenches(
    points: np.ndarray, normals: np.ndarray, friction: float, centre: np.ndarray, length: float, edges: int = 8
) -> np.ndarray:
    """(n·edges, 6) primitive wrenches of the linearised friction cones (module docstring)."""
    points = np.atleast_2d(np.asarray(points, dtype=float))
    normals = np.atleast_2d(np.asarray(normals, dtype=float))
    if points.shape != normals.shape or points.shape[1] != 3:
        raise ValueError("points and normals must both be (n, 3)")
    if not length > 0:
        raise ValueError("the characteristic length must be positive")
    angles = 2.0 * np.pi * np.arange(edges) / edges
    cos, sin = np.cos(angles)[:, None], np.sin(angles)[:, None]
    blocks = []
    for p, n in zip(points, normals):
        n = n / np.linalg.norm(n)
        t1, t2 = tangent_basis(n)
        forces = n[None, :] + friction * (cos * t1[None, :] + sin * t2[None, :])  # (edges, 3)
        blocks.append(np.hstack([forces, np.cross(p - centre, forces) / length]))
    return np.vstack(blocks) if blocks else np.zeros((0, 6))


def epsilon_of_wrenches(wrenches: np.ndarray, floor: float = 0.0) -> float:
    """Radius of the largest origin-centred ball in conv(wrenches); 0 if the origin is not interior.

    Every unit direction u bounds epsilon from above by the support h(u) = max_i w_i·u (the ball
    of radius ε lies in the hull). With `floor` > 0 the caller only asks whether epsilon reaches
    it: once some h(u) lies below `floor` (`support_bound`), max(0, h(u)) is returned, an upper
    bound on epsilon below `floor` too, and the 6-D hull (~1 700 facets for 40 wrenches, ~8 ms)
    is not built. Above the floor the value is the hull's, exactly."""
    w = np.asarray(wrenches, dtype=float)
    if len(w) <= w.shape[1] or np.linalg.matrix_rank(w, tol=1e-9) < w.shape[1]:
        return 0.0  # the wrenches do not span the space: some direction cannot be resisted
    if w.shape[1] == 6:
        # the projections: if forces or torques alone cannot oppose every direction, epsilon is 0
        # (the projection of a hull with the origin inside contains the origin too); else each
        # projected facet's offset is h(u) for u = (its normal, 0) or (0, its normal)
        forces, torques = _interior_depth(w[:, :3]), _interior_depth(w[:, 3:])
        if forces is None or torques is None:
            return 0.0
        depth = min(forces, torques)
        if depth < floor:
            return depth
    if floor > 0.0:
        support = support_bound(w, floor)
        if support is not None:
            return max(0.0, support)
    try:
        hull = ConvexHull(w)
    except QhullError:
        # many near-coplanar wrenches (two palms flat on a box's faces: ~180 of them) can end in a
        # Qhull topology error; the joggled hull (points moved by ~1e-11) is then the answer
        try:
            hull = ConvexHull(w, qhull_options="QJ")
        except QhullError:
            return 0.0
    # Facet equations a·x + b <= 0 inside, with |a| = 1: the origin's distance to facet is -b.
    offsets = -hull.equations[:, -1]
    return float(max(0.0, offsets.min()))


SUBSET_STRIDES = (4, 2)
"""`support_bound` tries the facet normals of the hulls of every 4th, then every 2nd wrench."""


def support_bound(wrenches: np.ndarray, floor: float) -> float | None:
    """A support value h(u) = max_i w_i·u below `floor` for some unit u, or None if none was found.

    The directions u are the facet normals of the hull of a subset of the wrenches (every k-th
    row, k in `SUBSET_STRIDES`): a hull inside the full one whose facets lie near the full
    hull's, so that its normals near the origin's nearest facets find supports close to
    epsilon. Every h(u) is an exact upper bound, whatever the subset. For 40 wrenches (five
    contacts, 8 cone edges each) the hull of every 4th has ~45 facets (~0.4 ms) and of every 2nd
    ~370 (~2.6 ms), against ~1 700 (~8 ms) for all. 649 grasp tests of four Table 2 plans (floor
    0.01): 10 do not span, 341 fail the projections' interior test, 51 have a projection's depth
    below the floor, every 4th finds 27 and every 2nd 115 more; 105 hulls are built (69 reach the
    floor), where Frank–Wolfe iterations toward the hull's point nearest the origin (before) left
    235 to build. The verdicts and the values reaching the floor are the same; 0.61x the time."""
    w = np.asarray(wrenches, dtype=float)
    for stride in SUBSET_STRIDES:
        subset = w[::stride]
        if len(subset) <= w.shape[1]:
            continue
        try:
            normals = ConvexHull(subset).equations[:, :-1]
        except QhullError:
            continue  # the subset is flat or degenerate: no facets to take directions from
        support = float((w @ normals.T).max(axis=0).min())
        if support < floor:
            return support
    return None


def _interior_depth(points: np.ndarray) -> float | None:
    """The distance from the origin to the nearest facet of conv(points) (3-D, cheap next to the
    6-D hull), or None when the origin does not lie strictly inside."""
    try:
        hull = ConvexHull(points)
    except QhullError:
        return None  # flat or degenerate: no interior
    offsets = -hull.equations[:, -1]
    return float(offsets.min()) if np.all(offsets > 1e-12) else None


def ferrari_canny_epsilon(
    points: np.ndarray,
    normals: np.ndarray,
    friction: float,
    centre: np.ndarray,
    length: float,
    edges: int = 8,
) -> float:
    """Ferrari–Canny epsilon of point contacts with friction (see the module docstring)."""
    return epsilon_of_wrenches(contact_wrenches(points, normals, friction, np.asarray(centre, dtype=float), length, edges))
