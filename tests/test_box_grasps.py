"""Grasps of heavy boxes: two palms squeezing a low box, open digits that must pass around an
object, the palms' press through the arms' servos, and the pads' press of a drag by friction."""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh

from pregrasp.grasp.contacts import GRAVITY, GraspContact, carries_weight
from pregrasp.grasp.search import GraspSearch, _exit_shifts, _part_planes, template_from_grasp_type
from pregrasp.knowledge.loader import load_database
from pregrasp.planner import Planner, PlannerConfig, _TrajectoryBuilder
from pregrasp.world.kinematics import SceneQuery
from pregrasp.world.objects import load_library_object, load_mesh_object
from pregrasp.world.scene import TablePose, scene_for, yaw_rotation

# a 24 x 17.5 x 6 cm, 1.5 kg book in front of the body, turned by 0.27 rad, and straight
BOOK_TURNED = TablePose(0.60, -0.05, 0.27)
BOOK_STRAIGHT = TablePose(0.60, 0.0, 0.0)


@pytest.fixture(scope="module")
def db():
    return load_database()


@pytest.fixture(scope="module")
def book():
    scene = scene_for(load_library_object("dictionary"))
    return scene, GraspSearch(SceneQuery(scene))


def test_squeezing_palms_lie_flat_on_the_faces_of_a_turned_low_box_clear_of_the_table(book, db):
    scene, search = book
    template = template_from_grasp_type(db.grasp_types["two_handed_side_grasp"])
    search.query.set_configuration(scene.home_configuration(), BOOK_TURNED)
    palms = search.candidates("right", template, BOOK_TURNED, 1)
    assert palms
    rot = yaw_rotation(BOOK_TURNED.yaw)
    face = rot @ np.array([0.0, -1.0, 0.0])  # the book's own right face
    centre = np.array([BOOK_TURNED.x, BOOK_TURNED.y, scene.table.top_z + 0.03])
    parts = _part_planes(scene.object.convex_parts, rot, centre)
    opened, closed = search._open_hand("right", template)
    shells = [search._hand_shell("right", opened), search._hand_shell("right", closed)]
    palm_first = []
    for palm in palms:
        assert np.allclose(-palm.rot[:, 1], -face, atol=1e-9)  # the palm faces the face, untilted
        lowest = min(float(np.min(s.world_points(palm)[:, 2] - s.radii)) for s in shells)
        assert lowest == pytest.approx(scene.table.top_z + search.config.table_clearance, abs=1e-6)  # 6 cm: raised to clear the table
        # the open hand is `palm_gap` from the book
        shift = _exit_shifts(parts, shells[0].world_points(palm)[None], shells[0].radii, -face)[0]
        assert shift == pytest.approx(-search.config.palm_gap, abs=1e-9)
        face_points = search.palm_face("right") @ palm.rot.T + palm.pos
        assert face_points[:, 2].min() <= scene.table.top_z + 0.03  # the palm covers the lower half of the side
        # the palm's contact face on the book's side, or (the wrist or thenar touching first) behind it
        contact = float(np.dot(palm.pos + palm.rot @ search.palm_contact("right") - centre, face))
        assert contact >= 0.0875 + search.config.palm_gap - 1e-6
        palm_first.append(contact == pytest.approx(0.0875 + search.config.palm_gap, abs=1e-6))
    # the palm-first placements first, then the others
    assert palm_first[0] and palm_first == sorted(palm_first, reverse=True)
    # the left palm mirrors the right one through the book's own mid-plane: on its left face
    left = search._mirror_palm(palms[0], BOOK_TURNED, face)
    contact = left.pos + left.rot @ search.palm_contact("left")
    assert float(np.dot(contact - centre, face)) == pytest.approx(-(0.0875 + search.config.palm_gap), abs=1e-6)


