"""`pregrasp adapt`: phase 2 on its own — the category's preshapes adapted to an object at a pose."""

from __future__ import annotations

import argparse
import sys

import numpy as np

from pregrasp.adapt.database import adaptation_config, category_inputs
from pregrasp.adapt.preshapes import AdaptedPreshape, PreshapeAdapter, adapt_preshapes
from pregrasp.classify.classifier import classify
from pregrasp.commands import CommandResult
from pregrasp.commands.common import add_pose_argument, add_robot_argument, scene_from_args
from pregrasp.knowledge.loader import load_database
from pregrasp.knowledge.schema import VARIANTS
from pregrasp.sim.render import check_output_path, render_frame, renderer, save_png, view_of
from pregrasp.world.kinematics import Pose, SceneQuery
from pregrasp.world.objects import add_object_arguments


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    parser = subparsers.add_parser("adapt", help="adapt the category's preshapes to an object at a pose (phase 2)")
    add_object_arguments(parser)
    add_pose_argument(parser)
    parser.add_argument("--variant", choices=VARIANTS, default="categories", help="template database variant (§7.1, §7.2)")
    parser.add_argument("--render", metavar="FILE.png", help="render the best adapted preshape")
    parser.add_argument("--force", action="store_true", help="overwrite --render if it exists")
    add_robot_argument(parser)
    return parser


def pose_payload(pose: Pose) -> dict[str, list[float]]:
    return {"pos": [round(float(v), 6) for v in pose.pos], "quat": [round(float(v), 6) for v in pose.quat]}


def adapted_payload(adapted: AdaptedPreshape) -> dict:
    return {
        "name": adapted.name,
        "score": adapted.score.total,
        "terms": adapted.score.as_dict(),
        "contacts": adapted.n_contacts,
        "constraints_ok": adapted.constraints_ok,
        "new_start": adapted.new_start,
        "hand_pose": {h.side: pose_payload(h.contact_pose) for h in adapted.hands},
        "hands": [
            {
                "side": h.side,
                "modes": list(h.modes),
                "arm_q": [round(v, 6) for v in h.arm_q],
                "fingers": {c.finger: {"distance_m": round(c.distance, 6), "in_contact": c.in_contact} for c in h.contacts},
            }
            for h in adapted.hands
        ],
    }


def show_adaptation(query: SceneQuery, adapted: AdaptedPreshape) -> None:
    """Put the robot of `query` in the adapted preshape (arms at their contact poses, fingers adapted)."""
    for hand in adapted.hands:
        query.set_arm(hand.side, np.asarray(hand.arm_q))
        query.set_joints(hand.hand_q)


def run(args: argparse.Namespace) -> CommandResult:
    render_path = check_output_path(args.render, (".png",), args.force) if args.render else None
    obj, robot, pose, scene = scene_from_args(args)
    db = load_database(variant=args.variant, available_hands=robot.sides)
    classification = classify(obj.mesh, obj.mass)
    category = db.category_for(classification.category)
    adapter = PreshapeAdapter(scene, adaptation_config(db))
    result = adapt_preshapes(scene, pose, category_inputs(db, category, scene, pose), adapter=adapter)
    reason = ""
    if not result.adapted:
        reachable = result.counts.get("adapted", 0)
        reason = "no reachable starting pose" if reachable == 0 else f"no adapted preshape rates above the threshold {db.rating.qp_threshold:g}"
    if render_path is not None and result.best is not None:
        query = SceneQuery(scene)
        query.set_object(pose)
        show_adaptation(query, result.best)
        points = [h.contact_pose.pos for h in result.best.hands] + [np.array([pose.x, pose.y, scene.table.top_z])]
        with renderer(scene.model) as r:
            save_png(render_frame(r, query.data, view_of(points, margin=0.3)), render_path)
    payload = {
        "object": obj.name,
        "classified": classification.category,
        "category": category.name,
        "variant": args.variant,
        "pose": {"x": pose.x, "y": pose.y, "yaw": pose.yaw},
        "preshapes": [adapted_payload(a) for a in result.adapted],
        "counts": dict(result.counts),
        "elapsed_s": result.elapsed_s,
        "reason": reason,
        "render": str(render_path) if render_path is not None and result.best is not None else None,
    }
    lines = [f"{obj.name}: classified {classification.category}, templates of {category.name} ({args.variant}); "
             f"{len(result.adapted)} adapted preshapes above the threshold in {result.elapsed_s * 1000:.0f} ms"]
    for a in result.adapted[:10]:
        lines.append(f"  {a.score.total:6.2f}  {a.name:<36} contacts {a.n_contacts}  "
                     + " ".join(f"{k}={v:.2f}" for k, v in a.score.as_dict().items()))
    if reason:
        lines.append(f"none: {reason}")
        print(f"pregrasp adapt: {reason}", file=sys.stderr)
    if payload["render"]:
        lines.append(f"best preshape rendered to {render_path}")
    return CommandResult(payload=payload, text="\n".join(lines), exit_code=0 if result.adapted else 1)
