"""`pregrasp plan`: plan the acquisition of an object on the table (all four phases)."""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

from pregrasp.commands import CommandResult
from pregrasp.commands.common import add_pose_argument, add_robot_argument, positive_seconds, scene_from_args
from pregrasp.knowledge.loader import load_database
from pregrasp.knowledge.schema import VARIANTS
from pregrasp.planner import STRATEGIES, Planner, PlannerConfig
from pregrasp.plan import Plan
from pregrasp.sim.render import check_output_path
from pregrasp.world.objects import add_object_arguments


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    parser = subparsers.add_parser("plan", help="plan the acquisition of an object (pre-grasp sliding or direct grasp)")
    add_object_arguments(parser)
    add_pose_argument(parser)
    parser.add_argument("--strategy", choices=STRATEGIES, default="pregrasp", help="pre-grasp sliding (the paper) or the direct-grasp baseline")
    parser.add_argument("--seed", type=int, default=0, help="seed of every random choice (default 0)")
    parser.add_argument("--variant", choices=VARIANTS, default="categories", help="template database variant (§7.1, §7.2)")
    parser.add_argument("--budget", type=positive_seconds, default=PlannerConfig().time_budget_s, metavar="S",
                        help="wall-clock safety net for the whole plan, s (plans cut by it are not repeatable)")
    parser.add_argument("--kinematic", action="store_true", help="plan by kinematics alone, as the paper does: no slide played and no grasp lifted in physics while planning (PlannerConfig.physics_check off; faster, fewer plans confirmed when executed)")
    parser.add_argument("--out", metavar="PLAN.json", help="write the plan here")
    parser.add_argument("--force", action="store_true", help="overwrite --out if it exists")
    add_robot_argument(parser)
    return parser


def make_plan(args: argparse.Namespace) -> tuple[Plan, object]:
    obj, robot, pose, scene = scene_from_args(args)
    db = load_database(variant=args.variant, available_hands=robot.sides)
    print(f"pregrasp plan: {obj.name} at x={pose.x:g} y={pose.y:g} yaw={pose.yaw:g}, strategy {args.strategy} ...", file=sys.stderr)
    planner = Planner(scene, db, PlannerConfig(time_budget_s=args.budget, physics_check=not args.kinematic))
    return planner.plan(pose, args.strategy, args.seed), scene


def plan_text(plan: Plan) -> str:
    t = plan.timings_s
    times = f"pre-grasp {t['pregrasp']:.2f} s, grasp {t['grasp']:.2f} s, trajectory {t['trajectory']:.2f} s, total {t['total']:.2f} s"
    if not plan.success:
        return f"no plan for {plan.object} ({plan.strategy}): {plan.failure}\n{times}"
    lines = [f"plan for {plan.object} ({plan.strategy}): category {plan.category}, preshape {plan.preshape}, "
             f"manipulation {plan.manipulation}, grasp {plan.grasp_type} (epsilon {plan.epsilon:.3f})"]
    if plan.slid:
        lines.append(f"slide from x={plan.start_pose.x:.3f} y={plan.start_pose.y:.3f} to x={plan.final_pose.x:.3f} y={plan.final_pose.y:.3f}")
    lines.append(f"{len(plan.phases)} phases, {sum(p.trajectory.duration for p in plan.phases):.1f} s of motion: "
                 + ", ".join(p.name for p in plan.phases))
    lines.append(times)
    return "\n".join(lines)


def run(args: argparse.Namespace) -> CommandResult:
    out = check_output_path(args.out, (".json",), args.force) if args.out else None
    plan, _ = make_plan(args)
    if args.mesh:
        plan = dataclasses.replace(plan, object_source={"mesh": str(Path(args.mesh).resolve()), "units": args.units})
    if out is not None:
        plan.save(out, force=args.force)
    payload = {**plan.summary(), "out": str(out) if out else None}
    text = plan_text(plan) + (f"\nplan written to {out}" if out else "")
    return CommandResult(payload=payload, text=text, exit_code=0 if plan.success else 1)
