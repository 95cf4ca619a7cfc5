"""Phase 2 end to end: database preshapes adapted on real objects; unreachable poses; 2c; the command."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import trimesh
from PIL import Image

from pregrasp.adapt.database import adaptation_config, category_inputs, scene_anchors
from pregrasp.adapt.preshapes import PreshapeAdapter, adapt_preshapes, turned_box
from pregrasp.cli import main
from pregrasp.knowledge.loader import load_database
from pregrasp.world.objects import load_library_object
from pregrasp.world.scene import TablePose, scene_for


@pytest.fixture(scope="module")
def db():
    return load_database()


def _adapt(db, name: str, category: str, pose: TablePose, **config):
    scene = scene_for(load_library_object(name))
    adapter = PreshapeAdapter(scene, dataclasses.replace(adaptation_config(db), **config))
    return scene, adapter, adapt_preshapes(scene, pose, category_inputs(db, db.categories[category], scene, pose), adapter=adapter)


def test_light_box_preshapes_touch_the_stapler(db):
    _, _, result = _adapt(db, "stapler", "light_box", TablePose(0.70, -0.40, 0.5))
    assert result.adapted, result.counts
    best = result.best
    assert best.score.total >= db.rating.qp_threshold
    assert best.n_contacts >= 3 and best.constraints_ok
    scores = [a.score.total for a in result.adapted]
    assert scores == sorted(scores, reverse=True)
    for hand in best.hands:
        for contact in hand.contacts:
            if contact.in_contact:
                assert abs(contact.distance) <= 1e-3


def test_terms_add_up_to_the_score(db):
    _, _, result = _adapt(db, "dictionary", "heavy_box", TablePose(0.62, -0.30, -0.4))
    for a in result.adapted:
        terms = a.score.as_dict()
        assert sum(terms.values()) == pytest.approx(a.score.total)
        assert terms["contacts"] == pytest.approx(db.rating.alpha[0] * a.n_contacts)
        assert terms["constraints"] == pytest.approx(db.rating.alpha[2] * a.constraints_ok)


def test_unreachable_pose_is_discarded_before_adaptation(db):
    # the far left corner of the table: 1.6 m from the right shoulder
    _, _, result = _adapt(db, "cd", "flat", TablePose(1.30, 0.90, 0.0))
    assert result.adapted == ()
    assert result.counts.get("adapted", 0) == 0
    assert result.counts["unreachable"] + result.counts.get("duplicates", 0) == result.counts["starting_poses"]


def test_degenerate_objects(db):
    for name, category, pose in [("credit_card", "flat", TablePose(0.6, -0.4, 0.3)), ("baseball_bat", "light_box", TablePose(0.75, -0.35, 0.2))]:
        _, _, result = _adapt(db, name, category, pose)
        for a in result.adapted + result.rejected:
            assert np.isfinite(a.score.total)
            assert all(np.isfinite(c.distance) for h in a.hands for c in h.contacts)
        assert result.adapted, name


def test_new_starting_poses_move_the_hand_to_the_surface(db):
    """2c: with the threshold out of reach, the hand is moved toward its fingertips' closest
    points and adapted again; the retried adaptation is no farther from the object."""
    scene, adapter, result = _adapt(db, "stapler", "light_box", TablePose(0.70, -0.40, 0.5), threshold=1e6)
    assert result.adapted == ()
    rejected = result.rejected[0]
    pose = TablePose(0.70, -0.40, 0.5)
    by_name = {p.name: p for p in category_inputs(db, db.categories["light_box"], scene, pose)}
    shifted = dataclasses.replace(rejected, hands=tuple(
        dataclasses.replace(h, contacts=tuple(dataclasses.replace(c, in_contact=False) for c in h.contacts)) for h in rejected.hands
    ))
    counts: dict[str, int] = {}
    retried = adapter.new_starting_pose(by_name[rejected.name], shifted, pose, counts)
    assert retried is not None and retried.new_start
    assert counts["adapted"] >= 1
    assert not np.allclose(retried.hands[0].contact_pose.pos, rejected.hands[0].contact_pose.pos)


def test_a_preshape_nowhere_placeable_is_tried_in_the_boxs_other_labelling(db):
    """The jug (square 0.15 m footprint) far out at yaw -1.19: in its box's first labelling the
    far-side finger pull puts the palm 0.84-0.88 m out from the right shoulder, where no
    starting pose can be placed; with the box's x and y axes swapped (the frame turned 90°, the
    same box) the far side is a face the arm reaches, and the pull adapts with pads touching."""
    pose = TablePose(0.7329, -0.3696, -1.1923)
    scene = scene_for(load_library_object("water_jug"))
    adapter = PreshapeAdapter(scene, adaptation_config(db))
    by_name = {p.name: p for p in category_inputs(db, db.categories["cylinder"], scene, pose)}
    preshape = by_name["canister_fingers_far_side"]
    first = adapter._adapt_starting_poses(preshape, pose, {}, turn=0.0)
    assert first == []
    counts: dict[str, int] = {}
    adapted = adapter.adapt_preshape(preshape, pose, counts)
    assert counts["frame_turns"] == 1 and counts["adapted"] >= 1
    best = max(adapted, key=lambda a: a.score.total)
    assert best.score.total >= db.rating.qp_threshold and best.n_contacts >= 3
    # the turned labelling's far side faces +90° from the first one's: the palm sits across the
    # object's other axis (object frame y of the first labelling is x of the turned one)
    turned = adapter.poses_of(preshape.hands[0], pose, turn=np.pi / 2)
    assert any(np.allclose(best.hands[0].nominal_pose.pos, p.nominal.pos) for p in turned)
    # a preshape placeable in the first labelling is not tried in the other
    counts = {}
    adapter.adapt_preshape(by_name["pot_rim_fingertips"], pose, counts)
    assert "frame_turns" not in counts


def test_a_far_side_pull_out_of_reach_in_both_labellings_hooks_the_objects_diagonal(db):
    """The jug at Table 2's pose 0, 0.80 m out to the right of the right shoulder: its far faces
    in either labelling lie beyond the arm's reach (no far-side pull placeable), and so does the
    far corner of the frame turned 45° (its box 0.196 m across); turned 135°, the template's far
    side is the jug's outer side, which the arm reaches over from above: the fingers hook it
    there (pads touching, Q_p above the threshold), to pull it toward the body."""
    pose = TablePose(0.6822, -0.6763, -2.8841)
    scene = scene_for(load_library_object("water_jug"))
    adapter = PreshapeAdapter(scene, adaptation_config(db))
    preshape = {p.name: p for p in category_inputs(db, db.categories["cylinder"], scene, pose)}["canister_fingers_far_side"]
    for turn in (0.0, np.pi / 2):
        assert adapter._adapt_starting_poses(preshape, pose, {}, turn=turn) == []
    counts: dict[str, int] = {}
    adapted = adapter.adapt_preshape(preshape, pose, counts)
    assert counts["frame_turns"] == 3  # placed at the last turn, 135°
    best = max(adapted, key=lambda a: a.score.total)
    assert best.score.total >= db.rating.qp_threshold and best.n_contacts >= 3
    # every pad on the jug's outer half (right of its centre, away from the body), 4-8 cm out
    pads = np.array([c.object_point for c in best.hands[0].contacts if c.in_contact])
    assert np.all(pads[:, 1] < pose.y - 0.04)


def test_turned_box_of_a_rectangle():
    """A 0.2 x 0.1 x 0.05 box: turned 90° the same box with x and y swapped; turned 45° a square
    of side (0.2 + 0.1)/√2; an object whose mesh is off its frame's origin keeps its box centre."""
    box = trimesh.creation.box((0.2, 0.1, 0.05))
    pose = TablePose(0.5, -0.2, 0.3)
    dims, centre = turned_box(box.vertices, pose, 0.0)
    assert dims == pytest.approx((0.2, 0.1, 0.05)) and centre == pose
    dims, centre = turned_box(box.vertices, pose, np.pi / 2)
    assert dims == pytest.approx((0.1, 0.2, 0.05))
    assert (centre.x, centre.y, centre.yaw) == pytest.approx((0.5, -0.2, 0.3 + np.pi / 2))
    dims, _ = turned_box(box.vertices, pose, np.pi / 4)
    assert dims == pytest.approx((0.3 / np.sqrt(2), 0.3 / np.sqrt(2), 0.05))
    shifted = box.vertices + [0.1, 0.0, 0.0]  # the box's centre at x = 0.1 in the object frame
    _, centre = turned_box(shifted, TablePose(0.0, 0.0, np.pi / 2), np.pi / 4)  # object x axis along world y
    assert (centre.x, centre.y) == pytest.approx((0.0, 0.1))


