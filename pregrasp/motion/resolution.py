"""Collision-checking resolution: how finely a joint-space segment must be sampled.

Bound. Turning hinge i by Δθ_i moves a point p of a body below it by at most r_i(p)·|Δθ_i|,
with r_i(p) its distance from the joint axis. Along a straight joint-space segment all joints
turn together, and by the triangle inequality no point of the robot moves more than

    d ≤ Σ_i L_i |Δθ_i|,     L_i = max over the collision geoms below joint i of (chain length to the geom
                                  centre + the geom's bounding radius),

where the chain length runs from joint i's anchor through the anchors of the joints between it
and the geom. Each term of the chain is a distance between two points fixed in one link, so
`L_i` does not depend on the configuration: it is an upper bound on the lever arm valid
everywhere. For the Panda + Shadow Hand the shoulder joints have L ≈ 1.1–1.2 m (shoulder to
fingertip), the wrist joints ≈ 0.25 m, a finger's base ≈ 0.1 m. (A slide joint moves its
bodies by exactly |Δx|: L = 1.)

A point moves only with the joints above it: the sum runs over the joints on its body's way
from the root, so the motion of the whole robot is bounded by the largest such sum over the
branches of the kinematic tree (the collision geoms' ancestor joints among the planned ones,
`lever_paths`): d ≤ max_p Σ_{i ∈ p} L_i |Δθ_i|. Two arms moving together are two branches (the
bound of the faster arm, not of both), and so are the fingers of a hand that closes.

So a segment a → b sampled in n = ⌈max_p Σ_{i ∈ p} L_i|b_i − a_i| / δ⌉ equal steps moves no point
of the robot more than δ (default 5 mm, finer than a fingertip's 8–10 mm radius) between two
checks. For one shoulder joint alone that is δ / 1.1 m ≈ 0.0045 rad per step.

OMPL's own motion validator steps a fixed distance in the Euclidean metric of the state space;
by Cauchy–Schwarz Σ L_i|Δθ_i| ≤ ‖L‖₂ ‖Δθ‖₂, so the equivalent Euclidean step is δ / ‖L‖₂
(≈ 0.0022 rad for the 9 IK joints of one arm) — `ompl_resolution_fraction` computes it as the
fraction of the space's maximum extent that `setStateValidityCheckingResolution` expects.
"""

from __future__ import annotations

import weakref
from collections.abc import Sequence

import mujoco
import numpy as np

from pregrasp.world.scene import Scene

DEFAULT_MAX_STEP = 0.005  # m: largest motion of any robot point between two collision checks


_LEVER_CACHE: weakref.WeakKeyDictionary[mujoco.MjModel, dict[str, float]] = weakref.WeakKeyDictionary()


def lever_arms(scene: Scene, joint_names: Sequence[str]) -> np.ndarray:
    """(n,) configuration-independent upper bounds L_i (m/rad) on how far a point of the robot
    below joint i moves per radian of that joint (see the module docstring). Cached per model
    and joint (the model is never modified)."""
    cache = _LEVER_CACHE.setdefault(scene.model, {})
    missing = [n for n in joint_names if n not in cache]
    if missing:
        cache.update(zip(missing, _compute_lever_arms(scene, missing)))
    return np.array([cache[n] for n in joint_names])


def lever_paths(scene: Scene, joint_names: Sequence[str]) -> np.ndarray:
    """(branches, n) 0/1 rows: for each collision geom that one of `joint_names` moves, which of
    them lie on its body's way from the root (its ancestor joints), each distinct row once. A
    point of that geom moves by at most the row's Σ L_i |Δθ_i| (the module docstring)."""
    m = scene.model
    column = {m.joint(n).id: k for k, n in enumerate(joint_names)}
    rows = set()
    for g in _collision_geoms(m):
        row = np.zeros(len(joint_names))
        b = int(m.geom_bodyid[g])
        while b != 0:
            start = int(m.body_jntadr[b])
            for j in range(start, start + int(m.body_jntnum[b])) if start >= 0 else ():
                if j in column:
                    row[column[j]] = 1.0
            b = int(m.body_parentid[b])
        if row.any():
            rows.add(tuple(row))
    return np.array(sorted(rows), dtype=float).reshape(-1, len(joint_names))


