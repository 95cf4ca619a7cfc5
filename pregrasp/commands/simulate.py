"""`pregrasp simulate plan.json [--video out.mp4]`: execute a plan in MuJoCo physics and judge it."""

from __future__ import annotations

import argparse

import numpy as np

from pregrasp.commands import CommandResult
from pregrasp.commands.common import add_robot_argument, robot_from_args
from pregrasp.commands.render import scene_of
from pregrasp.errors import PregraspInputError
from pregrasp.plan import Plan, PlanFileError
from pregrasp.sim.render import check_output_path, view_of
from pregrasp.sim.execute import RECORD_DT
from pregrasp.sim.run_plan import execute_plan
from pregrasp.sim.video import write_frames


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    parser = subparsers.add_parser("simulate", help="execute a plan in physics and judge whether the object slid and was lifted")
    parser.add_argument("plan", metavar="PLAN.json")
    parser.add_argument("--video", metavar="FILE.mp4|.gif", help="record the execution")
    parser.add_argument("--closed-loop", action="store_true",
                        help="after each slide, read the object's actual pose and re-plan the rest from there unless it lies where "
                             "the plan put it (paper §6.5)")
    parser.add_argument("--kinematic", action="store_true",
                        help="with --closed-loop: re-plan by kinematics alone (as `pregrasp plan --kinematic`)")
    parser.add_argument("--no-disturbance", action="store_true", help="skip the 10 x weight push test")
    parser.add_argument("--force", action="store_true", help="overwrite --video if it exists")
    add_robot_argument(parser)
    return parser


def verdict_text(verdict) -> str:
    def flag(value):
        return "n/a" if value is None else ("yes" if value else "no")

    lines = [f"physics: {'SUCCESS' if verdict.success else 'FAILED'} — slide in region {flag(verdict.slide_ok)}, "
             f"lifted {flag(verdict.lifted)} ({verdict.lift_height_m * 100:.1f} cm), held {flag(verdict.held)}, "
             f"10x-weight pushes {flag(verdict.disturbance_ok)}"]
    lines += [f"  {reason}" for reason in verdict.reasons]
    return "\n".join(lines)


def run(args: argparse.Namespace) -> CommandResult:
    if args.kinematic and not args.closed_loop:
        raise PregraspInputError("--kinematic sets how the closed loop re-plans: pass --closed-loop too")
    video = check_output_path(args.video, (".mp4", ".gif"), args.force) if args.video else None
    plan = Plan.load(args.plan)
    if not plan.phases:
        raise PlanFileError(f"{args.plan}: the plan has no motion (it failed: {plan.failure})")
    scene = scene_of(plan, robot_from_args(args))
    film = Film(scene) if video is not None else None
    notes: tuple[str, ...] = ()
    if args.closed_loop:
        from pregrasp.knowledge.loader import load_database
        from pregrasp.planner import Planner, PlannerConfig
        from pregrasp.sim.closed_loop import execute_closed_loop

        result = execute_closed_loop(scene, plan, Planner(scene, load_database(), PlannerConfig(physics_check=not args.kinematic)), disturbance=not args.no_disturbance,
                                     observer=film)
        verdict, notes = result.verdict, result.notes
    else:
        _, verdict = execute_plan(scene, plan, disturbance=not args.no_disturbance, observer=film)
    if film is not None:
        film.write(plan, video)
    payload = {**verdict.to_dict(), "closed_loop": bool(args.closed_loop), "replanning": list(notes),
               "video": str(video) if video else None}
    text = "\n".join([*(f"closed loop: {n}" for n in notes), verdict_text(verdict)]) + (f"\nvideo: {video}" if video else "")
    return CommandResult(payload=payload, text=text, exit_code=0 if verdict.success else 1)


class Film:
    """Keeps every `every`-th recorded sample of an execution (samples are `RECORD_DT` = 10 ms
    apart, so 10 frames per second of simulated time by default) and writes them as a video."""

    def __init__(self, scene, every: int = 10):
        self.scene = scene
        self.every = every
        self.qpos: list[np.ndarray] = []
        self._count = 0

    def __call__(self, phase: str, data) -> None:
        if self._count % self.every == 0:
            self.qpos.append(data.qpos.copy())
        self._count += 1

    def write(self, plan: Plan, out) -> int:
        import mujoco

        data = mujoco.MjData(self.scene.model)

        def states():
            for qpos in self.qpos:
                data.qpos[:] = qpos
                mujoco.mj_kinematics(self.scene.model, data)
                yield data

        points = [np.array([plan.start_pose.x, plan.start_pose.y, self.scene.table.top_z])]
        if plan.final_pose is not None:
            points.append(np.array([plan.final_pose.x, plan.final_pose.y, self.scene.table.top_z + 0.15]))
        return write_frames(self.scene.model, states(), view_of(points, margin=0.5), out, 1.0 / (RECORD_DT * self.every), width=480, height=360)
