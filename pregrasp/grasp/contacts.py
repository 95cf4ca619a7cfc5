"""Grasp contacts from the real finger and object geometry, and whether they hold the object.

Contacts are the hand's finger links and palm geoms within `tolerance` of the object; each
contact's point is the nearest point on the object and its normal points from the hand's nearest
point to it (into the object) — at an edge or a corner that is the true contact normal, where a
face normal is not; for a gap too small to give a direction, the normal of the touching capsule
there, and for a pad pressed slightly inside the object, the mesh's face normal. Quality is the Ferrari–Canny
epsilon (`pregrasp.grasp.quality`) about the object's centre of mass, torques divided by the
radius of the object's bounding sphere.

`carries_weight` asks whether contact forces within each contact's force limit can balance the
object's weight: a linear feasibility problem over the friction-cone edge magnitudes λ_ij ≥ 0,

    Σ_ij λ_ij w_ij = (0, 0, m g, 0, 0, 0) / (1, L)   and   Σ_j λ_ij ≤ F_i,

with w_ij the primitive wrenches of `contact_wrenches` (normal component 1, so Σ_j λ_ij is the
normal force of contact i; F_i a finger link's limit from its servos), and for each hand the
torques its contact forces load on each arm and wrist joint k within that servo's limit,
|Σ_(i on the hand) Σ_j λ_ij J_k(p_i)ᵀ f_ij| ≤ τ_k (f_ij the force part of w_ij).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import trimesh
from scipy.optimize import linprog

from pregrasp.adapt.rating import finger_force_limit
from pregrasp.grasp.quality import contact_wrenches, epsilon_of_wrenches
from pregrasp.world.kinematics import FingerChain, SceneQuery, arm_servo_limits, finger_chains

GRAVITY = 9.81
NORMAL_FROM_GAP = 2e-4  # m: gaps at least this wide give the contact normal


@dataclass(frozen=True)
class GraspContact:
    """A hand–object contact: which part, where (world), inward normal (world), gap (m)."""

    side: str
    part: str  # finger name ("th", "ff", ...) or "palm"
    point: tuple[float, float, float]
    normal: tuple[float, float, float]
    distance: float
    force_limit: float  # N along the normal (a finger link: its own servos'; the palm: unbounded here, see `carries_weight`)
    body: int = -1  # the hand body that touches (its arm and wrist servos carry the contact's load)


def _surface_normals(query: SceneQuery, points_world: np.ndarray) -> np.ndarray:
    """Outward mesh normals of the object at (the points nearest to) world points."""
    obj = query.scene.object
    body = query.model.body("object").id
    rot = query.data.xmat[body].reshape(3, 3)
    origin = query.data.xpos[body]
    local = (points_world - origin) @ rot
    _, _, faces = trimesh.proximity.closest_point(obj.mesh, local)
    return np.asarray(obj.mesh.face_normals)[faces] @ rot.T


def link_force_limit(query: SceneQuery, chain: FingerChain, body: int, point: np.ndarray, direction: np.ndarray) -> float:
    """Largest force (N) a finger link can exert at `point` along `direction` (its servos' torques)."""
    jac = chain.fold_jacobian(query.point_jacobian(body, point, chain.dofs))
    return finger_force_limit(jac, direction, chain.torque_limits)


def grasp_contacts(query: SceneQuery, sides: Sequence[str], tolerance: float = 2e-3) -> tuple[GraspContact, ...]:
    """The hand–object contacts at the current state: every finger link and palm geom within
    `tolerance` of the object (see the module docstring)."""
    model = query.model
    found: list[tuple[str, str, int, int, np.ndarray, np.ndarray, float, FingerChain | None]] = []
    for side in sides:
        chain_of = {g: c for c in finger_chains(query.scene, side) for g in c.geoms}
        palm_body = model.body(query.scene.robot.palm_body(side)).id
        for geom in sorted(query.hand_geoms(side)):
            chain = chain_of.get(geom)
            if chain is None and model.geom_bodyid[geom] != palm_body:
                continue  # wrist and other non-contact parts
            dist, on_hand, on_object = query.geom_distance(geom)
            if dist <= tolerance and np.all(np.isfinite(on_object)):
                part = chain.name if chain is not None else "palm"
                found.append((side, part, int(model.geom_bodyid[geom]), geom, on_hand, on_object, dist, chain))
    if not found:
        return ()
    face_normals = -_surface_normals(query, np.array([f[5] for f in found]))
    contacts = []
    for (side, part, body, geom, on_hand, on_object, dist, chain), face_normal in zip(found, face_normals):
        # the contact normal is the direction between the nearest points (exact for convex
        # shapes, and right at edges and corners); when they coincide, the mesh face normal
        gap = np.asarray(on_object) - np.asarray(on_hand)
        if dist > NORMAL_FROM_GAP:
            normal = gap / np.linalg.norm(gap)
        elif dist >= 0.0:
            normal = _capsule_normal(query, geom, np.asarray(on_object))
            normal = face_normal if normal is None else normal
        else:  # penetrating: the nearest points of MuJoCo's distance query give no direction
            normal = face_normal
        limit = np.inf if chain is None else link_force_limit(query, chain, body, on_hand, normal)
        contacts.append(GraspContact(side=side, part=part, point=tuple(map(float, on_object)), normal=tuple(map(float, normal)),
                                     distance=float(dist), force_limit=float(limit), body=body))
    return tuple(contacts)


def _capsule_normal(query: SceneQuery, geom: int, point: np.ndarray) -> np.ndarray | None:
    """For a capsule touching `point`: the direction from its axis to the point (its surface
    normal there), or None for other geom types."""
    import mujoco

    model, data = query.model, query.data
    if model.geom_type[geom] != mujoco.mjtGeom.mjGEOM_CAPSULE:
        return None
    axis = data.geom_xmat[geom].reshape(3, 3)[:, 2]
    half = model.geom_size[geom][1]
    centre = data.geom_xpos[geom]
    t = np.clip(np.dot(point - centre, axis), -half, half)
    direction = point - (centre + t * axis)
    norm = np.linalg.norm(direction)
    return direction / norm if norm > 1e-9 else None


def object_centre_and_length(query: SceneQuery) -> tuple[np.ndarray, float]:
    """The object's centre of mass (world) and its bounding-sphere radius (the torque scale L)."""
    body = query.model.body("object").id
    extents = np.asarray(query.scene.object.extents, dtype=float)
    return query.data.xipos[body].copy(), float(np.linalg.norm(extents) / 2)


def grasp_epsilon(query: SceneQuery, contacts: Sequence[GraspContact], friction: float, edges: int = 8, floor: float = 0.0) -> float:
    """Ferrari–Canny epsilon of the contacts on the object in `query` (with `floor`: an upper
    bound below `floor` when epsilon is shown to lie below it, `epsilon_of_wrenches`)."""
    if len(contacts) < 2:
        return 0.0
    centre, length = object_centre_and_length(query)
    wrenches = contact_wrenches(
        np.array([c.point for c in contacts]), np.array([c.normal for c in contacts]), friction, centre, length, edges
    )
    return epsilon_of_wrenches(wrenches, floor)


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
    limits = np.array([c.force_limit for c in contacts])
    bounded = np.flatnonzero(np.isfinite(limits))
    rows = np.zeros((len(bounded), n * edges))
    for r, i in enumerate(bounded):
        rows[r, i * edges:(i + 1) * edges] = 1.0
    arm_rows, arm_limits = _arm_load_rows(query, contacts, wrenches[:, :3], edges)
    result = linprog(
        c=np.ones(n * edges), A_eq=wrenches.T, b_eq=target, A_ub=np.vstack([rows, arm_rows]),
        b_ub=np.concatenate([limits[bounded], arm_limits]), bounds=(0, None), method="highs",
    )
    return bool(result.status == 0)


def _arm_load_rows(query: SceneQuery, contacts: Sequence[GraspContact], forces: np.ndarray, edges: int) -> tuple[np.ndarray, np.ndarray]:
    """Rows of |Σ_(i on hand h) Σ_j λ_ij J_k(p_i)ᵀ f_ij| ≤ τ_k for each hand h and each of its arm
    and wrist joints k: every contact force of a hand is carried through its wrist and arm, whose
    servos hold at most their torque limits τ_k (a Shadow Hand's wrist flexion 2.2 N m caps a
    two-handed squeeze of a 3.85 kg jug). The robot's own weight is compensated in the model."""
    n = len(contacts)
    rows, limits = [], []
    for side in sorted({c.side for c in contacts}):
        dofs, torque = arm_servo_limits(query.scene, side)
        load = np.zeros((len(dofs), n * edges))
        for i, c in enumerate(contacts):
            if c.side != side or c.body < 0:
                continue
            jac = query.point_jacobian(c.body, np.asarray(c.point), dofs)  # (3, k)
            load[:, i * edges:(i + 1) * edges] = jac.T @ forces[i * edges:(i + 1) * edges].T
        finite = np.isfinite(torque)
        rows += [load[finite], -load[finite]]
        limits += [torque[finite], torque[finite]]
    if not rows:
        return np.zeros((0, n * edges)), np.zeros(0)
    return np.vstack(rows), np.concatenate(limits)
