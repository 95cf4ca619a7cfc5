"""Closed-loop execution (§6.5): re-planning after the slide from the object's actual pose."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from pregrasp.knowledge.loader import load_database
from pregrasp.planner import Planner
from pregrasp.sim.closed_loop import execute_closed_loop, table_pose_of
from pregrasp.world.objects import load_library_object
from pregrasp.world.scene import TablePose, scene_for

BOX_START = TablePose(0.405, 0.036, 0.26)  # a §6.1 pose of the food container: slid to the box edge, then grasped
NUDGE_Y = -0.04  # m, along the edge band: the object stays in F but not where the grasp was planned


@pytest.fixture(scope="module")
def box():
    scene = scene_for(load_library_object("food_container"))
    planner = Planner(scene, load_database())
    plan = planner.plan(BOX_START, "pregrasp", seed=0)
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


def test_closed_loop_recovers_when_the_object_is_nudged_after_the_slide(box):
    scene, planner, plan = box
    # open loop with a do-nothing re-planner that only nudges: the grasp closes where the object was
    from pregrasp.sim.closed_loop import execute_closed_loop as run

    closed = run(scene, plan, planner, disturbance=False, nudge=_nudge(scene))
    assert len(closed.replans) >= 1 and closed.replans[0].success, closed.notes
    assert closed.replans[0].start_pose.y == pytest.approx(plan.final_pose.y + NUDGE_Y, abs=0.02)
    assert closed.verdict.lifted and closed.verdict.held, closed.verdict.reasons

    open_loop = run(scene, plan, planner, disturbance=False, nudge=_nudge(scene), max_replans=0)
    assert open_loop.replans == ()
    assert not open_loop.verdict.success
