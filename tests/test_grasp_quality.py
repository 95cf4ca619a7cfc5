"""Ferrari–Canny epsilon against independent reference values (DESIGN.md)."""

from __future__ import annotations

import numpy as np
import pytest

from pregrasp.grasp.quality import contact_wrenches, epsilon_of_wrenches, ferrari_canny_epsilon, support_bound, tangent_basis


def _cube_face_contacts(half: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    points, normals = [], []
    for axis in range(3):
        for sign in (1.0, -1.0):
            p = np.zeros(3)
            p[axis] = sign * half
            points.append(p)
            normals.append(-p / half)  # inward
    return np.array(points), np.array(normals)


def test_cross_polytope():
    assert epsilon_of_wrenches(np.vstack([np.eye(6), -np.eye(6)])) == pytest.approx(1 / np.sqrt(6), abs=1e-9)


def test_a_floor_keeps_the_exact_value_above_it_and_a_bound_below_it():
    cross = np.vstack([np.eye(6), -np.eye(6)])  # epsilon 1/sqrt(6) = 0.408
    assert epsilon_of_wrenches(cross, floor=0.3) == pytest.approx(1 / np.sqrt(6), abs=1e-9)
    shifted = cross + np.array([1.5, 0, 0, 0, 0, 0])  # the origin lies outside, 0.5 beyond the face x = 1
    assert epsilon_of_wrenches(shifted) == 0.0 and epsilon_of_wrenches(shifted, floor=0.01) == 0.0
    tight = cross.copy()
    tight[1] *= 0.005  # the +y vertex moves to 0.005 e_y: the faces around it pass within 0.005 of the origin
    assert epsilon_of_wrenches(tight) < 0.01
    assert epsilon_of_wrenches(tight, floor=0.01) < 0.01


def test_support_bound_is_an_exact_upper_bound_found_below_the_floor(rng):
    """Random cube grasps (5-6 contacts, 40-48 wrenches): a support the subsets' facet normals
    find is never below epsilon, and found only when epsilon is below the floor (for some of those:
    it is a heuristic; the hull decides the rest)."""
    points, normals = _cube_face_contacts()
    found = below = 0
    for _ in range(60):
        keep = rng.permutation(6)[: rng.integers(5, 7)]
        p = points[keep] + rng.normal(scale=0.02, size=(len(keep), 3))
        n = normals[keep] + rng.normal(scale=0.3, size=(len(keep), 3))
        w = contact_wrenches(p, n, 0.5, np.zeros(3), 0.05)
        full, support = epsilon_of_wrenches(w), support_bound(w, 0.05)
        below += full < 0.05
        if support is not None:
            found += 1
            assert full - 1e-12 <= max(0.0, support) and support < 0.05  # epsilon is 0 when the origin lies outside
    assert 0 < below < 60 and found > 0


def test_a_floor_changes_no_verdict_against_it(rng):
    """Random cube grasps: with a floor, epsilon is below it exactly when the full computation says so,
    and equal to it whenever it reaches the floor."""
    points, normals = _cube_face_contacts()
    verdicts = set()
    for _ in range(60):
        keep = rng.permutation(6)[: rng.integers(3, 7)]
        p = points[keep] + rng.normal(scale=0.02, size=(len(keep), 3))
        n = normals[keep] + rng.normal(scale=0.3, size=(len(keep), 3))
        w = contact_wrenches(p, n, 0.5, np.zeros(3), 0.05)
        full, floored = epsilon_of_wrenches(w), epsilon_of_wrenches(w, floor=0.05)
        assert (full < 0.05) == (floored < 0.05)
        assert floored >= full - 1e-12
        if full >= 0.05:
            assert floored == full
        verdicts.add(full < 0.05)
    assert verdicts == {True, False}  # both kinds were tested


@pytest.mark.parametrize(("edges", "expected"), [(8, 0.40825), (4, 0.28868)])
def test_cube_six_face_contacts(edges, expected):
    points, normals = _cube_face_contacts()
    eps = ferrari_canny_epsilon(points, normals, friction=0.5, centre=np.zeros(3), length=0.05, edges=edges)
    assert eps == pytest.approx(expected, abs=1e-5)


def test_two_antipodal_point_contacts_have_no_closure():
    points = np.array([[0.05, 0.0, 0.0], [-0.05, 0.0, 0.0]])
    normals = np.array([[-1.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    assert ferrari_canny_epsilon(points, normals, 0.5, np.zeros(3), 0.05) == 0.0


def test_contacts_on_one_side_have_no_closure():
    points, normals = _cube_face_contacts()
    top_only = points[2:3].repeat(4, axis=0) + np.array([[0.01, 0, 0], [-0.01, 0, 0], [0, 0.01, 0], [0, -0.01, 0]])
    assert ferrari_canny_epsilon(top_only, normals[2:3].repeat(4, axis=0), 0.5, np.zeros(3), 0.05) == 0.0


def test_epsilon_is_invariant_to_rotating_the_grasp(rng):
    points, normals = _cube_face_contacts()
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    rot = q * np.sign(np.linalg.det(q))
    base = ferrari_canny_epsilon(points, normals, 0.5, np.zeros(3), 0.05, edges=16)
    turned = ferrari_canny_epsilon(points @ rot.T, normals @ rot.T, 0.5, np.zeros(3), 0.05, edges=16)
    assert turned == pytest.approx(base, rel=0.03)  # the cone edges turn with the tangent basis only approximately


def test_more_friction_gives_a_better_grasp():
    points, normals = _cube_face_contacts()
    low = ferrari_canny_epsilon(points, normals, 0.2, np.zeros(3), 0.05)
    high = ferrari_canny_epsilon(points, normals, 0.8, np.zeros(3), 0.05)
    assert 0.0 < low < high


def test_tangent_basis_is_orthonormal(rng):
    for _ in range(10):
        n = rng.normal(size=3)
        t1, t2 = tangent_basis(n)
        frame = np.column_stack([t1, t2, n / np.linalg.norm(n)])
        np.testing.assert_allclose(frame.T @ frame, np.eye(3), atol=1e-12)
        assert np.linalg.det(frame) == pytest.approx(1.0)


def test_bad_input():
    with pytest.raises(ValueError, match="characteristic length"):
        contact_wrenches(np.zeros((1, 3)), np.array([[0, 0, 1.0]]), 0.5, np.zeros(3), 0.0)
    with pytest.raises(ValueError, match=r"\(n, 3\)"):
        contact_wrenches(np.zeros((2, 3)), np.array([[0, 0, 1.0]]), 0.5, np.zeros(3), 1.0)


def test_carries_weight_bounds_finite_limits_and_leaves_arm_borne_pushes_free():
    from pregrasp.grasp.contacts import GraspContact, carries_weight
    from pregrasp.world.kinematics import SceneQuery
    from pregrasp.world.objects import load_library_object
    from pregrasp.world.scene import TablePose, scene_for

    scene = scene_for(load_library_object("stapler"))  # 0.4 kg: 3.9 N of weight
    query = SceneQuery(scene)
    pose = TablePose(0.5, -0.3, 0.0)
    query.set_object(pose)
    z = scene.table.top_z + scene.object.extents[2] / 2

    def pinch(limit_a: float, limit_b: float) -> tuple[GraspContact, ...]:
        half = scene.object.extents[1] / 2  # squeezed across its 40 mm width
        return (GraspContact("right", "th", (0.5, -0.3 - half, z), (0.0, 1.0, 0.0), 0.0, limit_a),
                GraspContact("right", "ff", (0.5, -0.3 + half, z), (0.0, -1.0, 0.0), 0.0, limit_b))

    assert carries_weight(query, pinch(10.0, 10.0), 1.0)  # each side lifts half the weight by friction: 2 N of squeeze
    assert not carries_weight(query, pinch(1.0, 1.0), 1.0)
    assert carries_weight(query, pinch(np.inf, 10.0), 1.0)  # a push along the finger is the arm's: unbounded