def _compute_lever_arms(scene: Scene, joint_names: Sequence[str]) -> np.ndarray:
    m = scene.model
    d = scene.new_data()  # any configuration: the chain lengths are constant
    mujoco.mj_kinematics(m, d)
    arms = np.empty(len(joint_names))
    for k, name in enumerate(joint_names):
        j = m.joint(name).id
        kind = m.jnt_type[j]
        if kind == mujoco.mjtJoint.mjJNT_SLIDE:
            arms[k] = 1.0
            continue
        if kind != mujoco.mjtJoint.mjJNT_HINGE:
            raise ValueError(f"joint '{name}': only hinge and slide joints can be planned for")
        arms[k] = _hinge_reach(m, d, j)
    return arms


def _hinge_reach(m: mujoco.MjModel, d: mujoco.MjData, joint: int) -> float:
    """max over geoms below `joint` of (anchor chain length to the geom centre + rbound)."""
    top = int(m.jnt_bodyid[joint])
    best = 0.0
    for g in _collision_geoms(m):
        chain = _joints_between(m, top, int(m.geom_bodyid[g]), joint)
        if chain is None:
            continue
        length = 0.0
        point = d.xanchor[joint]
        for j in chain:
            length += float(np.linalg.norm(d.xanchor[j] - point))
            point = d.xanchor[j]
        length += float(np.linalg.norm(d.geom_xpos[g] - point)) + float(m.geom_rbound[g])
        best = max(best, length)
    return best


def _collision_geoms(m: mujoco.MjModel) -> list[int]:
    """Geoms that take part in collisions: nonzero contype/conaffinity or named in a <pair>."""
    paired = set(int(g) for g in m.pair_geom1) | set(int(g) for g in m.pair_geom2)
    return [g for g in range(m.ngeom) if m.geom_contype[g] or m.geom_conaffinity[g] or g in paired]


def _joints_between(m: mujoco.MjModel, top: int, body: int, joint: int) -> list[int] | None:
    """Joints after `joint` on the way from body `top` down to `body` (None if `body` is not in
    `top`'s subtree), in order from the top."""
    path = []
    b = body
    while b != top:
        if b == 0:
            return None
        path.append(b)
        b = int(m.body_parentid[b])
    def body_joints(b: int) -> list[int]:
        start = int(m.body_jntadr[b])
        return list(range(start, start + int(m.body_jntnum[b]))) if start >= 0 else []

    joints = [j for j in body_joints(top) if j > joint]
    for b in reversed(path):
        joints += body_joints(b)
    return joints


def segment_steps(lever: np.ndarray, a: np.ndarray, b: np.ndarray, max_step: float, paths: np.ndarray | None = None) -> int:
    """Number of equal steps n ≥ 1 so that no robot point moves more than `max_step` per step:
    n = ⌈max_p Σ_{i ∈ p} L_i |b_i − a_i| / max_step⌉ over the branches p of `paths`
    (`lever_paths`; None: one branch of every joint, n = ⌈Σ L_i |b_i − a_i| / max_step⌉)."""
    moved = lever * np.abs(np.asarray(b) - np.asarray(a))
    travel = float(np.max(paths @ moved)) if paths is not None and len(paths) else float(np.sum(moved))
    return max(1, int(np.ceil(travel / max_step - 1e-12)))


def euclidean_step(lever: np.ndarray, max_step: float) -> float:
    """Joint-space Euclidean step (rad) that moves no robot point more than `max_step`:
    δ / ‖L‖₂ (Cauchy–Schwarz on Σ L_i |Δθ_i|)."""
    return max_step / float(np.linalg.norm(lever))


def ompl_resolution_fraction(lever: np.ndarray, max_step: float, maximum_extent: float) -> float:
    """`euclidean_step` as the fraction of the state space's maximum extent that OMPL's
    `setStateValidityCheckingResolution` takes."""
    return euclidean_step(lever, max_step) / maximum_extent
