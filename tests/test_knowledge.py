"""Template database (paper §4.1, Table 1): schema, shipped data, validation, variants, regions."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest

from pregrasp.cli import main
from pregrasp.errors import PregraspInputError, TemplateError
from pregrasp.knowledge import (
    SceneAnchors,
    hand_pose_in_object,
    load_database,
    palm_rotation,
    parse_database,
    region_area,
    relative_size,
    resolve_region,
    shadow_hand_couplings,
    shadow_hand_joint_limits,
    shoulder_alignment,
    validate_file,
)
from pregrasp.knowledge.authoring import offset_from_contacts
from pregrasp.knowledge.loader import default_database_path, read_toml
from pregrasp.knowledge.serialize import database_to_data, dumps_toml

TABLE2 = {"cd", "ruler_15cm", "baseball_bat", "stapler", "dictionary", "food_container", "cookie_tin", "water_jug"}


@pytest.fixture(scope="module")
def shipped_data() -> dict:
    return read_toml(default_database_path())


@pytest.fixture
def data(shipped_data) -> dict:
    return copy.deepcopy(shipped_data)


@pytest.fixture(scope="module")
def db():
    return load_database()


def problems_of(data: dict, **kwargs) -> tuple[str, ...]:
    with pytest.raises(TemplateError) as info:
        parse_database(data, source="templates.toml", **kwargs)
    return info.value.problems


def has(problems, path: str, text: str) -> bool:
    return any(p.startswith(f"templates.toml: {path}: ") and text in p for p in problems)


# --- shipped database --------------------------------------------------------------------------


def test_shipped_database_matches_table1(db):
    assert list(db.categories) == ["flat", "light_box", "heavy_box", "cylinder"]
    assert [c.paper_id for c in db.categories.values()] == ["O0", "O1", "O2", "O3"]
    for category in db.categories.values():
        assert len(category.preshapes) == 5
        assert len(category.examples) == 2
        assert {p.example_object for p in category.preshapes} == set(category.examples)
        assert not set(category.examples) & TABLE2
        for p in category.preshapes:
            assert p.source and "hand" in p.source
            assert db.final_manipulations(category, p), p.name
    assert len(db.grasp_types) == 12
    assert {g.hands for g in db.grasp_types.values()} == {"right", "both"}
    assert set(db.held_out) == TABLE2
    # two hands for large heavy boxes (§4.1.3)
    assert any(p.hand_names == ("right", "left") for p in db.categories["heavy_box"].preshapes)


def test_round_trip_through_toml_text(db, tmp_path):
    text = dumps_toml(database_to_data(db))
    path = tmp_path / "templates.toml"
    path.write_text(text)
    assert validate_file(path) == ()
    again = load_database(path)
    assert again == db
    assert dumps_toml(database_to_data(again)) == text


def test_configurations_are_complete_and_within_limits(db):
    limits = shadow_hand_joint_limits()
    fingers = [j for j in limits if not j.startswith("WR")]
    assert len(fingers) == 22
    configs = [h.c for p in db.preshapes.values() for h in p.hands]
    configs += [c for g in db.grasp_types.values() for c in g.configurations.values()]
    for c in configs:
        assert list(c) == fingers
        for joint, q in c.items():
            lo, hi = limits[joint]
            assert lo <= q <= hi
        for coupling in shadow_hand_couplings():
            assert coupling.residual(c[coupling.joint_a], c[coupling.joint_b]) == 0.0


def test_offsets_follow_from_forward_kinematics(db):
    """f was derived from c, r, w and the contacts (authoring.py); stored to 0.1 mm."""
    for p in db.preshapes.values():
        for h in p.hands:
            pose = h.pose
            f = offset_from_contacts(h.c, pose.contacts, pose.r, pose.w, pose.normal, h.hand)
            assert np.allclose(f, pose.f, atol=6e-5), (p.name, h.hand, f, pose.f)


def test_starting_position_counts(db):
    pose = db.preshapes["card_four_pad_drag"].pose
    assert pose.position_count() == 27  # 1 + 6 + 12 + 8 (§4.3)
    pose = db.preshapes["tape_fingertips_behind_far_face"].pose
    assert pose.position_count() == 3 * 2 * 3


def test_equations_5_and_6(db):
    heavy = db.categories["heavy_box"]
    p = heavy.preshape("linen_palm_top_drag")
    assert [m.name for m in db.final_manipulations(heavy, p)] == ["slide_to_body_centre", "slide_to_box_edge", "slide_to_right_shoulder"]
    assert [g.name for g in db.final_grasp_types(p, "front_of_body_centre")] == ["two_handed_side_grasp", "top_span_grasp"]
    assert [g.name for g in db.final_grasp_types(p, "box_edge_band")] == ["edge_power_grasp"]
    assert [g.name for g in db.final_grasp_types(p, "front_of_right_shoulder")] == ["top_span_grasp"]
    flat = db.categories["flat"]
    card = flat.preshape("card_four_pad_drag")
    assert db.final_manipulations(db.categories["light_box"], card) == ()  # O.M ∩ S.M empty
    assert [g.name for g in db.final_grasp_types(card, "table_edge_band")] == ["edge_pinch", "lateral_pinch"]


# --- variants (§7) -----------------------------------------------------------------------------


def test_three_variants_load(db):
    assert {name: db.category_for(name).name for name in db.categories} == {n: n for n in db.categories}
    single = load_database(variant="single_class")
    assert list(single.categories) == ["single_class"]
    (only,) = single.categories.values()
    assert len(only.preshapes) == 20
    assert set(only.manipulations) == set(db.manipulations)
    assert all(single.category_for(n) is only for n in db.categories)
    swapped = load_database(variant="misclassified")
    got = {n: swapped.category_for(n).name for n in db.categories}
    assert got == {"flat": "light_box", "light_box": "flat", "heavy_box": "cylinder", "cylinder": "heavy_box"}
    with pytest.raises(TemplateError, match="unknown database variant"):
        load_database(variant="shuffled")


# --- regions -----------------------------------------------------------------------------------


def test_region_geometry_is_a_pure_function(db):
    scene = SceneAnchors(table_near_edge_x=0.30, right_shoulder_y=-0.25, left_shoulder_y=0.25)
    band = db.regions["table_edge_band"]
    bounds = resolve_region(band, scene, object_depth=0.12)  # a CD: 30-45 % overhang
    assert bounds.x_min == pytest.approx(0.30 + 0.05 * 0.12)
    assert bounds.x_max == pytest.approx(0.30 + 0.20 * 0.12)
    assert (bounds.y_min, bounds.y_max) == pytest.approx((-0.55, -0.15))
    assert region_area(band, scene, 0.12) == pytest.approx(0.15 * 0.12 * 0.40)
    front = db.regions["front_of_right_shoulder"]
    assert region_area(front, scene) == pytest.approx(0.28 * 0.30)
    assert relative_size(front, scene, db.rating.size_reference_area) == pytest.approx(0.084 / 0.72)
    b = resolve_region(front, scene)
    assert b.contains(0.5, -0.35) and not b.contains(0.5, 0.0)
    assert b.distance(b.x_max + 0.03, b.y_min - 0.04) == pytest.approx(0.05)
    with pytest.raises(ValueError, match="depth"):
        resolve_region(band, scene)


def test_rating_defaults(db):
    a1, a2, a3, a4 = db.rating.alpha
    assert a3 > 2 * a1  # a satisfied C_S is worth more than two extra contacts (file comment)
    assert db.rating.qp_threshold == pytest.approx(2 * a1 + a3)
    b1, b2, b3 = db.rating.beta
    assert b1 < 0 and b2 < 0 < b3
    assert db.rating.size_reference_area == pytest.approx(0.72)


# --- frames ------------------------------------------------------------------------------------


def test_palm_frame_convention():
    # right hand, palm down, fingers pointing forward (+x): thumb side (x_p) points left (+y)
    R = palm_rotation(r=(0, 0, -1), w=(1, 0, 0))
    assert np.allclose(R, [[0, 0, 1], [1, 0, 0], [0, 1, 0]])
    assert np.linalg.det(R) == pytest.approx(1.0)


def test_shoulder_alignment_undone_right_handed(db):
    pose = db.preshapes["card_four_pad_drag"].pose
    same_position, same_rotation = hand_pose_in_object(pose, shoulder_in_object=(0.3, 0.6, 0.5))
    assert np.allclose(same_position, np.add(pose.x_s, pose.f))
    assert np.allclose(same_rotation, palm_rotation(pose.r, pose.w))
    assert list(shoulder_alignment((-0.3, 0.6, 0.5))) == [-1, 1, 1]
    position, rotation = hand_pose_in_object(pose, shoulder_in_object=(-0.3, 0.6, 0.5))
    assert position[0] == pytest.approx(-(pose.x_s[0] + pose.f[0]))
    assert np.linalg.det(rotation) == pytest.approx(1.0)  # proper rotation despite the mirror
    assert np.allclose(rotation[:, 2], [-pose.w[0], pose.w[1], pose.w[2]])


def test_hand_limits_provider():
    limits = shadow_hand_joint_limits()
    assert len(limits) == 24
    assert limits["FFJ3"] == pytest.approx((-0.349, 0.349))
    assert limits["LFJ4"] == pytest.approx((0.0, 0.785))
    assert limits["THJ0"] == pytest.approx((-1.571, 0.0))
    assert limits["WRJ1"] == pytest.approx((-0.489, 0.14))
    assert {c.joint_a for c in shadow_hand_couplings()} == {"FFJ0", "MFJ0", "RFJ0", "LFJ0"}


# --- validation faults (issue item 3) -------------------------------------------------------------


def test_unknown_key(data):
    data["categories"]["flat"]["preshapes"][0]["colour"] = "red"
    data["regions"]["table_edge_band"]["height"] = 1.0
    p = problems_of(data)
    assert has(p, "categories.flat.preshapes[0].colour", "unknown key (known: name, example_object")
    assert has(p, "regions.table_edge_band.height", "unknown key")


def test_missing_field(data):
    del data["grasp_types"]["edge_pinch"]["aperture"]
    del data["categories"]["cylinder"]["preshapes"][1]["right"]["w"]
    del data["rating"]
    p = problems_of(data)
    assert has(p, "grasp_types.edge_pinch.aperture", "missing field")
    assert has(p, "categories.cylinder.preshapes[1].right.w", "missing field")
    assert has(p, "rating", "missing field")


def test_joint_not_of_the_hand(data):
    data["categories"]["flat"]["preshapes"][2]["right"]["c"]["FFJ9"] = 0.1
    data["grasp_types"]["tripod"]["configuration"]["right"]["WRJ1"] = 0.0
    p = problems_of(data)
    assert has(p, "categories.flat.preshapes[2].right.c.FFJ9", "joint 'FFJ9' is not a joint of the hand (known: FFJ3, FFJ2")
    assert has(p, "grasp_types.tripod.configuration.right.WRJ1", "belongs to the arm's IK chain")


def test_joint_value_outside_limits(data):
    data["categories"]["light_box"]["preshapes"][0]["right"]["c"]["THJ2"] = 0.5
    data["grasp_types"]["top_grasp"]["configuration"]["right"]["FFJ2"] = "bent"
    p = problems_of(data)
    assert has(p, "categories.light_box.preshapes[0].right.c.THJ2", "THJ2 = 0.5 rad is outside the hand's range [-0.209, 0.209]")
    assert has(p, "grasp_types.top_grasp.configuration.right.FFJ2", "must be a finite number (rad)")


def test_tendon_coupling(data):
    c = data["categories"]["flat"]["preshapes"][0]["right"]["c"]
    c["FFJ1"], c["FFJ0"] = 1.2, 0.2
    p = problems_of(data)
    assert has(p, "categories.flat.preshapes[0].right.c.FFJ0", "break the tendon coupling T_FFJ1c")


def test_hand_limits_are_an_argument(data):
    limits = dict(shadow_hand_joint_limits())
    limits["FFJ2"] = (0.0, 1.0)
    p = problems_of(data, hand_limits=limits)
    assert has(p, "categories.light_box.preshapes[0].right.c.FFJ2", "outside the hand's range [0, 1]")


def test_empty_regions(data):
    data["regions"]["front_of_body_centre"]["width"] = 0.0
    data["regions"]["front_of_right_shoulder"]["x_range"] = [0.4, 0.1]
    data["regions"]["box_edge_band"]["overhang_fraction"] = [0.3, 0.3]
    p = problems_of(data)
    assert has(p, "regions.front_of_body_centre.width", "the region is empty")
    assert has(p, "regions.front_of_right_shoulder.x_range", "[0.4, 0.1] is empty")
    assert has(p, "regions.box_edge_band.overhang_fraction", "is empty")


def test_overlapping_regions(data):
    data["regions"]["front_of_body_centre"]["y_offset"] = -0.2
    p = problems_of(data)
    assert has(p, "regions.front_of_body_centre", "overlaps regions.front_of_right_shoulder by")
    data = copy.deepcopy(data)
    data["regions"]["front_of_body_centre"]["y_offset"] = 0.0
    data["regions"]["box_edge_band"]["overhang_fraction"] = [0.15, 0.35]
    assert has(problems_of(data), "regions.box_edge_band", "overlaps regions.table_edge_band")


def test_grasp_types_no_hand_can_perform(data):
    p = problems_of(copy.deepcopy(data), available_hands=("right",))
    assert has(p, "grasp_types.two_handed_side_grasp.hands", "needs the left hand, which the robot does not have")
    assert has(p, "grasp_types.two_handed_side_grasp.hands", "no hand can perform this grasp")
    assert has(p, "categories.heavy_box.preshapes[0].left", "the robot has no left hand")
    d = copy.deepcopy(data)
    del d["grasp_types"]["two_handed_cylinder_grasp"]["configuration"]["left"]
    d["grasp_types"]["edge_pinch"]["hands"] = "thumb"
    d["grasp_types"]["tripod"]["configuration"]["left"] = {"FFJ2": 0.5}
    p = problems_of(d)
    assert has(p, "grasp_types.two_handed_cylinder_grasp.configuration.left", "missing field")
    assert has(p, "grasp_types.edge_pinch.hands", "'thumb' is not one of right, left, both")
    assert has(p, "grasp_types.tripod.configuration.left", "given, but hands = 'right' does not use the left hand")


def test_pose_and_reference_faults(data):
    pre = data["categories"]["flat"]["preshapes"]
    pre[0]["right"]["w"] = [1.0, 0.0, 0.0]
    pre[0]["right"]["r"] = [1.0, 0.0, 0.0]
    pre[1]["right"]["r"] = [0.0, 0.0, -2.0]
    pre[2]["right"]["x_s"] = [0.5, 0.0, 0.0]
    pre[3]["grasp_types"] = ["edge_pinch", "lasso"]
    pre[4]["grasp_types"] = ["top_grasp"]
    data["manipulations"]["slide_to_box_edge"]["final_region"] = "garden"
    data["categories"]["light_box"]["examples"] = ["stapler", "vga_splitter"]
    p = problems_of(data)
    assert has(p, "categories.flat.preshapes[0].right.w", "must be orthogonal")
    assert has(p, "categories.flat.preshapes[1].right.r", "must be a unit vector")
    assert has(p, "categories.flat.preshapes[2].right.x_s", "outside the example's bounding box")
    assert has(p, "categories.flat.preshapes[3].grasp_types[1]", "unknown grasp type 'lasso'")
    assert has(p, "categories.flat.preshapes[4].grasp_types", "G_f of eq. (6) is empty")
    assert has(p, "manipulations.slide_to_box_edge.final_region", "unknown region 'garden'")
    assert has(p, "categories.light_box.examples[0]", "'stapler' is a held-out test object")


def test_all_faults_are_reported_and_message_is_one_line(data):
    data["categories"]["flat"]["preshapes"][2]["right"]["c"]["FFJ9"] = 0.1
    data["regions"]["front_of_body_centre"]["width"] = -1.0
    with pytest.raises(TemplateError) as info:
        parse_database(data, source="templates.toml")
    assert len(info.value.problems) >= 2
    assert "\n" not in str(info.value) and "(and " in str(info.value)
    assert isinstance(info.value, PregraspInputError)


def test_file_faults(tmp_path):
    with pytest.raises(TemplateError, match="not found"):
        load_database(tmp_path / "missing.toml")
    bad = tmp_path / "broken.toml"
    bad.write_text("[rating\nalpha = 1\n")
    with pytest.raises(TemplateError, match=r"broken\.toml: not valid TOML"):
        load_database(bad)


# --- command line ------------------------------------------------------------------------------


def write_toml(tmp_path, data, name="bad.toml"):
    path = tmp_path / name
    path.write_text(dumps_toml(data))
    return path


def test_cli_validate(tmp_path, data, capsys):
    assert main(["templates", "validate", str(default_database_path())]) == 0
    assert "valid (4 categories, 20 preshapes, 12 grasp types" in capsys.readouterr().out
    data["categories"]["flat"]["preshapes"][2]["right"]["c"]["FFJ9"] = 0.1
    data["grasp_types"]["edge_pinch"]["aperture"] = [0.02, 0.01]
    path = write_toml(tmp_path, data)
    before = path.read_bytes()
    assert main(["templates", "validate", str(path)]) == 2
    out = capsys.readouterr().out.splitlines()
    assert any(line.startswith("bad.toml: categories.flat.preshapes[2].right.c.FFJ9: joint 'FFJ9'") for line in out)
    assert any(line.startswith("bad.toml: grasp_types.edge_pinch.aperture:") for line in out)
    assert main(["templates", "validate", str(path), "--json"]) == 2
    payload = json.loads(capsys.readouterr().out)
    assert payload["valid"] is False and len(payload["problems"]) == 2
    assert path.read_bytes() == before


def test_cli_list_and_show(capsys):
    assert main(["templates", "list", "--json"]) == 0
    payload = json.loads(capsys.readouterr().out)
    assert len(payload["categories"]["cylinder"]["preshapes"]) == 5
    assert main(["templates", "list", "--variant", "single_class"]) == 0
    assert "single_class (O*): 20 preshapes" in capsys.readouterr().out
    assert main(["templates", "show", "two_handed_side_grasp", "--json"]) == 0
    shown = json.loads(capsys.readouterr().out)
    assert shown["kind"] == "grasp_type" and shown["entry"]["hands"] == "both"
    assert main(["templates", "show", "front_of_right_shoulder"]) == 0
    assert "area: 0.084" in capsys.readouterr().out
    assert main(["templates", "show", "card_four_pad_drag"]) == 0
    text = capsys.readouterr().out
    assert "slide_to_table_edge" in text and "starting_positions" in text
    assert main(["templates", "show", "lasso"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no entry named 'lasso'" in err


def test_cli_bad_database_file(tmp_path, data, capsys):
    data["regions"]["front_of_body_centre"]["y_offset"] = -0.2
    path = write_toml(tmp_path, data)
    assert main(["templates", "list", "--file", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "bad.toml: regions.front_of_body_centre: overlaps" in err


def test_command_line_variants_match_the_schema():
    from pregrasp.commands.templates import VARIANTS as cli_variants
    from pregrasp.knowledge.schema import VARIANTS

    assert cli_variants == VARIANTS


def test_example_boxes_match_the_object_library(db):
    """d of every preshape is its example object's bounding box in the object frame."""
    from pregrasp.world.objects import load_library_object

    for p in db.preshapes.values():
        extents = load_library_object(p.example_object).extents
        assert np.allclose(extents, p.pose.d, atol=1.5e-3), (p.name, extents, p.pose.d)


