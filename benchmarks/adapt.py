"""Benchmark of phase 2 (preshape adaptation) on the eight Table 2 test objects.

    .venv/bin/python benchmarks/adapt.py [--poses 10] [--seed 0] [--json]

For each object, `--poses` seeded reachable poses of the §6.1 protocol; per pose the category's
preshapes are adapted. Reports the median and maximum time per pose (all preshapes of the
category), the number of poses with at least one adapted preshape touching with ≥ 3 fingertips,
and the median of one `mj_forward` of the scene timed in the same process, as a baseline.
Targets (issue 4): median ≤ 100 ms; every pose has an adapted preshape with ≥ 3 contacts.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import mujoco  # noqa: E402

from pregrasp.adapt.database import adaptation_config, category_inputs  # noqa: E402
from pregrasp.adapt.preshapes import PreshapeAdapter, adapt_preshapes  # noqa: E402
from pregrasp.bench.protocol import TABLE2_OBJECTS, sample_poses  # noqa: E402
from pregrasp.classify.classifier import classify  # noqa: E402
from pregrasp.knowledge.loader import load_database  # noqa: E402
from pregrasp.world.objects import load_library_object  # noqa: E402
from pregrasp.world.scene import scene_for  # noqa: E402



def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--poses", type=int, default=10)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    db = load_database()
    rows = []
    all_times = []
    for name in TABLE2_OBJECTS:
        obj = load_library_object(name)
        scene = scene_for(obj)
        category = db.category_for(classify(obj.mesh, obj.mass).category)
        adapter = PreshapeAdapter(scene, adaptation_config(db))
        times, ok = [], 0
        for pose in sample_poses(scene, args.poses, args.seed):
            result = adapt_preshapes(scene, pose, category_inputs(db, category, scene, pose), adapter=adapter)
            times.append(result.elapsed_s)
            ok += any(a.n_contacts >= 3 for a in result.adapted)
        all_times += times
        rows.append({"object": name, "category": category.name, "poses": args.poses, "with_3_contacts": ok,
                     "median_ms": statistics.median(times) * 1e3, "max_ms": max(times) * 1e3})
    data = mujoco.MjData(scene.model)
    samples = []
    for _ in range(200):
        start = time.perf_counter()
        mujoco.mj_forward(scene.model, data)
        samples.append(time.perf_counter() - start)
    forward_us = statistics.median(samples) * 1e6
    summary = {"rows": rows, "median_ms": statistics.median(all_times) * 1e3, "mj_forward_us": forward_us,
               "poses_with_3_contacts": sum(r["with_3_contacts"] for r in rows), "poses": len(all_times)}
    if args.json:
        print(json.dumps(summary))
        return
    for r in rows:
        print(f"{r['object']:<15} {r['category']:<10} ≥3 contacts {r['with_3_contacts']}/{r['poses']}  "
              f"median {r['median_ms']:6.1f} ms  max {r['max_ms']:6.1f} ms")
    print(f"all: median {summary['median_ms']:.1f} ms per pose ({summary['median_ms'] * 1e3 / forward_us:.0f}x one mj_forward "
          f"of {forward_us:.0f} µs); ≥3 contacts on {summary['poses_with_3_contacts']}/{summary['poses']} poses")


if __name__ == "__main__":
    main()
