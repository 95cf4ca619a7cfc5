"""`pregrasp demo`: the main job on a CD lying mid-table.

Until the planner lands, the demo builds the scene (robot, table, CD), checks the kinematic
primitives on it and renders it; later phases extend it to plan, execute and film the
acquisition.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from pregrasp.commands import CommandResult
from pregrasp.commands.scene import render_scene_image
from pregrasp.errors import OutputPathError
from pregrasp.sim.render import save_png
from pregrasp.world.kinematics import Pose, SceneQuery, arm_ik
from pregrasp.world.objects import load_library_object
from pregrasp.world.robot import load_robot
from pregrasp.world.scene import TablePose, scene_for

DEMO_POSE = TablePose(0.75, -0.35, 0.4)


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    parser = subparsers.add_parser("demo", help="the main job: a CD lying mid-table")
    parser.add_argument("--out-dir", default="demo_output", help="folder for the demo's files (default: demo_output)")
    return parser


def run(args: argparse.Namespace) -> CommandResult:
    out_dir = Path(args.out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise OutputPathError(f"--out-dir {out_dir}: exists and is not a folder")
    started = time.perf_counter()
    print("pregrasp demo: building the scene (humanoid, table, CD) ...", file=sys.stderr)
    robot = load_robot()
    cd = load_library_object("cd")
    scene = scene_for(cd, robot)
    scene.check_pose(DEMO_POSE)
    query = SceneQuery(scene)
    query.set_object(DEMO_POSE)
    ik = arm_ik(robot, "right")
    palm = query.palm_pose("right")
    # A reachability probe: the right palm 10 cm above the CD, fingers forward, palm down.
    target_rot = np.column_stack([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
    probe = ik.solve(Pose(np.array([DEMO_POSE.x, DEMO_POSE.y, scene.table.top_z + 0.10]), target_rot), restarts=5)
    out_dir.mkdir(parents=True, exist_ok=True)
    image_path = out_dir / "scene.png"
    save_png(render_scene_image(scene, DEMO_POSE, 960, 720), image_path)
    elapsed = time.perf_counter() - started
    payload = {
        "object": cd.name,
        "pose": {"x": DEMO_POSE.x, "y": DEMO_POSE.y, "yaw": DEMO_POSE.yaw},
        "palm_home_m": [round(float(v), 4) for v in palm.pos],
        "reach_probe": {"success": probe.success, "position_error_m": probe.position_error, "iterations": probe.iterations},
        "files": {"scene": str(image_path)},
        "elapsed_s": elapsed,
        "planner": "not yet available: this demo renders the scene",
    }
    text = "\n".join(
        [
            f"CD ({cd.mass * 1000:.0f} g, {cd.extents[0] * 1000:.0f} x {cd.extents[1] * 1000:.0f} x {cd.extents[2] * 1000:.1f} mm) "
            f"at x={DEMO_POSE.x} y={DEMO_POSE.y} yaw={DEMO_POSE.yaw}",
            f"right palm 10 cm above it reachable: {probe.success} (IK error {probe.position_error * 1000:.2f} mm)",
            f"scene image: {image_path}",
            "the planner is not built yet: this demo shows the world it will plan in",
            f"done in {elapsed:.1f} s",
        ]
    )
    return CommandResult(payload=payload, text=text)