def test_scene_anchors_read_off_the_robot():
    anchors = scene_anchors(scene_for(load_library_object("cd")))
    assert anchors.table_near_edge_x == pytest.approx(0.30)
    assert anchors.right_shoulder_y == pytest.approx(-0.25, abs=1e-6)
    assert anchors.left_shoulder_y == pytest.approx(0.25, abs=1e-6)


def test_adapt_command_json_and_render(tmp_path, capsys):
    out = tmp_path / "best.png"
    code = main(["adapt", "stapler", "--pose", "0.7", "-0.4", "0.5", "--json", "--render", str(out)])
    payload = json.loads(capsys.readouterr().out)
    assert code == 0
    assert payload["category"] == "light_box"
    items = payload["preshapes"]
    assert items and [i["score"] for i in items] == sorted((i["score"] for i in items), reverse=True)
    for item in items:
        assert {"name", "score", "terms", "contacts", "hand_pose"} <= set(item)
        assert set(item["terms"]) == {"contacts", "region", "constraints", "joint_limits"}
        assert len(item["hand_pose"]["right"]["pos"]) == 3 and len(item["hand_pose"]["right"]["quat"]) == 4
    assert np.asarray(Image.open(out)).std() > 10


def test_adapt_command_out_of_reach_is_a_result(capsys):
    code = main(["adapt", "cd", "--pose", "1.3", "0.9", "0", "--json"])
    payload = json.loads(capsys.readouterr().out)
    assert code == 1
    assert payload["preshapes"] == [] and payload["reason"] == "no reachable starting pose"


def test_adapt_command_bad_input(tmp_path, capsys):
    assert main(["adapt", "cd", "--pose", "0.1", "0", "0"]) == 2
    assert "leaves the table top" in capsys.readouterr().err
    existing = tmp_path / "x.png"
    existing.write_bytes(b"keep")
    assert main(["adapt", "cd", "--pose", "0.7", "-0.4", "0", "--render", str(existing)]) == 2
    assert existing.read_bytes() == b"keep"
