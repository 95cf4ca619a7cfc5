"""The weight test of a grasp (grasp/contacts.py `carries_weight`): contact forces within the
finger servos' limits and, per hand, within what its wrist and arm servos can hold."""

from __future__ import annotations

import numpy as np
import pytest

import pregrasp.grasp.contacts as contacts_module
from pregrasp.grasp.contacts import GraspContact, carries_weight
from pregrasp.world.kinematics import SceneQuery
from pregrasp.world.objects import load_library_object
from pregrasp.world.scene import scene_for


def _two_palm_squeeze(query: SceneQuery, reach: float = 0.07) -> list[GraspContact]:
    """Each palm (robot at home), at a point `reach` from its frame toward the fingers, pressing
    toward the other, with the object's centre of mass midway: the weight is carried by friction
    only, and each squeeze loads its wrist."""
    right, left = (query.palm_pose(s).pos + reach * query.palm_pose(s).rot[:, 2] for s in ("right", "left"))
    middle = 0.5 * (right + left)
    # the object's centre of mass midway between the palms (free joint qpos: position first)
    qpos = query.data.qpos[query.scene.object_qpos].copy()
    qpos[:3] += middle - query.data.xipos[query.model.body("object").id]
    query.set_object(qpos)
    out = []
    for side, p, q in (("right", right, left), ("left", left, right)):
        normal = (q - p) / np.linalg.norm(q - p)
        body = query.model.body(query.scene.robot.palm_body(side)).id
        out.append(GraspContact(side, "palm", tuple(p), tuple(normal), 0.0, np.inf, body))
    return out


@pytest.mark.parametrize("name, carried", [("food_container", True), ("water_jug", False)])
def test_wrist_torque_limits_decide_a_two_palm_squeeze(name, carried):
    """With friction 0.3, 0.1 kg is carried; 3.85 kg (37.8 N) is not: each hand's wrist flexion
    servo (2.175 N m, 5 cm of lever along the squeeze) lets its palm press at most 43.9 N, so
    friction carries at most ~2 x 0.3 x 43.9 = 26 N."""
    query = SceneQuery(scene_for(load_library_object(name)))
    query.set_configuration(query.scene.home_configuration())
    assert carries_weight(query, _two_palm_squeeze(query), friction=0.3) is carried


def test_without_servo_limits_the_heavy_squeeze_would_carry(monkeypatch):
    """The same 3.85 kg squeeze with unlimited servos is feasible: the limits are what reject it."""
    query = SceneQuery(scene_for(load_library_object("water_jug")))
    query.set_configuration(query.scene.home_configuration())
    real = contacts_module.arm_servo_limits
    monkeypatch.setattr(contacts_module, "arm_servo_limits", lambda scene, side: (real(scene, side)[0], np.full(len(real(scene, side)[0]), np.inf)))
    assert carries_weight(query, _two_palm_squeeze(query), friction=0.3)


def test_palms_pressing_near_the_wrist_carry_the_jug():
    """The jug between the palms' centres (4 cm from the wrist's flexion axis, where the
    two-handed cylinder grasp rests them) with the hand's friction 1: each palm needs 18.9 N and
    its wrist lets it press ~54 N, so the servo limits allow it."""
    query = SceneQuery(scene_for(load_library_object("water_jug")))
    query.set_configuration(query.scene.home_configuration())
    assert carries_weight(query, _two_palm_squeeze(query, reach=0.04), friction=1.0)
