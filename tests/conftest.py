"""Shared fixtures: real robot and scene models, built once per test session."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
import pytest  # noqa: E402
import trimesh  # noqa: E402

from pregrasp.world.objects import ObjectModel  # noqa: E402
from pregrasp.world.robot import load_robot  # noqa: E402
from pregrasp.world.scene import scene_for  # noqa: E402

BOX_EXTENTS = (0.20, 0.10, 0.05)


@pytest.fixture(scope="session")
def robot():
    return load_robot()


@pytest.fixture(scope="session")
def box_object() -> ObjectModel:
    """A 20 × 10 × 5 cm, 0.4 kg box (known geometry for distance tests)."""
    mesh = trimesh.creation.box(BOX_EXTENTS)
    return ObjectModel(name="test_box", mesh=mesh, mass=0.4, convex_parts=(mesh,))


@pytest.fixture(scope="session")
def box_scene(robot, box_object):
    return scene_for(box_object, robot)


@pytest.fixture()
def rng():
    return np.random.default_rng(1234)
