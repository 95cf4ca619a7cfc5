"""A cheap test, before any arm IK, of whether a hand at a palm pose would already lie inside the
table top or the object: most rejected grasp candidates put the hand there, and an IK solve with
its collision checks costs ~100 times more than this test.

The hand's collision geoms, at one finger configuration, are fixed in the palm frame. Each is
reduced to points with radii that lie inside it — a capsule to spheres along its axis, a box to
its corners (radius 0) — so that a point's penetration is a lower bound on the geom's:

- the table top, a slab z ∈ [top − thickness, top] over its rectangle: a point (x, y, z) with
  radius ρ above the rectangle penetrates by min(top − (z − ρ), (z + ρ) − (top − thickness));
- a convex object part {p : A p + b ≤ 0} (rows of A unit normals): a point inside it,
  d = max(A p + b) ≤ 0, penetrates by ρ − d (its distance to the nearest face plane, exact inside
  a convex polytope).

A pose is rejected only when some point penetrates deeper than the tolerance, so the test never
rejects a pose that the full collision check (MuJoCo's, at the IK solution) would accept."""

from __future__ import annotations

from collections.abc import Mapping

import mujoco
import numpy as np
from scipy.spatial import ConvexHull

from pregrasp.world.kinematics import Pose, SceneQuery
from pregrasp.world.scene import OBJECT_BODY

_SPHERES_PER_CAPSULE = 5


def face_planes(vertices: np.ndarray) -> np.ndarray:
    """The distinct face planes (A | b, |A| = 1, A x + b ≤ 0 inside) of the convex hull of
    `vertices`: Qhull gives one per triangle, so a planar face split into triangles repeats its
    plane (a box: 12 rows, 6 planes)."""
    return np.unique(np.round(ConvexHull(vertices).equations, 9), axis=0)


class HandShell:
    """Inner points of one hand's collision geoms in its palm frame (module docstring)."""

    def __init__(self, query: SceneQuery, side: str, hand_q: Mapping[str, float]):
        m, d = query.model, query.data
        saved = query.configuration()
        query.set_joints(dict(hand_q))
        palm = query.palm_pose(side)
        points, radii = [], []
        for g in sorted(query.hand_geoms(side)):
            if m.geom_contype[g] == 0 and m.geom_conaffinity[g] == 0:
                continue  # visual only
            pos = palm.rot.T @ (d.geom_xpos[g] - palm.pos)
            rot = palm.rot.T @ d.geom_xmat[g].reshape(3, 3)
            size = m.geom_size[g]
            if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE:
                for t in np.linspace(-1.0, 1.0, _SPHERES_PER_CAPSULE):
                    points.append(pos + rot[:, 2] * size[1] * t)
                    radii.append(size[0])
            elif m.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE:
                points.append(pos)
                radii.append(size[0])
            elif m.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX:
                for corner in np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).T.reshape(-1, 3):
                    points.append(pos + rot @ (corner * size[:3]))
                    radii.append(0.0)
            # other shapes (meshes, cylinders) contribute nothing: the test stays a lower bound
        query.set_configuration(saved)
        self.points = np.array(points).reshape(-1, 3)
        self.radii = np.array(radii)

    def world_points(self, palm: Pose) -> np.ndarray:
        return self.points @ palm.rot.T + palm.pos


class ObstacleShell:
    """The table top and the object's convex parts (at its current pose) as penetration tests."""

    def __init__(self, query: SceneQuery):
        m, d = query.model, query.data
        table = query.scene.table
        self.top, self.bottom = table.top_z, table.top_z - table.thickness
        self.table = table
        body = m.body(OBJECT_BODY).id if query.scene.object_qpos is not None else -1
        parts: list[np.ndarray] = []  # (A | b) rows in the object's body frame
        for g in sorted(query.scene.object_geoms):
            if m.geom_type[g] != mujoco.mjtGeom.mjGEOM_MESH:
                continue
            mesh = int(m.geom_dataid[g])
            verts = m.mesh_vert[m.mesh_vertadr[mesh]: m.mesh_vertadr[mesh] + m.mesh_vertnum[mesh]]
            rot = np.zeros(9)
            mujoco.mju_quat2Mat(rot, m.geom_quat[g])
            in_body = verts @ rot.reshape(3, 3).T + m.geom_pos[g]
            try:
                parts.append(face_planes(in_body))
            except Exception:  # a degenerate part (flat or too few vertices) is skipped: lower bound
                continue
        self._body = body
        self._data = d
        # all parts' face planes stacked, with where each part's rows start (one matrix product)
        self._planes = np.concatenate(parts) if parts else np.zeros((0, 4))
        self._starts = np.cumsum([0] + [len(p) for p in parts[:-1]])

    def penetration(self, points: np.ndarray, radii: np.ndarray) -> float:
        """Lower bound (m) of the deepest penetration of the spheres into the table or the object."""
        deepest = 0.0
        over = self.table.contains(points[:, :2])
        if over.any():
            z, r = points[over, 2], radii[over]
            depth = np.minimum(self.top - (z - r), (z + r) - self.bottom)
            deepest = max(deepest, float(depth.max()))
        if len(self._planes) and self._body >= 0:
            pos = self._data.xpos[self._body]
            rot = self._data.xmat[self._body].reshape(3, 3)
            local = (points - pos) @ rot
            d = np.maximum.reduceat(local @ self._planes[:, :3].T + self._planes[:, 3], self._starts, axis=1)  # (points, parts)
            inside = d <= 0.0
            if inside.any():
                deepest = max(deepest, float((radii[:, None] - d)[inside].max()))
        return deepest
