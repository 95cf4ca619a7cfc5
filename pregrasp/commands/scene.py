"""`pregrasp scene`: render the robot, the table and an object at a pose, offscreen, to PNG."""

from __future__ import annotations

import argparse

import numpy as np

from pregrasp.commands import CommandResult
from pregrasp.commands.common import add_pose_argument, add_robot_argument, positive_int, scene_from_args
from pregrasp.sim.render import check_output_path, render_frame, renderer, save_png, view_of
from pregrasp.world.kinematics import SceneQuery
from pregrasp.world.objects import add_object_arguments


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    parser = subparsers.add_parser("scene", help="render the robot, the table and an object to a PNG")
    add_object_arguments(parser)
    add_pose_argument(parser)
    parser.add_argument("--out", required=True, metavar="FILE.png", help="image to write")
    parser.add_argument("--width", type=positive_int, default=960)
    parser.add_argument("--height", type=positive_int, default=720)
    parser.add_argument("--force", action="store_true", help="overwrite --out if it exists")
    add_robot_argument(parser)
    return parser


def render_scene_image(scene, pose, width: int, height: int) -> np.ndarray:
    """The scene with the robot at home and the object at `pose`, framed on the object and right hand."""
    query = SceneQuery(scene)
    query.set_object(pose)
    side = "right" if "right" in scene.robot.sides else scene.robot.sides[0]
    points = [query.palm_pose(side).pos, np.array([pose.x, pose.y, scene.table.top_z])]
    with renderer(scene.model, width, height) as r:
        return render_frame(r, query.data, view_of(points))


def run(args: argparse.Namespace) -> CommandResult:
    out = check_output_path(args.out, (".png",), args.force)
    obj, robot, pose, scene = scene_from_args(args)
    image = render_scene_image(scene, pose, args.width, args.height)
    save_png(image, out)
    payload = {
        "out": str(out),
        "object": obj.name,
        "pose": {"x": pose.x, "y": pose.y, "yaw": pose.yaw},
        "width": args.width,
        "height": args.height,
        "robot": robot.description.name,
    }
    return CommandResult(payload=payload, text=f"wrote {out} ({args.width}x{args.height}): {obj.name} at x={pose.x:g} y={pose.y:g} yaw={pose.yaw:g}")
