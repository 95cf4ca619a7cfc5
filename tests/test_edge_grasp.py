"""Edge grasps of a flat object overhanging the near table edge, checked in physics."""

from __future__ import annotations

from pregrasp.grasp.contacts import GraspContact
from pregrasp.knowledge.loader import load_database
from pregrasp.grasp.search import GraspTemplate, held_with, template_from_grasp_type
from pregrasp.planner import Planner, PlannerConfig
from pregrasp.world.objects import load_library_object
from pregrasp.world.scene import TablePose, scene_for

# a credit card (85.6 mm along x) overhanging the near edge (x = 0.30) by 40 % of its depth,
# in front of the right shoulder: inside the table edge band
CARD_AT_EDGE = TablePose(0.3086, -0.35, 0.0)


def test_edge_grasp_of_a_card_lifts_it_in_physics_with_digits_below_and_above():
    scene = scene_for(load_library_object("credit_card"))
    db = load_database()
    planner = Planner(scene, db)
    result = planner.search_grasp([db.grasp_types["edge_pinch"], db.grasp_types["lateral_pinch"]], CARD_AT_EDGE)
    assert result.success, result.reason
    assert planner.physics_checks_used >= 1  # the grasp was lifted in physics, not only judged by its contacts
    mid = scene.table.top_z + scene.object.extents[2] / 2
    heights = [c.point[2] - mid for c in result.contacts]
    assert min(heights) < 0.0 < max(heights), heights  # a digit under the plate and one on top


def test_edge_candidates_put_the_digits_below_within_a_narrow_overhang():
    # a key turned across the edge overhangs it by 40 % of its 23 mm width: about 9 mm, less than
    # a fixed inset from the rim; the digits below reach a share of the actual overhang instead
    scene = scene_for(load_library_object("house_key"))
    db = load_database()
    planner = Planner(scene, db)
    pose = TablePose(0.3023, -0.35, 1.5708)
    planner.query.set_configuration(planner.home, pose)
    search = planner.grasps
    template = template_from_grasp_type(db.grasp_types["edge_pinch"])
    palms = search.candidates("right", template, pose, 1)
    assert palms
    closing = search.closing_axis("right", template)
    thumb, centre = search.thumb_tip("right", template), search.grasp_centre("right", template)
    rim = pose.x - scene.object.extents[1] / 2
    for palm in palms:
        under = thumb if float((palm.rot @ closing)[2]) >= 0.0 else 2.0 * centre - thumb
        x = float((palm.pos + palm.rot @ under)[0])
        assert rim < x < scene.table.near_edge_x, (rim, x)  # under the overhang, clear of the table


def test_held_with_asks_every_hand_for_one_part_of_each_group():
    pinch = GraspTemplate("pinch", ("right",), {"right": {}}, {"right": "near"}, holds_with=(("th",), ("ff", "mf")))

    def touching(*parts: tuple[str, str]) -> tuple[GraspContact, ...]:
        return tuple(GraspContact(side, part, (0.0, 0.0, 0.0), (0.0, 0.0, 1.0), 0.0, 1.0) for side, part in parts)

    assert held_with(pinch, touching(("right", "th"), ("right", "mf")))
    assert not held_with(pinch, touching(("right", "ff"), ("right", "mf"), ("right", "rf")))  # no thumb
    assert not held_with(pinch, touching(("right", "th"), ("right", "palm")))  # no finger of the group
    both = GraspTemplate("squeeze", ("right", "left"), {}, {}, holds_with=(("palm",),))
    assert not held_with(both, touching(("right", "palm"), ("left", "ff")))  # the left palm does not touch
    assert held_with(both, touching(("right", "palm"), ("left", "palm")))
    assert held_with(GraspTemplate("any", ("right",), {}, {}), ())  # no groups: nothing asked


def test_edge_pinch_of_a_ruler_found_by_kinematics_has_the_thumb_on_it():
    # a 15 cm ruler (2 mm thick) overhanging the near edge, turned 156 degrees: fingertips alone
    # pressing its 2 mm sides gave force closure on paper (epsilon 0.012, no thumb contact) and
    # pushed it away in physics; the pinch must hold it with the thumb and a finger
    scene = scene_for(load_library_object("ruler_15cm"))
    db = load_database()
    planner = Planner(scene, db, PlannerConfig(physics_check=False))
    result = planner.search_grasp([db.grasp_types["edge_pinch"]], TablePose(0.311, -0.273, 2.73))
    assert result.success, result.reason
    parts = {c.part for c in result.contacts}
    assert "th" in parts and parts & {"ff", "mf", "rf"}, parts
