"""State and segment validity in a subspace of the robot's joints.

A `SubspaceChecker` plans for `joint_names` (e.g. one arm's IK joints) while every other joint
and the object stay where they are in the `SceneQuery` when the checker is made. A state is
valid when it is inside the joint limits and the scene is collision-free (contacts of geoms in
`allow_object` with the object and penetrations up to `tolerance` excepted) and, with
`object_clearance` > 0, no other robot geom is nearer the object than that; a segment is valid
when its end state and its samples every `max_step` metres of robot motion are
(`pregrasp.motion.resolution`). The start of a segment is assumed checked already.
"""

from __future__ import annotations

from collections.abc import Collection, Sequence

import numpy as np

from pregrasp.motion.resolution import DEFAULT_MAX_STEP, lever_arms, lever_paths, segment_steps
from pregrasp.world.kinematics import SceneQuery


def coarse_to_fine(n: int) -> np.ndarray:
    """The indices 1..n ordered coarse to fine (n first, then the midpoints by halving the
    stride): a collision in the middle of a segment is found after few checks."""
    k = np.arange(1, n + 1)
    stride = np.zeros(n, dtype=np.int64)
    level = 1
    while level <= n:
        stride[k % level == 0] = level
        level *= 2
    order = np.lexsort((k, -stride))
    out = k[order]
    return np.concatenate([[n], out[out != n]])


class SubspaceChecker:
    """Validity of configurations of `joint_names`, the rest of the scene held fixed.

    Counts the collision queries it makes (`checks`). Not thread-safe: it drives the query's
    `MjData`. `restore()` puts the query back into the configuration it had when the checker
    was made.
    """

    def __init__(
        self,
        query: SceneQuery,
        joint_names: Sequence[str],
        *,
        allow_object: Collection[int] = (),
        tolerance: float = 1e-4,
        max_step: float = DEFAULT_MAX_STEP,
        object_clearance: float = 0.0,
    ):
        scene = query.scene
        index = {name: i for i, name in enumerate(scene.joint_names)}
        unknown = [n for n in joint_names if n not in index]
        if unknown:
            raise ValueError(f"joint_names: '{unknown[0]}' is not a robot joint of this scene")
        if len(set(joint_names)) != len(joint_names):
            raise ValueError("joint_names: a joint is named twice")
        if not joint_names:
            raise ValueError("joint_names: at least one joint is needed")
        if not (np.isfinite(max_step) and max_step > 0):
            raise ValueError(f"resolution: must be a positive distance in m, not {max_step}")
        if not (np.isfinite(object_clearance) and object_clearance >= 0):
            raise ValueError(f"object_clearance: must be a distance >= 0 in m, not {object_clearance}")
        self.query = query
        self.joint_names = tuple(joint_names)
        self.allow_object = frozenset(allow_object)
        self.tolerance = float(tolerance)
        self.max_step = float(max_step)
        self.object_clearance = float(object_clearance)
        self._columns = np.array([index[n] for n in self.joint_names])
        self._base = query.configuration()
        model = scene.model
        ids = [model.joint(n).id for n in self.joint_names]
        if not all(model.jnt_limited[j] for j in ids):
            free = next(n for n, j in zip(self.joint_names, ids) if not model.jnt_limited[j])
            raise ValueError(f"joint_names: joint '{free}' has no limits; planning needs bounded joints")
        self.limits = model.jnt_range[ids].copy()
        self.lever = lever_arms(scene, self.joint_names)
        self.paths = lever_paths(scene, self.joint_names)
        self.checks = 0

    @property
    def dimension(self) -> int:
        return len(self.joint_names)

    def full(self, q: np.ndarray) -> np.ndarray:
        """The full robot configuration with the subspace joints at `q`."""
        out = self._base.copy()
        out[self._columns] = q
        return out

    def restore(self) -> None:
        self.query.set_configuration(self._base)

    # -- states
    def limit_violation(self, q: np.ndarray, slack: float = 1e-9) -> str | None:
        """Which joint is outside its limits, as a message, or None."""
        lo, hi = self.limits[:, 0] - slack, self.limits[:, 1] + slack
        bad = np.nonzero((q < lo) | (q > hi) | ~np.isfinite(q))[0]
        if bad.size == 0:
            return None
        i = int(bad[0])
        return f"joint '{self.joint_names[i]}' = {q[i]:.4f} outside its limits [{self.limits[i, 0]:.4f}, {self.limits[i, 1]:.4f}]"

    def in_collision(self, q: np.ndarray) -> bool:
        self.checks += 1
        self.query.set_configuration(self.full(q))
        return self.query.in_collision(self.allow_object, self.tolerance, object_clearance=self.object_clearance)

    def is_valid(self, q: np.ndarray) -> bool:
        return self.limit_violation(q) is None and not self.in_collision(q)

    def why_invalid(self, q: np.ndarray) -> str | None:
        """None if `q` is valid, else what is wrong: the joint off its limits or the contacts."""
        violation = self.limit_violation(q)
        if violation is not None:
            return violation
        self.checks += 1
        self.query.set_configuration(self.full(q))
        contacts = self.query.collisions(self.allow_object, self.tolerance, object_clearance=self.object_clearance)
        if not contacts:
            return None
        deepest: dict[tuple[str, str, str], float] = {}  # one entry per geom pair (meshes give several contacts)
        for c in contacts:
            key = (c.kind, c.geom1, c.geom2)
            deepest[key] = max(deepest.get(key, -np.inf), c.depth)
        pairs = sorted(deepest.items(), key=lambda item: -item[1])
        shown = ", ".join(f"{kind} {g1} / {g2} ({depth * 1000:.1f} mm)" if depth > 0 else f"{kind} {g1} / {g2} ({-depth * 1000:.1f} mm apart)"
                          for (kind, g1, g2), depth in pairs[:3])
        more = f" and {len(pairs) - 3} more geom pairs" if len(pairs) > 3 else ""
        return f"in collision: {shown}{more}"

    # -- segments
    def steps(self, a: np.ndarray, b: np.ndarray) -> int:
        return segment_steps(self.lever, a, b, self.max_step, self.paths)

    def segment_valid(self, a: np.ndarray, b: np.ndarray) -> bool:
        """Whether b and the samples between a and b (every `max_step` of robot motion, coarse
        to fine) are valid; a is not checked. Limits hold on the segment if they hold at b and a
        (the limits are a box, hence convex)."""
        a = np.asarray(a, dtype=float)
        b = np.asarray(b, dtype=float)
        if self.limit_violation(b) is not None:
            return False
        n = self.steps(a, b)
        delta = b - a
        for k in coarse_to_fine(n):
            if self.in_collision(b if k == n else a + (k / n) * delta):
                return False
        return True

    def path_valid(self, waypoints: np.ndarray) -> bool:
        """Whether every state and segment of a path is valid (its first state included)."""
        if not self.is_valid(waypoints[0]):
            return False
        return all(self.segment_valid(a, b) for a, b in zip(waypoints[:-1], waypoints[1:]))
