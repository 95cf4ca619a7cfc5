"""Forward and inverse kinematics, collision queries and fingertip distances on the real model."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from pregrasp.world import kinematics
from pregrasp.world.kinematics import Pose, SceneQuery, arm_ik, rotation_angle
from pregrasp.world.objects import load_library_object
from pregrasp.world.scene import TABLE_GEOM, TablePose, scene_for
from tests.conftest import BOX_EXTENTS


def test_ik_fk_round_trip_20_random_reachable_poses(robot, box_scene, rng):
    """Targets are FK of random configurations (so reachable); IK from home, checked on the scene model."""
    ik = arm_ik(robot, "right")
    query = SceneQuery(box_scene)
    lo, hi = ik.limits[:, 0], ik.limits[:, 1]
    solved = 0
    for _ in range(20):
        target = ik.fk(lo + (hi - lo) * rng.uniform(0.2, 0.8, size=len(lo)))
        result = ik.solve(target, restarts=8, rng=rng)
        assert result.success, result
        query.set_arm("right", result.q)
        palm = query.palm_pose("right")
        assert np.linalg.norm(palm.pos - target.pos) < 1e-3
        assert rotation_angle(palm.rot, target.rot) < 0.01
        assert np.all(result.q >= lo - 1e-9) and np.all(result.q <= hi + 1e-9)
        solved += 1
    assert solved == 20


def test_a_repeated_ik_solve_is_remembered_exactly_and_cannot_be_changed_by_its_caller(robot, rng):
    ik = arm_ik(robot, "right")
    lo, hi = ik.limits[:, 0], ik.limits[:, 1]
    target = ik.fk(lo + (hi - lo) * rng.uniform(0.2, 0.8, size=len(lo)))
    seed = ik.home + 0.05
    fresh = ik._solve_uncached(target, seed, 60, 5e-4, 5e-3)
    first = ik._solve_from(target, seed, 60, 5e-4, 5e-3)
    first.q[:] = 99.0  # a caller changing its result
    again = ik._solve_from(target, seed, 60, 5e-4, 5e-3)
    assert again.success == fresh.success and again.iterations == fresh.iterations
    assert again.position_error == fresh.position_error and again.rotation_error == fresh.rotation_error
    np.testing.assert_array_equal(again.q, fresh.q)
    other = ik._solve_from(target, seed + 1e-3, 60, 5e-4, 5e-3)  # another seed is another solve
    assert not np.array_equal(other.q, 99.0)
    assert len(ik._solved) <= kinematics.SOLVE_CACHE_SIZE


def test_ik_failure_is_a_value(robot):
    ik = arm_ik(robot, "right")
    result = ik.solve(Pose(np.array([3.0, -0.25, 1.0]), np.eye(3)))
    assert not result.success
    assert result.position_error > 1.0


def test_home_pose_is_collision_free(box_scene):
    query = SceneQuery(box_scene)
    query.set_object(TablePose(0.7, -0.3, 0.2))
    assert query.collisions() == []


def _palm_down_fingers_down() -> np.ndarray:
    """Palm frame with the fingers (palm z) pointing down and the palm facing the robot."""
    return np.column_stack([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])


def test_palm_pushed_into_table_is_flagged(robot, box_scene):
    query = SceneQuery(box_scene)
    query.set_object(TablePose(1.1, 0.6, 0.0))  # far from the hand
    ik = arm_ik(robot, "right")
    table_z = box_scene.table.top_z
    above = ik.solve(Pose(np.array([0.55, -0.35, table_z + 0.25]), _palm_down_fingers_down()), restarts=8)
    assert above.success
    query.set_arm("right", above.q)
    assert query.collisions() == []
    into = ik.solve(Pose(np.array([0.55, -0.35, table_z + 0.02]), _palm_down_fingers_down()), seed=above.q, restarts=8)
    assert into.success
    query.set_arm("right", into.q)
    kinds = {c.kind for c in query.collisions()}
    assert "robot-table" in kinds


def _segment_box_distance(a: np.ndarray, b: np.ndarray, half: np.ndarray) -> float:
    """Distance from segment ab to an axis-aligned box centred at 0 (dense sampling, then refine)."""
    def dist(t: np.ndarray) -> np.ndarray:
        p = a[None, :] + t[:, None] * (b - a)[None, :]
        return np.linalg.norm(np.maximum(np.abs(p) - half, 0.0), axis=1)
    t = np.linspace(0.0, 1.0, 20001)
    d = dist(t)
    i = int(np.argmin(d))
    fine = np.linspace(t[max(i - 1, 0)], t[min(i + 1, len(t) - 1)], 20001)
    return float(dist(fine).min())


def test_fingertip_distance_matches_analytic_box_distance(robot, box_scene, rng):
    query = SceneQuery(box_scene)
    pose = TablePose(0.60, -0.35, 0.0)
    query.set_object(pose)
    ik = arm_ik(robot, "right")
    centre = np.array([pose.x, pose.y, box_scene.table.top_z + BOX_EXTENTS[2] / 2])
    half = np.array(BOX_EXTENTS) / 2
    model, data = box_scene.model, query.data
    checked = 0
    for k in range(10):
        target = Pose(centre + np.array([-0.05 + 0.012 * k, 0.01 * (k % 3), 0.13 + 0.006 * k]), _palm_down_fingers_down())
        result = ik.solve(target, restarts=4, rng=rng)
        assert result.success
        query.set_arm("right", result.q)
        for tip in query.fingertip_distances("right"):
            geom = model.geom(robot.distal_geoms("right")[tip.finger]).id
            radius, half_len = model.geom_size[geom][:2]
            axis = data.geom_xmat[geom].reshape(3, 3)[:, 2]
            a = data.geom_xpos[geom] - half_len * axis - centre
            b = data.geom_xpos[geom] + half_len * axis - centre
            expected = _segment_box_distance(a, b, half) - radius
            if 0.0 < expected < 0.1:
                assert tip.distance == pytest.approx(expected, abs=1e-4)
                assert np.linalg.norm(tip.object_point - tip.finger_point) == pytest.approx(expected, abs=1e-4)
                checked += 1
    assert checked >= 10


def _middle_fingertip_above_box(robot, box_scene, height: float) -> SceneQuery:
    """A query with the right palm down over a box, its middle fingertip `height` above the box
    top (negative: pressed into it)."""
    query = SceneQuery(box_scene)
    pose = TablePose(0.60, -0.35, 0.0)
    query.set_object(pose)
    ik = arm_ik(robot, "right")
    top = box_scene.table.top_z + BOX_EXTENTS[2]
    result = ik.solve(Pose(np.array([pose.x, pose.y, top + 0.25]), _palm_down_fingers_down()), restarts=8)
    query.set_arm("right", result.q)
    mf = {t.finger: t for t in query.fingertip_distances("right")}["mf"]
    target = Pose(query.palm_pose("right").pos - np.array([0, 0, mf.distance - height]), _palm_down_fingers_down())
    moved = ik.solve(target, seed=result.q)
    assert moved.success
    query.set_arm("right", moved.q)
    return query


@pytest.mark.parametrize("height", [0.001, 0.0, -0.001])
def test_a_fingertip_on_the_box_top_has_the_downward_inward_normal(robot, box_scene, height):
    """The middle fingertip 1 mm above, touching or 1 mm into the box top: `hand_contacts` lists
    a contact on the top there with the inward normal straight down, whatever the sign of the
    distance; none within 0.5 mm when it is 1 mm above; the model's margins are left as they were."""
    query = _middle_fingertip_above_box(robot, box_scene, height)
    top = box_scene.table.top_z + BOX_EXTENTS[2]
    margins = box_scene.model.geom_margin.copy()
    mf = {t.finger: t for t in query.fingertip_distances("right")}["mf"]
    contacts = [c for c in query.hand_contacts("right") if np.linalg.norm(c[0][:2] - mf.object_point[:2]) < 0.01]
    assert contacts
    for point, normal in contacts:
        assert point[2] == pytest.approx(top + height / 2, abs=5e-4)  # midway between the surfaces
        np.testing.assert_allclose(normal, [0.0, 0.0, -1.0], atol=1e-6)
    np.testing.assert_array_equal(box_scene.model.geom_margin, margins)
    near = [c for c in query.hand_contacts("right", within=5e-4) if np.linalg.norm(c[0][:2] - mf.object_point[:2]) < 0.01]
    assert bool(near) == (height <= 0.0)


