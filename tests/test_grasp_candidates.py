"""Final-grasp candidates along a long, tapered object (a bat lying on the table) and a box."""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh

from pregrasp.grasp.search import GraspSearch, PreferredGrasp, _chords, _exit_shift, _inside_shifts, _line_intervals, _part_planes, template_from_grasp_type
from pregrasp.knowledge.loader import load_database
from pregrasp.planner import Planner
from pregrasp.world.objects import load_library_object
from pregrasp.world.scene import TablePose, scene_for, yaw_rotation

BAT_IN_FRONT = TablePose(0.6000, -0.3696, -1.1923)  # the bat after its slide in front of the right shoulder


def test_exit_shift_moves_a_sphere_just_out_of_a_box():
    centre = np.array([1.0, 0.0, 0.5])
    parts = _part_planes([trimesh.creation.box((0.2, 0.04, 0.06))], np.eye(3), centre)
    u = np.array([0.0, 1.0, 0.0])
    # a 1 cm sphere 5 mm inside the box's -y face leaves it 5 mm back along -u; one 2 cm clear may come 2 cm closer
    assert _exit_shift(parts, centre + [[0.0, -0.025, 0.0]], np.array([0.01]), u) == pytest.approx(0.005)
    assert _exit_shift(parts, centre + [[0.0, -0.05, 0.0]], np.array([0.01]), u) == pytest.approx(-0.02)
    assert _exit_shift(parts, centre + [[0.0, -0.05, 0.1]], np.array([0.01]), u) == -math.inf  # its line misses the box


def test_inside_shift_moves_only_spheres_inside_the_box():
    """A thumb sphere 5 mm inside the box's -y face is moved 5 mm back; one clear in front of it,
    or beyond it, is not moved (the palm that rests on the object stays where it rests)."""
    centre = np.array([1.0, 0.0, 0.5])
    parts = _part_planes([trimesh.creation.box((0.2, 0.04, 0.06))], np.eye(3), centre)
    u = np.array([0.0, 1.0, 0.0])
    spheres = centre + np.array([[[0.0, -0.025, 0.0]], [[0.0, -0.05, 0.0]], [[0.0, 0.05, 0.0]]])
    assert _inside_shifts(parts, spheres, np.array([0.01]), u) == pytest.approx([0.005, 0.0, 0.0])


def _intervals_face_by_face(parts, points, d, radii):
    """`_line_intervals` by its definition, one face at a time."""
    bounds = list(parts.starts) + [len(parts.planes)]
    lo = np.full((len(points), len(parts.starts)), math.inf)
    hi = np.full((len(points), len(parts.starts)), -math.inf)
    for i, (p, r) in enumerate(zip(points, radii)):
        for k in range(len(parts.starts)):
            low, high = -math.inf, math.inf
            for n0, n1, n2, b in parts.planes[bounds[k]:bounds[k + 1]]:
                n = np.array([n0, n1, n2])
                s, a = n @ p + b - r, n @ d
                if a > 1e-12:
                    high = min(high, -s / a)
                elif a < -1e-12:
                    low = max(low, -s / a)
                elif s > 0:
                    low, high = math.inf, -math.inf
            lo[i, k], hi[i, k] = low, high
    return lo, hi


