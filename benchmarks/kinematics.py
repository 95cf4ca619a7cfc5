"""Benchmark of the kinematic primitives the planner calls in tight loops.

    .venv/bin/python benchmarks/kinematics.py [--repeats N] [--json]

Reports medians (µs) of: an arm IK solve to a reachable palm pose (from home), one IK step
(`_IKStep`) and the same step by `mink.solve_ik` (their ratio: both give the same step), a collision
query (set a full configuration, forward kinematics, collision detection), and the signed
distances of the five distal finger pads to the object, each also as a ratio to one
`mj_forward` of the whole scene timed in the same process (the machine is shared and noisy).
Targets (issue 2): IK ≤ 2 ms, collision query ≤ 50 µs, five fingertip distances ≤ 100 µs.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

import mink  # noqa: E402

from pregrasp.world.kinematics import IK_DAMPING, Pose, SceneQuery, arm_ik  # noqa: E402
from pregrasp.world.objects import load_library_object  # noqa: E402
from pregrasp.world.robot import load_robot  # noqa: E402
from pregrasp.world.scene import TablePose, scene_for  # noqa: E402


def _median_us(fn: Callable[[], object], repeats: int) -> float:
    samples = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        samples.append(time.perf_counter() - start)
    return statistics.median(samples) * 1e6


def run(repeats: int) -> dict[str, float]:
    robot = load_robot()
    scene = scene_for(load_library_object("dictionary"), robot)
    query = SceneQuery(scene)
    query.set_object(TablePose(0.65, -0.35, 0.3))
    ik = arm_ik(robot, "right")
    rng = np.random.default_rng(0)
    lo, hi = ik.limits[:, 0], ik.limits[:, 1]
    targets = [ik.fk(lo + (hi - lo) * rng.uniform(0.25, 0.75, len(lo))) for _ in range(repeats)]
    iterator = iter(targets)
    ik_us = _median_us(lambda: ik.solve(next(iterator)), repeats)
    successes = sum(ik.solve(t).success for t in targets[:50])
    target = targets[0]
    ik.configuration.update(ik._to_qpos(lo + (hi - lo) * rng.uniform(0.25, 0.75, len(lo))))
    ik.frame_task.set_target(mink.SE3.from_rotation_and_translation(mink.SO3.from_matrix(target.rot), target.pos))
    ik.posture_task.set_target(ik.configuration.q + 0.1)
    step_us = _median_us(lambda: ik._step(ik.configuration), repeats)
    mink_step_us = _median_us(lambda: mink.solve_ik(ik.configuration, [ik.frame_task, ik.posture_task], 1.0, "daqp",
                                                    damping=IK_DAMPING, limits=ik.mink_limits), repeats)

    q = scene.home_configuration()
    collision_us = _median_us(lambda: (query.set_configuration(q), query.in_collision()), repeats)
    # Hand just above the object so that the distance queries do real work.
    top = scene.table.top_z + float(scene.object.extents[2])
    fingers_down = np.column_stack([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
    above = ik.solve(Pose(np.array([0.65, -0.35, top + 0.14]), fingers_down), restarts=8)
    query.set_arm("right", above.q)
    distance_us = _median_us(lambda: query.fingertip_distances("right"), repeats)

    data = mujoco.MjData(scene.model)
    forward_us = _median_us(lambda: mujoco.mj_forward(scene.model, data), repeats)
    return {
        "ik_solve_us": ik_us,
        "ik_success_from_home_of_50": successes,
        "ik_step_us": step_us,
        "mink_solve_ik_step_us": mink_step_us,
        "ik_step_per_mink_step": step_us / mink_step_us,
        "collision_query_us": collision_us,
        "fingertip_distances_5_us": distance_us,
        "mj_forward_us": forward_us,
        "ik_per_forward": ik_us / forward_us,
        "collision_per_forward": collision_us / forward_us,
        "distances_per_forward": distance_us / forward_us,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=500)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    results = run(args.repeats)
    if args.json:
        print(json.dumps(results))
        return
    print(f"median over {args.repeats} calls (ratio to one mj_forward of the scene, {results['mj_forward_us']:.1f} µs):")
    print(f"  IK solve (arm + wrist, 9 DoF)     {results['ik_solve_us']:8.1f} µs  ({results['ik_per_forward']:.1f}x)  target ≤ 2000 µs;"
          f" {results['ik_success_from_home_of_50']}/50 solved from home")
    print(f"  IK step                           {results['ik_step_us']:8.1f} µs  ({results['ik_step_per_mink_step']:.2f}x mink.solve_ik's"
          f" {results['mink_solve_ik_step_us']:.1f} µs)")
    print(f"  collision query (set q, FK, coll) {results['collision_query_us']:8.1f} µs  ({results['collision_per_forward']:.2f}x)  target ≤ 50 µs")
    print(f"  fingertip distances (5 fingers)   {results['fingertip_distances_5_us']:8.1f} µs  ({results['distances_per_forward']:.2f}x)  target ≤ 100 µs")


if __name__ == "__main__":
    main()
