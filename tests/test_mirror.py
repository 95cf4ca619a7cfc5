"""The left Shadow Hand is the exact mirror image of the right one."""

from __future__ import annotations

import numpy as np

from pregrasp.world.kinematics import SceneQuery


def _tips_in_palm(query: SceneQuery, side: str) -> np.ndarray:
    palm = query.palm_pose(side)
    tips = query.fingertip_positions(side)
    return np.array([palm.rot.T @ (tips[f] - palm.pos) for f in sorted(tips)])


def test_fingertips_mirror_for_random_hand_configurations(robot, box_scene, rng):
    query = SceneQuery(box_scene)
    names = box_scene.joint_names
    limits = box_scene.joint_range()
    reflect = np.array([-1.0, 1.0, 1.0])
    for _ in range(10):
        q = box_scene.home_configuration()
        local = {}
        for side in robot.sides:
            for joint in robot.hand_joints(side):
                i = names.index(joint)
                key = robot.hand_local_name(side, joint)
                if key not in local:
                    local[key] = rng.uniform(*limits[i])
                q[i] = local[key]
        query.set_configuration(q)
        right = _tips_in_palm(query, "right")
        left = _tips_in_palm(query, "left")
        np.testing.assert_allclose(left, right * reflect, atol=1e-9)
        # the thumb is on +x of the right palm and on -x of the left palm
        assert right[sorted(robot.fingertip_sites("right")).index("th"), 0] > 0.0


def test_hand_masses_equal(robot, box_scene):
    model = box_scene.model
    def hand_mass(side: str) -> float:
        root = model.body_parentid[model.body(robot.palm_body(side)).id]
        return float(model.body_subtreemass[root])
    assert hand_mass("left") == hand_mass("right") > 0.5