def test_allowed_finger_contacts_are_not_collisions(robot, box_scene):
    query = _middle_fingertip_above_box(robot, box_scene, -0.002)
    contacts = query.collisions()
    assert any(c.kind == "robot-object" for c in contacts)
    allowed = query.hand_geoms("right")
    assert not any(c.kind == "robot-object" for c in query.collisions(allow_object=allowed))


def test_a_clearance_counts_robot_geoms_near_the_object_and_leaves_the_model_as_it_was(robot, box_scene):
    """The middle fingertip 6 mm above the box top: free, but within a 1 cm clearance (reported
    as a negative depth, minus the gap) and not within 5 mm; allowed geoms never count, and the
    object's geom margins are back to the model's after the query."""
    query = _middle_fingertip_above_box(robot, box_scene, 0.006)
    gap = min(t.distance for t in query.fingertip_distances("right"))
    assert 0.005 < gap < 0.007
    margins = box_scene.model.geom_margin.copy()
    assert not query.in_collision()
    assert not query.in_collision(object_clearance=0.005)
    found = query.collisions(object_clearance=0.01)
    assert found and all(c.kind == "robot-object" and -0.01 < c.depth < 0 for c in found)
    assert min(-c.depth for c in found) == pytest.approx(gap, abs=2e-4)
    assert not query.in_collision(allow_object=query.hand_geoms("right"), object_clearance=0.01)
    assert np.array_equal(box_scene.model.geom_margin, margins)


