"""`pregrasp render plan.json --out F.png|F.gif|F.mp4`: pictures of a plan's planned motion."""

from __future__ import annotations

import argparse

import numpy as np

from pregrasp.commands import CommandResult
from pregrasp.commands.common import add_robot_argument, robot_from_args
from pregrasp.plan import Plan, PlanFileError
from pregrasp.sim.render import check_output_path, view_of
from pregrasp.sim.replay import frames
from pregrasp.sim.video import VIDEO_SUFFIXES, write_frames
from pregrasp.world.objects import load_library_object, load_mesh_object
from pregrasp.world.scene import scene_for


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    parser = subparsers.add_parser("render", help="key frames (PNG) or an animation (GIF, MP4) of a plan")
    parser.add_argument("plan", metavar="PLAN.json")
    parser.add_argument("--out", required=True, metavar="FILE")
    parser.add_argument("--fps", type=float, default=20.0)
    parser.add_argument("--force", action="store_true", help="overwrite --out if it exists")
    add_robot_argument(parser)
    return parser


def scene_of(plan: Plan, robot):
    """The scene a plan was made in: its robot (checked by name) and its object (from the library,
    or from the mesh file the plan names), checked against the plan's mass and size."""
    if plan.robot != robot.description.name:
        raise PlanFileError(f"the plan is for robot '{plan.robot}', not '{robot.description.name}'; pass its --robot description")
    source = plan.object_source or {}
    if "mesh" in source:
        obj = load_mesh_object(source["mesh"], plan.object_mass, units=source.get("units", "m"), name=plan.object)
    else:
        obj = load_library_object(plan.object)
    if abs(obj.mass - plan.object_mass) > 1e-9 or not np.allclose(obj.extents, plan.object_extents, atol=1e-6):
        raise PlanFileError(f"the plan's object '{plan.object}' differs from the library's (mass or size)")
    return scene_for(obj, robot)


def run(args: argparse.Namespace) -> CommandResult:
    out = check_output_path(args.out, VIDEO_SUFFIXES, args.force)
    plan = Plan.load(args.plan)
    if not plan.phases:
        raise PlanFileError(f"{args.plan}: the plan has no motion (it failed: {plan.failure})")
    scene = scene_of(plan, robot_from_args(args))
    points = [np.array([plan.start_pose.x, plan.start_pose.y, scene.table.top_z])]
    if plan.final_pose is not None:
        points.append(np.array([plan.final_pose.x, plan.final_pose.y, scene.table.top_z + 0.15]))
    view = view_of(points, margin=0.5)
    count = write_frames(scene.model, (data for _, _, data in frames(scene, plan, args.fps)), view, out, args.fps)
    return CommandResult(payload={"out": str(out), "frames": count}, text=f"wrote {out} ({count} frames)")
