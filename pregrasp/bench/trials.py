"""One trial of the §6.1 protocol: plan one object at one seeded pose with one planner setting,
execute the plan in physics, and return a JSON-able record (one line of the results file).

A `TrialSpec` is plain data (it crosses process and machine boundaries as a dict). A
`TrialContext` lives in a worker and builds each scene, template database and planner once per
(object, variant, budget), reusing them for every trial it runs. `run_trial(spec, context)` is
the default trial function; the runner accepts any other with the same signature (a hook for
tests and experiments), must be importable by module and name, and turns an exception it raises
into that trial's failure record (`error_record`).
"""

from __future__ import annotations

import hashlib
import json
import math
import time
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass
from typing import Any

RECORD_SCHEMA = "pregrasp-bench-trial/1"
TIMING_PHASES = ("pregrasp", "grasp", "trajectory", "total")
STATUSES = ("ok", "error", "timeout", "crash")
# Fields of a record that depend on the machine, its load or the worker that ran the trial: all
# others are the same whichever runner or worker ran it (plans are deterministic given pose+seed).
RUN_DEPENDENT_FIELDS = ("timings_s", "physics_time_s", "replan_time_s", "trial_time_s", "run")


@dataclass(frozen=True)
class TrialSpec:
    """What to run: the key (variant, strategy, object, pose index, seed) plus the pose itself
    and the settings that must match on resume."""

    table: int
    variant: str
    strategy: str
    object: str
    pose_index: int
    pose: tuple[float, float, float]  # x, y, yaw of the object's centre on the table
    seed: int  # the run's seed: poses are sample_poses(scene, N, seed), the first N of one stream
    budget_s: float  # the planner's wall-clock safety net (PlannerConfig.time_budget_s)
    physics: bool = True  # execute found plans in physics (with the 10 x weight disturbance test)
    closed_loop: bool = True  # re-plan after each slide from the object's actual pose (§6.5), else open loop
    kinematic: bool = False  # plan by kinematics alone (`PlannerConfig.physics_check` off), as the paper

    @property
    def plan_seed(self) -> int:
        """The seed of the planner's random choices: one per pose, the same for every planner."""
        return self.seed * 1000 + self.pose_index

    @property
    def key(self) -> tuple[str, str, str, int, int]:
        return trial_key(self.variant, self.strategy, self.object, self.pose_index, self.seed)

    def settings(self) -> dict[str, Any]:
        """Settings a finished trial must share with a resumed run to be reused."""
        settings = {"budget_s": self.budget_s, "physics": self.physics, "closed_loop": self.closed_loop}
        return {**settings, "kinematic": True} if self.kinematic else settings  # files from before the option stay reusable

    def to_dict(self) -> dict[str, Any]:
        data = asdict(self)
        data["pose"] = list(self.pose)
        return data

    @staticmethod
    def from_dict(data: Mapping[str, Any]) -> TrialSpec:
        return TrialSpec(int(data["table"]), str(data["variant"]), str(data["strategy"]), str(data["object"]),
                         int(data["pose_index"]), tuple(float(v) for v in data["pose"]),  # type: ignore[arg-type]
                         int(data["seed"]), float(data["budget_s"]), bool(data["physics"]), bool(data.get("closed_loop", True)),
                         bool(data.get("kinematic", False)))


def trial_key(variant: str, strategy: str, obj: str, pose_index: int, seed: int) -> tuple[str, str, str, int, int]:
    return (variant, strategy, obj, int(pose_index), int(seed))


def record_key(record: Mapping[str, Any]) -> tuple[str, str, str, int, int]:
    return trial_key(record["variant"], record["strategy"], record["object"], record["pose_index"], record["seed"])


def without_run_fields(record: Mapping[str, Any]) -> dict[str, Any]:
    """The record minus what depends on the machine or worker (for comparing runners)."""
    return {k: v for k, v in record.items() if k not in RUN_DEPENDENT_FIELDS}


TrialFunction = Callable[[TrialSpec, "TrialContext"], dict[str, Any]]


class TrialContext:
    """Per-worker cache of scenes, databases and planners (built once, reused by every trial)."""

    def __init__(self) -> None:
        self._planners: dict[tuple[str, str, float, bool], Any] = {}
        self._databases: dict[str, Any] = {}

    def scene(self, name: str):
        from pregrasp.world.objects import load_library_object
        from pregrasp.world.scene import scene_for

        return scene_for(load_library_object(name))  # cached per process

    def database(self, variant: str):
        if variant not in self._databases:
            from pregrasp.knowledge.loader import load_database

            self._databases[variant] = load_database(variant=variant)
        return self._databases[variant]

    def planner(self, name: str, variant: str, budget_s: float, kinematic: bool = False):
        key = (name, variant, float(budget_s), bool(kinematic))
        if key not in self._planners:
            from pregrasp.planner import Planner, PlannerConfig

            config = PlannerConfig(time_budget_s=budget_s, physics_check=not kinematic)
            self._planners[key] = Planner(self.scene(name), self.database(variant), config)
        return self._planners[key]