def test_distances_to_a_many_part_object_and_the_table_are_exact_within_their_bound(robot, rng):
    """A CD (16 convex parts, a convex-hull support geom): with the palm at heights from inside
    the table to 5 cm above the disc, every hand geom's `geom_distance` equals the least distance
    to any part, cut at its bound (the hull shortcut never hides a nearer part), and
    `table_penetration` the depth that an unbounded query to the table top gives."""
    scene = scene_for(load_library_object("cd"))
    query = SceneQuery(scene)
    pose = TablePose(0.55, -0.35, 0.3)
    query.set_object(pose)
    parts = sorted(scene.object_geoms)
    assert len(parts) == 16
    ik = arm_ik(robot, "right")
    model, data, table = scene.model, query.data, scene.model.geom(TABLE_GEOM).id
    seen = {"near": 0, "far": 0, "in table": 0}
    for height in (0.09, 0.1, 0.104, 0.108, 0.115, 0.15):
        result = ik.solve(Pose(np.array([pose.x - 0.03, pose.y, scene.table.top_z + height]), _palm_down_fingers_down()), restarts=4, rng=rng)
        assert result.success
        query.set_arm("right", result.q)
        for geom in query.hand_geoms("right"):
            exact = min(mujoco.mj_geomDistance(model, data, geom, p, 1.0, None) for p in parts)
            for bound in (0.002, 0.05):
                assert query.geom_distance(geom, max_distance=bound)[0] == pytest.approx(min(exact, bound), abs=1e-9)
            seen["near" if exact < 0.002 else "far"] += 1
            depth = max(0.0, -mujoco.mj_geomDistance(model, data, geom, table, 1.0, None))
            assert query.table_penetration([geom]) == pytest.approx(depth, abs=1e-9)
            seen["in table"] += depth > 0
    assert min(seen.values()) > 0, seen


