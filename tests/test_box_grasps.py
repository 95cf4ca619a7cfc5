"""Grasps of heavy boxes: two palms squeezing a low box, open digits that must pass around an
object, the palms' press through the arms' servos (checked in physics), and the hull geometry."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pregrasp.grasp.contacts import GraspContact, carries_weight
from pregrasp.grasp.search import GraspSearch, template_from_grasp_type
from pregrasp.knowledge.loader import load_database
from pregrasp.planner import Planner, PlannerConfig, _TrajectoryBuilder
from pregrasp.world.kinematics import SceneQuery
from pregrasp.world.objects import load_library_object
from pregrasp.world.scene import TablePose, scene_for, yaw_rotation

# a 24 x 17.5 x 6 cm, 1.5 kg book in front of the body, turned by 0.27 rad
BOOK_TURNED = TablePose(0.60, -0.05, 0.27)
BOOK_STRAIGHT = TablePose(0.50, 0.0, 0.0)


@pytest.fixture(scope="module")
def db():
    return load_database()


@pytest.fixture(scope="module")
def book():
    scene = scene_for(load_library_object("dictionary"))
    return scene, GraspSearch(SceneQuery(scene))


def test_first_contact_of_a_ball_with_a_box_face():
    scene = scene_for(load_library_object("dictionary"))
    search = GraspSearch(SceneQuery(scene))
    planes = search._hull_planes(yaw_rotation(0.0))
    n = np.array([0.0, -1.0, 0.0])  # the right face, 87.5 mm from the centre
    # a 1 cm ball 20 cm out, level with the face's middle: it touches when its centre is 97.5 mm out
    t = search._first_contact(np.array([0.0, -0.2, 0.0]), np.zeros((1, 3)), np.array([0.01]), planes, n)
    assert t == pytest.approx(0.0975 - 0.2, abs=1e-9)
    # above the book (its top 30 mm above the centre) a ball never touches coming in sideways
    assert search._first_contact(np.array([0.0, -0.2, 0.05]), np.zeros((1, 3)), np.array([0.01]), planes, n) == -math.inf


def test_squeezing_palms_lie_flat_on_the_faces_of_a_turned_low_box_clear_of_the_table(book, db):
    scene, search = book
    template = template_from_grasp_type(db.grasp_types["two_handed_side_grasp"])
    search.query.set_configuration(scene.home_configuration(), BOOK_TURNED)
    palms = search.candidates("right", template, BOOK_TURNED, 1)
    assert palms
    face = yaw_rotation(BOOK_TURNED.yaw) @ np.array([0.0, -1.0, 0.0])  # the book's own right face
    centre = np.array([BOOK_TURNED.x, BOOK_TURNED.y, scene.table.top_z + 0.03])
    planes = search._hull_planes(yaw_rotation(BOOK_TURNED.yaw))
    points, radii = search.hand_shape("right", template)
    open_points, open_radii = search.hand_shape("right", template, opened=True)
    for palm in palms:
        assert np.allclose(-palm.rot[:, 1], -face, atol=1e-9)  # the palm faces the face, untilted
        lowest = palm.pos[2] + float(np.min((points @ palm.rot.T)[:, 2] - radii))
        assert lowest == pytest.approx(scene.table.top_z + search.config.table_clearance, abs=1e-6)  # 6 cm: raised to clear the table
        # the open hand is `palm_gap` from the book, the palm's contact face on the book's side
        gap = -search._first_contact(palm.pos - centre, open_points @ palm.rot.T, open_radii, planes, face)
        assert gap == pytest.approx(search.config.palm_gap, abs=1e-9)
        contact = palm.pos + palm.rot @ search.palm_contact("right")
        assert float(np.dot(contact - centre, face)) == pytest.approx(0.0875 + search.config.palm_gap, abs=1e-6)
        lo, hi = search.query.palm_extent("right")
        corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
        assert palm.pos[2] + float(np.min((corners @ palm.rot.T)[:, 2])) <= scene.table.top_z + 0.03  # the palm covers the lower half of the side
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
    # a 6 cm box passes between the open thumb and fingertips of the top grasp (11 cm apart)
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
        builder = _TrajectoryBuilder(planner, 0)
        for h in grasp.hands:
            builder.state.update(builder._ik_joint_values(h.side, h.arm_q))
        builder._sync_query(BOOK_STRAIGHT)
        palm = planner.query.palm_pose("right")
        depths[name] = builder.palm_depth("right", palm.pos + palm.rot @ planner.query.palm_contact("right"), -palm.rot[:, 1], 2)
    # 0.1 kg needs less than the 1 cm minimum; 1.5 kg: 2 x 14.7 N per palm through ~1 kN/m of servos
    assert depths["food_container"] == pytest.approx(PlannerConfig().palm_press)
    assert 0.012 < depths["dictionary"] < 0.03


def test_a_book_squeezed_by_both_palms_is_lifted_in_physics(db):
    scene = scene_for(load_library_object("dictionary"))
    planner = Planner(scene, db)
    planner.stats, planner.timers = {}, {"grasp": 0.0}
    planner.grasp_candidates_used = planner.physics_checks_used = 0
    planner._physics_verdicts = {}
    planner.query.set_configuration(planner.home, BOOK_STRAIGHT)
    result = planner._grasp([db.grasp_types["two_handed_side_grasp"]], BOOK_STRAIGHT, 0.0)
    assert result.success, result.reason
    assert planner.physics_checks_used >= 1  # lifted 80 % of 15 cm in physics, not only judged by its contacts
    assert {c.part for c in result.contacts} >= {"palm"}


def test_an_unbounded_push_does_not_break_the_weight_check():
    scene = scene_for(load_library_object("food_container"))
    query = SceneQuery(scene)
    query.set_configuration(scene.home_configuration(), BOOK_STRAIGHT)
    z = scene.table.top_z + 0.035
    # two palms squeezing the box's side faces, one of them pushing along a finger (no joint loaded)
    contacts = [GraspContact("right", "palm", (0.5, -0.06, z), (0.0, 1.0, 0.0), 0.0, math.inf),
                GraspContact("left", "palm", (0.5, 0.06, z), (0.0, -1.0, 0.0), 0.0, 40.0)]
    assert carries_weight(query, contacts, 1.0)
