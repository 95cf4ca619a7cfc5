"""Finger contact adaptation (paper §4.4, Fig. 4 left, step 2b).

With the hand placed (the arm already at its pose), each finger chain is moved from the template
configuration toward the object's nearest surface by an iterative, damped least-squares IK on the
distal pad's nearest point, until the pad touches (|d| ≤ tolerance) or the chain's limits stop it.
The table is an obstacle: a chain whose links enter it is treated like a pad inside the object.
The search is local, so the hand keeps its template shape (§4.4: "prevents awkward hand
configurations ... even if no fingertip contact is made the fingertips are close").

One step for a finger with pad point p_f, nearest object point p_o and Jacobian J (3 × k, over
its independent joints, coupled followers folded into their leaders):

    Δq = Jᵀ (J Jᵀ + λ² I)⁻¹ (p_o − p_f),   clipped to ±`max_step` rad and to the joint limits.

A step that ends inside the object is bisected between the last configurations outside and
inside it until the pad is within tolerance; a pad that starts inside is first opened toward the
extended hand (q → q − ½(q − q_open)) until it is out — MuJoCo's penetration depths between a
capsule and a mesh are not reliable directions to back off along.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from pregrasp.world.kinematics import FingerChain, SceneQuery


@dataclass(frozen=True)
class FingerContact:
    """A finger's pad after adaptation: signed distance to the object (m) and nearest points."""

    finger: str
    distance: float
    finger_point: tuple[float, float, float]
    object_point: tuple[float, float, float]
    in_contact: bool


@dataclass(frozen=True)
class FingerAdaptation:
    """Result of adapting all fingers: their joint values (by model joint name) and contacts."""

    joint_values: Mapping[str, float]
    contacts: tuple[FingerContact, ...]
    iterations: int

    @property
    def n_contacts(self) -> int:
        return sum(c.in_contact for c in self.contacts)


def _approach_step(
    query: SceneQuery, chain: FingerChain, dist: float, on_finger: np.ndarray, on_object: np.ndarray,
    tolerance: float, damping: float, max_step: float,
) -> np.ndarray:
    """Damped least-squares step of the chain's independent joints moving the pad point onto the object."""
    jac_free = chain.fold_jacobian(query.point_jacobian(chain.distal_body, on_finger, chain.dofs))
    # aim at the middle of the tolerance band so that the step ends in contact
    delta_x = (on_object - on_finger) * (dist - 0.5 * tolerance) / max(dist, 1e-9)
    gram = jac_free @ jac_free.T + damping**2 * np.eye(3)
    return np.clip(jac_free.T @ np.linalg.solve(gram, delta_x), -max_step, max_step)


def adapt_fingers(
    query: SceneQuery,
    chains: Sequence[FingerChain],
    start: Mapping[str, float],
    contact_tolerance: float = 1e-3,
    max_iterations: int = 25,
    max_step: float = 0.25,
    damping: float = 0.01,
    active: Sequence[str] | None = None,
) -> FingerAdaptation:
    """Adapt the fingers of `chains` (one hand) to the object from joint values `start`
    (model joint names; missing joints start at 0). Only fingers named in `active` move
    (default: all); the others stay at `start`. The arm must already be placed in `query`."""
    active_set = set(active) if active is not None else {c.name for c in chains}
    free_q = {}
    for chain in chains:
        values = np.array([start.get(j, 0.0) for j in chain.joints])
        free_q[chain.name] = np.clip(values[chain.free], *chain.free_limit_array.T)
        query.set_qpos(chain.qpos, chain.expand(free_q[chain.name]), forward=False)
    query.forward()

    moving = {c.name for c in chains if c.name in active_set}
    outside: dict[str, np.ndarray] = {}  # last configuration with the pad outside the object
    inside: dict[str, np.ndarray] = {}  # last configuration with the pad inside it
    iterations = 0
    for iterations in range(1, max_iterations + 1):
        if not moving:
            break
        for chain in chains:
            if chain.name not in moving:
                continue
            dist, on_finger, on_object = query.geom_distance(chain.distal_geom)
            q = free_q[chain.name]
            limits = chain.free_limit_array
            blocked = query.table_penetration(chain.geoms) > contact_tolerance
            if abs(dist) <= contact_tolerance and not blocked:
                moving.discard(chain.name)
                continue
            if dist > contact_tolerance and not blocked:
                outside[chain.name] = q
            else:
                inside[chain.name] = q
            if chain.name in outside and chain.name in inside:
                # bracketed: bisect between the last outside and inside configurations
                new_q = 0.5 * (outside[chain.name] + inside[chain.name])
            elif dist < -contact_tolerance or blocked:
                # started inside the object or the table: open toward the extended hand until out
                q_open = np.clip(np.zeros_like(q), limits[:, 0], limits[:, 1])
                new_q = q - 0.5 * (q - q_open)
            else:
                new_q = np.clip(q + _approach_step(query, chain, dist, on_finger, on_object, contact_tolerance, damping, max_step),
                                limits[:, 0], limits[:, 1])
            if np.max(np.abs(new_q - q)) < 1e-5:
                moving.discard(chain.name)  # the chain's limits stop it
                continue
            free_q[chain.name] = new_q
            query.set_qpos(chain.qpos, chain.expand(new_q), forward=False)
        query.forward()

    joint_values: dict[str, float] = {}
    contacts = []
    for chain in chains:
        joint_values.update(zip(chain.joints, (float(v) for v in chain.expand(free_q[chain.name]))))
        dist, on_finger, on_object = query.geom_distance(chain.distal_geom)
        contacts.append(
            FingerContact(
                finger=chain.name,
                distance=dist,
                finger_point=tuple(float(v) for v in on_finger),  # type: ignore[arg-type]
                object_point=tuple(float(v) for v in on_object),  # type: ignore[arg-type]
                in_contact=abs(dist) <= contact_tolerance,
            )
        )
    return FingerAdaptation(joint_values=joint_values, contacts=tuple(contacts), iterations=iterations)