def test_grasp_type_open_configuration_is_validated_and_used(data):
    from pregrasp.grasp.search import template_from_grasp_type

    data["grasp_types"]["tripod"]["open"] = {"right": {"THJ2": 0.5}}
    data["grasp_types"]["top_grasp"]["open"] = {"right": {}, "left": {"FFJ2": 0.1}}
    p = problems_of(data)
    assert has(p, "grasp_types.tripod.open.right.THJ2", "THJ2 = 0.5 rad is outside the hand's range [-0.209, 0.209]")
    assert has(p, "grasp_types.top_grasp.open.left", "given, but hands = 'right' does not use the left hand")
    del data["grasp_types"]["top_grasp"]["open"]
    data["grasp_types"]["tripod"]["open"] = {"right": {"FFJ2": 0.1, "THJ4": 0.9}}
    db = parse_database(data, source="templates.toml")
    opened = db.grasp_types["tripod"].open_configurations["right"]
    assert opened["FFJ2"] == 0.1 and opened["THJ4"] == 0.9 and opened["MFJ2"] == 0.0  # omitted joints are 0, as in c
    assert template_from_grasp_type(db.grasp_types["tripod"]).open_configurations["right"]["FFJ2"] == 0.1
    assert not template_from_grasp_type(db.grasp_types["top_grasp"]).open_configurations  # default: c scaled open