def test_open_digits_that_cannot_pass_around_the_box_give_no_candidates(book, db):
    scene, search = book
    # the wide top grasp opens ~11 cm: it cannot span the book's 17.5 cm from above
    template = template_from_grasp_type(db.grasp_types["top_span_grasp"])
    search.query.set_configuration(scene.home_configuration(), BOOK_STRAIGHT)
    assert search.candidates("right", template, BOOK_STRAIGHT, 2) == []
    # a 6 cm wide stapler passes between the open thumb and fingertips of the top grasp
    stapler = scene_for(load_library_object("stapler"))
    other = GraspSearch(SceneQuery(stapler))
    pose = TablePose(0.55, -0.35, 0.0)
    other.query.set_configuration(stapler.home_configuration(), pose)
    assert other.candidates("right", template_from_grasp_type(db.grasp_types["top_grasp"]), pose, 1)


def test_palms_press_with_the_force_that_carries_the_weight(db):
    template = template_from_grasp_type(db.grasp_types["two_handed_side_grasp"])
    depths = {}
    for name in ("dictionary", "food_container"):
        planner = Planner(scene_for(load_library_object(name)), db, PlannerConfig(physics_check=False))
        planner.query.set_configuration(planner.home, BOOK_STRAIGHT)
        grasp = planner.grasps.search(template, BOOK_STRAIGHT)
        assert grasp.success, grasp.reason
        assert {c.part for c in grasp.contacts} >= {"palm"}
        builder = _TrajectoryBuilder(planner, 0)
        for h in grasp.hands:
            builder.state.update(builder._ik_joint_values(h.side, h.arm_q))
        builder._sync_query(BOOK_STRAIGHT)
        palm = planner.query.palm_pose("right")
        depths[name] = builder.palm_depth("right", palm.pos + palm.rot @ planner.grasps.palm_contact("right"), -palm.rot[:, 1], 2)
    # a light box needs less than the 1 cm minimum; 1.5 kg: 3 x 7.4 N per palm (`palm_force_safety`) through ~0.5-1 mm/N of servos
    assert depths["food_container"] == pytest.approx(PlannerConfig().palm_press)
    assert 0.011 < depths["dictionary"] < 0.03


def test_palms_that_cannot_reach_the_asked_depth_press_with_fewer_multiples(db):
    """Asked to squeeze a 1.5 kg book with 150 times its carrying force (~1 m deep through the
    servos' compliance: out of the arms' reach), both palms press with the largest multiple they
    both reach: each palm is commanded that multiple's `palm_depth` into the book, the same
    multiple for both, fewer than 150."""
    scene = scene_for(load_library_object("dictionary"))
    planner = Planner(scene, db, PlannerConfig(physics_check=False, palm_force_safety=150.0))
    planner.query.set_configuration(planner.home, BOOK_STRAIGHT)
    grasp = planner.grasps.search(template_from_grasp_type(db.grasp_types["two_handed_side_grasp"]), BOOK_STRAIGHT)
    assert grasp.success, grasp.reason
    builder = _TrajectoryBuilder(planner, 0)
    for h in grasp.hands:
        builder.state.update(builder._ik_joint_values(h.side, h.arm_q))
    builder._sync_query(BOOK_STRAIGHT)
    palms = {h.side: planner.query.palm_pose(h.side) for h in grasp.hands}
    depths = {s: {m: builder.palm_depth(s, p.pos + p.rot @ planner.grasps.palm_contact(s), -p.rot[:, 1], 2, m)
                  for m in range(1, 151)} for s, p in palms.items()}
    builder._press_palms(grasp.hands, builder._joints(list(palms)), BOOK_STRAIGHT)
    press = builder.phases[-1]
    assert press.name == "press palms"
    builder.state.update(zip(press.trajectory.joint_names, press.trajectory.end))
    builder._sync_query(BOOK_STRAIGHT)
    multiples = []
    for s, p in palms.items():
        moved = float((planner.query.palm_pose(s).pos - p.pos) @ -p.rot[:, 1])
        multiple = min(depths[s], key=lambda m: abs(depths[s][m] - moved))
        assert moved == pytest.approx(depths[s][multiple], abs=2e-3)  # IK to 1 mm-ish
        multiples.append(multiple)
    assert 1 < multiples[0] == multiples[1] < 150  # 70 on this arm


