"""Finger contact adaptation (§4.4, Fig. 4 left) on the real Shadow Hand."""

from __future__ import annotations

import numpy as np

from pregrasp.adapt.fingers import adapt_fingers
from pregrasp.world.kinematics import Pose, SceneQuery, arm_ik, finger_chains
from pregrasp.world.scene import TablePose
from tests.conftest import BOX_EXTENTS

PALM_DOWN_FINGERS_FORWARD = np.column_stack([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])


def _light_box_preshape(chains) -> dict[str, float]:
    """Fingers slightly curled, thumb neutral: the hand hovering over a box to press on it."""
    values = {}
    for chain in chains:
        for joint in chain.joints:
            local = joint.rsplit(":", 1)[-1]
            values[joint] = 0.3 if local[2:] in ("J2", "J1", "J0") and not local.startswith("TH") else 0.0
    return values


def _place_hand_above_box(box_scene, height: float):
    query = SceneQuery(box_scene)
    pose = TablePose(0.60, -0.35, 0.0)
    query.set_object(pose)
    top = box_scene.table.top_z + BOX_EXTENTS[2]
    ik = arm_ik(box_scene.robot, "right")
    result = ik.solve(Pose(np.array([pose.x - 0.10, pose.y, top + height]), PALM_DOWN_FINGERS_FORWARD), restarts=10)
    assert result.success
    query.set_arm("right", result.q)
    return query, top


def test_fingers_reach_the_box_top(box_scene):
    query, top = _place_hand_above_box(box_scene, 0.05)
    chains = finger_chains(box_scene, "right")
    before = {t.finger: t.distance for t in query.fingertip_distances("right")}
    assert min(before.values()) > 0.005  # the template does not already touch
    result = adapt_fingers(query, chains, _light_box_preshape(chains))
    touching = [c for c in result.contacts if c.in_contact]
    assert len(touching) >= 3
    for c in touching:
        assert abs(c.distance) <= 2e-3
        assert abs(c.object_point[2] - top) < 2e-3 or abs(abs(c.object_point[1] + 0.35) - BOX_EXTENTS[1] / 2) < 2e-3 \
            or abs(abs(c.object_point[0] - 0.60) - BOX_EXTENTS[0] / 2) < 2e-3  # on a face of the box
    # the state in the query is the adapted hand
    after = {t.finger: t.distance for t in query.fingertip_distances("right")}
    for c in result.contacts:
        assert after[c.finger] == c.distance


def test_adaptation_respects_limits_and_coupling(box_scene):
    query, _ = _place_hand_above_box(box_scene, 0.05)
    chains = finger_chains(box_scene, "right")
    result = adapt_fingers(query, chains, _light_box_preshape(chains))
    for chain in chains:
        q = np.array([result.joint_values[j] for j in chain.joints])
        assert np.all(q >= chain.limits[:, 0] - 1e-9) and np.all(q <= chain.limits[:, 1] + 1e-9)
        for follower, leader, ratio in chain.couplings:
            assert q[follower] == np.clip(ratio * q[leader], *chain.limits[follower]) or abs(q[follower] - ratio * q[leader]) < 1e-9


def test_far_object_stops_at_limits_without_contact(box_scene):
    query, _ = _place_hand_above_box(box_scene, 0.30)  # 30 cm above: out of the fingers' reach
    chains = finger_chains(box_scene, "right")
    result = adapt_fingers(query, chains, _light_box_preshape(chains))
    assert result.n_contacts == 0
    assert all(c.distance > 0.05 for c in result.contacts)


def test_inactive_fingers_keep_the_template(box_scene):
    query, _ = _place_hand_above_box(box_scene, 0.05)
    chains = finger_chains(box_scene, "right")
    start = _light_box_preshape(chains)
    result = adapt_fingers(query, chains, start, active=["ff"])
    for chain in chains:
        template = chain.expand(np.array([start[j] for j in chain.joints])[chain.free])
        adapted = np.array([result.joint_values[j] for j in chain.joints])
        if chain.name == "ff":
            assert not np.allclose(adapted, template)
        else:
            np.testing.assert_allclose(adapted, template, atol=1e-12)
