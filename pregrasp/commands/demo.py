"""`pregrasp demo`: the main job — a CD lying mid-table, slid to the table edge, grasped, lifted.

Plans the acquisition with the pre-grasp strategy (all four phases), writes the plan and an
animation of the planned motion, then executes the plan in MuJoCo physics — closed loop by
default: after the slide the object's actual pose is read and, unless it lies where the plan
put it, the rest re-planned (§6.5) —
judges it and films the execution.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from pregrasp.commands import CommandResult
from pregrasp.commands.plan import plan_text
from pregrasp.commands.simulate import Film, verdict_text
from pregrasp.errors import OutputPathError
from pregrasp.knowledge.loader import load_database
from pregrasp.planner import Planner
from pregrasp.sim.closed_loop import execute_closed_loop
from pregrasp.sim.render import view_of
from pregrasp.sim.replay import frames
from pregrasp.sim.run_plan import execute_plan
from pregrasp.sim.video import write_frames
from pregrasp.world.objects import load_library_object
from pregrasp.world.robot import load_robot
from pregrasp.world.scene import TablePose, scene_for

DEMO_POSE = TablePose(0.75, -0.35, 0.4)


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    parser = subparsers.add_parser("demo", help="the main job: a CD lying mid-table, slid to the edge, grasped, lifted")
    parser.add_argument("--out-dir", default="demo_output", help="folder for the demo's files (default: demo_output)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--no-video", action="store_true", help="skip filming the physics execution (faster)")
    parser.add_argument("--open-loop", action="store_true",
                        help="execute the plan as planned (default: closed loop, re-planning after the slide, unless the CD lies where "
                             "the plan put it, as on the paper's humanoid, §6.5)")
    return parser


def _log(message: str) -> None:
    print(f"pregrasp demo: {message}", file=sys.stderr, flush=True)


def run(args: argparse.Namespace) -> CommandResult:
    out_dir = Path(args.out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise OutputPathError(f"--out-dir {out_dir}: exists and is not a folder")
    started = time.perf_counter()
    _log("building the scene (humanoid, table, CD) ...")
    scene = scene_for(load_library_object("cd"), load_robot())
    scene.check_pose(DEMO_POSE)
    _log("planning (classify, adapt preshapes, slide, final grasp, arm motions) ...")
    planner = Planner(scene, load_database())
    plan = planner.plan(DEMO_POSE, "pregrasp", args.seed)
    out_dir.mkdir(parents=True, exist_ok=True)
    files = {"plan": str(plan.save(out_dir / "plan.json", force=True))}
    payload: dict = {"plan": plan.summary(), "files": files}
    lines = [plan_text(plan)]
    if plan.success:
        _log("rendering the planned motion ...")
        points = [np.array([DEMO_POSE.x, DEMO_POSE.y, scene.table.top_z]), np.array([plan.final_pose.x, plan.final_pose.y, scene.table.top_z + 0.15])]
        view = view_of(points, margin=0.5)
        animation = out_dir / "planned.gif"
        write_frames(scene.model, (d for _, _, d in frames(scene, plan, fps=5.0)), view, animation, 5.0, width=480, height=360)
        files["planned_animation"] = str(animation)
        loop = "open loop" if args.open_loop else "closed loop: re-planning after the slide if the CD lies off the plan"
        _log(f"executing the plan in physics ({loop}) and judging it ...")
        film = None if args.no_video else Film(scene)
        if args.open_loop:
            _, verdict = execute_plan(scene, plan, disturbance=True, observer=film)
            notes: tuple[str, ...] = ()
        else:
            result = execute_closed_loop(scene, plan, planner, disturbance=True, observer=film)
            verdict, notes = result.verdict, result.notes
        payload["physics"] = {**verdict.to_dict(), "closed_loop": not args.open_loop, "replanning": list(notes)}
        lines += [f"closed loop: {n}" for n in notes]
        lines.append(verdict_text(verdict))
        if film is not None:
            _log("writing the video of the execution ...")
            video = out_dir / "execution.mp4"
            film.write(plan, video)
            files["execution_video"] = str(video)
    elapsed = time.perf_counter() - started
    payload["elapsed_s"] = elapsed
    lines += [f"{name}: {path}" for name, path in files.items()]
    lines.append(f"done in {elapsed:.1f} s")
    return CommandResult(payload=payload, text="\n".join(lines), exit_code=0 if plan.success else 1)
