"""Arm motion planning on the real scene: straight segments, RRT-Connect around a wall,
resolution, determinism (in one process and across processes), failures as values, timing
within limits, and the JointTrajectory value type."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh

from pregrasp.motion import (
    JointTrajectory,
    SubspaceChecker,
    acceleration_limits,
    plan_motion,
    plan_path,
    time_parametrize,
    velocity_limits,
)
from pregrasp.motion.shortcut import remove_collinear
from pregrasp.motion.validity import coarse_to_fine
from pregrasp.world.kinematics import Pose, SceneQuery, arm_ik
from pregrasp.world.objects import ObjectModel
from pregrasp.world.robot import load_robot
from pregrasp.world.scene import Scene, TablePose, scene_for

ROOT = Path(__file__).resolve().parents[1]
WALL_EXTENTS = (0.40, 0.08, 0.45)  # a wall along x, thin in y, taller than the hand hangs
WALL_POSE = TablePose(0.70, -0.35, 0.0)
FAR_POSE = TablePose(1.10, 0.60, 0.0)  # the small test box, out of the right hand's way
HALF_STEP = 0.0025  # m: twice the default resolution (5 mm)


def _palm_down() -> np.ndarray:
    """Palm frame with the fingers pointing down and the palm facing the robot."""
    return np.column_stack([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])


def _right_arm(robot, x: float, y: float, height: float, seed: np.ndarray | None = None) -> np.ndarray:
    """IK joints of the right arm with the palm at (x, y, table top + height), fingers down."""
    result = arm_ik(robot, "right").solve(Pose(np.array([x, y, 0.72 + height]), _palm_down()), seed=seed, restarts=8)
    assert result.success, result
    return result.q


def _query(scene: Scene, pose: TablePose, robot, q_right: np.ndarray) -> SceneQuery:
    query = SceneQuery(scene)
    query.set_object(pose)
    query.set_arm("right", q_right)
    return query


def _wall_scene(robot) -> Scene:
    mesh = trimesh.creation.box(WALL_EXTENTS)
    return scene_for(ObjectModel(name="test_wall", mesh=mesh, mass=2.0, convex_parts=(mesh,)), robot)


def _wall_problem(robot) -> tuple[SceneQuery, tuple[str, ...], np.ndarray, np.ndarray]:
    """The right hand 25 cm above the table on either side of the wall (y = −0.60 and −0.10)."""
    start = _right_arm(robot, 0.60, -0.60, 0.25)
    goal = _right_arm(robot, 0.60, -0.10, 0.25)
    return _query(_wall_scene(robot), WALL_POSE, robot, start), robot.ik_joints("right"), start, goal


def _wall_plan(seed: int) -> dict[str, list]:
    """The wall motion planned from scratch (also run in a subprocess by the determinism test)."""
    robot = load_robot()
    query, names, start, goal = _wall_problem(robot)
    result = plan_motion(query, names, start, goal, seed=seed, time_limit=5.0)
    assert result.success, result.reason
    return {
        "raw": result.path.waypoints.tolist(),
        "waypoints": result.waypoints.tolist(),
        "positions": result.trajectory.positions.tolist(),
    }


def _print_wall_plan(seed: int) -> None:
    print(json.dumps(_wall_plan(seed)))


@pytest.fixture(scope="module")
def wall():
    robot = load_robot()
    return _wall_problem(robot)


@pytest.fixture(scope="module")
def free(robot, box_scene):
    """Two collision-free right-arm configurations above the table with a free segment between."""
    start = _right_arm(robot, 0.55, -0.45, 0.25)
    goal = _right_arm(robot, 0.75, -0.20, 0.35)
    return _query(box_scene, FAR_POSE, robot, start), robot.ik_joints("right"), start, goal


# --------------------------------------------------------------------------------------------
# Planning


def test_free_motion_is_the_straight_segment(free):
    query, names, start, goal = free
    before = query.configuration()
    result = plan_path(query, names, start, goal)
    np.testing.assert_array_equal(query.configuration(), before)  # the query is left as it was
    assert result.success, result.reason
    assert result.method == "straight"
    np.testing.assert_array_equal(result.waypoints, np.stack([start, goal]))
    checker = SubspaceChecker(query, names)
    assert result.collision_checks == checker.steps(start, goal) + 2  # the segment, start and goal
    assert SubspaceChecker(query, names, max_step=HALF_STEP).path_valid(result.waypoints)


def test_motion_around_a_wall_needs_rrt_connect(wall):
    query, names, start, goal = wall
    checker = SubspaceChecker(query, names)
    assert checker.is_valid(start) and checker.is_valid(goal)
    assert not checker.segment_valid(start, goal), "the straight segment must go through the wall"
    result = plan_path(query, names, start, goal, seed=1, time_limit=5.0)
    assert result.success, result.reason
    assert result.method == "rrtconnect"
    assert len(result.waypoints) >= 3
    np.testing.assert_array_equal(result.waypoints[0], start)
    np.testing.assert_array_equal(result.waypoints[-1], goal)
    assert SubspaceChecker(query, names, max_step=HALF_STEP).path_valid(result.waypoints)


def test_a_path_planned_with_a_clearance_keeps_it_along_the_whole_smoothed_motion(wall):
    """Around the wall with 2 cm to spare: every sample of the smoothed path, at half the step,
    keeps the robot 2 cm from the wall; a start nearer than that is refused, naming the gap."""
    query, names, start, goal = wall
    result = plan_motion(query, names, start, goal, seed=1, time_limit=5.0, object_clearance=0.02)
    assert result.success, result.reason
    assert SubspaceChecker(query, names, max_step=HALF_STEP, object_clearance=0.02).path_valid(result.waypoints)
    assert SubspaceChecker(query, names, max_step=HALF_STEP, object_clearance=0.02).path_valid(result.trajectory.positions)
    checker = SubspaceChecker(query, names)
    near = next(q for q in (start + (goal - start) * k / 50 for k in range(50)) if not SubspaceChecker(query, names, object_clearance=0.02).is_valid(q))
    assert checker.is_valid(near)  # free, only too near
    refused = plan_path(query, names, near, goal, object_clearance=0.02)
    assert not refused.success and refused.reason.startswith("start configuration is invalid") and "mm apart" in refused.reason
    assert refused.invalid_endpoint == "start"
    with pytest.raises(ValueError, match="object_clearance"):
        SubspaceChecker(query, names, object_clearance=-0.01)


def test_smoothed_paths_are_valid_at_half_the_step_and_shorter(wall):
    query, names, start, goal = wall
    fine = SubspaceChecker(query, names, max_step=HALF_STEP)
    for seed in range(3):
        result = plan_motion(query, names, start, goal, seed=seed, time_limit=5.0)
        assert result.success, result.reason
        assert fine.path_valid(result.waypoints), f"seed {seed}: the smoothed path collides at half the step"
        raw, smooth = result.path.waypoints, result.waypoints
        length = lambda w: float(np.linalg.norm(np.diff(w, axis=0), axis=1).sum())  # noqa: E731
        assert length(smooth) <= length(raw) + 1e-9
        samples = result.trajectory.positions[:: max(1, len(result.trajectory.positions) // 50)]
        for q in samples:  # the timed trajectory follows the checked segments
            assert fine.is_valid(q)


def _largest_fingertip_step(query: SceneQuery, checker: SubspaceChecker, a: np.ndarray, b: np.ndarray, sides: tuple[str, ...]) -> float:
    """The farthest any fingertip of `sides` moves between two of the checker's samples of a → b."""
    n = checker.steps(a, b)
    tips = []
    for k in range(n + 1):
        query.set_configuration(checker.full(a + k / n * (b - a)))
        tips.append([p for side in sides for p in query.fingertip_positions(side).values()])
    return float(np.linalg.norm(np.diff(np.array(tips), axis=0), axis=2).max())