def test_grasp_type_holds_with_is_validated_and_used(data):
    from pregrasp.grasp.search import template_from_grasp_type

    pinch = data["grasp_types"]["edge_pinch"]
    pinch["holds_with"] = ["th", "ff"]
    assert has(problems_of(data), "grasp_types.edge_pinch.holds_with[0]", "must be a non-empty list of strings")
    pinch["holds_with"] = [["thumb"], ["ff"]]
    assert has(problems_of(data), "grasp_types.edge_pinch.holds_with[0][0]", "'thumb' is not one of ff, mf, rf, lf, th, palm")
    pinch["holds_with"] = []
    assert has(problems_of(data), "grasp_types.edge_pinch.holds_with", "must be a non-empty list of lists")
    pinch["holds_with"] = [["th"], ["ff", "mf"]]
    db = parse_database(data, source="templates.toml")
    assert template_from_grasp_type(db.grasp_types["edge_pinch"]).holds_with == (("th",), ("ff", "mf"))
    assert "holds_with" not in data["grasp_types"]["top_grasp"]
    assert template_from_grasp_type(db.grasp_types["top_grasp"]).holds_with == ()  # checks no digits


def test_grasp_type_palm_hold_is_validated_and_used(data):
    from pregrasp.grasp.search import template_from_grasp_type

    data["grasp_types"]["power_wrap_horizontal"]["palm_hold"] = [0.05]
    assert has(problems_of(data), "grasp_types.power_wrap_horizontal.palm_hold", "must be a list of 2 numbers (m)")
    data["grasp_types"]["power_wrap_horizontal"]["palm_hold"] = [0.048, 0.064]
    db = parse_database(data, source="templates.toml")
    assert template_from_grasp_type(db.grasp_types["power_wrap_horizontal"]).palm_hold == (0.048, 0.064)
    assert template_from_grasp_type(db.grasp_types["top_grasp"]).palm_hold is None  # a pad grasp