@pytest.mark.parametrize("name, direction", [("water_jug", (0.6, -0.64, 0.48)), ("cd", (0.0, 0.0, -1.0))])
def test_line_intervals_follow_their_definition_face_by_face(name, direction):
    """Seeded lines with sphere radii through an object's convex parts: the jug's 3 (over a
    thousand faces) along an oblique direction, the CD's 16 wedges straight down (their sides
    parallel to the lines): each interval is, face by face, the largest entering bound and the
    smallest leaving bound of −s/a (s = n·p + b − r, a = n·d), empty where a parallel face has
    s > 0; and a cube crossed along its diagonal is entered at t = 0.5 and left at t = 1.5."""
    obj = load_library_object(name)
    centre = np.array([0.5, -0.3, 0.85])
    parts = _part_planes(obj.convex_parts, yaw_rotation(0.4), centre)
    rng = np.random.default_rng(3)
    d = np.asarray(direction, dtype=float)
    points = centre + rng.uniform(-0.12, 0.12, (60, 3)) * np.maximum(obj.extents, 0.05) / np.max(obj.extents)
    radii = rng.uniform(0.0, 0.02, 60)
    lo, hi = _line_intervals(parts, points, d, radii)
    low, high = _intervals_face_by_face(parts, points, d, radii)
    hit = low <= high
    np.testing.assert_array_equal(lo <= hi, hit)
    np.testing.assert_allclose(lo[hit], low[hit], atol=1e-12)
    np.testing.assert_allclose(hi[hit], high[hit], atol=1e-12)
    assert np.any(hit) and np.any(~hit)  # some lines cross the parts, some miss them
    cube = _part_planes([trimesh.creation.box((1.0, 1.0, 1.0))], np.eye(3), np.zeros(3))
    diagonal = np.ones(3) / math.sqrt(3.0)
    lo, hi = _line_intervals(cube, -diagonal[None] * math.sqrt(3.0), diagonal * math.sqrt(3.0))
    assert (lo[0, 0], hi[0, 0]) == pytest.approx((0.5, 1.5))


def test_chords_follow_the_bat_handle_not_its_hull():
    bat = load_library_object("baseball_bat")
    parts = _part_planes(bat.convex_parts, np.eye(3), np.zeros(3))
    up = np.array([0.0, 0.0, 1.0])
    chords = _chords(parts, np.zeros(3), up, [(np.array([-0.3, 0.0, 0.0]), "handle"), (np.array([0.3, 0.0, 0.0]), "barrel"),
                                              (np.array([-0.3, 0.02, 0.0]), "beside the handle")])
    assert chords["handle"] == pytest.approx((0.0125, -0.0125), abs=2e-4)  # 25 mm thick there
    assert chords["barrel"] == pytest.approx((0.0332, -0.0332), abs=2e-4)
    assert "beside the handle" not in chords  # within the barrel's width, but off the handle
    hull = _part_planes([bat.mesh.convex_hull], np.eye(3), np.zeros(3))
    top, _ = _chords(hull, np.zeros(3), up, [(np.array([-0.3, 0.0, 0.0]), "handle")])["handle"]
    assert top > 0.016  # the hull's cone from knob to barrel is much thicker than the handle


@pytest.fixture(scope="module")
def bat_planner():
    return Planner(scene_for(load_library_object("baseball_bat")), load_database())


def _bat_candidates(planner, grasp_type: str, pose: TablePose):
    """The right hand's candidate palm poses of `grasp_type` for the bat at `pose`, with the
    template, the bat's rotation and centre, and its collision parts there."""
    scene = planner.scene
    template = template_from_grasp_type(load_database().grasp_types[grasp_type])
    planner.query.set_configuration(planner.home, pose)
    palms = planner.grasps.candidates("right", template, pose, 1)
    rot = yaw_rotation(pose.yaw)
    centre = np.array([pose.x, pose.y, scene.table.top_z + scene.object.extents[2] / 2])
    return palms, template, rot, centre, _part_planes(scene.object.convex_parts, rot, centre)