def test_resolution_bounds_fingertip_motion_between_checks(robot, free):
    """No fingertip (the points farthest from the shoulder) moves more than the step."""
    query, names, _, _ = free
    checker = SubspaceChecker(query, names)
    lo, hi = checker.limits[:, 0], checker.limits[:, 1]
    rng = np.random.default_rng(7)
    worst = 0.0
    for _ in range(12):
        a = lo + (hi - lo) * rng.uniform(0.1, 0.9, len(lo))
        b = lo + (hi - lo) * rng.uniform(0.1, 0.9, len(lo))
        worst = max(worst, _largest_fingertip_step(query, checker, a, b, ("right",)))
    checker.restore()
    assert worst <= checker.max_step
    assert worst >= 0.2 * checker.max_step, f"the bound is very loose: fingertips move ≤ {worst * 1000:.2f} mm per step"


def test_resolution_of_both_arms_and_hands_bounds_every_fingertip_by_its_own_branch(robot, free):
    """Both arms with their wrists and fingers moving at once: the steps are set by the branch
    of the kinematic tree that moves most (`lever_paths`: an arm and one of its fingers), not by
    the sum over both arms and all fingers, and still no fingertip of either hand moves more than
    the step between two samples; the two arms need no more steps together than the faster one."""
    query = free[0]
    sides = ("right", "left")
    names = [n for side in sides for n in (*robot.ik_joints(side), *robot.finger_joints(side))]
    checker = SubspaceChecker(query, names)
    right = SubspaceChecker(query, [n for n in names if n in (*robot.ik_joints("right"), *robot.finger_joints("right"))])
    left = SubspaceChecker(query, [n for n in names if n not in right.joint_names])
    lo, hi = checker.limits[:, 0], checker.limits[:, 1]
    rng = np.random.default_rng(11)
    worst = 0.0
    for _ in range(6):
        a = lo + (hi - lo) * rng.uniform(0.3, 0.7, len(lo))
        b = a + (hi - lo) * rng.uniform(-0.1, 0.1, len(lo))
        n = checker.steps(a, b)
        split = len(right.joint_names)
        assert n == max(right.steps(a[:split], b[:split]), left.steps(a[split:], b[split:]))
        assert n < int(np.ceil(float(np.dot(checker.lever, np.abs(b - a))) / checker.max_step))  # tighter than the sum
        worst = max(worst, _largest_fingertip_step(query, checker, a, b, sides))
    checker.restore()
    assert worst <= checker.max_step
    assert worst >= 0.2 * checker.max_step, f"the bound is very loose: fingertips move ≤ {worst * 1000:.2f} mm per step"