def test_an_arm_reaches_no_farther_than_its_computed_reach_and_ik_is_not_tried_beyond(robot, box_scene, rng):
    """The reach r is measured from the first joint's anchor b (the shoulder): 2000 random
    configurations (another stream than `_arm_reach`'s) put the palm within r of b, and the
    estimate lies within 5 mm of the best of them. A palm 1 cm beyond r + `REACH_MARGIN` fails at
    once (no iterations, however many restarts) with that distance as its error; a reachable
    target 1 mm within r still solves."""
    ik = arm_ik(robot, "right")
    assert ik.base_point == pytest.approx(SceneQuery(box_scene).shoulder_position("right"), abs=1e-9)
    lo, hi = ik.limits[:, 0], ik.limits[:, 1]
    distances = [float(np.linalg.norm(ik.fk(lo + (hi - lo) * rng.uniform(size=len(lo))).pos - ik.base_point)) for _ in range(2000)]
    assert max(distances) <= ik.reach
    assert ik.reach - max(distances) < 0.05
    out = np.array([0.6, -0.6, -0.2]) / np.linalg.norm([0.6, -0.6, -0.2])
    beyond = Pose(ik.base_point + (ik.reach + kinematics.REACH_MARGIN + 0.01) * out, np.eye(3))
    result = ik.solve(beyond, restarts=8, rng=rng)
    assert not result.success and result.iterations == 0
    assert result.position_error == pytest.approx(0.01, abs=1e-12)
    assert not ik.reaches(beyond.pos) and ik.reaches(beyond.pos - 0.0104 * out)
    # the stretched arm found by the reach's own ascent, 1 mm short of it
    stretched = max((lo + (hi - lo) * rng.uniform(size=len(lo)) for _ in range(500)),
                    key=lambda q: np.linalg.norm(ik.fk(q).pos - ik.base_point))
    target = ik.fk(stretched)
    assert ik.solve(target, seed=stretched + 0.02).success


def test_an_ik_step_is_minks_own_to_the_bit(robot, rng):
    """`_IKStep` (mink's QP assembled once per step, solved by daqp directly) gives
    `mink.solve_ik`'s step exactly, at random configurations, targets and posture targets, with
    the solver's tasks and joint limits, and with a held wrist's narrowed limits."""
    import mink

    ik = arm_ik(robot, "right")
    lo, hi = ik.limits[:, 0], ik.limits[:, 1]
    tasks = [ik.frame_task, ik.posture_task]
    held = ik.holding(robot.wrist_joints("right"), lo + (hi - lo) * rng.uniform(0.3, 0.7, size=len(lo)))
    for solver in (ik, held):
        for _ in range(10):
            target = ik.fk(lo + (hi - lo) * rng.uniform(0.1, 0.9, size=len(lo)))
            ik.configuration.update(ik._to_qpos(lo + (hi - lo) * rng.uniform(0.1, 0.9, size=len(lo))))
            ik.frame_task.set_target(mink.SE3.from_rotation_and_translation(mink.SO3.from_matrix(target.rot), target.pos))
            ik.posture_task.set_target(ik.configuration.q + rng.normal(0.0, 0.2, size=len(lo)))  # a posture error too
            theirs = mink.solve_ik(ik.configuration, tasks, 1.0, "daqp", damping=kinematics.IK_DAMPING, limits=solver.mink_limits,
                                   safety_break=False)
            ours = solver._step(ik.configuration)
            np.testing.assert_array_equal(ours, theirs)
    with pytest.raises(ValueError, match="hinge and slide joints only"):
        kinematics._IKStep(mujoco.MjModel.from_xml_string("<mujoco><worldbody><body><freejoint/><geom size='.1'/></body></worldbody></mujoco>"),
                           ik.frame_task, ik.posture_task, ik.mink_limits[0])


def test_a_solver_holding_the_wrist_keeps_it_and_its_own_solve_cache(robot, rng):
    """`ArmIK.holding`: solves move the held joints by at most ~1e-6 rad, and their results are not
    remembered as the free solver's."""
    ik = arm_ik(robot, "right")
    wrist = robot.wrist_joints("right")
    held_index = [i for i, n in enumerate(ik.joint_names) if n in wrist]
    lo, hi = ik.limits[:, 0], ik.limits[:, 1]
    q = lo + (hi - lo) * rng.uniform(0.3, 0.7, size=len(lo))
    held = ik.holding(wrist, q)
    moved = q.copy()
    moved[: held_index[0]] += 0.05  # the arm joints only
    target = ik.fk(moved)
    cached = len(ik._solved)
    result = held.solve(target, seed=q)
    assert result.success
    np.testing.assert_allclose(result.q[held_index], q[held_index], atol=2e-6)  # within the narrowed limits and the QP tolerance
    assert len(ik._solved) == cached and held._solved is not ik._solved
    tilted = ik.fk(q + np.where(np.isin(np.arange(len(q)), held_index), 0.1, 0.0))  # the wrist turned
    arm_only = held.solve(tilted, seed=q)  # the redundant arm turns the palm instead
    np.testing.assert_allclose(arm_only.q[held_index], q[held_index], atol=2e-6)
    assert len(ik._solved) == cached
