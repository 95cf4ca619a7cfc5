"""Trial functions for the bench runner tests, passed through the runner's `trial_fn` hook.

They live in their own importable module (not a test module) because the runner's worker
processes import a trial function by module and name. None of them plans; `fake_record` makes a
deterministic, well-formed record from the spec alone, so the runner's handling of errors,
timeouts, crashes and interruptions is tested in seconds.
"""

from __future__ import annotations

import os
import time

from pregrasp.bench.trials import TrialContext, TrialSpec, base_record


def fake_specs(count: int, obj: str = "cd", strategy: str = "pregrasp") -> list[TrialSpec]:
    """Specs of `count` made-up poses (no scene is needed to run them with a fake trial)."""
    return [TrialSpec(2, "categories", strategy, obj, i, (0.6, -0.4 + 0.01 * i, 0.0), 0, 120.0, True) for i in range(count)]


def fake_record(spec: TrialSpec) -> dict:
    found = (spec.pose_index + len(spec.object)) % 2 == 0
    return {**base_record(spec), "status": "ok",
            "plan": {"success": found, "slid": found and spec.strategy == "pregrasp", "digest": f"fake{spec.pose_index}"},
            "physics": {"success": found and spec.pose_index % 4 == 0, "disturbance_ok": False} if found and spec.physics else None,
            "failure": None if found else "fake: no plan",
            "timings_s": {"pregrasp": 0.1, "grasp": 0.2, "trajectory": 0.3, "total": 0.6 + spec.pose_index}, "physics_time_s": None}


def fake_trial(spec: TrialSpec, context: TrialContext) -> dict:
    return fake_record(spec)


def slow_fake_trial(spec: TrialSpec, context: TrialContext) -> dict:
    time.sleep(0.3)
    return fake_record(spec)


def raising_trial(spec: TrialSpec, context: TrialContext) -> dict:
    """Raises for pose 1 of the pre-grasp planner; a fake record otherwise."""
    if spec.pose_index == 1 and spec.strategy == "pregrasp":
        raise RuntimeError("injected failure for pose 1")
    return fake_record(spec)


def faulty_fake_trial(spec: TrialSpec, context: TrialContext) -> dict:
    """Pose 1 raises, pose 2 hangs (past any limit), pose 3 kills its worker; others are fine."""
    if spec.pose_index == 1:
        raise ValueError("injected error")
    if spec.pose_index == 2:
        time.sleep(3600)
    if spec.pose_index == 3:
        os._exit(3)
    return fake_record(spec)


def blas_threads_trial(spec: TrialSpec, context: TrialContext) -> dict:
    """A fake record with the thread counts of the worker's loaded BLAS libraries."""
    import numpy  # noqa: F401  (loads the BLAS, if nothing has yet)
    from threadpoolctl import threadpool_info

    return {**fake_record(spec), "blas_threads": [lib["num_threads"] for lib in threadpool_info() if lib["user_api"] == "blas"]}