def test_coarse_to_fine_order_is_a_permutation_starting_at_the_end():
    for n in (1, 2, 7, 64, 100):
        order = coarse_to_fine(n)
        assert order[0] == n
        assert sorted(order.tolist()) == list(range(1, n + 1))
    assert coarse_to_fine(8).tolist()[:3] == [8, 4, 2]


def test_remove_collinear_keeps_corners_only():
    path = np.array([[0.0, 0.0], [0.5, 0.0], [0.5, 0.0], [1.0, 0.0], [1.0, 1.0], [1.0, 2.0]])
    np.testing.assert_array_equal(remove_collinear(path), [[0.0, 0.0], [1.0, 0.0], [1.0, 2.0]])


# --------------------------------------------------------------------------------------------
# Determinism


def test_same_seed_same_path_and_trajectory(wall):
    query, names, start, goal = wall
    first = plan_motion(query, names, start, goal, seed=3, time_limit=5.0)
    other = plan_motion(query, names, start, goal, seed=4, time_limit=5.0)
    again = plan_motion(query, names, start, goal, seed=3, time_limit=5.0)
    assert first.success and again.success and other.success
    assert first.path.method == "rrtconnect"
    np.testing.assert_array_equal(first.path.waypoints, again.path.waypoints)
    np.testing.assert_array_equal(first.waypoints, again.waypoints)
    np.testing.assert_array_equal(first.trajectory.positions, again.trajectory.positions)
    np.testing.assert_array_equal(first.trajectory.times, again.trajectory.times)
    assert first.path.waypoints.shape != other.path.waypoints.shape or not np.array_equal(
        first.path.waypoints, other.path.waypoints
    ), "another seed should give another RRT-Connect tree"


