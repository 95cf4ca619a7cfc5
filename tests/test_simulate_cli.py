"""`pregrasp simulate` (issue 6): verdict as JSON, videos, and bad input before anything runs."""

from __future__ import annotations

import json

import imageio.v2 as imageio
import numpy as np
import pytest

from pregrasp.cli import main
from pregrasp.knowledge.loader import load_database
from pregrasp.planner import Planner
from pregrasp.sim.run_plan import execute_plan
from pregrasp.world.objects import load_library_object
from pregrasp.world.scene import TablePose, scene_for

BOX_IN_FRONT = TablePose(0.664, -0.125, 0.27)  # a §6.1 pose: the food container, grasped with two hands


@pytest.fixture(scope="module")
def box_plan(tmp_path_factory):
    scene = scene_for(load_library_object("food_container"))
    plan = Planner(scene, load_database()).plan(BOX_IN_FRONT, "pregrasp", seed=0)
    assert plan.success, plan.failure
    return scene, plan, plan.save(tmp_path_factory.mktemp("plans") / "plan.json")


def test_simulate_json_has_the_verdict_fields(box_plan, capsys):
    _, plan, path = box_plan
    code = main(["simulate", str(path), "--no-disturbance", "--json"])
    payload = json.loads(capsys.readouterr().out)
    for key in ("slide_ok", "lifted", "held", "disturbance_ok", "lift_height_m", "object_final_pose", "success"):
        assert key in payload
    assert isinstance(payload["slide_ok"], bool) == plan.slid  # null when the plan makes no slide
    assert code == (0 if payload["success"] else 1)
    assert len(payload["object_final_pose"]) == 7


def test_video_has_one_frame_per_tenth_recorded_sample_and_is_not_blank(box_plan, tmp_path, capsys):
    scene, plan, path = box_plan
    samples = []
    execute_plan(scene, plan, disturbance=False, observer=lambda phase, data: samples.append(phase))
    out = tmp_path / "run.gif"
    main(["simulate", str(path), "--no-disturbance", "--video", str(out)])
    assert f"video: {out}" in capsys.readouterr().out
    frames = imageio.mimread(out)
    assert len(frames) == (len(samples) + 9) // 10  # every 10th sample of 10 ms: 10 frames per simulated second
    first, last = np.asarray(frames[0], dtype=float), np.asarray(frames[-1], dtype=float)
    assert first.std() > 10.0  # a picture, not a flat colour
    assert np.abs(first - last).mean() > 1.0  # the robot moved


def test_bad_input_is_refused_before_anything_runs(box_plan, tmp_path, capsys):
    _, _, path = box_plan
    missing_folder = tmp_path / "nowhere" / "run.mp4"
    assert main(["simulate", str(path), "--video", str(missing_folder)]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert main(["simulate", str(path), "--kinematic"]) == 2
    assert "pass --closed-loop too" in capsys.readouterr().err
    data = json.loads(path.read_text())
    data["phases"][-1]["trajectory"]["positions"][2][0] = float("nan")
    nan = tmp_path / "nan.json"
    nan.write_text(json.dumps(data).replace("NaN", "NaN"))
    assert main(["simulate", str(nan)]) == 2
    assert "nan" in capsys.readouterr().err.lower()
    other = tmp_path / "other_robot.json"
    other.write_text(path.read_text().replace('"robot": "humanoid_panda_shadow"', '"robot": "another_robot"'))
    assert main(["simulate", str(other)]) == 2
    assert "another_robot" in capsys.readouterr().err
    unknown_object = tmp_path / "other_object.json"
    unknown_object.write_text(path.read_text().replace('"object": "food_container"', '"object": "no_such_object"'))
    assert main(["simulate", str(unknown_object)]) == 2
    assert "no_such_object" in capsys.readouterr().err