def test_an_unbounded_push_does_not_break_the_weight_check():
    scene = scene_for(load_library_object("food_container"))
    query = SceneQuery(scene)
    query.set_configuration(scene.home_configuration(), BOOK_STRAIGHT)
    z = scene.table.top_z + 0.035
    # two palms squeezing the box's side faces, one of them pushing along a finger (no joint loaded)
    contacts = [GraspContact("right", "palm", (0.6, -0.06, z), (0.0, 1.0, 0.0), 0.0, math.inf),
                GraspContact("left", "palm", (0.6, 0.06, z), (0.0, -1.0, 0.0), 0.0, 40.0)]
    assert carries_weight(query, contacts, 1.0)


def test_pads_dragging_a_heavy_book_press_with_the_force_whose_friction_beats_the_table(db):
    """Four pads on the book's top: together 2 μ_t m g / (μ_h − μ_t) (19.6 N for 1.5 kg, μ_t 0.4,
    μ_h 1), straight down; the arm's and fingers' servos commanded past contact by K⁻¹ Jᵀ f push
    the pads with just that force (the arm's offset, back through its Jacobian and gains)."""
    from types import SimpleNamespace

    from pregrasp.adapt.fingers import FingerContact

    scene = scene_for(load_library_object("dictionary"))
    planner = Planner(scene, db, PlannerConfig(physics_check=False))
    builder = _TrajectoryBuilder(planner, 0)
    builder._sync_query(BOOK_STRAIGHT)
    top = scene.table.top_z + 0.06
    contacts = tuple(FingerContact(f, 0.0, (0.6 + 0.01 * k, -0.05, top), (0.6 + 0.01 * k, -0.05, top), True)
                     for k, f in enumerate(("ff", "mf", "rf", "lf")))
    adapted = SimpleNamespace(hands=(SimpleNamespace(side="right", contacts=contacts),))
    pads = builder.drag_pads(adapted, BOOK_STRAIGHT)
    total = sum(f for _, _, f in pads)
    expected = 2.0 * 0.4 * 1.5 * GRAVITY / (1.0 - 0.4)
    assert len(pads) == 4
    assert total == pytest.approx([0.0, 0.0, -expected], abs=1e-9)
    fingers = builder._finger_push(pads)
    assert any(abs(v) > 1e-3 for v in fingers.values())
    arm = builder.robot.ik_joints("right")
    start = np.array([builder.state[j] for j in arm])
    pushed = builder._arm_push(adapted, pads, {"right": start[None]}, BOOK_STRAIGHT, {})
    m = scene.model
    dofs = np.array([m.jnt_dofadr[m.joint(j).id] for j in arm])
    torque = sum(planner.query.point_jacobian(c.distal_body, p, dofs).T @ f for c, p, f in pads)
    gains = np.array([planner.servo_gains[j] for j in arm])
    assert np.allclose((pushed["right"][0] - start) * gains, torque, atol=1e-6)


