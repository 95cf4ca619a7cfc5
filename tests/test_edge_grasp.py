"""Edge grasps of a flat object overhanging the near table edge, checked in physics."""

from __future__ import annotations

from pregrasp.knowledge.loader import load_database
from pregrasp.grasp.search import template_from_grasp_type
from pregrasp.planner import Planner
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
