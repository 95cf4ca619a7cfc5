"""The pre-IK hand test (grasp/hand_shell.py): known penetrations, and it never rejects a pose
that MuJoCo's collision check accepts."""

from __future__ import annotations

import numpy as np
import pytest

from pregrasp.grasp.hand_shell import HandShell, ObstacleShell
from pregrasp.world.kinematics import Pose, SceneQuery, arm_ik
from pregrasp.world.objects import load_library_object
from pregrasp.world.scene import TablePose, scene_for


@pytest.fixture(scope="module")
def dictionary_query():
    """A 24 x 17.5 x 6 cm box lying at (0.7, -0.3), not turned."""
    query = SceneQuery(scene_for(load_library_object("dictionary")))
    query.set_object(TablePose(0.7, -0.3, 0.0))
    return query


def test_table_and_box_penetrations_of_known_points(dictionary_query):
    shell = ObstacleShell(dictionary_query)
    top = dictionary_query.scene.table.top_z
    cases = [
        ((0.9, 0.5, top - 0.005), 0.0, 0.005),  # 5 mm into the table top
        ((0.9, 0.5, top + 0.010), 0.015, 0.005),  # a 15 mm sphere 10 mm above it
        ((0.2, 0.5, top - 0.005), 0.0, 0.0),  # beyond the near edge (x = 0.30): under no table
        ((0.9, 0.5, top + 0.050), 0.010, 0.0),  # clear of everything
        ((0.7, -0.3, top + 0.05), 0.0, 0.010),  # 1 cm below the box's top face (6 cm tall)
        ((0.7 + 0.115, -0.3, top + 0.03), 0.002, 0.007),  # 5 mm inside its +x face, 2 mm sphere
    ]
    for point, radius, expected in cases:
        got = shell.penetration(np.array([point]), np.array([radius]))
        assert got == pytest.approx(expected, abs=1e-6), (point, radius)


def test_hand_points_lie_inside_the_hand(dictionary_query):
    """Every point, grown by its radius, lies within the bounding sphere of some collision geom
    of the hand where forward kinematics puts it."""
    query = dictionary_query
    shell = HandShell(query, "right", {})
    points = shell.world_points(query.palm_pose("right"))
    m, d = query.model, query.data
    geoms = [g for g in query.hand_geoms("right") if m.geom_contype[g] or m.geom_conaffinity[g]]
    centres, bounds = d.geom_xpos[geoms], m.geom_rbound[geoms]
    for p, r in zip(points, shell.radii):
        assert np.any(np.linalg.norm(centres - p, axis=1) + r <= bounds + 1e-9)
    assert len(points) > 50


def test_never_rejects_a_pose_the_collision_check_accepts(dictionary_query):
    """Palm poses lowered onto and into the box and the table: wherever the shell finds more
    than 2 mm of penetration, the arm's IK solution for that pose is in collision too."""
    query = dictionary_query
    ik = arm_ik(query.scene.robot, "right")
    shell, obstacles = HandShell(query, "right", {}), ObstacleShell(query)
    down = np.array([[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])  # fingers down, palm facing -x
    rejected = 0
    for x, y, z in [(0.55, -0.3, 0.80), (0.55, -0.3, 0.76), (0.62, -0.3, 0.77), (0.7, -0.3, 0.82), (0.7, -0.3, 0.86)]:
        palm = Pose(np.array([x, y, z]), down)
        if obstacles.penetration(shell.world_points(palm), shell.radii) <= 2e-3:
            continue
        rejected += 1
        result = ik.solve(palm, restarts=1, rng=np.random.default_rng(0))
        if result.success:
            query.set_arm("right", result.q)
            assert query.in_collision(tolerance=2e-3), (x, y, z)
    assert rejected >= 2
