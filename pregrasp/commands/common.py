"""Argument helpers shared by several commands: robot description, object pose, output files."""

from __future__ import annotations

import argparse
import math

from pregrasp.errors import PoseError, PregraspInputError
from pregrasp.world.robot import Robot, load_robot
from pregrasp.world.scene import TablePose


def add_robot_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--robot", metavar="FILE", help="robot description (TOML); default: the built-in humanoid")


def robot_from_args(args: argparse.Namespace) -> Robot:
    return load_robot(args.robot)


def add_pose_argument(parser: argparse.ArgumentParser, required: bool = True, default: tuple[float, float, float] | None = None) -> None:
    parser.add_argument(
        "--pose", nargs=3, metavar=("X", "Y", "YAW"), required=required, default=default,
        help="object pose on the table: x, y of its centre (m, world frame) and yaw about z (rad)",
    )


def pose_from_args(args: argparse.Namespace) -> TablePose:
    values = []
    for text in args.pose:
        try:
            value = float(text)
        except (TypeError, ValueError):
            raise PoseError(f"--pose {' '.join(map(str, args.pose))}: '{text}' is not a number (x y yaw in m, m, rad)") from None
        if not math.isfinite(value):
            raise PoseError(f"--pose {' '.join(map(str, args.pose))}: the pose must be finite numbers")
        values.append(value)
    return TablePose(*values)


def scene_from_args(args: argparse.Namespace):
    """(object, robot, pose, scene) of a command's object, --robot and --pose arguments; the pose
    is checked (on the table, clear of the robot)."""
    from pregrasp.world.objects import resolve_object
    from pregrasp.world.scene import scene_for

    obj = resolve_object(args.object, args.mesh, args.mass, args.units)
    robot = robot_from_args(args)
    pose = pose_from_args(args)
    scene = scene_for(obj, robot)
    scene.check_pose(pose)
    return obj, robot, pose, scene


def positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not a whole number") from None
    if value <= 0:
        raise argparse.ArgumentTypeError(f"'{text}' must be positive")
    return value


def positive_seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"'{text}' is not a number") from None
    if not value > 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"'{text}' must be a positive number of seconds")
    return value


def require(condition: bool, message: str) -> None:
    if not condition:
        raise PregraspInputError(message)
