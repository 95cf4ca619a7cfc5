"""Benchmark of arm motion planning (pregrasp.motion) on the built-in humanoid.

    .venv/bin/python benchmarks/motion.py [--seeds N] [--json]

Two right-arm problems (palm down, 25–35 cm above the table): a free motion that the straight
segment solves, and a motion across a 0.40 × 0.08 × 0.45 m wall standing on the table, which
needs RRT-Connect. Reports medians over seeds 0..N−1 of the planning time (plan_path), the
smoothing time, the collision checks, the number of waypoints and the trajectory duration.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402
import trimesh  # noqa: E402

from pregrasp.motion import plan_motion  # noqa: E402
from pregrasp.world.kinematics import Pose, SceneQuery, arm_ik  # noqa: E402
from pregrasp.world.objects import ObjectModel  # noqa: E402
from pregrasp.world.robot import load_robot  # noqa: E402
from pregrasp.world.scene import TablePose, scene_for  # noqa: E402

PALM_DOWN = np.column_stack([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])


def _problem(robot, extents, pose, a, b):
    mesh = trimesh.creation.box(extents)
    scene = scene_for(ObjectModel(name=f"bench_{extents}", mesh=mesh, mass=1.0, convex_parts=(mesh,)), robot)
    ik = arm_ik(robot, "right")
    top = scene.table.top_z
    start = ik.solve(Pose(np.array([a[0], a[1], top + a[2]]), PALM_DOWN), restarts=8).q
    goal = ik.solve(Pose(np.array([b[0], b[1], top + b[2]]), PALM_DOWN), restarts=8).q
    query = SceneQuery(scene)
    query.set_object(pose)
    query.set_arm("right", start)
    return query, robot.ik_joints("right"), start, goal


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    robot = load_robot()
    problems = {
        "free": _problem(robot, (0.20, 0.10, 0.05), TablePose(1.10, 0.60, 0.0), (0.55, -0.45, 0.25), (0.75, -0.20, 0.35)),
        "wall": _problem(robot, (0.40, 0.08, 0.45), TablePose(0.70, -0.35, 0.0), (0.60, -0.60, 0.25), (0.60, -0.10, 0.25)),
    }
    report = {}
    for name, (query, names, start, goal) in problems.items():
        runs = [plan_motion(query, names, start, goal, seed=seed, time_limit=5.0) for seed in range(args.seeds)]
        ok = [r for r in runs if r.success]
        report[name] = {
            "success": f"{len(ok)}/{len(runs)}",
            "methods": sorted({r.path.method for r in ok}),
            "median_planning_ms": 1000 * statistics.median(r.planning_time_s for r in ok),
            "max_planning_ms": 1000 * max(r.planning_time_s for r in ok),
            "median_smoothing_ms": 1000 * statistics.median(r.smoothing_time_s for r in ok),
            "median_planning_checks": statistics.median(r.path.collision_checks for r in ok),
            "median_total_checks": statistics.median(r.collision_checks for r in ok),
            "median_raw_waypoints": statistics.median(len(r.path.waypoints) for r in ok),
            "median_waypoints": statistics.median(len(r.waypoints) for r in ok),
            "median_duration_s": statistics.median(r.trajectory.duration for r in ok),
        }
    if args.json:
        print(json.dumps(report))
        return
    for name, row in report.items():
        print(name)
        for key, value in row.items():
            print(f"  {key:24s} {value if not isinstance(value, float) else round(value, 2)}")


if __name__ == "__main__":
    main()
