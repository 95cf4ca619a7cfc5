"""Quick planning benchmark: the eight Table 2 objects at seeded reachable §6.1 poses.

    .venv/bin/python benchmarks/plan.py [--poses 3] [--seed 0] [--strategy pregrasp|direct] [--physics]

Prints, per object, plans found, median planning time (total) and, with --physics, how many
plans the physics judge confirmed (lifted and held). The full protocol with reports is
`pregrasp bench` (to come); this is the developers' quick look.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pregrasp.bench.protocol import TABLE2_OBJECTS, sample_poses  # noqa: E402
from pregrasp.knowledge.loader import load_database  # noqa: E402
from pregrasp.planner import Planner  # noqa: E402
from pregrasp.sim.run_plan import execute_plan  # noqa: E402
from pregrasp.world.objects import load_library_object  # noqa: E402
from pregrasp.world.scene import scene_for  # noqa: E402



def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--poses", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--strategy", default="pregrasp")
    parser.add_argument("--physics", action="store_true")
    parser.add_argument("--objects", default=",".join(TABLE2_OBJECTS))
    args = parser.parse_args()
    db = load_database()
    found_all = confirmed_all = trials = 0
    times_all = []
    for name in args.objects.split(","):
        scene = scene_for(load_library_object(name))
        planner = Planner(scene, db)
        found = confirmed = 0
        times = []
        failures = []
        for pose in sample_poses(scene, args.poses, args.seed):
            plan = planner.plan(pose, args.strategy, args.seed)
            times.append(plan.timings_s["total"])
            if plan.success:
                found += 1
                if args.physics:
                    confirmed += execute_plan(scene, plan, disturbance=False)[1].success
            else:
                failures.append(plan.failure[:90])
        found_all += found
        confirmed_all += confirmed
        trials += len(times)
        times_all += times
        line = f"{name:<15} plans {found}/{len(times)}  median {statistics.median(times):6.2f} s  max {max(times):6.2f} s"
        if args.physics:
            line += f"  physics-confirmed {confirmed}/{found}"
        print(line + (f"  first failure: {failures[0]}" if failures else ""), flush=True)
    print(f"all: plans {found_all}/{trials}, median {statistics.median(times_all):.2f} s"
          + (f", physics-confirmed {confirmed_all}/{found_all}" if args.physics else ""))


if __name__ == "__main__":
    main()
