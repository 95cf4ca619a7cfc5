"""The experimental protocol of §6.1: seeded object poses in front of the robot.

Each object is placed at a random position and yaw in a 1.2 m × 0.6 m region in front of the
robot, shifted 0.4 m to the right of its centre (x from the near table edge 0.6 m onto the table,
y from −1.0 to 0.2 m), and a pose is discarded when the object does not lie wholly on the table
or the right arm cannot reach it. *Reachable* here: the right palm can be placed 10 cm above the
object's top, palm down, with the fingers pointing in one of eight directions, free of collisions
(the same test for every planner, so that all see the same poses).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pregrasp.errors import PoseError
from pregrasp.world.kinematics import Pose, SceneQuery, arm_ik
from pregrasp.world.scene import Scene, TablePose

TABLE2_OBJECTS = ("cd", "ruler_15cm", "baseball_bat", "stapler", "dictionary", "food_container", "cookie_tin", "water_jug")
"""The eight test objects of the paper's Table 2 (two per category)."""
REGION_DEPTH = 0.6  # m along x, from the near table edge
REGION_WIDTH = 1.2  # m along y
REGION_SHIFT = -0.4  # m: the region's centre is 0.4 m to the robot's right


@dataclass(frozen=True)
class PoseRegion:
    x_min: float
    x_max: float
    y_min: float
    y_max: float

    @staticmethod
    def paper(scene: Scene) -> PoseRegion:
        edge = scene.table.near_edge_x
        return PoseRegion(edge, edge + REGION_DEPTH, REGION_SHIFT - REGION_WIDTH / 2, REGION_SHIFT + REGION_WIDTH / 2)


def right_arm_reaches(scene: Scene, pose: TablePose, query: SceneQuery | None = None, side: str = "right") -> bool:
    """Whether the palm can be placed 10 cm above the object, palm down, collision-free (module docstring)."""
    query = query if query is not None else SceneQuery(scene)
    query.set_configuration(scene.home_configuration(), pose)
    ik = arm_ik(scene.robot, side)
    top = scene.table.top_z + float(scene.object.extents[2])
    target = np.array([pose.x, pose.y, top + 0.10])
    for k in range(8):
        a = 2 * math.pi * k / 8
        fingers = np.array([math.cos(a), math.sin(a), 0.0])
        palm_normal_down = np.array([0.0, 0.0, 1.0])  # palm frame y = −r = up
        rot = np.column_stack([np.cross(palm_normal_down, fingers), palm_normal_down, fingers])

        def free(q: np.ndarray) -> bool:
            query.set_arm(side, q)
            return not query.in_collision()

        if ik.solve(Pose(target, rot), accept=free).success:
            return True
    return False


def sample_poses(scene: Scene, count: int, seed: int, region: PoseRegion | None = None, max_draws: int = 10_000) -> list[TablePose]:
    """`count` seeded poses in the §6.1 region that lie on the table and are reachable."""
    region = region if region is not None else PoseRegion.paper(scene)
    rng = np.random.default_rng(seed)
    query = SceneQuery(scene)
    poses: list[TablePose] = []
    for _ in range(max_draws):
        if len(poses) == count:
            break
        pose = TablePose(float(rng.uniform(region.x_min, region.x_max)), float(rng.uniform(region.y_min, region.y_max)),
                         float(rng.uniform(-math.pi, math.pi)))
        try:
            scene.check_pose(pose)
        except PoseError:
            continue
        if right_arm_reaches(scene, pose, query):
            poses.append(pose)
    if len(poses) < count:
        raise RuntimeError(f"only {len(poses)} of {count} reachable poses in {max_draws} draws")
    return poses
