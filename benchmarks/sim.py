"""Benchmark of physics execution and judging (pregrasp.sim) on the reference plans.

    .venv/bin/python benchmarks/sim.py [--runs N] [--sweep] [--json]

* grasp: the reference top pinch of the stapler (0.4 kg), lifted 0.15 m and held 2 s, then the
  six 0.5 s pushes of 10 × its weight. Reports the median computer time of execute + judge
  over N runs (with and without the pushes), the real-time factor, and the verdict.
* slide: four finger pads drag a credit card (and, for comparison, a CD) 15 cm toward the
  table's near edge; reports the slip (object displacement minus palm displacement).
* --sweep: the slide and the grasp under alternative contact settings (which ones matter).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import sys
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from pregrasp.sim.execute import Disturbance, execute  # noqa: E402
from pregrasp.sim.judge import Rectangle, judge  # noqa: E402
from pregrasp.sim.physics import PhysicsSettings, geom_groups  # noqa: E402
from pregrasp.sim.reference_plans import CD_POSE, pad_slide, top_pinch_grasp  # noqa: E402
from pregrasp.world.objects import load_library_object  # noqa: E402
from pregrasp.world.scene import scene_for  # noqa: E402

SOFT = dict(solref=(0.02, 1.0), solimp=(0.9, 0.95, 0.001, 0.5, 2.0))
SWEEP: dict[str, dict] = {
    "chosen (dt 1 ms, solref 4 ms, solimp .95-.99, elliptic, impratio 10, pads condim 6)": {},
    "MuJoCo default contacts (solref 20 ms, solimp .9-.95)": SOFT,
    "pyramidal cones, impratio 1": dict(cone="pyramidal", impratio=1.0),
    "elliptic, impratio 1": dict(impratio=1.0),
    "impratio 100": dict(impratio=100.0),
    "pads condim 3 (point contacts)": dict(pad_condim=3),
    "time step 2 ms": dict(timestep=0.002),
    "time step 0.5 ms": dict(timestep=0.0005),
    "no-slip pass, 10 iterations": dict(noslip_iterations=10),
    "hand friction 0.5": dict(hand_friction=(0.5, 0.005, 0.0001), pad_friction=(0.5, 0.005, 0.002)),
    "wrist kp 50 (description: 5)": dict(wrist_kp=50.0),
}


def _grasp(runs: int) -> dict:
    scene = scene_for(load_library_object("stapler"))
    plan = top_pinch_grasp(scene)
    execute(scene, plan.phases, plan.initial_q, plan.object_pose)  # warm the model cache
    walls, walls_plain = [], []
    for _ in range(runs):
        t = time.perf_counter()
        record = execute(scene, plan.phases, plan.initial_q, plan.object_pose)
        verdict = judge(record)
        walls.append(time.perf_counter() - t)
        t = time.perf_counter()
        plain = execute(scene, plan.phases, plan.initial_q, plan.object_pose, disturbance=None)
        judge(plain)
        walls_plain.append(time.perf_counter() - t)
    sim_s = record.sim_s + sum(d.push_s + d.relax_s for d in record.disturbances)
    return {
        "wall_s_median": statistics.median(walls),
        "wall_s_median_without_pushes": statistics.median(walls_plain),
        "sim_s": sim_s,
        "sim_s_without_pushes": record.sim_s,
        "real_time_factor": sim_s / statistics.median(walls),
        "real_time_factor_without_pushes": record.sim_s / statistics.median(walls_plain),
        "verdict": verdict.to_dict(),
        "pushes_at_1x_weight_ok": judge(execute(scene, plan.phases, plan.initial_q, plan.object_pose,
                                                disturbance=Disturbance(factor=1.0))).disturbance_ok,
    }


def _slide(name: str, settings: PhysicsSettings) -> dict:
    scene = scene_for(load_library_object(name))
    plan = pad_slide(scene) if name == "credit_card" else pad_slide(scene, CD_POSE, pad_offset=(0.03, 0.0))
    groups = geom_groups(scene)
    hand, obj, table = set(groups.hand["right"]), set(groups.object), set(groups.table)
    seen = {"pad_depth": 0.0, "hand_table": 0}

    def watch(phase: str, data) -> None:  # deepest hand–object penetration; hand touching the table
        if phase not in ("press", "slide"):
            return
        for i in range(data.ncon):
            pair = {int(g) for g in data.contact.geom[i]}
            if pair & hand and pair & obj:
                seen["pad_depth"] = max(seen["pad_depth"], -float(data.contact.dist[i]))
            if pair & hand and pair & table:
                seen["hand_table"] += 1

    t = time.perf_counter()
    record = execute(scene, plan.phases, plan.initial_q, plan.object_pose, hold_s=0.5, settings=settings, observer=watch)
    wall = time.perf_counter() - t
    tx, ty = plan.object_pose.x - 0.15, plan.object_pose.y
    verdict = judge(record, Rectangle(tx - 0.02, tx + 0.02, ty - 0.02, ty + 0.02))
    slide = record.phases_of_kind("slide")[0]
    return {
        "slip_mm": verdict.slide_slip_mm, "slide_ok": verdict.slide_ok,
        "moved_mm": 1000.0 * float(np.linalg.norm(slide.object_final[:2] - slide.object_pose[0, :2])),
        "pad_depth_mm": 1000.0 * seen["pad_depth"], "hand_table_samples": seen["hand_table"],
        "thickness_mm": 1000.0 * float(scene.object.extents[2]), "wall_s": wall,
    }


def _grasp_under(settings: PhysicsSettings) -> dict:
    scene = scene_for(load_library_object("stapler"))
    plan = top_pinch_grasp(scene)
    record = execute(scene, plan.phases, plan.initial_q, plan.object_pose, disturbance=None, settings=settings)
    verdict = judge(record)
    turned = 2.0 * math.acos(min(1.0, abs(float(np.dot(record.rest_pose[3:], record.final_pose[3:])))))
    return {"success": verdict.success, "lift_m": verdict.lift_height_m, "turned_deg": math.degrees(turned)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--sweep", action="store_true")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    report: dict = {"grasp": _grasp(args.runs), "slide": {n: _slide(n, PhysicsSettings()) for n in ("credit_card", "cd")}}
    if args.sweep:
        report["sweep"] = {
            label: {"card": _slide("credit_card", PhysicsSettings(**kw)), "cd": _slide("cd", PhysicsSettings(**kw)),
                    "grasp": _grasp_under(PhysicsSettings(**kw))}
            for label, kw in SWEEP.items()
        }
    if args.json:
        print(json.dumps(report))
        return
    g = report["grasp"]
    print(f"grasp-and-lift + judge: {g['wall_s_median']:.2f} s median with the pushes ({g['sim_s']:.1f} s simulated, "
          f"real-time factor {g['real_time_factor']:.1f}); {g['wall_s_median_without_pushes']:.2f} s without "
          f"({g['sim_s_without_pushes']:.1f} s, factor {g['real_time_factor_without_pushes']:.1f})")
    v = g["verdict"]
    print(f"  verdict: success {v['success']}, lifted {v['lift_height_m']:.3f} m, disturbance_ok {v['disturbance_ok']} "
          f"(at 1 × weight: {g['pushes_at_1x_weight_ok']})")
    for name, s in report["slide"].items():
        print(f"slide {name}: slip {s['slip_mm']:.1f} mm over {s['moved_mm']:.0f} mm moved, slide_ok {s['slide_ok']}, "
              f"pads {s['pad_depth_mm']:.2f} mm deep in the {s['thickness_mm']:.2f} mm object, {s['wall_s']:.2f} s")
    for label, row in report.get("sweep", {}).items():
        c, d, gr = row["card"], row["cd"], row["grasp"]
        print(f"{label:80s} card slip {c['slip_mm']:6.1f} mm (pads {c['pad_depth_mm']:.2f} mm deep, "
              f"{c['hand_table_samples']} hand-table samples)  CD slip {d['slip_mm']:6.1f} mm  "
              f"grasp {'ok' if gr['success'] else 'FAIL'} (lift {gr['lift_m']:.3f} m, turned {gr['turned_deg']:.1f} deg)")


if __name__ == "__main__":
    main()