def test_two_palms_in_front_of_the_body_take_the_lead_arm_pose_that_leaves_the_other_arm_room(db):
    """The book in front of the body right of centre: the right arm's first collision-free pose
    swings its elbow where the left arm must pass; the search goes on to the right arm's next
    pose (`lead_solutions`). The grasp's approach is free where it was found, not with the book
    moved toward the right palm by more than the approach clearance."""
    from dataclasses import replace

    pose = TablePose(0.664, -0.125, 0.274)
    planner = Planner(scene_for(load_library_object("dictionary")), db, PlannerConfig(physics_check=False))
    template = template_from_grasp_type(db.grasp_types["two_handed_side_grasp"])
    config = planner.grasps.config
    try:
        planner.grasps.config = replace(config, lead_solutions=1)
        planner.query.set_configuration(planner.home, pose)
        assert not planner.grasps.search(template, pose).success
    finally:
        planner.grasps.config = config
    planner.query.set_configuration(planner.home, pose)
    grasp = planner.grasps.search(template, pose)
    assert grasp.success, grasp.reason
    planner.query.set_configuration(planner.home, pose)
    for h in grasp.hands:
        planner.query.set_arm(h.side, np.asarray(h.arm_q))
    assert not any(c.kind == "robot-robot" for c in planner.query.collisions())
    assert planner._approach_free(grasp.hands, pose)
    right = next(h for h in grasp.hands if h.side == "right")
    back = right.palm_pose.rot[:, 1] * (config.clearance + 0.01)  # from the book toward the right hand
    assert not planner._approach_free(grasp.hands, TablePose(pose.x + back[0], pose.y + back[1], pose.yaw))


def test_a_two_handed_search_with_no_palm_pose_for_one_hand_fails_without_error(db, monkeypatch):
    """When one hand has no candidate palm pose (here the left hand's list is emptied), the
    template has no grasp: the search reports none found instead of indexing an empty list."""
    scene = scene_for(load_library_object("dictionary"))
    search = GraspSearch(SceneQuery(scene))
    template = template_from_grasp_type(db.grasp_types["two_handed_side_grasp"])
    original = search.candidates
    monkeypatch.setattr(search, "candidates", lambda side, *args: [] if side == "left" else original(side, *args))
    search.query.set_configuration(scene.home_configuration(), BOOK_STRAIGHT)
    result = search.search(template, BOOK_STRAIGHT)
    assert not result.success and result.candidates == 0 and result.reason.startswith("no stable grasp")


def test_palms_squeeze_a_box_whose_sides_are_larger_than_the_hand(db, tmp_path):
    """A 16 x 15.8 x 8.6 cm, 0.81 kg box (a user's mesh) in front of the body: no placement of a
    palm on its sides clears the wrist and the thenar, which stand 1.4-1.6 cm proud of the palm's
    face, so no palm touches first. Such placements are kept (the open hand `palm_gap` from the
    side, the palm's face behind it) and the two palms squeeze the box stably."""
    path = tmp_path / "box.stl"
    trimesh.creation.box((0.16, 0.158, 0.086)).export(path)
    scene = scene_for(load_mesh_object(path, 0.81, name="box"))
    pose = TablePose(0.5, 0.0, 0.3)
    planner = Planner(scene, db, PlannerConfig(physics_check=False))
    template = template_from_grasp_type(db.grasp_types["two_handed_side_grasp"])
    planner.query.set_configuration(planner.home, pose)
    palms = planner.grasps.candidates("right", template, pose, 1)
    assert palms
    rot = yaw_rotation(pose.yaw)
    centre = np.array([pose.x, pose.y, scene.table.top_z + 0.043])
    parts = _part_planes(scene.object.convex_parts, rot, centre)
    opened, _ = planner.grasps._open_hand("right", template)
    shell = planner.grasps._hand_shell("right", opened)
    for palm in palms:
        normal = -palm.rot[:, 1]  # the palm normal, into the side
        assert _exit_shifts(parts, shell.world_points(palm)[None], shell.radii, normal)[0] == pytest.approx(
            -planner.grasps.config.palm_gap, abs=1e-9)
        face = planner.grasps.palm_face("right") @ palm.rot.T + palm.pos
        assert _exit_shifts(parts, face[None], np.zeros(len(face)), normal)[0] < -planner.grasps.config.palm_gap - 0.005
    planner.query.set_configuration(planner.home, pose)
    grasp = planner.grasps.search(template, pose)
    assert grasp.success, grasp.reason
    assert grasp.epsilon > 0 and {c.side for c in grasp.contacts} == {"right", "left"}