def test_top_grasp_candidates_put_the_thumb_at_the_bat_side_around_its_centre_of_mass(bat_planner):
    scene, search = bat_planner.scene, bat_planner.grasps
    palms, template, rot, centre, parts = _bat_candidates(bat_planner, "top_grasp", BAT_IN_FRONT)
    assert palms
    (open_thumb, radii), _ = search.thumb_spheres("right", template)
    closing = search.closing_axis("right", template)
    for palm in palms:
        # top_grasp's thumb does not move while the fingers close: it waits touching the object's side
        shift = _exit_shift(parts, palm.pos + open_thumb @ palm.rot.T, radii, palm.rot @ closing)
        assert shift == pytest.approx(0.0, abs=1e-6) or shift == -math.inf
    # the most natural orientation is tried first at the centre of mass along the bat (gravity's
    # torque about the grasp is m g times the distance): fingers across its axis
    first = rot.T @ (palms[0].pos + palms[0].rot @ search.grasp_centre("right", template) - centre)
    com = np.asarray(scene.object.mesh.center_mass)
    assert abs(first[0] - com[0]) < 0.03, (first, com)
    assert abs(float((rot.T @ palms[0].rot[:, 2])[0])) < 1e-6


def test_the_bat_is_grasped_from_above_and_lifted_in_physics(bat_planner):
    planner = bat_planner
    result = planner.search_grasp([load_database().grasp_types["top_grasp"]], BAT_IN_FRONT)
    assert result.success, result.reason
    assert planner.physics_checks_used >= 1



BAT_TURNED = TablePose(0.575, -0.387, -2.50)  # where the bat ended a slide: top_grasp's pinch rolls it out of the hand


def test_power_wrap_candidates_rest_the_palm_on_the_bat(bat_planner):
    search = bat_planner.grasps
    palms, _, rot, _, parts = _bat_candidates(bat_planner, "power_wrap_horizontal", BAT_TURNED)
    assert palms
    face = search.palm_face("right")
    for palm in palms:
        normal = -palm.rot[:, 1]
        assert _exit_shift(parts, palm.pos + face @ palm.rot.T, np.zeros(len(face)), normal) == pytest.approx(0.0, abs=1e-6)
    # the first one: fingers across the bat (they curl round it from the palm), at its centre of mass
    assert abs(float((rot.T @ palms[0].rot[:, 2])[0])) < 1e-6


def test_the_lying_bat_is_wrapped_first_and_lifted_in_physics(bat_planner):
    planner, db = bat_planner, load_database()
    result = planner.search_grasp([db.grasp_types["top_grasp"], db.grasp_types["power_wrap_horizontal"]], BAT_TURNED)
    assert result.success, result.reason
    assert result.grasp_type == "power_wrap_horizontal"  # a body of revolution lying down: power grasps first
    axis_z = planner.scene.table.top_z + planner.scene.object.extents[2] / 2
    parts = {c.part for c in result.contacts}
    assert "palm" in parts
    assert any(c.part != "palm" and c.point[2] < axis_z - 0.005 for c in result.contacts)  # fingers below its middle


def test_a_search_at_the_same_pose_again_reuses_its_candidates_and_finds_the_same_grasp(bat_planner, monkeypatch):
    """The planner searches a slide's goal by kinematics, then again with physics checks: the
    candidate palm poses (pure geometry) are kept per side, template, pose and density, so the
    second search computes none, and it finds the same grasp; another pose computes its own."""
    search = GraspSearch(bat_planner.query, bat_planner.grasps.config)
    made = []
    candidates = search.candidates
    monkeypatch.setattr(search, "candidates", lambda *args: made.append(args[2]) or candidates(*args))
    template = template_from_grasp_type(load_database().grasp_types["top_grasp"])
    first = search.search(template, BAT_IN_FRONT)
    assert first.success and made == [BAT_IN_FRONT]
    again = search.search(template, BAT_IN_FRONT)
    assert made == [BAT_IN_FRONT]
    assert again.candidates == first.candidates and again.epsilon == first.epsilon
    assert np.array_equal(again.hands[0].arm_q, first.hands[0].arm_q)
    moved = TablePose(BAT_IN_FRONT.x + 0.02, BAT_IN_FRONT.y, BAT_IN_FRONT.yaw)
    search.search(template, moved)
    assert made == [BAT_IN_FRONT, moved]


