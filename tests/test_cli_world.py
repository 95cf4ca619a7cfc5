"""End-to-end tests of the world commands: `pregrasp scene`, `pregrasp demo`, bad input."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from pregrasp.cli import main
from pregrasp.world.robot import DEFAULT_DESCRIPTION


def _run(args: list[str], capsys) -> tuple[int, str, str]:
    code = main(args)
    out, err = capsys.readouterr()
    return code, out, err


def test_scene_renders_a_picture(tmp_path, capsys):
    out = tmp_path / "scene.png"
    code, stdout, _ = _run(["scene", "cd", "--pose", "0.75", "-0.35", "0.4", "--out", str(out),
                            "--width", "320", "--height", "240", "--json"], capsys)
    assert code == 0
    payload = json.loads(stdout)
    assert payload["out"] == str(out) and payload["object"] == "cd"
    image = np.asarray(Image.open(out).convert("RGB"), dtype=float)
    assert image.shape == (240, 320, 3)
    assert image.std() > 20.0  # not blank: table, robot, object and sky differ
    assert len(np.unique(image.reshape(-1, 3), axis=0)) > 500


def test_scene_never_overwrites_without_force(tmp_path, capsys):
    out = tmp_path / "scene.png"
    out.write_bytes(b"precious")
    code, _, err = _run(["scene", "cd", "--pose", "0.75", "-0.35", "0", "--out", str(out)], capsys)
    assert code == 2
    assert "exists; pass --force" in err and len(err.strip().splitlines()) == 1
    assert out.read_bytes() == b"precious"


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["cdx", "--pose", "0.75", "-0.35", "0"], "unknown object"),
        (["cd", "--pose", "0.1", "-0.35", "0"], "leaves the table top"),
        (["cd", "--pose", "0.75", "-3", "0"], "leaves the table top"),
        (["cd", "--pose", "0.75", "nan", "0"], "finite"),
        (["cd", "--pose", "0.75", "abc", "0"], "is not a number"),
        (["--mesh", "missing.stl", "--mass", "0.2", "--pose", "0.75", "-0.35", "0"], "missing.stl"),
    ],
)
def test_scene_bad_input(tmp_path, capsys, args, message):
    out = tmp_path / "scene.png"
    code, _, err = _run(["scene", *args, "--out", str(out)], capsys)
    assert code == 2
    assert message in err.lower() or message in err
    assert len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_scene_object_inside_the_robot(tmp_path, capsys):
    """The right hand hangs 0.39 m above the near table edge at home: a 45 cm tall box under it is inside it."""
    import trimesh

    mesh_path = tmp_path / "tall.stl"
    trimesh.creation.box((0.12, 0.12, 0.45)).export(mesh_path)
    out = tmp_path / "scene.png"
    code, _, err = _run(["scene", "--mesh", str(mesh_path), "--mass", "1", "--pose", "0.37", "-0.27", "0", "--out", str(out)], capsys)
    assert code == 2 and "inside the robot" in err
    assert not out.exists()
    code, _, _ = _run(["scene", "--mesh", str(mesh_path), "--mass", "1", "--pose", "0.9", "-0.27", "0", "--out", str(out),
                       "--width", "64", "--height", "48"], capsys)
    assert code == 0


def test_scene_bad_mass_and_units(tmp_path, capsys):
    import trimesh

    mesh_path = tmp_path / "box_mm.stl"
    trimesh.creation.box((100.0, 60.0, 40.0)).export(mesh_path)  # millimetres, read as metres
    out = tmp_path / "scene.png"
    code, _, err = _run(["scene", "--mesh", str(mesh_path), "--mass", "0.3", "--pose", "0.7", "-0.3", "0", "--out", str(out)], capsys)
    assert code == 2 and "--units mm" in err
    code, _, err = _run(["scene", "--mesh", str(mesh_path), "--mass", "-1", "--units", "mm", "--pose", "0.7", "-0.3", "0", "--out", str(out)], capsys)
    assert code == 2 and "--mass" in err
    code, _, _ = _run(["scene", "--mesh", str(mesh_path), "--mass", "0.3", "--units", "mm", "--pose", "0.7", "-0.3", "0",
                       "--out", str(out), "--width", "160", "--height", "120"], capsys)
    assert code == 0 and out.exists()


def test_scene_with_a_broken_robot_description(tmp_path, capsys):
    robot = tmp_path / "robot.toml"
    robot.write_text(DEFAULT_DESCRIPTION.read_text().replace('"robot:panda0_joint4",', '"robot:elbow",', 1))
    out = tmp_path / "scene.png"
    code, _, err = _run(["scene", "cd", "--pose", "0.75", "-0.35", "0", "--out", str(out), "--robot", str(robot)], capsys)
    assert code == 2
    assert "robot.toml: arm.joints names a joint 'robot:elbow'" in err
    assert not out.exists()


def test_missing_output_folder(tmp_path, capsys):
    code, _, err = _run(["scene", "cd", "--pose", "0.75", "-0.35", "0", "--out", str(tmp_path / "no" / "s.png")], capsys)
    assert code == 2 and "does not exist" in err


def test_json_error_is_one_object(tmp_path, capsys):
    code, stdout, _ = _run(["scene", "cdx", "--pose", "0.75", "-0.35", "0", "--out", str(tmp_path / "s.png"), "--json"], capsys)
    assert code == 2
    assert json.loads(stdout)["exit_code"] == 2


def test_console_script_version_and_usage_errors():
    result = subprocess.run([sys.executable, "-m", "pregrasp.cli", "--version"], capture_output=True, text=True)
    assert result.returncode == 0 and result.stdout.startswith("pregrasp ")
    result = subprocess.run([sys.executable, "-m", "pregrasp.cli", "scene", "cd"], capture_output=True, text=True)
    assert result.returncode == 2
    assert "Traceback" not in result.stderr and len(result.stderr.strip().splitlines()) == 1
