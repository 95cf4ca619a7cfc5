"""One call from two configurations to a timed, collision-free trajectory.

`plan_motion` = `plan_path` (straight segment or RRT-Connect) → `shortcut` (RRT-Connect paths
only) → `time_parametrize`. Failure is a value, as in `plan_path`.
"""

from __future__ import annotations

import time
from collections.abc import Collection, Sequence
from dataclasses import dataclass

import numpy as np

from pregrasp.motion.resolution import DEFAULT_MAX_STEP
from pregrasp.motion.rrt import PathResult, plan_path
from pregrasp.motion.shortcut import shortcut
from pregrasp.motion.timing import DEFAULT_DT, acceleration_limits, time_parametrize, velocity_limits
from pregrasp.motion.trajectory import JointTrajectory
from pregrasp.motion.validity import SubspaceChecker
from pregrasp.world.kinematics import SceneQuery


@dataclass(frozen=True, eq=False)
class MotionResult:
    """Outcome of `plan_motion`: the trajectory (None on failure), the raw path, the smoothed
    waypoints and where the time went (s)."""

    success: bool
    trajectory: JointTrajectory | None
    reason: str
    path: PathResult
    waypoints: np.ndarray
    planning_time_s: float
    smoothing_time_s: float
    timing_time_s: float
    collision_checks: int

    @property
    def total_time_s(self) -> float:
        return self.planning_time_s + self.smoothing_time_s + self.timing_time_s


def plan_motion(
    query: SceneQuery,
    joint_names: Sequence[str],
    start: np.ndarray,
    goal: np.ndarray,
    *,
    allow_object: Collection[int] = (),
    seed: int = 0,
    time_limit: float = 1.0,
    resolution: float = DEFAULT_MAX_STEP,
    tolerance: float = 1e-4,
    max_checks: int | None = None,
    shortcut_attempts: int = 20,
    dt: float = DEFAULT_DT,
    vmax: np.ndarray | None = None,
    amax: np.ndarray | None = None,
    object_clearance: float = 0.0,
) -> MotionResult:
    """Plan, smooth and time a motion of `joint_names` from `start` to `goal` (see `plan_path`
    for the planning arguments). `vmax` / `amax` default to the robot's limits
    (`velocity_limits`, `acceleration_limits`). The query is left as it was."""
    robot = query.scene.robot
    vmax = velocity_limits(robot, joint_names) if vmax is None else np.asarray(vmax, dtype=float)
    amax = acceleration_limits(robot, joint_names) if amax is None else np.asarray(amax, dtype=float)
    path = plan_path(
        query, joint_names, start, goal, allow_object=allow_object, seed=seed,
        time_limit=time_limit, resolution=resolution, tolerance=tolerance, max_checks=max_checks, object_clearance=object_clearance,
    )
    if not path.success:
        return MotionResult(False, None, path.reason, path, path.waypoints, path.planning_time_s, 0.0, 0.0, path.collision_checks)
    t0 = time.perf_counter()
    checks = path.collision_checks
    waypoints = np.asarray(path.waypoints)
    if len(waypoints) > 2:
        checker = SubspaceChecker(query, joint_names, allow_object=allow_object, tolerance=tolerance, max_step=resolution,
                                  object_clearance=object_clearance)
        try:
            waypoints = shortcut(checker, waypoints, attempts=shortcut_attempts, seed=seed)
        finally:
            checker.restore()
        checks += checker.checks
    t1 = time.perf_counter()
    trajectory = time_parametrize(waypoints, tuple(joint_names), vmax, amax, dt)
    t2 = time.perf_counter()
    reason = f"{path.reason}; {len(waypoints)} waypoints, {trajectory.duration:.2f} s"
    return MotionResult(True, trajectory, reason, path, waypoints, path.planning_time_s, t1 - t0, t2 - t1, checks)