def test_a_preferred_grasp_moves_with_the_object_and_is_tried_first(bat_planner, monkeypatch):
    """`PreferredGrasp` keeps the palms' pose relative to the object: found at one pose and moved
    with the object 6 mm and 0.02 rad, each palm keeps its offset in the object's frame. A search
    at the moved pose that prefers it evaluates it before any candidate (no candidate list is
    made) and finds a stable grasp in one try."""
    search = GraspSearch(bat_planner.query, bat_planner.grasps.config)
    template = template_from_grasp_type(load_database().grasp_types["top_grasp"])
    first = search.search(template, BAT_IN_FRONT)
    assert first.success and first.candidates > 1
    palms = {h.side: h.palm_pose for h in first.hands}
    preferred = PreferredGrasp.from_world(template.name, palms, BAT_IN_FRONT)
    moved = TablePose(BAT_IN_FRONT.x + 0.006, BAT_IN_FRONT.y - 0.003, BAT_IN_FRONT.yaw + 0.02)
    for side, palm in preferred.at(moved).items():
        before = yaw_rotation(BAT_IN_FRONT.yaw).T @ (palms[side].pos - np.array([BAT_IN_FRONT.x, BAT_IN_FRONT.y, 0.0]))
        after = yaw_rotation(moved.yaw).T @ (palm.pos - np.array([moved.x, moved.y, 0.0]))
        assert after == pytest.approx(before, abs=1e-12)
        assert yaw_rotation(moved.yaw).T @ palm.rot == pytest.approx(yaw_rotation(BAT_IN_FRONT.yaw).T @ palms[side].rot, abs=1e-12)
    made = []
    monkeypatch.setattr(search, "candidates", lambda *args: made.append(args[2]) or ())
    search.preferred = preferred
    again = search.search(template, moved)
    assert again.success and again.candidates == 1 and made == []


def test_a_search_after_a_kinematic_one_skips_the_candidates_it_ruled_out(bat_planner, monkeypatch):
    """The planner searches a slide's goal by kinematics alone, then again with every stable
    candidate checked in physics. The candidates before the first stable one are counted, not
    evaluated again, and the second search is the one a fresh search makes: the same candidates
    validated with the same arm poses, the same count, reason and rejections."""
    query, config = bat_planner.query, bat_planner.grasps.config
    template = template_from_grasp_type(load_database().grasp_types["top_grasp"])
    limit = 0

    def checked_search(search: GraspSearch) -> tuple[object, list, dict]:
        validated = []
        search.validate = lambda hands, pose: validated.append(hands[0].arm_q) or "not lifted in physics"  # a check refusing all
        before = dict(search.rejections)
        result = search.search(template, BAT_IN_FRONT, limit=limit)
        added = {why: n - before.get(why, 0) for why, n in search.rejections.items() if n != before.get(why, 0)}
        return result, validated, added

    planned = GraspSearch(query, config)
    first = planned.search(template, BAT_IN_FRONT)  # by kinematics: validate is None
    assert first.success and first.candidates > 3
    limit = first.candidates + 4
    evaluated = []
    evaluate = planned._evaluate
    monkeypatch.setattr(planned, "_evaluate", lambda *args: evaluated.append(1) or evaluate(*args))
    again, validated, added = checked_search(planned)
    expected, expected_validated, expected_added = checked_search(GraspSearch(query, config))
    assert len(evaluated) == limit - first.candidates + 1  # from the first stable candidate on
    assert not again.success and again.candidates == expected.candidates == limit
    assert again.reason == expected.reason
    assert added == expected_added and added.get("not lifted in physics", 0) >= 1
    assert len(validated) == len(expected_validated)
    # (a fresh search's own IK solvers agree with another's to ~1e-12 rad, not to the bit)
    assert all(np.asarray(a) == pytest.approx(np.asarray(b), abs=1e-9) for a, b in zip(validated, expected_validated))
    assert np.array_equal(validated[0], first.hands[0].arm_q)
