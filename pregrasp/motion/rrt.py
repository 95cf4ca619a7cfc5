"""Collision-free joint-space paths: the straight segment if it is free, else OMPL RRT-Connect.

`plan_path` plans in the subspace of `joint_names` (one arm's IK joints, arm + hand joints, …)
with every other joint and the object held where they are in the `SceneQuery`. Most motions
near the table are free, so the straight segment is tried first; only if it collides does
RRT-Connect (Kuffner & LaValle 2000) search a RealVectorStateSpace over the joint limits.

Collision checking along edges uses our own motion validator (`SubspaceChecker.segment_valid`),
so OMPL's edges and the straight / shortcut segments are sampled the same way: no robot point
moves more than `resolution` metres between two checks (`pregrasp.motion.resolution`). OMPL's
`setStateValidityCheckingResolution` is set to the equivalent Euclidean fraction as well, for
any OMPL code that would use its discrete validator.

Determinism. OMPL seeds each RNG it creates (state sampler, nearest-neighbour structure) from a
global seed generator. `ompl.util.RNG.setSeed(s)` re-seeds that generator even after random
numbers were drawn (it then logs an error, "Random number generation already started …", which
we silence), so calling it before building each problem makes every RNG of that problem
identical from run to run, in one process or across processes (tests check both). RRT-Connect
returns its first solution, so the path does not depend on the time limit as long as one is
found in time (or within the collision-check budget `max_checks`, which does not depend on the
machine's load). Not thread-safe: two threads planning at once share the seed generator.

Leak warnings. nanobind reports OMPL objects still alive when the interpreter exits. Every OMPL
object here lives only inside `_rrt_connect` (no module-level state, no reference cycles: the
Python callbacks hold the checker, never the OMPL objects) and is released before it returns.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Collection, Sequence
from dataclasses import dataclass, field

import numpy as np
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

from pregrasp.motion.resolution import DEFAULT_MAX_STEP, ompl_resolution_fraction
from pregrasp.motion.validity import SubspaceChecker
from pregrasp.world.kinematics import SceneQuery

ou.setLogLevel(ou.LogLevel.LOG_WARN)

MAX_SEED = 2**32 - 2  # OMPL seeds are uint32 and must be > 0: we pass seed + 1


@dataclass(frozen=True, eq=False)
class PathResult:
    """Outcome of `plan_path`. Failure is a value: `success` False, no waypoints, a `reason`.

    `waypoints` is (k, n) over `joint_names` from start to goal (k ≥ 2 on success); `method` is
    "straight", "rrtconnect" or "none"; `collision_checks` counts collision queries;
    `invalid_endpoint` is "start" or "goal" when that state itself is invalid (no search ran).
    """

    success: bool
    waypoints: np.ndarray
    reason: str
    planning_time_s: float
    collision_checks: int
    method: str
    joint_names: tuple[str, ...] = field(default=())
    invalid_endpoint: str | None = None

    def __post_init__(self) -> None:
        waypoints = np.array(self.waypoints, dtype=float, copy=True)
        waypoints.setflags(write=False)
        object.__setattr__(self, "waypoints", waypoints)


def plan_path(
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
    planner_range: float | None = None,
    max_checks: int | None = None,
    object_clearance: float = 0.0,
) -> PathResult:
    """A collision-free path of `joint_names` from `start` to `goal`.

    Valid states are inside the joint limits and free of penetrations deeper than `tolerance`
    (m), contacts of `allow_object` geoms with the object excepted, and (with `object_clearance`
    > 0) no other robot geom nearer the object than that (m). `resolution` (m) is the
    largest motion of any robot point between two checks along a segment. RRT-Connect gets
    `time_limit` seconds and, if given, `planner_range` (rad, its extension step; OMPL's
    default is 0.2 × the space's diagonal). `max_checks` also stops RRT-Connect after that
    many collision queries in all: unlike the time limit, a budget gives the same outcome on a
    loaded machine. The query is left as it was.
    """
    t0 = time.perf_counter()
    checker = SubspaceChecker(query, joint_names, allow_object=allow_object, tolerance=tolerance, max_step=resolution,
                              object_clearance=object_clearance)
    names = checker.joint_names
    start = _as_state(start, checker.dimension, "start")
    goal = _as_state(goal, checker.dimension, "goal")
    if not (isinstance(seed, int | np.integer) and 0 <= seed <= MAX_SEED):
        raise ValueError(f"seed: must be an integer in [0, {MAX_SEED}], not {seed!r}")
    if not (np.isfinite(time_limit) and time_limit > 0):
        raise ValueError(f"time_limit: must be a positive number of seconds, not {time_limit}")
    if max_checks is not None and not (isinstance(max_checks, int | np.integer) and max_checks > 0):
        raise ValueError(f"max_checks: must be a positive integer, not {max_checks!r}")

    def result(success: bool, waypoints: np.ndarray, reason: str, method: str, invalid_endpoint: str | None = None) -> PathResult:
        waypoints = waypoints if len(waypoints) else np.empty((0, checker.dimension))
        return PathResult(success, waypoints, reason, time.perf_counter() - t0, checker.checks, method, names, invalid_endpoint)

    try:
        for label, state in (("start", start), ("goal", goal)):
            problem = checker.why_invalid(state)
            if problem is not None:
                return result(False, np.empty((0, checker.dimension)), f"{label} configuration is invalid: {problem}", "none", label)
        if checker.segment_valid(start, goal):
            return result(True, np.stack([start, goal]), "the straight segment is collision-free", "straight")
        deadline = t0 + float(time_limit)
        budget = max_checks if max_checks is not None else np.inf

        def stop() -> bool:
            return checker.checks >= budget or time.perf_counter() >= deadline

        waypoints, status = _rrt_connect(checker, start, goal, int(seed), stop, planner_range)
        if waypoints is None:
            limit = f"{max_checks} collision checks" if checker.checks >= budget else f"{time_limit:g} s"
            return result(False, np.empty((0, checker.dimension)), f"RRT-Connect found no path within {limit} (OMPL status: {status})", "none")
        waypoints[0], waypoints[-1] = start, goal  # exact end points (OMPL copies them anyway)
        return result(True, waypoints, "RRT-Connect path (straight segment collides)", "rrtconnect")
    finally:
        checker.restore()


def _as_state(q: np.ndarray, n: int, name: str) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    if q.shape != (n,):
        raise ValueError(f"{name}: must have one value per joint ({n}), not shape {q.shape}")
    if not np.all(np.isfinite(q)):
        raise ValueError(f"{name}: must be finite")
    return q.copy()


def seed_ompl(seed: int) -> None:
    """Re-seed OMPL's global seed generator (seed + 1: OMPL rejects 0), silencing the error it
    logs when random numbers have been drawn before; the re-seeding happens regardless."""
    level = ou.getLogLevel()
    ou.setLogLevel(ou.LogLevel.LOG_NONE)
    try:
        ou.RNG.setSeed(int(seed) + 1)
    finally:
        ou.setLogLevel(level)


class _SegmentValidator(ob.MotionValidator):
    """OMPL motion validator backed by `SubspaceChecker.segment_valid` (same sampling as ours)."""

    def __init__(self, si: ob.SpaceInformation, checker: SubspaceChecker):
        super().__init__(si)
        self._checker = checker
        self._n = checker.dimension

    def checkMotion(self, s1: ob.State, s2: ob.State) -> bool:  # noqa: N802 (OMPL's name)
        return self._checker.segment_valid(_to_array(s1, self._n), _to_array(s2, self._n))


def _to_array(state: ob.State, n: int) -> np.ndarray:
    return np.array([state[i] for i in range(n)])


def _rrt_connect(
    checker: SubspaceChecker, start: np.ndarray, goal: np.ndarray, seed: int, stop: Callable[[], bool], planner_range: float | None
) -> tuple[np.ndarray | None, str]:
    """Run RRT-Connect until it connects or `stop()`; the waypoints (k, n) of an exact solution
    or None, and OMPL's status."""
    n = checker.dimension
    seed_ompl(seed)  # before any OMPL object that owns an RNG exists
    space = ob.RealVectorStateSpace(n)
    bounds = ob.RealVectorBounds(n)
    for i, (lo, hi) in enumerate(checker.limits):
        bounds.setLow(i, float(lo))
        bounds.setHigh(i, float(hi))
    space.setBounds(bounds)
    setup = og.SimpleSetup(space)
    si = setup.getSpaceInformation()
    setup.setStateValidityChecker(lambda state: checker.is_valid(_to_array(state, n)))
    validator = _SegmentValidator(si, checker)
    si.setMotionValidator(validator)
    si.setStateValidityCheckingResolution(ompl_resolution_fraction(checker.lever, checker.max_step, space.getMaximumExtent()))
    s, g = space.allocState(), space.allocState()
    for i in range(n):  # set values only after the space is complete (copying reals earlier segfaults)
        s[i], g[i] = float(start[i]), float(goal[i])
    setup.setStartAndGoalStates(s, g)
    planner = og.RRTConnect(si)
    if planner_range is not None:
        planner.setRange(float(planner_range))
    setup.setPlanner(planner)
    setup.setup()
    termination = ob.PlannerTerminationCondition(stop)
    status = str(setup.solve(termination))
    waypoints = None
    if setup.haveExactSolutionPath():
        path = setup.getSolutionPath()
        waypoints = np.array([_to_array(path.getState(i), n) for i in range(path.getStateCount())])
        del path
    setup.clear()
    del termination, planner, validator, si, setup, s, g, bounds, space
    return waypoints, status
