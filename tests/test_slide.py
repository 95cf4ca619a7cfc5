"""Sliding (phase 3): the tipping test, targets in the region, interpolation, slides aimed past the edge."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pregrasp.adapt.database import category_inputs
from pregrasp.adapt.preshapes import adapt_preshapes
from pregrasp.knowledge.loader import load_database
from pregrasp.knowledge.regions import RegionBounds
from pregrasp.manipulate.slide import SlideConfig, SlidePlanner, interpolate, sample_targets
from pregrasp.planner import Planner, PlannerConfig
from pregrasp.world.kinematics import SceneQuery
from pregrasp.world.objects import load_library_object
from pregrasp.world.scene import TablePose, scene_for


def test_tall_narrow_object_tips_when_pushed_across_but_slides_along():
    # stapler 0.20 x 0.04 x 0.06 m, table friction 0.4, pushed at its top (6 cm):
    # across: 0.4 * 0.06 = 0.024 > 0.8 * 0.02 -> tips; along: 0.024 < 0.8 * 0.10 -> slides
    planner = SlidePlanner(SceneQuery(scene_for(load_library_object("stapler"))))
    start = TablePose(0.7, -0.4, 0.0)
    assert planner.tips_over(start, TablePose(0.7, -0.2, 0.0), push_height=0.06)
    assert not planner.tips_over(start, TablePose(0.5, -0.4, 0.0), push_height=0.06)
    # turned by 90°, its long side lies along y
    turned = TablePose(0.7, -0.4, math.pi / 2)
    assert not planner.tips_over(turned, TablePose(0.7, -0.2, 0.0), push_height=0.06)
    # turned by 15° from pulling straight across: a corner leads, but it pivots about its long
    # edge: 0.4 * 0.06 * cos 15° = 0.0232 > 0.016 -> tips (the farthest corner's 0.045 m would say slides)
    corner = TablePose(0.7, -0.4, math.radians(15))
    assert planner.tips_over(corner, TablePose(0.7, -0.2, math.radians(15)), push_height=0.06)


def test_flat_object_never_tips():
    planner = SlidePlanner(SceneQuery(scene_for(load_library_object("cd"))))
    start = TablePose(0.7, -0.4, 0.3)
    for angle in np.linspace(0, 2 * math.pi, 8, endpoint=False):
        target = TablePose(0.7 + 0.2 * math.cos(angle), -0.4 + 0.2 * math.sin(angle), 0.3)
        assert not planner.tips_over(start, target, push_height=0.0012)


def test_a_bat_dragged_from_above_rolls_across_its_axis_but_slides_along_it():
    """A bat lying at yaw −0.68 (axis (0.78, −0.63)): pads on its top may drag it along its axis
    and up to `roll_across` across it; farther across it rolls under them. A pad on its side
    pushing it that way (its inward normal along the motion) takes it along: not refused; one on
    the other side pulls off it. The test is the contact normal's tilt, whatever the local radius
    (the handle is thinner than the barrel)."""
    planner = SlidePlanner(SceneQuery(scene_for(load_library_object("baseball_bat"))))
    start = TablePose(0.657, -0.595, -0.68)
    axis = np.array([math.cos(start.yaw), math.sin(start.yaw)])
    across = np.array([-axis[1], axis[0]])
    centre = np.array([start.x, start.y, planner.centre_z])

    def moved(d: np.ndarray) -> TablePose:
        return TablePose(start.x + d[0], start.y + d[1], start.yaw)

    handle_top = centre + np.r_[0.3 * axis, 0.0] + [0.0, 0.0, 0.012]  # 1.2 cm radius there
    behind = centre + np.r_[-0.01 * across, 0.0] + [0.0, 0.0, 0.01]  # 45° from the top, on the side the motion leaves
    assert planner.rolls_under(start, moved(0.14 * across - 0.15 * axis), handle_top[None, :])
    assert not planner.rolls_under(start, moved(-0.2 * axis), handle_top[None, :])
    assert not planner.rolls_under(start, moved(-0.2 * axis + 0.015 * across), handle_top[None, :])
    assert not planner.rolls_under(start, moved(0.14 * across), np.array([handle_top, behind + [0.0, 0.0, -0.005]]))
    assert planner.rolls_under(start, moved(-0.14 * across), np.array([handle_top, behind + [0.0, 0.0, -0.005]]))
    assert not planner.rolls_under(start, moved(0.14 * across), np.zeros((0, 3)))  # nothing touches
    # a box is no body of revolution: never refused
    box = SlidePlanner(SceneQuery(scene_for(load_library_object("dictionary"))))
    assert not box.rolls_under(start, moved(0.14 * across), handle_top[None, :])


def test_side_pads_push_only_within_their_friction_cone():
    """A dictionary lying at yaw 0.3: a pad on the middle of its far face has the inward normal
    −x' of its frame; it pulls the box toward the robot and up to atan(0.8 μ_h) = 38.7° off that
    (μ_h = 1), not at 45°, across (90°) or away. A pad on its top (normal straight down) drags it
    any way, and so do pads squeezing two opposite faces."""
    planner = SlidePlanner(SceneQuery(scene_for(load_library_object("dictionary"))))
    start = TablePose(0.6, -0.3, 0.3)
    far = np.array([-math.cos(0.3), -math.sin(0.3), 0.0])
    top = np.array([0.0, 0.0, -1.0])

    def toward(angle: float) -> TablePose:  # 0.3 m from the start, `angle` from the far pad's inward normal
        heading = 0.3 + math.pi + angle
        return TablePose(start.x + 0.3 * math.cos(heading), start.y + 0.3 * math.sin(heading), start.yaw)

    for angle in (0.0, 35.0, -35.0):
        assert planner.drives(start, toward(math.radians(angle)), far[None, :])
    for angle in (45.0, -45.0, 90.0, 180.0):
        assert not planner.drives(start, toward(math.radians(angle)), far[None, :])
    assert planner.drives(start, toward(math.radians(90)), np.array([far, top]))
    assert planner.drives(start, toward(math.radians(90)), np.array([far, -far]))
    tilted = np.array([-0.6, 0.0, -0.8])  # on a rounded top edge, 53° from the horizontal: a top pad
    assert planner.drives(start, toward(math.radians(90)), np.array([far, tilted]))
    assert planner.drives(start, toward(math.radians(90)), np.zeros((0, 3)))  # nothing touches: nothing to judge by


def test_the_contacts_of_an_adapted_drag_on_a_ruler_are_on_its_top():
    """The key two-finger drag adapted to a 2 mm ruler touches its top next to an edge: the
    contact normals point down (the mesh's nearest face to such a point may be its side), so
    every way drives it."""
    scene = scene_for(load_library_object("ruler_15cm"))
    query = SceneQuery(scene)
    pose = TablePose(0.4197, 0.1305, -0.8475)  # Table 2 pose 16
    db = load_database()
    category = db.categories["flat"]
    adapted = [a for a in adapt_preshapes(scene, pose, category_inputs(db, category, scene, pose)).adapted
               if a.name == "key_two_finger_drag"]
    assert adapted
    planner = SlidePlanner(query)
    query.set_configuration(Planner(scene, db).home, pose)
    hand = adapted[0].hands[0]
    query.set_arm(hand.side, np.asarray(hand.arm_q))
    query.set_joints(dict(hand.hand_q))
    normals = planner.contact_normals([hand.side])
    assert len(normals) >= 1 and np.all(normals[:, 2] < -0.9)
    assert planner.drives(pose, TablePose(0.31, -0.28, pose.yaw), normals)


def test_targets_lie_in_the_region_nearest_first():
    region = RegionBounds(0.31, 0.33, -0.55, -0.15)
    start = TablePose(0.75, -0.35, 0.4)
    targets = sample_targets(start, region, SlideConfig(targets=6, margin=0.0), np.random.default_rng(3))
    assert len(targets) == 7
    for t in targets:
        assert region.contains(t.x, t.y) and abs(t.yaw - start.yaw) <= 0.6 + 1e-12
    distances = [math.hypot(t.x - start.x, t.y - start.y) + 0.1 * abs(t.yaw - start.yaw) for t in targets]
    assert distances == sorted(distances)


def test_other_attempts_slide_toward_other_targets():
    """§4.6's "the same manipulation toward another pose in F": the targets of earlier attempts,
    and every target within `distinct` of them (3 cm plus 0.1 m per rad), are not offered again."""
    region = RegionBounds(0.31, 0.33, -0.55, -0.15)
    start = TablePose(0.75, -0.35, 0.4)
    config = SlideConfig(targets=6, margin=0.0)
    first = sample_targets(start, region, config, np.random.default_rng(3))
    again = sample_targets(start, region, config, np.random.default_rng(3), avoid=[first[0]])
    assert first[0] not in again and 0 < len(again) < len(first)
    for t in again:
        assert math.hypot(t.x - first[0].x, t.y - first[0].y) + 0.1 * abs(t.yaw - first[0].yaw) >= config.distinct
    assert [t for t in first if t in again] == again  # the same seeded targets, in the same order, minus the avoided


def test_interpolation_steps():
    poses = interpolate(TablePose(0.0, 0.0, 0.0), TablePose(0.1, 0.0, 0.2), step=0.01, turn_step=0.05)
    assert len(poses) == 11 and poses[0] == TablePose(0.0, 0.0, 0.0) and poses[-1] == TablePose(0.1, 0.0, 0.2)
    steps = [math.hypot(b.x - a.x, b.y - a.y) for a, b in zip(poses, poses[1:])]
    assert max(steps) <= 0.01 + 1e-12


def test_a_slide_aimed_past_the_edge_is_supported_where_the_object_is_expected():
    """A slide aimed past the table edge by a lag that physics predicts: refused while the object
    is assumed to move rigidly with the hand (its centre would leave the table), allowed when
    the object is expected to trail the hand by the lag (it ends 2 cm onto the table)."""
    db = load_database()
    planner = Planner(scene_for(load_library_object("cd")), db, PlannerConfig(physics_check=False))
    start = TablePose(0.45, -0.35, 0.4)
    category = db.category_for("flat")
    adaptation = adapt_preshapes(planner.scene, start, category_inputs(db, category, planner.scene, start), adapter=planner.adapter)
    adapted = adaptation.adapted[0]
    sides = [h.side for h in adapted.hands]
    arm_q = {h.side: np.asarray(h.arm_q) for h in adapted.hands}
    hand_q = {h.side: dict(h.hand_q) for h in adapted.hands}
    past_edge = TablePose(0.29, -0.35, 0.4)  # the near edge is at x = 0.30
    planner.query.set_configuration(planner.home, start)
    rigid = planner.slider.plan_to(sides, arm_q, hand_q, start, past_edge)
    assert not rigid.success and rigid.valid_fraction > 0.8  # it got to the edge
    planner.query.set_configuration(planner.home, start)
    trailing = planner.slider.plan_to(sides, arm_q, hand_q, start, past_edge, lag=(-0.03, 0.0))
    assert trailing.success, trailing.reason
    assert trailing.expected_end.x == pytest.approx(0.32) and trailing.reached == past_edge
