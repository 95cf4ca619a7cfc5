"""Generalisation probe: the pre-grasp planner on seeded objects that are not in the library.

    .venv/bin/python benchmarks/unseen.py [--objects 10] [--poses 2] [--seed 0] [--json]

Draws `--objects` shapes from five families in turn — thin plates and discs (cards, coasters),
boxes (4-16 cm sides, 100-500 kg/m³), large boxes (15-32 cm, 0.8-3 kg), standing cylinders —
with seeded sizes and masses (`FAMILIES`), writes each as an STL and loads it the way a user's mesh is loaded (`load_mesh_object`: recentred,
decomposed into convex parts), samples `--poses` reachable §6.1 poses (`sample_poses`), plans
with the pre-grasp planner, and executes each plan closed loop in MuJoCo and judges it, as
`pregrasp bench` does. Prints one line per trial (family, size, mass, the category the
classifier gave, plan, verdict, planning time, the first failure reason) and the totals per
family. None of these objects is one the planner or its templates were developed on: the
numbers say how it does on what it has not seen. Slow (a plan and an execution per trial):
10 objects x 2 poses took 18 minutes beside a 2-worker bench.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402
import trimesh  # noqa: E402

from pregrasp.bench.protocol import sample_poses  # noqa: E402
from pregrasp.classify.classifier import classify  # noqa: E402
from pregrasp.knowledge.loader import load_database  # noqa: E402
from pregrasp.planner import Planner  # noqa: E402
from pregrasp.sim.closed_loop import execute_closed_loop  # noqa: E402
from pregrasp.world.objects import load_mesh_object  # noqa: E402
from pregrasp.world.scene import scene_for  # noqa: E402

Shape = tuple[trimesh.Trimesh, float, str]  # mesh (m), mass (kg), description


def _plate(rng: np.random.Generator) -> Shape:
    x = rng.uniform(0.06, 0.18)
    y = rng.uniform(0.04, x)
    z = rng.uniform(0.0008, 0.005)
    return trimesh.creation.box((x, y, z)), x * y * z * rng.uniform(1000, 2000), f"plate {x * 1e3:.0f}x{y * 1e3:.0f}x{z * 1e3:.1f} mm"


def _disc(rng: np.random.Generator) -> Shape:
    r = rng.uniform(0.03, 0.07)
    z = rng.uniform(0.001, 0.004)
    return (trimesh.creation.cylinder(r, z, sections=64), np.pi * r * r * z * rng.uniform(1000, 2000),
            f"disc r {r * 1e3:.0f} x {z * 1e3:.1f} mm")


def _box(rng: np.random.Generator) -> Shape:
    x, y, z = sorted(rng.uniform(0.04, 0.16, 3), reverse=True)
    return trimesh.creation.box((x, y, z)), x * y * z * rng.uniform(100, 500), f"box {x * 1e3:.0f}x{y * 1e3:.0f}x{z * 1e3:.0f} mm"


def _large_box(rng: np.random.Generator) -> Shape:
    x, y, z = rng.uniform(0.15, 0.32), rng.uniform(0.10, 0.25), rng.uniform(0.04, 0.12)
    return trimesh.creation.box((x, y, z)), rng.uniform(0.8, 3.0), f"large box {x * 1e3:.0f}x{y * 1e3:.0f}x{z * 1e3:.0f} mm"


def _cylinder(rng: np.random.Generator) -> Shape:
    r, h = rng.uniform(0.03, 0.08), rng.uniform(0.08, 0.25)
    return (trimesh.creation.cylinder(r, h, sections=64), np.pi * r * r * h * rng.uniform(300, 1000),
            f"cylinder r {r * 1e3:.0f} x {h * 1e3:.0f} mm")


FAMILIES: dict[str, Callable[[np.random.Generator], Shape]] = {
    "plate": _plate, "disc": _disc, "box": _box, "large box": _large_box, "cylinder": _cylinder,
}
"""Shape families (sizes in m, densities in kg/m³ of plastic, cardboard, wood): drawn in turn."""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--objects", type=int, default=10, help="objects drawn, the families in turn (default 10)")
    parser.add_argument("--poses", type=int, default=2, help="seeded reachable poses per object (default 2)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", action="store_true", help="print the trials and totals as one JSON object")
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    db = load_database()
    trials = []
    names = list(FAMILIES)
    with tempfile.TemporaryDirectory() as folder:
        for k in range(args.objects):
            family = names[k % len(names)]
            mesh, mass, description = FAMILIES[family](rng)
            path = Path(folder) / f"unseen_{k}.stl"
            mesh.export(path)
            obj = load_mesh_object(path, mass, name=f"unseen_{k}")
            category = classify(obj.mesh, obj.mass).category
            scene = scene_for(obj)
            planner = Planner(scene, db)
            for i, pose in enumerate(sample_poses(scene, args.poses, args.seed + k)):
                started = time.perf_counter()
                plan = planner.plan(pose, "pregrasp", args.seed * 1000 + k * 100 + i)
                planning = time.perf_counter() - started
                verdict = execute_closed_loop(scene, plan, planner, disturbance=True).verdict if plan.success else None
                trial = {
                    "object": k, "family": family, "shape": description, "mass_kg": round(mass, 4),
                    "pose": [round(pose.x, 3), round(pose.y, 3), round(pose.yaw, 3)], "category": category,
                    "plan": plan.success, "grasp_type": plan.grasp_type, "slid": plan.slid,
                    "confirmed": bool(verdict and verdict.success), "pushes_ok": bool(verdict and verdict.disturbance_ok),
                    "planning_s": round(planning, 2), "failure": (plan.failure or (None if verdict is None or verdict.success else "; ".join(verdict.reasons)))
                }
                trials.append(trial)
                if not args.json:
                    print(f"{family:<10} {description:<32} {mass * 1e3:6.0f} g  {str(trial['category']):<10} "
                          f"plan {'yes' if plan.success else 'no ':<3} confirmed {'yes' if trial['confirmed'] else 'no ':<3} "
                          f"{planning:6.1f} s  {(trial['failure'] or '')[:100]}", flush=True)
    totals = {}
    for family in names:
        rows = [t for t in trials if t["family"] == family]
        if rows:
            totals[family] = {"trials": len(rows), "plans": sum(t["plan"] for t in rows), "confirmed": sum(t["confirmed"] for t in rows),
                              "median_planning_s": round(statistics.median(t["planning_s"] for t in rows), 2)}
    totals["all"] = {"trials": len(trials), "plans": sum(t["plan"] for t in trials), "confirmed": sum(t["confirmed"] for t in trials),
                     "median_planning_s": round(statistics.median(t["planning_s"] for t in trials), 2) if trials else None}
    if args.json:
        print(json.dumps({"trials": trials, "totals": totals}, indent=1))
        return
    for family, row in totals.items():
        print(f"{family:<10} plans {row['plans']}/{row['trials']}, confirmed {row['confirmed']}, median planning {row['median_planning_s']} s")


if __name__ == "__main__":
    main()
