"""Shared, cached physics fixtures for the sim tests: real scenes, reference plans, executions.

Each execution takes about a second of computer time, so every one is made once per test
session (`functools.cache`) and shared by the tests that read it.
"""

from __future__ import annotations

import functools

from pregrasp.sim.execute import ExecutionRecord, execute
from pregrasp.sim.reference_plans import ReferencePlan, pad_slide, top_pinch_grasp
from pregrasp.world.objects import load_library_object
from pregrasp.world.scene import Scene, scene_for

AIR_OFFSET = (0.0, 0.0, 0.05)
"""The pinch grasp with the hand 5 cm higher: every finger closes 1.5–2 cm above the stapler."""


@functools.cache
def stapler_scene() -> Scene:
    return scene_for(load_library_object("stapler"))


@functools.cache
def card_scene() -> Scene:
    return scene_for(load_library_object("credit_card"))


@functools.cache
def grasp_plan() -> ReferencePlan:
    return top_pinch_grasp(stapler_scene())


@functools.cache
def grasp_record() -> ExecutionRecord:
    plan = grasp_plan()
    return execute(stapler_scene(), plan.phases, plan.initial_q, plan.object_pose)


@functools.cache
def air_plan() -> ReferencePlan:
    return top_pinch_grasp(stapler_scene(), palm_offset=AIR_OFFSET)


@functools.cache
def air_record() -> ExecutionRecord:
    plan = air_plan()
    return execute(stapler_scene(), plan.phases, plan.initial_q, plan.object_pose)


@functools.cache
def slide_plan() -> ReferencePlan:
    return pad_slide(card_scene())


@functools.cache
def slide_record() -> ExecutionRecord:
    plan = slide_plan()
    return execute(card_scene(), plan.phases, plan.initial_q, plan.object_pose, hold_s=0.5)
