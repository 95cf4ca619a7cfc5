"""Benchmark of phase 1 (object classification) on 10k-face meshes.

    .venv/bin/python benchmarks/classify.py [--runs 15] [--json]

Two meshes of ~10,000 faces: a cylinder (2,500 sections) and a noisy double-walled sphere (a
scan-like mesh). Per mesh, `classify` is timed `--runs` times after a warm-up; reports the
fastest and the median run, and the ratio to a fixed unit of work timed in the same process as
a baseline (sorting 10^6 seeded floats: the ratio compares across machines, times do not).
Target (issue 3): classifying a 10k-face mesh takes at most 50 ms. Timing lives here, not in
the test suite: a shared machine's load moved the fastest of 15 runs from 44 to 56 ms.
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

import numpy as np  # noqa: E402
import trimesh  # noqa: E402

from pregrasp.classify.classifier import classify  # noqa: E402


def meshes() -> dict[str, trimesh.Trimesh]:
    """The two 10k-face test meshes (seeded)."""
    rng = np.random.default_rng(2)
    scan = trimesh.creation.icosphere(4, radius=0.05)
    scan = trimesh.Trimesh(np.vstack([scan.vertices, scan.vertices * 0.98]),
                           np.vstack([scan.faces, scan.faces + len(scan.vertices)]), process=False)
    scan.vertices += rng.normal(0.0, 2e-4, scan.vertices.shape)
    return {"cylinder": trimesh.creation.cylinder(radius=0.05, height=0.2, sections=2500), "scan": scan}


def timed(fn, runs: int) -> list[float]:
    fn()  # warm-up (model file read, caches)
    out = []
    for _ in range(runs):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--runs", type=int, default=15)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    if args.runs < 1:
        parser.error(f"--runs must be at least 1, not {args.runs}")
    values = np.random.default_rng(0).random(1_000_000)
    unit = statistics.median(timed(lambda: np.sort(values), args.runs))
    rows = []
    for name, mesh in meshes().items():
        times = timed(lambda: classify(mesh, 1.0), args.runs)
        rows.append({"mesh": name, "faces": len(mesh.faces), "category": classify(mesh, 1.0).category,
                     "fastest_ms": 1e3 * min(times), "median_ms": 1e3 * statistics.median(times),
                     "baseline_median_ms": 1e3 * unit, "ratio_to_baseline": statistics.median(times) / unit})
    if args.json:
        print(json.dumps(rows, indent=2))
        return
    for r in rows:
        print(f"{r['mesh']:9s} {r['faces']:6d} faces -> {r['category']:10s} fastest {r['fastest_ms']:6.1f} ms, median "
              f"{r['median_ms']:6.1f} ms ({r['ratio_to_baseline']:.2f}x sorting 1e6 floats, {r['baseline_median_ms']:.1f} ms); target <= 50 ms")


if __name__ == "__main__":
    main()
