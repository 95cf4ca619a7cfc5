"""Closing a hand on an object: each finger moves along its template's closing direction until a
link touches the object (the classic "close until contact" of grasp planners).

Finger i follows the straight joint-space line q_i(t) = q_open + t (q_closed − q_open) from t = 0
in steps of `step`, up to `t_max` (past the template, so that smaller objects are reached) or
its joint limits, and stops at the first t where one of its links is within `tolerance` of the
object — the crossing is bisected so the link ends touching, not inside. Coupled joints follow
their leaders (the Shadow Hand's J0 follows J1).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from pregrasp.world.kinematics import FingerChain, SceneQuery

TABLE_CLEARANCE = 1e-4  # m: fingers stop before they press into the table (the collision tolerance)


@dataclass(frozen=True)
class ClosedHand:
    joint_values: Mapping[str, float]  # model joint names
    touching: tuple[str, ...]  # fingers that stopped on the object


def _chain_gap(query: SceneQuery, chain: FingerChain, tolerance: float) -> tuple[float, bool]:
    """The chain's smallest distance to the object, exact up to 2 × `tolerance` and that value
    beyond (closing compares it with ±`tolerance` only; a bound that small skips the object's
    convex parts whose bounding spheres lie farther: a CD has 16), and whether it has entered the table."""
    gap = min(query.geom_distance(g, max_distance=2.0 * tolerance)[0] for g in chain.geoms)
    return gap, query.table_penetration(chain.geoms) > TABLE_CLEARANCE


def close_fingers(
    query: SceneQuery,
    chains: Sequence[FingerChain],
    opened: Mapping[str, float],
    closed: Mapping[str, float],
    tolerance: float = 1e-3,
    step: float = 0.08,
    t_max: float = 1.6,
) -> ClosedHand:
    """Close every finger of `chains` from `opened` toward `closed` until it touches (module docstring)."""
    values: dict[str, float] = {}
    touching = []
    for chain in chains:
        q_open = np.array([opened.get(j, 0.0) for j in chain.joints])[chain.free]
        q_closed = np.array([closed.get(j, 0.0) for j in chain.joints])[chain.free]
        lo, hi = chain.free_limit_array.T

        def at(t: float) -> np.ndarray:
            return np.minimum(np.maximum(q_open + t * (q_closed - q_open), lo), hi)  # np.clip's values, without its dispatch

        def place(t: float) -> tuple[float, bool]:
            query.set_qpos(chain.qpos, chain.expand(at(t)))
            return _chain_gap(query, chain, tolerance)

        t_prev, t = 0.0, 0.0
        gap, blocked = place(0.0)
        stopped = gap <= tolerance or blocked
        on_object = gap <= tolerance
        while not stopped and t < t_max:
            t_prev, t = t, min(t + step, t_max)
            gap, blocked = place(t)
            if gap <= tolerance or blocked:
                # bisect the crossing: end touching the object (or just short of the table)
                a, b = t_prev, t
                for _ in range(10):
                    mid = 0.5 * (a + b)
                    g, in_table = place(mid)
                    if in_table or g < -tolerance:
                        b = mid
                    elif g > tolerance:
                        a = mid
                    else:
                        a = b = mid
                        break
                g, in_table = place(b)
                if in_table or g < -tolerance:
                    b = a
                    g, in_table = place(a)
                t = b
                on_object = abs(g) <= tolerance
                stopped = True
        if on_object:
            touching.append(chain.name)
        values.update(zip(chain.joints, (float(v) for v in chain.expand(at(t)))))
    query.forward()
    return ClosedHand(joint_values=values, touching=tuple(touching))
