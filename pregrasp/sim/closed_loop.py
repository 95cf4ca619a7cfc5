"""Closed-loop execution (§6.5, as on the paper's humanoid): after each slide, read where the
object really is and re-plan the rest of the acquisition from there.

Open loop, a slide that leaves the object a centimetre from where the plan put it spoils the
grasp planned for that spot. Closed loop, execution stops after the hand has retreated from
each slide (a phase of kind "retreat"), waits with the arm still until the object is at rest
(a "rest" phase, at most the planner's `slide_rest_s`: re-planned right after the retreat, a
bat released from its drag was still rolling and the grasp closed 1.5 cm from where it
stopped), takes the object's actual pose from the simulation (as the paper's robot took it
from its vision system) and asks the planner for a new plan from that pose and the robot's
current configuration: another slide if the object is not in a final region, else the final
grasp (Fig. 7b) — unless the slide just made ended outside its final region as the judge reads
it (the object's centre at the end of the slide phases, still held), though the object then came
to rest inside one: the re-plan must slide it again (`Planner.plan(must_slide=True)`), since a
grasp without a new slide leaves that slide judged outside (a CD at Table 2 pose 5 ended its slide
at x 0.33327 m, 0.27 mm beyond the edge band's 0.33300, came to rest just inside, was grasped
there, lifted and held, and failed the judge; re-planned with a slide first, it was slid 2.2 cm
deeper into the band, grasped and confirmed). After the plan's last slide, an object lying where the plan put it (within
`LANDED_AS_PLANNED_M` and `LANDED_AS_PLANNED_RAD`: where the planner's physics left it and
checked the plan's grasp) is not re-planned: the plan goes on. Each re-plan tries the grasp of the plan being executed first
(`planned_grasp`, `Planner.plan(prefer=...)`): the object lies within a few mm of where that
plan put it (Table 2, 18 poses: median 1 mm, 90th percentile 4.6 mm). When the rest of the
plan is a grasp where the object lies outside any final region (after a §4.2 partial slide, the planner found no slide into F
and grasped in place), only that grasp is re-planned (`Planner.plan(in_place=True)`), and the
whole plan only if no grasp is found there: re-planned from scratch, such a plan tried new
slides, which fell short like the ones before (a bat at Table 2 poses 15 and 16, slid three
times and then grasped where it no longer was). The new plan's phases replace the rest of the old one.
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
from pregrasp.grasp.search import PreferredGrasp
from pregrasp.motion.trajectory import JointTrajectory
from pregrasp.sim.execute import REST_KIND, Disturbance, ExecutionRecord, Observer, Phase, PhaseRecord, execute, tendon_plays
from pregrasp.sim.judge import Rectangle, Verdict, judge
from pregrasp.sim.run_plan import sim_phases
from pregrasp.world.kinematics import SceneQuery
from pregrasp.world.scene import Scene, TablePose, table_pose_of

LANDED_AS_PLANNED_M = 0.002
LANDED_AS_PLANNED_RAD = math.radians(2.0)
"""After its last slide, an object this near the plan's final pose (position and yaw) lies where
the planner's physics put it, and where the plan's grasp was closed and lifted in physics: the
plan goes on without re-planning. (The planner's physics of a slide and execution's agree to
0.0–0.8 mm and 0.0–1.4° since the tendon-coupled finger joints start where execution leaves them,
docs/physics.md; re-planned there, the planner did not always find the plan's own grasp again and
slid the object once more.)"""

Nudge = Callable[[mujoco.MjData], None]
"""Changes the simulation state after each slide, before re-planning (tests: move the object)."""


def planned_grasp(scene: Scene, plan: Plan, query: SceneQuery | None = None) -> PreferredGrasp | None:
    """The grasp a plan makes, as a `PreferredGrasp`: the palms where its last phase of kind
    "grasp" leaves them (forward kinematics of the plan's joint values there), in the frame of
    the object where that grasp was found (`Plan.grasp_object_pose`: a slide's goal, when the
    grasp was then checked in physics where the slide leaves the object; else the final pose),
    and then, in that case, the palms as planned; None for a failed plan or one without a grasp phase."""
    if not plan.success or plan.final_pose is None or not plan.grasp_type:
        return None
    names = {n: i for i, n in enumerate(scene.joint_names)}
    q = np.array([plan.initial_configuration[n] for n in scene.joint_names])
    at_grasp = None
    for phase in plan.phases:
        q[[names[n] for n in phase.trajectory.joint_names]] = phase.trajectory.end
        if phase.kind == "grasp":
            at_grasp = q.copy()
    if at_grasp is None:
        return None
    query = query if query is not None else SceneQuery(scene)
    query.set_configuration(at_grasp, plan.final_pose)
    found_at = plan.grasp_object_pose or plan.final_pose
    return PreferredGrasp.from_world(plan.grasp_type, {s: query.palm_pose(s) for s in plan.hands}, found_at,
                                     keep_planned=found_at != plan.final_pose)


def replanning_start(scene: Scene, command: np.ndarray, data: mujoco.MjData) -> np.ndarray:
    """Where a re-plan starts the robot (`scene.joint_names` order): each servo at its command
    (the arm at rest after the slide's retreat), each tendon-coupled finger joint where it hangs
    in `data` (execution never commands those; the planner's physics starts from them)."""
    start = np.array(command, dtype=float, copy=True)
    for play in tendon_plays(scene):
        start[play.follower] = data.qpos[scene.qpos_index[play.follower]]
    return start


def landed_as_planned(pose: TablePose, planned: TablePose) -> bool:
    """Whether `pose` lies within `LANDED_AS_PLANNED_M` and `LANDED_AS_PLANNED_RAD` of `planned`."""
    turn = abs(math.remainder(pose.yaw - planned.yaw, 2.0 * math.pi))
    return math.hypot(pose.x - planned.x, pose.y - planned.y) <= LANDED_AS_PLANNED_M and turn <= LANDED_AS_PLANNED_RAD


@dataclass(frozen=True, eq=False)
class ClosedLoopResult:
    record: ExecutionRecord
    verdict: Verdict
    replans: tuple[Plan, ...]  # the plans made during execution, in order
    notes: tuple[str, ...]  # what happened at each re-planning point


def execute_closed_loop(scene: Scene, plan: Plan, planner: Planner, disturbance: bool = True,
                        observer: Observer | None = None, nudge: Nudge | None = None, max_replans: int = 3) -> ClosedLoopResult:
    """Execute `plan`, re-planning with `planner` after each slide (module docstring)."""
    if planner.scene is not scene:
        raise ValueError("the planner must plan on the scene being executed")
    replans: list[Plan] = []
    notes: list[str] = []
    region = plan.final_region if plan.slid else None
    query = SceneQuery(scene)  # for `planned_grasp`
    current = plan  # the plan being executed
    retreats = 0  # its retreats done
    slide_end: np.ndarray | None = None  # the object's centre at the end of the last slide phase (the judge's reading)

    def rest_then_rest_of(plan_now: Plan, command: np.ndarray) -> list[Phase]:
        """A rest with every joint held at its command, then `plan_now`'s phases after its
        `retreats`-th retreat."""
        phases = sim_phases(plan_now)
        at = [k for k, p in enumerate(phases) if p.kind == "retreat"][retreats - 1]
        held = np.repeat(command[None, :], 2, axis=0)
        rest = JointTrajectory.from_samples(scene.joint_names, held, planner.config.slide_rest_s)
        return [Phase("rest after slide", REST_KIND, rest, phases[at].side), *phases[at + 1:]]

    def after_phase(record: PhaseRecord, data: mujoco.MjData, command: np.ndarray):
        nonlocal region, current, retreats, slide_end
        if record.kind == "slide":
            slide_end = record.object_final[:2]
        if record.kind == "retreat":
            retreats += 1
            if nudge is not None:
                nudge(data)
            return rest_then_rest_of(current, command) if len(replans) < max_replans else None
        if record.kind != REST_KIND:
            return None
        pose = table_pose_of(data.qpos[scene.object_qpos], scene.object.roll_axis)
        if pose is None:
            notes.append("after a slide the object is tilted: the rest of the plan goes on unchanged")
            return None
        slides_left = sum(p.kind == "retreat" for p in current.phases) - retreats  # each slide ends in a retreat
        ended_outside = region is not None and slide_end is not None and not Rectangle(**region)(slide_end)
        if (slides_left <= 0 and not ended_outside and current.final_pose is not None
                and landed_as_planned(pose, current.final_pose)):
            notes.append(f"after the slide the object lies where the plan put it ({pose.x:.3f}, {pose.y:.3f}, {pose.yaw:.2f}): "
                         "the plan goes on")
            return None
        new = None
        start = replanning_start(scene, command, data)
        prefer = planned_grasp(scene, current, query)  # checked first: the object lies within mm of where it was planned
        if current.final_region is None and slides_left <= 0:  # the rest: a grasp in place
            new = planner.plan(pose, plan.strategy, plan.seed, start=start, in_place=True, prefer=prefer)
            if not new.success:
                replans.append(new)
                notes.append(f"re-planned the grasp in place at ({pose.x:.3f}, {pose.y:.3f}, {pose.yaw:.2f}): failed; "
                             "the whole plan is re-planned")
                new = None
        if new is None:
            new = planner.plan(pose, plan.strategy, plan.seed, start=start, prefer=prefer, must_slide=ended_outside)
        replans.append(new)
        if not new.success:
            notes.append(f"re-planned from ({pose.x:.3f}, {pose.y:.3f}, {pose.yaw:.2f}): failed ({new.failure[:200]}); "
                         "the rest of the plan goes on unchanged")
            return None
        notes.append(f"re-planned from ({pose.x:.3f}, {pose.y:.3f}, {pose.yaw:.2f}): "
                     f"{'another slide, then ' if new.slid else ''}{new.grasp_type}")
        if new.slid:
            region = new.final_region
        current, retreats = new, 0
        return sim_phases(new)

    initial = np.array([plan.initial_configuration[n] for n in scene.joint_names])
    record = execute(scene, sim_phases(plan), initial, plan.start_pose, disturbance=Disturbance() if disturbance else None,
                     observer=observer, replan=after_phase)
    verdict = judge(record, Rectangle(**region) if region else None)
    return ClosedLoopResult(record, verdict, tuple(replans), tuple(notes))
