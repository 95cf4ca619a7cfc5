"""Closed-loop execution (§6.5): re-planning after the slide from the object's actual pose."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from pregrasp.grasp.search import GraspSearch
from pregrasp.knowledge.loader import load_database
from pregrasp.planner import Planner
from pregrasp.sim.closed_loop import execute_closed_loop, landed_as_planned, planned_grasp, replanning_start
from pregrasp.sim.execute import tendon_plays
from pregrasp.world.scene import table_pose_of
from pregrasp.sim.run_plan import execute_plan
from pregrasp.world.kinematics import SceneQuery
from pregrasp.world.objects import load_library_object
from pregrasp.world.scene import TablePose, scene_for

TIN_START = TablePose(0.682, -0.676, -2.884)  # a §6.1 pose of the cookie tin: slid toward the body, grasped with two hands
NUDGE_Y = 0.10  # m: after each slide the tin is moved 10 cm to the robot's left, away from where the plan put it
# (the two palms squeeze the tin along y and centre it between them: open loop still lifts it
# nudged by 8 cm, not by 10)


@pytest.fixture(scope="module")
def tin():
    scene = scene_for(load_library_object("cookie_tin"))
    planner = Planner(scene, load_database())
    plan = planner.plan(TIN_START, "pregrasp", seed=0)
    assert plan.success and plan.slid, plan.failure
    return scene, planner, plan


def _nudge(scene):
    def nudge(data: mujoco.MjData) -> None:
        data.qpos[scene.object_qpos.start + 1] += NUDGE_Y
        data.qvel[:] = 0.0
    return nudge


def test_table_pose_of_reads_position_and_yaw_and_refuses_tilted_objects():
    yaw = 0.7
    upright = np.array([0.4, -0.2, 0.75, math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])
    pose = table_pose_of(upright)
    assert (pose.x, pose.y) == (0.4, -0.2) and pose.yaw == pytest.approx(yaw)
    tilt = math.radians(20)
    tilted = np.array([0.4, -0.2, 0.75, math.cos(tilt / 2), math.sin(tilt / 2), 0.0, 0.0])
    assert table_pose_of(tilted) is None


def test_table_pose_of_a_rolled_bat_is_the_heading_of_its_axis():
    yaw, roll = 0.7, 1.1  # a bat lying along x, turned by `yaw` and rolled about its own axis
    q = np.zeros(4)
    mujoco.mju_mulQuat(q, np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]), np.array([math.cos(roll / 2), math.sin(roll / 2), 0.0, 0.0]))
    rolled = np.array([0.4, -0.2, 0.75, *q])
    assert table_pose_of(rolled) is None  # read as an upright object, it is tilted by the roll
    pose = table_pose_of(rolled, roll_axis=0)
    assert (pose.x, pose.y) == (0.4, -0.2) and pose.yaw == pytest.approx(yaw)
    pitch = math.radians(20)  # its axis no longer level: not lying the way the planner assumes
    pitched = np.array([0.4, -0.2, 0.75, math.cos(pitch / 2), 0.0, math.sin(pitch / 2), 0.0])
    assert table_pose_of(pitched, roll_axis=0) is None


def test_the_grasp_is_planned_where_physics_leaves_the_slid_tin(tin):
    """Pulled by its lid, the 0.45 kg tin lags behind the hand (the pads creep under ~14 N of
    drag): the slide aimed where the kinematic model puts it ends ~15 cm short, outside F. The
    planner plays its slides in physics and aims past the goal by the shortfall, so the plan's
    final pose is where execution really leaves the tin, and the plan lifts it open loop. The
    planner's play starts where the free approach ends (the arm at rest there), the execution
    plays that approach from home: they part by millimetres (1.3 mm here)."""
    scene, planner, plan = tin
    assert plan.stats["physics_slides"] >= 2  # the first slide fell short and was aimed further
    record, verdict = execute_plan(scene, plan, disturbance=False)
    landed = table_pose_of([p for p in record.phases if p.kind == "retreat"][-1].object_final)
    assert math.hypot(landed.x - plan.final_pose.x, landed.y - plan.final_pose.y) < 5e-3
    assert verdict.success, verdict.reasons


def test_closed_loop_recovers_when_the_object_is_nudged_after_the_slide(tin):
    scene, planner, plan = tin
    closed = execute_closed_loop(scene, plan, planner, disturbance=False, nudge=_nudge(scene))
    assert closed.replans and all(p.success for p in closed.replans), closed.notes
    assert all(note.startswith("re-planned from") for note in closed.notes)
    assert closed.verdict.success, closed.verdict.reasons

    open_loop = execute_closed_loop(scene, plan, planner, disturbance=False, nudge=_nudge(scene), max_replans=0)
    assert open_loop.replans == ()
    assert not open_loop.verdict.success


def test_a_plan_whose_rest_is_a_grasp_in_place_re_plans_only_that_grasp(tin, monkeypatch):
    """A plan whose slide ends outside every final region and whose rest is a grasp where the
    object lies (a §4.2 partial slide, then the grasp in place; here the tin's plan with its
    region taken away, nudged after the slide): the closed loop asks the planner for that grasp alone
    (`in_place`), not for a new plan that would slide again, and executes it. (Whether it lifts
    the tin is physics' verdict: this two-palm grasp passed the planner's check and rose 7 cm in
    the closed loop, short of the judge's 10.)"""
    from dataclasses import replace

    scene, planner, plan = tin
    grasp_after_slide = replace(plan, final_region=None)
    calls = []
    original = planner.plan

    def recording(pose, *args, **kwargs):
        calls.append(kwargs.get("in_place", False))
        return original(pose, *args, **kwargs)

    monkeypatch.setattr(planner, "plan", recording)
    result = execute_closed_loop(scene, grasp_after_slide, planner, disturbance=False, nudge=_nudge(scene))
    assert calls == [True]
    replanned = result.replans[0]
    assert replanned.success and not replanned.slid and replanned.stats.get("grasped_in_place")
    assert "slide" not in [p.kind for p in replanned.phases]
    executed = [p.name for p in result.record.phases]
    assert executed[-len(replanned.phases):] == [p.name for p in replanned.phases]


def test_an_in_place_plan_grasps_the_object_where_it_lies_without_sliding():
    """`Planner.plan(in_place=True)`: the stapler across the slide toward the right shoulder,
    where the pre-grasp plan slides it, is grasped where it lies."""
    planner = Planner(scene_for(load_library_object("stapler")), load_database())
    pose = TablePose(0.405, 0.036, 0.26)
    plan = planner.plan(pose, "pregrasp", seed=0, in_place=True)
    assert plan.success, plan.failure
    assert not plan.slid and plan.final_pose == pose and plan.final_region is None
    assert plan.stats.get("grasped_in_place") and "slide" not in [p.kind for p in plan.phases]


def test_the_planned_grasp_is_re_planned_first(tin, monkeypatch):
    """`planned_grasp` reads the plan's grasp back: its palms, placed where the grasp was found
    (`Plan.grasp_object_pose`), are where forward kinematics of the plan's grasp phase puts them.
    Re-planned in place where the plan grasps the tin, preferring it, the planner tries it first
    (moved with the tin, then as planned) and finds a grasp of the same type."""
    scene, planner, plan = tin
    prefer = planned_grasp(scene, plan)
    assert prefer is not None and prefer.grasp_type == plan.grasp_type and set(prefer.palms) == set(plan.hands)
    assert plan.grasp_object_pose is not None
    query = SceneQuery(scene)
    q = dict(plan.initial_configuration)
    at_grasp = None
    for phase in plan.phases:
        q.update(zip(phase.trajectory.joint_names, map(float, phase.trajectory.end)))
        if phase.kind == "grasp":
            at_grasp = dict(q)
    query.set_configuration(np.array([at_grasp[n] for n in scene.joint_names]), plan.final_pose)
    for side, palm in prefer.at(plan.grasp_object_pose).items():
        assert palm.pos == pytest.approx(query.palm_pose(side).pos, abs=1e-12)
        assert palm.rot == pytest.approx(query.palm_pose(side).rot, abs=1e-12)
    evaluated = []
    evaluate = GraspSearch._evaluate

    def spy(self, template, palms):
        evaluated.append((template.name, palms))
        return evaluate(self, template, palms)

    monkeypatch.setattr(GraspSearch, "_evaluate", spy)
    again = planner.plan(plan.final_pose, "pregrasp", seed=0, in_place=True, prefer=prefer)
    assert again.success and again.grasp_type == plan.grasp_type, again.failure
    tries = prefer.tries(plan.final_pose)
    assert prefer.planned is not None and len(tries) == 2
    assert len(evaluated) >= min(2, again.stats["grasp_candidates"])
    for (name, palms), expected in zip(evaluated, tries):  # the first evaluations: the preferred grasp's tries, in order
        assert name == plan.grasp_type
        for side, palm in expected.items():
            assert palms[side].pos == pytest.approx(palm.pos, abs=1e-12) and palms[side].rot == pytest.approx(palm.rot, abs=1e-12)
    # the slide turned the tin (16-17 deg): the palms moved with it, or left as planned, may
    # not close to a stable grasp there; a few candidates of the same type at most then
    assert again.stats["grasp_candidates"] <= 4


def test_a_re_plan_starts_the_fingers_coupled_joints_where_they_hang():
    """`replanning_start`: every servo at its command, each tendon-coupled J0 (no servo) where
    the simulation has it, not at the value its command row happens to carry."""
    scene = scene_for(load_library_object("stapler"))
    command = scene.home_configuration()
    data = mujoco.MjData(scene.model)
    data.qpos[scene.qpos_index] = command
    plays = tendon_plays(scene)
    hanging = {p.follower: 0.05 * (k + 1) for k, p in enumerate(plays)}
    for follower, value in hanging.items():
        data.qpos[scene.qpos_index[follower]] = value
    arm = scene.joint_names.index(scene.robot.arm_joints("right")[0])
    data.qpos[scene.qpos_index[arm]] += 0.3  # a servo still on its way: the re-plan starts at its command
    start = replanning_start(scene, command, data)
    assert start[list(hanging)] == pytest.approx(list(hanging.values()))
    others = [k for k in range(len(command)) if k not in hanging]
    assert np.array_equal(start[others], command[others])


def test_an_object_lying_where_the_plan_put_it_is_not_re_planned(tin, monkeypatch):
    """After the last slide, an object within 2 mm and 2° of where the planner's physics left it
    (here: put back exactly there) is not re-planned: the plan's own grasp, checked in physics
    there, goes on (the tin as execution leaves it lies about 2 mm off and is re-planned)."""
    scene, planner, plan = tin
    calls = []
    original = planner.plan
    monkeypatch.setattr(planner, "plan", lambda *a, **k: calls.append(1) or original(*a, **k))
    landed = scene.object_pose_qpos(plan.final_pose)

    def put_back(data: mujoco.MjData) -> None:
        data.qpos[scene.object_qpos] = landed
        data.qvel[:] = 0.0

    result = execute_closed_loop(scene, plan, planner, disturbance=False, nudge=put_back)
    assert calls == [] and result.replans == ()
    assert len(result.notes) == 1 and "lies where the plan put it" in result.notes[0]
    executed = [p.name for p in result.record.phases if p.kind != "rest"]
    assert executed == [p.name for p in plan.phases]
    assert result.verdict.success, result.verdict.reasons
    assert landed_as_planned(TablePose(0.5, 0.0, math.pi - 0.01), TablePose(0.5015, 0.001, -math.pi + 0.02))
    assert not landed_as_planned(TablePose(0.5, 0.0, 0.0), TablePose(0.5025, 0.0, 0.0))
    assert not landed_as_planned(TablePose(0.5, 0.0, 0.0), TablePose(0.5, 0.0, math.radians(2.5)))


def test_a_slide_judged_outside_its_region_is_followed_by_another_though_the_object_rests_inside(tin, monkeypatch):
    """The tin's plan with its final region moved so that the slide's end (the judge's reading)
    lies outside it, and the tin put back where the plan put it (without the region's move it
    would not be re-planned, previous test): the closed loop re-plans with `must_slide`, the
    re-plan slides again (the tin rests in the body-centre region, where a plain re-plan would
    grasp it in place), and the judge reads that new slide against its own region."""
    from dataclasses import replace

    scene, planner, plan = tin
    landed = scene.object_pose_qpos(plan.final_pose)
    region = plan.final_region
    moved = {**region, "y_min": plan.final_pose.y + 0.05, "y_max": plan.final_pose.y + 0.30}  # the tin's centre lies 5 cm off it
    calls = []
    original = planner.plan

    def recording(pose, *args, **kwargs):
        calls.append(kwargs.get("must_slide", False))
        return original(pose, *args, **kwargs)

    def put_back(data: mujoco.MjData) -> None:
        data.qpos[scene.object_qpos] = landed
        data.qvel[:] = 0.0

    monkeypatch.setattr(planner, "plan", recording)
    result = execute_closed_loop(scene, replace(plan, final_region=moved), planner, disturbance=False, nudge=put_back)
    assert calls[0] is True
    replanned = result.replans[0]
    assert replanned.success and replanned.slid, replanned.failure
    assert "slide" in [p.kind for p in result.record.phases[len(plan.phases):]]


def test_a_tin_in_its_region_that_must_slide_is_slid():
    """`Planner.plan(must_slide=True)` skips Fig. 7b's grasp in place for a cookie tin lying in a
    final region (in front of the body centre), and slides it."""
    scene = scene_for(load_library_object("cookie_tin"))
    planner = Planner(scene, load_database())
    pose = TablePose(0.55, -0.02, 0.0)  # in front of the body centre
    category = planner._category()
    assert any(b.contains(pose.x, pose.y) for b in planner._regions(category, pose).values())
    plan = planner.plan(pose, "pregrasp", seed=0, must_slide=True)
    assert plan.success and plan.slid, plan.failure
