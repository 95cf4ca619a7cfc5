"""The composed humanoid: joints, actuators, names, description validation."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from pregrasp.errors import RobotDescriptionError
from pregrasp.world.robot import DEFAULT_DESCRIPTION, compose_robot, load_description

SHADOW_JOINTS = {
    "WRJ1", "WRJ0", "FFJ3", "FFJ2", "FFJ1", "FFJ0", "MFJ3", "MFJ2", "MFJ1", "MFJ0",
    "RFJ3", "RFJ2", "RFJ1", "RFJ0", "LFJ4", "LFJ3", "LFJ2", "LFJ1", "LFJ0",
    "THJ4", "THJ3", "THJ2", "THJ1", "THJ0",
}


def test_humanoid_has_two_7dof_arms_and_shadow_hands(robot, box_scene):
    model = box_scene.model
    assert robot.sides == ("right", "left")
    for side in robot.sides:
        arm = robot.arm_joints(side)
        assert len(arm) == 7
        hand = robot.hand_joints(side)
        assert len(hand) == 24
        assert {robot.hand_local_name(side, j) for j in hand} == SHADOW_JOINTS
        for name in arm + hand:
            assert model.joint(name).type == mujoco.mjtJoint.mjJNT_HINGE
    # 7 + 7 arm joints, 2 x 24 hand joints, the object's free joint.
    assert model.njnt == 14 + 48 + 1
    # Position servos: 7 per arm, the Shadow Hand's 20 per hand (J0 is tendon-coupled to J1).
    assert model.nu == 14 + 40
    targets = {model.joint(model.actuator_trnid[a, 0]).name for a in range(model.nu) if model.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT}
    for side in robot.sides:
        assert set(robot.arm_joints(side)) <= targets
    assert np.all(model.actuator_biastype == mujoco.mjtBias.mjBIAS_AFFINE)  # position servos


def test_named_frames_exist(robot, box_scene):
    model = box_scene.model
    for side in robot.sides:
        assert model.body(robot.palm_body(side)).id > 0
        assert model.body(robot.shoulder_body(side)).id > 0
        assert set(robot.fingertip_sites(side)) == {"th", "ff", "mf", "rf", "lf"}
        for site in robot.fingertip_sites(side).values():
            assert model.site(site).id >= 0
        assert len(robot.finger_joints(side, "lf")) == 5
        assert len(robot.finger_joints(side, "th")) == 5


def test_arm_servo_gains_from_description(robot, box_scene):
    model = box_scene.model
    act = model.actuator("right/robot:panda0_joint1/servo")
    assert act.gainprm[0] == pytest.approx(870.0)
    assert act.forcerange[1] == pytest.approx(87.0)
    finger = model.actuator("right/hand/robot0:A_FFJ2")
    assert finger.gainprm[0] == pytest.approx(robot.description.hand.finger_kp)
    assert finger.biasprm[1] == pytest.approx(-robot.description.hand.finger_kp)


def test_gravity_compensation_holds_the_arm(box_scene):
    """With servos at the home pose and gravity compensation the arms do not sag (< 2 mrad in 1 s)."""
    model, data = box_scene.model, box_scene.new_data()
    home = box_scene.home_configuration()
    for a in range(model.nu):
        joint = model.actuator_trnid[a, 0]
        if model.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT:
            data.ctrl[a] = data.qpos[model.jnt_qposadr[joint]]
    data.qpos[box_scene.object_qpos] = [1.0, 0.5, 0.745, 1, 0, 0, 0]
    for _ in range(500):
        mujoco.mj_step(model, data)
    arm = [i for i, n in enumerate(box_scene.joint_names) if "panda0_joint" in n]
    drift = np.abs(data.qpos[box_scene.qpos_index][arm] - home[arm])
    assert drift.max() < 2e-3


def _write_variant(tmp_path: Path, old: str, new: str) -> Path:
    text = DEFAULT_DESCRIPTION.read_text()
    assert old in text
    path = tmp_path / "robot.toml"
    path.write_text(text.replace(old, new, 1))
    return path


def test_description_missing_joint(tmp_path):
    path = _write_variant(tmp_path, '"robot:panda0_joint7",', '"robot:panda0_joint9",')
    with pytest.raises(RobotDescriptionError, match=r"robot.toml: arm.joints names a joint 'robot:panda0_joint9'"):
        compose_robot(load_description(path))


def test_description_missing_model_file(tmp_path):
    text = DEFAULT_DESCRIPTION.read_text()
    start = text.index('mjcf = """', text.index("[arm]"))
    end = text.index('"""', start + 10) + 3
    path = tmp_path / "robot.toml"
    path.write_text(text[:start] + 'file = "{here}/no_such_arm.xml"' + text[end:])
    with pytest.raises(RobotDescriptionError, match=r"arm.file: model file '.*no_such_arm.xml' does not exist"):
        compose_robot(load_description(path))


def test_description_unknown_field_and_missing_field(tmp_path):
    path = _write_variant(tmp_path, "finger_kp = 5.0", "finger_kp = 5.0\nfinger_kq = 3.0")
    with pytest.raises(RobotDescriptionError, match=r"hand.finger_kq is not a known field"):
        load_description(path)
    path = _write_variant(tmp_path, 'palm_body = "robot0:palm"', "")
    with pytest.raises(RobotDescriptionError, match=r"hand.palm_body is missing"):
        load_description(path)


def test_description_missing_file_and_bad_toml(tmp_path):
    with pytest.raises(RobotDescriptionError, match="does not exist"):
        load_description(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("name = [unclosed")
    with pytest.raises(RobotDescriptionError, match="bad.toml: not valid TOML"):
        load_description(bad)


def test_description_wrong_length(tmp_path):
    path = _write_variant(tmp_path, "kp = [870.0, 870.0, 870.0, 870.0, 120.0, 120.0, 120.0]", "kp = [870.0]")
    with pytest.raises(RobotDescriptionError, match=r"arm.kp must have 7 entries, not 1"):
        load_description(path)
