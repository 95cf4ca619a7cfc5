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

    With `floor` > 0 the caller only asks whether epsilon reaches it: when a direction u is found
    whose support h(u) = max_i w_i·u lies below `floor` (`support_below`), the result is
    max(0, h(u)), an upper bound on epsilon (the ball of radius ε lies in the hull, so ε ≤ h(u)
    for every unit u) that is below `floor` too, and the 6-D hull is not built."""
    w = np.asarray(wrenches, dtype=float)
    if len(w) <= w.shape[1] or np.linalg.matrix_rank(w, tol=1e-9) < w.shape[1]:
        return 0.0  # the wrenches do not span the space: some direction cannot be resisted
    if w.shape[1] == 6 and not (_origin_interior(w[:, :3]) and _origin_interior(w[:, 3:])):
        # exact shortcut: the projection of a hull with the origin inside contains the origin
        # too, so forces or torques alone that cannot oppose every direction mean epsilon 0
        return 0.0
    if floor > 0.0:
        support = support_below(w, floor)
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


def support_below(wrenches: np.ndarray, floor: float, iterations: int = 256) -> float | None:
    """A support value h(u) = max_i w_i·u below `floor` for some unit u, or None if none was found.

    u = −x/|x| along Frank–Wolfe iterates x toward the point of conv(w) nearest the origin
    (x ← x + t (s − x), s the wrench minimising s·x, t the exact line-search step): when the
    origin lies outside the hull, −x*/|x*| has h < 0; when it lies inside but near a facet, the
    iterates' directions approach that facet's normal. ~2 µs an iteration for 32 wrenches, where
    the 6-D hull takes ~3 ms (over 480 grasp tests of three Table 2 plans, 461 below 0.01, this
    found 407 of them)."""
    w = np.asarray(wrenches, dtype=float)
    x = w[np.argmin(np.einsum("ij,ij->i", w, w))].copy()
    for _ in range(iterations):
        norm = float(np.sqrt(x @ x))
        if norm < 1e-12:
            return None
        d = w @ x
        k = int(np.argmin(d))
        support = -float(d[k]) / norm
        if support < floor:
            return support
        g = x - w[k]
        gg = float(g @ g)
        t = float(x @ g) / gg if gg > 1e-18 else 0.0
        if t <= 0.0:
            return None  # x is the nearest point already and its direction shows nothing below floor
        x -= min(1.0, t) * g
    return None


def _origin_interior(points: np.ndarray) -> bool:
    """Whether the origin lies strictly inside conv(points) (3-D, cheap next to the 6-D hull)."""
    try:
        hull = ConvexHull(points)
    except QhullError:
        return False  # flat or degenerate: no interior
    return bool(np.all(hull.equations[:, -1] < -1e-12))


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