def test_same_seed_same_path_in_a_subprocess_without_stderr_noise():
    """A fresh interpreter plans the same path; OMPL logs nothing and nanobind reports no leaks."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    prelude = "import objshim; " if "objshim" in sys.modules else ""  # the stand-in objects module, if in use
    code = f"{prelude}from tests.test_motion import _print_wall_plan; _print_wall_plan(5)"
    child = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True, timeout=120)
    assert child.returncode == 0, child.stderr
    assert child.stderr == "", f"stderr must stay quiet, got:\n{child.stderr}"
    theirs = json.loads(child.stdout)
    ours = _wall_plan(5)
    assert theirs["raw"] == ours["raw"]
    assert theirs["waypoints"] == ours["waypoints"]
    assert theirs["positions"] == ours["positions"]


# --------------------------------------------------------------------------------------------
# Failures are values


def test_start_or_goal_in_collision_fails_with_the_contact(robot, free):
    query, names, start, goal = free
    into_table = _right_arm(robot, 0.55, -0.45, 0.02, seed=start)
    result = plan_path(query, names, into_table, goal)
    assert not result.success
    assert result.reason.startswith("start configuration is invalid") and "robot-table" in result.reason
    assert result.waypoints.shape == (0, len(names))
    result = plan_path(query, names, start, into_table)
    assert not result.success
    assert result.reason.startswith("goal configuration is invalid") and "robot-table" in result.reason


def test_start_outside_joint_limits_fails_naming_the_joint(free):
    query, names, start, goal = free
    bad = start.copy()
    bad[3] = 0.0  # the Panda's elbow range is [-3.07, -0.4]
    result = plan_path(query, names, bad, goal)
    assert not result.success
    assert "start" in result.reason and names[3] in result.reason


def test_boxed_in_goal_fails_within_the_time_limit(wall):
    """Only the shoulder yaw may move: the wall separates start and goal in that 1-D subspace."""
    query, names, start, _ = wall
    query.set_arm("right", start)  # the joints that do not move stay as in `start`
    goal = start.copy()
    goal[0] += 0.8  # swings the hand to the other side of the wall
    assert SubspaceChecker(query, names).why_invalid(goal) is None
    result = plan_path(query, names[:1], start[:1], goal[:1], time_limit=0.5)
    assert not result.success
    assert "no path" in result.reason
    assert result.planning_time_s < 0.5 + 0.5
    assert plan_motion(query, names[:1], start[:1], goal[:1], time_limit=0.2).trajectory is None
    budget = plan_path(query, names[:1], start[:1], goal[:1], time_limit=30.0, max_checks=2000)
    assert not budget.success and "2000 collision checks" in budget.reason
    assert 2000 <= budget.collision_checks < 2000 + 1000  # stops after the extension under way
    again = plan_path(query, names[:1], start[:1], goal[:1], time_limit=30.0, max_checks=2000)
    assert again.collision_checks == budget.collision_checks  # a budget is deterministic


def test_bad_arguments_raise_value_errors(free):
    query, names, start, goal = free
    with pytest.raises(ValueError, match="start"):
        plan_path(query, names, start[:5], goal)
    with pytest.raises(ValueError, match="joint_names"):
        plan_path(query, ("no/such/joint",), start[:1], goal[:1])
    with pytest.raises(ValueError, match="seed"):
        plan_path(query, names, start, goal, seed=-1)


# --------------------------------------------------------------------------------------------
# Timing


def test_timed_trajectory_within_limits_from_start_to_goal(robot, wall):
    query, names, start, goal = wall
    result = plan_motion(query, names, start, goal, seed=2, time_limit=5.0, dt=0.01)
    assert result.success, result.reason
    trajectory = result.trajectory
    assert trajectory.joint_names == names
    np.testing.assert_array_equal(trajectory.positions[0], start)
    np.testing.assert_array_equal(trajectory.positions[-1], goal)
    assert trajectory.fixed_dt() == pytest.approx(0.01, rel=1e-9)
    np.testing.assert_allclose(np.diff(trajectory.times), 0.01, rtol=1e-9)
    vmax = velocity_limits(robot, names)
    amax = acceleration_limits(robot, names)
    velocity = np.abs(np.diff(trajectory.positions, axis=0)) / 0.01
    assert np.all(velocity <= vmax * 1.01), (velocity.max(axis=0), vmax)
    assert velocity.max() > 0.5 * vmax.min(), "the trajectory should use the speed it may"
    acceleration = np.abs(np.diff(trajectory.positions, n=2, axis=0)) / 0.01**2
    assert np.all(acceleration <= amax * 1.01)
    for waypoint in result.waypoints:  # it stops at every waypoint: each one is a sample
        assert np.min(np.abs(trajectory.positions - waypoint).max(axis=1)) < 1e-12


def test_trapezoid_and_triangle_durations():
    """One joint, v = 2 rad/s, a = 5 rad/s²: 1 rad reaches cruise (0.4 + 0.5 s); 0.1 rad does
    not (2 √(0.1 / 5) = 0.283 s, rounded up to 0.29 s)."""
    names = ("j",)
    long = time_parametrize(np.array([[0.0], [1.0]]), names, np.array([2.0]), np.array([5.0]), dt=0.01)
    assert long.duration == pytest.approx(0.90, abs=1e-9)
    assert np.abs(long.velocities()).max() == pytest.approx(2.0, rel=0.01)
    short = time_parametrize(np.array([[0.0], [0.1]]), names, np.array([2.0]), np.array([5.0]), dt=0.01)
    assert short.duration == pytest.approx(0.29, abs=1e-9)
    assert short.at(short.duration / 2)[0] == pytest.approx(0.05, abs=2e-3)


def test_velocity_limits_from_the_description(robot):
    names = robot.arm_joints("right") + robot.wrist_joints("right") + robot.finger_joints("left", "ff")
    limits = velocity_limits(robot, names)
    np.testing.assert_array_equal(limits[:7], robot.description.arm.velocity_limit)
    np.testing.assert_array_equal(limits[7:], 2.0)
    with pytest.raises(ValueError, match="joint_names"):
        velocity_limits(robot, ("elbow",))


# --------------------------------------------------------------------------------------------
# JointTrajectory


def _example() -> JointTrajectory:
    return JointTrajectory(("a", "b"), np.array([0.0, 0.5, 1.5]), np.array([[0.0, 1.0], [1.0, 1.0], [1.0, 3.0]]))


def test_trajectory_json_round_trip():
    trajectory = _example()
    back = JointTrajectory.from_dict(json.loads(json.dumps(trajectory.to_dict())))
    assert back.joint_names == trajectory.joint_names
    np.testing.assert_array_equal(back.times, trajectory.times)
    np.testing.assert_array_equal(back.positions, trajectory.positions)
    with pytest.raises(ValueError):
        trajectory.positions[0, 0] = 9.0  # read-only


def test_trajectory_interpolation_and_concatenation():
    trajectory = _example()
    np.testing.assert_allclose(trajectory.at(0.25), [0.5, 1.0])
    np.testing.assert_allclose(trajectory.at(1.0), [1.0, 2.0])
    np.testing.assert_allclose(trajectory.at(np.array([-1.0, 9.0])), [[0.0, 1.0], [1.0, 3.0]])
    assert trajectory.duration == 1.5
    back = JointTrajectory(("a", "b"), np.array([0.0, 1.0]), np.array([[1.0, 3.0], [0.0, 0.0]]))
    joined = JointTrajectory.concatenate([trajectory, back])
    assert joined.n_samples == 4 and joined.duration == pytest.approx(2.5)
    np.testing.assert_allclose(joined.at(2.0), [0.5, 1.5])
    with pytest.raises(ValueError, match="positions"):
        JointTrajectory.concatenate([trajectory, trajectory])  # jumps from (1, 3) to (0, 1)
    uniform = trajectory.resample(0.1)
    assert uniform.fixed_dt() == pytest.approx(0.1) and uniform.duration == pytest.approx(1.5)


@pytest.mark.parametrize(
    ("change", "field"),
    [
        ({"positions": [[0.0, math.nan], [1.0, 1.0], [1.0, 3.0]]}, "positions"),
        ({"times": [0.0, 1.0, 0.5]}, "times"),
        ({"times": [0.0, 1.0, 1.0]}, "times"),
        ({"times": [0.0, math.inf, 2.0]}, "times"),
        ({"positions": [[0.0, 1.0], [1.0, 1.0]]}, "positions"),
        ({"positions": [[0.0, 1.0, 2.0], [1.0, 1.0, 2.0], [1.0, 3.0, 2.0]]}, "positions"),
        ({"joint_names": ["a", "a"]}, "joint_names"),
        ({"joint_names": "ab"}, "joint_names"),
        ({"times": ["0", 1.0, 2.0]}, "times"),
        ({"extra": 1}, "extra"),
    ],
)
def test_bad_trajectory_data_names_the_field(change, field):
    data = _example().to_dict() | change
    with pytest.raises(ValueError, match=f"JointTrajectory.{field}"):
        JointTrajectory.from_dict(data)


def test_missing_trajectory_field_is_named():
    data = _example().to_dict()
    del data["times"]
    with pytest.raises(ValueError, match="JointTrajectory.times: is missing"):
        JointTrajectory.from_dict(data)
