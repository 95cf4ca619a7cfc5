"""Rating functions Q_p (eq. 7) and Q_m (eq. 8) of the paper (§5.2).

Q_p(c, p, q, F, C_S) = α1 Σ_i b_i + α2 size(F) + α3 sat(C_S)
                       + α4 Σ_j ( ((min_j − q_j)² + (max_j − q_j)²) / (min_j − max_j)² )⁻¹

b_i is 1 when finger i touches the object, size(F) the final region's area relative to the
table top, sat(C_S) 1 when the preshape's constraints hold (fingertip contact, collision-free
arm, enough finger force to push the object), and the last sum runs over the arm's joints: each
term is 2 at mid-range and falls to 1 at a limit, so the term prefers arm poses away from limits.

Q_m(p_f, F, C_M, g) = β1 d(p_f, F) + β2 d(p_f, C_M) + β3 g

rates the outcome of a manipulation attempt for the fallback of §4.2: d(p_f, F) is the distance
(m) from the reached object pose to the final region, d(p_f, C_M) how far the attempt was from
satisfying its constraints (the fraction of the path that violated them), g is 1 when a grasp
was found. With β1, β2 < 0 and β3 > 0 a higher Q_m is better.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

GRAVITY = 9.81


@dataclass(frozen=True)
class PreshapeWeights:
    """α1..α4 of eq. (7). Defaults: a finger contact (α1 = 1) counts as much as a whole table of
    final region (α2 = 1, and regions are a few % of the table); a satisfied constraint set
    (α3 = 3) outweighs two extra contacts; the joint-limit term (α4 = 0.1 per joint: 1.4–2.8 for
    seven joints) breaks ties between otherwise equal adaptations."""

    contacts: float = 1.0
    region: float = 1.0
    constraints: float = 3.0
    joint_limits: float = 0.1


@dataclass(frozen=True)
class ManipulationWeights:
    """β1..β3 of eq. (8): 10 per metre from the region, 2 per unit of constraint violation,
    5 for a found grasp."""

    region_distance: float = -10.0
    constraint_distance: float = -2.0
    grasp: float = 5.0


@dataclass(frozen=True)
class PreshapeScore:
    """The four terms of eq. (7), each already multiplied by its weight, and their sum."""

    contacts: float
    region: float
    constraints: float
    joint_limits: float

    @property
    def total(self) -> float:
        return self.contacts + self.region + self.constraints + self.joint_limits

    def as_dict(self) -> dict[str, float]:
        return {"contacts": self.contacts, "region": self.region, "constraints": self.constraints, "joint_limits": self.joint_limits}


def joint_limit_term(q: np.ndarray, limits: np.ndarray) -> float:
    """Σ_j ( ((min_j − q_j)² + (max_j − q_j)²) / (min_j − max_j)² )⁻¹ : 2 per joint at mid-range, 1 at a limit."""
    q = np.asarray(q, dtype=float)
    lo, hi = np.asarray(limits, dtype=float).T
    span = hi - lo
    if np.any(span <= 0):
        raise ValueError("every joint needs a range with max > min")
    ratio = ((lo - q) ** 2 + (hi - q) ** 2) / span**2
    return float(np.sum(1.0 / ratio))


def preshape_score(
    n_contacts: int,
    region_size: float,
    constraints_satisfied: bool,
    arm_q: np.ndarray,
    arm_limits: np.ndarray,
    weights: PreshapeWeights = PreshapeWeights(),
) -> PreshapeScore:
    """Q_p of eq. (7) with its terms."""
    return PreshapeScore(
        contacts=weights.contacts * n_contacts,
        region=weights.region * region_size,
        constraints=weights.constraints * float(constraints_satisfied),
        joint_limits=weights.joint_limits * joint_limit_term(arm_q, arm_limits),
    )


def manipulation_score(
    region_distance: float, constraint_distance: float, grasp_found: bool, weights: ManipulationWeights = ManipulationWeights()
) -> float:
    """Q_m of eq. (8)."""
    return (
        weights.region_distance * region_distance
        + weights.constraint_distance * constraint_distance
        + weights.grasp * float(grasp_found)
    )


def pushing_force_needed(mass: float, table_friction: float) -> float:
    """The force (N) that slides the object: Coulomb friction μ_table · m · g."""
    return table_friction * mass * GRAVITY


def finger_force_limit(jacobian: np.ndarray, direction: np.ndarray, torque_limits: np.ndarray) -> float:
    """Largest force (N) a finger pad can exert along `direction`.

    With pad Jacobian J (3 × k), unit direction u and joint torque limits τ, a force f u needs
    joint torques f Jᵀu, so f ≤ min_j τ_j / |(Jᵀu)_j|. A push that loads no finger joint
    (straight along the finger) is carried by the arm: unbounded here.
    """
    lever = np.abs(jacobian.T @ (direction / np.linalg.norm(direction)))
    with np.errstate(divide="ignore"):
        per_joint = np.where(lever > 1e-9, torque_limits / np.maximum(lever, 1e-12), np.inf)
    return float(np.min(per_joint))


def finger_force_capacity(jacobians: list[np.ndarray], directions: list[np.ndarray], torque_limits: list[np.ndarray]) -> float:
    """Largest total force (N) the touching fingers can exert along their push directions:
    Σ_i `finger_force_limit` of each finger."""
    return float(sum(finger_force_limit(j, u, t) for j, u, t in zip(jacobians, directions, torque_limits)))
