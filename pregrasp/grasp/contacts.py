"""Grasp contacts from the real finger and object geometry, and whether they hold the object.

Contacts are the hand's distal pads and palm geoms within `tolerance` of the object; each
contact's point is the nearest point on the object and its normal the object's outward face
normal there (from the mesh), negated to point into the object. Quality is the Ferrari–Canny
epsilon (`pregrasp.grasp.quality`) about the object's centre of mass, torques divided by the
radius of the object's bounding sphere.

`carries_weight` asks whether contact forces within each contact's force limit can balance the
object's weight: a linear feasibility problem over the friction-cone edge magnitudes λ_ij ≥ 0,

    Σ_ij λ_ij w_ij = (0, 0, m g, 0, 0, 0) / (1, L)   and   Σ_j λ_ij ≤ F_i,

with w_ij the primitive wrenches of `contact_wrenches` (normal component 1, so Σ_j λ_ij is the
normal force of contact i).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import trimesh
from scipy.optimize import linprog

from pregrasp.adapt.rating import finger_force_limit
from pregrasp.grasp.quality import contact_wrenches, epsilon_of_wrenches
from pregrasp.world.kinematics import FingerChain, SceneQuery, finger_chains

GRAVITY = 9.81
PALM_FORCE_LIMIT = 40.0  # N: a palm contact is pushed by the arm, far stronger than a finger


@dataclass(frozen=True)
class GraspContact:
    """A hand–object contact: which part, where (world), inward normal (world), gap (m)."""

    side: str
    part: str  # finger name ("th", "ff", ...) or "palm"
    point: tuple[float, float, float]
    normal: tuple[float, float, float]
    distance: float
    force_limit: float  # N along the normal


def _surface_normals(query: SceneQuery, points_world: np.ndarray) -> np.ndarray:
    """Outward mesh normals of the object at (the points nearest to) world points."""
    obj = query.scene.object
    body = query.model.body("object").id
    rot = query.data.xmat[body].reshape(3, 3)
    origin = query.data.xpos[body]
    local = (points_world - origin) @ rot
    _, _, faces = trimesh.proximity.closest_point(obj.mesh, local)
    return np.asarray(obj.mesh.face_normals)[faces] @ rot.T


def pad_force_limit(query: SceneQuery, chain: FingerChain, point: np.ndarray, direction: np.ndarray) -> float:
    """Largest force (N) a finger pad can exert at `point` along `direction` (its servos' torques)."""
    jac = chain.fold_jacobian(query.point_jacobian(chain.distal_body, point, chain.dofs))
    return finger_force_limit(jac, direction, chain.torque_limits)


def grasp_contacts(query: SceneQuery, sides: Sequence[str], tolerance: float = 2e-3) -> tuple[GraspContact, ...]:
    """The hand–object contacts at the current state (see the module docstring)."""
    found: list[tuple[str, str, np.ndarray, float]] = []
    chains = {(side, c.name): c for side in sides for c in finger_chains(query.scene, side)}
    finger_points: dict[int, np.ndarray] = {}
    for side in sides:
        for tip in query.fingertip_distances(side):
            if tip.distance <= tolerance and np.all(np.isfinite(tip.object_point)):
                finger_points[len(found)] = tip.finger_point
                found.append((side, tip.finger, tip.object_point, tip.distance))
        pads = query.hand_geoms(side, query.scene.robot.finger_names())
        palm_body = query.model.body(query.scene.robot.palm_body(side)).id
        for geom in query.hand_geoms(side) - pads:
            if query.model.geom_bodyid[geom] != palm_body:
                continue
            dist, _, on_object = query.geom_distance(geom)
            if dist <= tolerance and np.all(np.isfinite(on_object)):
                found.append((side, "palm", on_object, dist))
    if not found:
        return ()
    points = np.array([f[2] for f in found])
    normals = -_surface_normals(query, points)
    contacts = []
    for i, ((side, part, point, dist), normal) in enumerate(zip(found, normals)):
        limit = PALM_FORCE_LIMIT if part == "palm" else pad_force_limit(query, chains[(side, part)], finger_points[i], normal)
        contacts.append(GraspContact(side=side, part=part, point=tuple(map(float, point)), normal=tuple(map(float, normal)),
                                     distance=float(dist), force_limit=float(limit)))
    return tuple(contacts)


def object_centre_and_length(query: SceneQuery) -> tuple[np.ndarray, float]:
    """The object's centre of mass (world) and its bounding-sphere radius (the torque scale L)."""
    body = query.model.body("object").id
    extents = np.asarray(query.scene.object.extents, dtype=float)
    return query.data.xipos[body].copy(), float(np.linalg.norm(extents) / 2)


def grasp_epsilon(query: SceneQuery, contacts: Sequence[GraspContact], friction: float, edges: int = 8) -> float:
    """Ferrari–Canny epsilon of the contacts on the object in `query`."""
    if len(contacts) < 2:
        return 0.0
    centre, length = object_centre_and_length(query)
    wrenches = contact_wrenches(
        np.array([c.point for c in contacts]), np.array([c.normal for c in contacts]), friction, centre, length, edges
    )
    return epsilon_of_wrenches(wrenches)


def carries_weight(query: SceneQuery, contacts: Sequence[GraspContact], friction: float, edges: int = 8) -> bool:
    """Whether contact forces within their limits can hold the object against gravity (module docstring)."""
    if not contacts:
        return False
    centre, length = object_centre_and_length(query)
    wrenches = contact_wrenches(
        np.array([c.point for c in contacts]), np.array([c.normal for c in contacts]), friction, centre, length, edges
    )
    weight = query.scene.object.mass * GRAVITY
    target = np.array([0.0, 0.0, weight, 0.0, 0.0, 0.0])
    n = len(contacts)
    bounds_matrix = np.zeros((n, n * edges))
    for i in range(n):
        bounds_matrix[i, i * edges:(i + 1) * edges] = 1.0
    result = linprog(
        c=np.ones(n * edges), A_eq=wrenches.T, b_eq=target, A_ub=bounds_matrix,
        b_ub=np.array([c.force_limit for c in contacts]), bounds=(0, None), method="highs",
    )
    return bool(result.status == 0)
