"""Edge grasps of a flat object overhanging the near table edge, checked in physics."""

from __future__ import annotations

from pregrasp.knowledge.loader import load_database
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
    planner.stats, planner.timers = {}, {"grasp": 0.0}
    planner.grasp_candidates_used = planner.physics_checks_used = 0
    planner._physics_verdicts = {}
    planner.query.set_configuration(planner.home, CARD_AT_EDGE)
    result = planner._grasp([db.grasp_types["edge_pinch"], db.grasp_types["lateral_pinch"]], CARD_AT_EDGE, 0.0)
    assert result.success, result.reason
    assert planner.physics_checks_used >= 1  # the grasp was lifted in physics, not only judged by its contacts
    mid = scene.table.top_z + scene.object.extents[2] / 2
    heights = [c.point[2] - mid for c in result.contacts]
    assert min(heights) < 0.0 < max(heights), heights  # a digit under the plate and one on top
