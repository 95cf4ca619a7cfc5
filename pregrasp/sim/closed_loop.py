"""Closed-loop execution (§6.5, as on the paper's humanoid): after each slide, read where the
object really is and re-plan the rest of the acquisition from there.

Open loop, a slide that leaves the object a centimetre from where the plan put it spoils the
grasp planned for that spot. Closed loop, execution stops after the hand has retreated from
each slide (a phase of kind "retreat"), takes the object's actual pose from the simulation (as
the paper's robot took it from its vision system) and asks the planner for a new plan from
that pose and the robot's current configuration: another slide if the object is not in a final
region, else the final grasp (Fig. 7b). The new plan's phases replace the rest of the old one.
If the object is no longer flat on the table, or the new plan fails, execution goes on with
the old plan (and the record says so).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np

from pregrasp.plan import Plan
from pregrasp.planner import Planner
from pregrasp.sim.execute import Disturbance, ExecutionRecord, Observer, PhaseRecord, execute
from pregrasp.sim.judge import Rectangle, Verdict, judge
from pregrasp.sim.run_plan import sim_phases
from pregrasp.world.scene import Scene, TablePose

MAX_TILT_RAD = math.radians(10.0)
"""An object tilted more than this is not lying on the table the way the planner assumes."""

Nudge = Callable[[mujoco.MjData], None]
"""Changes the simulation state after each slide, before re-planning (tests: move the object)."""


@dataclass(frozen=True, eq=False)
class ClosedLoopResult:
    record: ExecutionRecord
    verdict: Verdict
    replans: tuple[Plan, ...]  # the plans made during execution, in order
    notes: tuple[str, ...]  # what happened at each re-planning point


def table_pose_of(object_qpos: np.ndarray, roll_axis: int | None = None) -> TablePose | None:
    """The table pose (x, y, yaw) of an object lying upright; None when it is tilted more than
    `MAX_TILT_RAD` (yaw of the rotation q = (w, x, y, z): atan2(2(wz + xy), 1 − 2(y² + z²))).

    An object that is a body of revolution about its horizontal `roll_axis` (0: x, 1: y;
    `ObjectModel.roll_axis`) may have rolled about it: it lies the way the planner assumes when
    that axis is level, and its yaw is the axis' heading (minus the axis' own, 90° for y)."""
    w, x, y, z = (float(v) for v in object_qpos[3:7] / np.linalg.norm(object_qpos[3:7]))
    if roll_axis is not None:
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, np.array([w, x, y, z]))
        axis = rot.reshape(3, 3)[:, roll_axis]
        if abs(math.asin(max(-1.0, min(1.0, float(axis[2]))))) > MAX_TILT_RAD:
            return None
        return TablePose(float(object_qpos[0]), float(object_qpos[1]), math.atan2(axis[1], axis[0]) - roll_axis * math.pi / 2)
    up_z = 1.0 - 2.0 * (x * x + y * y)  # world z of the body's z axis
    if math.acos(max(-1.0, min(1.0, up_z))) > MAX_TILT_RAD:
        return None
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return TablePose(float(object_qpos[0]), float(object_qpos[1]), yaw)


def execute_closed_loop(scene: Scene, plan: Plan, planner: Planner, disturbance: bool = True,
                        observer: Observer | None = None, nudge: Nudge | None = None, max_replans: int = 3) -> ClosedLoopResult:
    """Execute `plan`, re-planning with `planner` after each slide (module docstring)."""
    if planner.scene is not scene:
        raise ValueError("the planner must plan on the scene being executed")
    replans: list[Plan] = []
    notes: list[str] = []
    region = plan.final_region if plan.slid else None

    def after_phase(record: PhaseRecord, data: mujoco.MjData, command: np.ndarray):
        nonlocal region
        if record.kind != "retreat":
            return None
        if nudge is not None:
            nudge(data)
        if len(replans) >= max_replans:
            return None
        pose = table_pose_of(data.qpos[scene.object_qpos], scene.object.roll_axis)
        if pose is None:
            notes.append("after a slide the object is tilted: the rest of the plan goes on unchanged")
            return None
        new = planner.plan(pose, plan.strategy, plan.seed, start=command)
        replans.append(new)
        if not new.success:
            notes.append(f"re-planned from ({pose.x:.3f}, {pose.y:.3f}, {pose.yaw:.2f}): failed ({new.failure[:200]}); "
                         "the rest of the plan goes on unchanged")
            return None
        notes.append(f"re-planned from ({pose.x:.3f}, {pose.y:.3f}, {pose.yaw:.2f}): "
                     f"{'another slide, then ' if new.slid else ''}{new.grasp_type}")
        if new.slid:
            region = new.final_region
        return sim_phases(new)

    initial = np.array([plan.initial_configuration[n] for n in scene.joint_names])
    record = execute(scene, sim_phases(plan), initial, plan.start_pose, disturbance=Disturbance() if disturbance else None,
                     observer=observer, replan=after_phase)
    verdict = judge(record, Rectangle(**region) if region else None)
    return ClosedLoopResult(record, verdict, tuple(replans), tuple(notes))
