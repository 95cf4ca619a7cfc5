"""Executing a `Plan` in physics and judging it: the bridge from the planner's plan to
`pregrasp.sim.execute` and `pregrasp.sim.judge`."""

from __future__ import annotations

import numpy as np

from pregrasp.plan import Plan
from pregrasp.sim.execute import Disturbance, ExecutionRecord, Observer, Phase, execute
from pregrasp.sim.judge import Rectangle, Verdict, judge
from pregrasp.world.scene import Scene


def sim_phases(plan: Plan) -> list[Phase]:
    side = plan.hands[0] if plan.hands else None
    return [Phase(name=p.name, kind=p.kind, trajectory=p.trajectory, side=side) for p in plan.phases]


def execute_plan(scene: Scene, plan: Plan, disturbance: bool = True, observer: Observer | None = None) -> tuple[ExecutionRecord, Verdict]:
    """Run `plan` open-loop in `scene` (its robot and object) and judge what happened;
    `observer(phase, data)` sees every recorded sample (e.g. to film it)."""
    initial = np.array([plan.initial_configuration[n] for n in scene.joint_names])
    record = execute(scene, sim_phases(plan), initial, plan.start_pose, disturbance=Disturbance() if disturbance else None,
                     observer=observer)
    region = Rectangle(**plan.final_region) if plan.final_region and plan.slid else None
    return record, judge(record, region)