def _finite(value: Any) -> Any:
    """JSON-safe: non-finite floats become None, numpy scalars plain numbers, recursively."""
    if isinstance(value, Mapping):
        return {str(k): _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    if isinstance(value, bool) or value is None or isinstance(value, (str, int)):
        return value
    try:
        number = float(value)
    except (TypeError, ValueError):
        return str(value)
    return number if math.isfinite(number) else None


def plan_digest(plan_dict: Mapping[str, Any]) -> str:
    """SHA-256 of the plan's JSON without its timings: equal digests are equal plans."""
    stripped = {k: v for k, v in plan_dict.items() if k != "timings_s"}
    text = json.dumps(_finite(stripped), sort_keys=True, allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def base_record(spec: TrialSpec) -> dict[str, Any]:
    """The fields every record has, from its spec."""
    return {
        "schema": RECORD_SCHEMA,
        "table": spec.table,
        "variant": spec.variant,
        "strategy": spec.strategy,
        "object": spec.object,
        "pose_index": spec.pose_index,
        "pose": {"x": spec.pose[0], "y": spec.pose[1], "yaw": spec.pose[2]},
        "seed": spec.seed,
        "plan_seed": spec.plan_seed,
        "settings": spec.settings(),
    }


def error_record(spec: TrialSpec, status: str, reason: str, trial_time_s: float | None = None) -> dict[str, Any]:
    """The record of a trial that raised (`error`), passed its time limit (`timeout`) or whose
    worker died (`crash`): no plan, with the reason as its failure."""
    assert status in STATUSES[1:]
    return {
        **base_record(spec), "status": status, "plan": {"success": False}, "physics": None,
        "failure": reason[:2000], "timings_s": None, "physics_time_s": None, "replan_time_s": None, "trial_time_s": trial_time_s,
    }


def run_trial(spec: TrialSpec, context: TrialContext) -> dict[str, Any]:
    """Plan (and, when `spec.physics`, execute and judge) one trial: §6.1 protocol, §6.3 timings."""
    from pregrasp.world.scene import TablePose

    started = time.perf_counter()
    planner = context.planner(spec.object, spec.variant, spec.budget_s, spec.kinematic)
    plan = planner.plan(TablePose(*spec.pose), spec.strategy, spec.plan_seed)
    plan_dict = plan.to_dict()
    record = {
        **base_record(spec),
        "status": "ok",
        "plan": _finite({
            "success": plan.success, "category": plan.category, "preshape": plan.preshape, "manipulation": plan.manipulation,
            "grasp_type": plan.grasp_type, "slid": plan.slid, "epsilon": plan.epsilon,
            "final_pose": plan_dict.get("final_pose"), "phases": [p.name for p in plan.phases],
            "failure": plan.failure or None, "digest": plan_digest(plan_dict), "stats": dict(plan.stats),
        }),
        "physics": None,
        "failure": plan.failure or None,
        "timings_s": {k: float(plan.timings_s.get(k, 0.0)) for k in TIMING_PHASES},
        "physics_time_s": None,
        "replan_time_s": None,
    }
    if plan.success and spec.physics:
        from pregrasp.sim.closed_loop import execute_closed_loop
        from pregrasp.sim.run_plan import execute_plan

        t0 = time.perf_counter()
        scene = context.scene(spec.object)
        notes: tuple[str, ...] = ()
        replan_s = 0.0
        if spec.closed_loop:
            result = execute_closed_loop(scene, plan, planner, disturbance=True)
            verdict, notes = result.verdict, result.notes
            replan_s = sum(float(p.timings_s.get("total", 0.0)) for p in result.replans)
        else:
            _, verdict = execute_plan(scene, plan, disturbance=True)
        # executing and judging, apart from the closed loop's re-planning (planning time, §6.5)
        record["physics_time_s"] = time.perf_counter() - t0 - replan_s
        record["replan_time_s"] = replan_s
        v = verdict.to_dict()
        record["physics"] = _finite({**{k: v[k] for k in ("success", "slide_ok", "slide_slip_mm", "lifted", "held", "lift_height_m",
                                                          "hold_drop_m", "disturbance_ok", "reasons")},
                                     "closed_loop": spec.closed_loop, "replanning": list(notes)})
        if not verdict.success:
            record["failure"] = "physics: " + ("; ".join(verdict.reasons) or "not lifted and held")
    record["trial_time_s"] = time.perf_counter() - started
    return record
