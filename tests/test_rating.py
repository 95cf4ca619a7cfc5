"""Rating functions Q_p (eq. 7) and Q_m (eq. 8)."""

from __future__ import annotations

import numpy as np
import pytest

from pregrasp.adapt.rating import (
    ManipulationWeights,
    PreshapeWeights,
    finger_force_capacity,
    joint_limit_term,
    manipulation_score,
    preshape_score,
    pushing_force_needed,
)


def test_joint_limit_term_is_2_at_mid_range_and_1_at_a_limit():
    limits = np.array([[-1.0, 1.0], [0.0, 3.0]])
    assert joint_limit_term(np.array([0.0, 1.5]), limits) == pytest.approx(4.0)
    assert joint_limit_term(np.array([1.0, 0.0]), limits) == pytest.approx(2.0)
    # a quarter of the way: ((1/4)² + (3/4)²)⁻¹ = 1.6
    assert joint_limit_term(np.array([-0.5]), limits[:1]) == pytest.approx(1.6)
    with pytest.raises(ValueError, match="range"):
        joint_limit_term(np.array([0.0]), np.array([[1.0, 1.0]]))


def test_preshape_score_fixture_by_hand():
    limits = np.array([[-2.0, 2.0]] * 7)
    q = np.array([0.0, 0.0, 0.0, 1.0, -1.0, 2.0, 0.0])
    # joint terms: 2, 2, 2, 1.6, 1.6, 1, 2 -> 12.2
    score = preshape_score(4, 0.05, True, q, limits, PreshapeWeights(1.0, 2.0, 3.0, 0.1))
    assert score.contacts == 4.0
    assert score.region == pytest.approx(0.1)
    assert score.constraints == 3.0
    assert score.joint_limits == pytest.approx(1.22)
    assert score.total == pytest.approx(4 + 0.1 + 3 + 1.22)
    assert set(score.as_dict()) == {"contacts", "region", "constraints", "joint_limits"}


def test_manipulation_score():
    w = ManipulationWeights(-10.0, -2.0, 5.0)
    assert manipulation_score(0.1, 0.5, True, w) == pytest.approx(-1.0 - 1.0 + 5.0)
    assert manipulation_score(0.0, 0.0, False, w) > manipulation_score(0.05, 0.0, False, w)


def test_pushing_force_and_finger_capacity():
    assert pushing_force_needed(1.0, 0.4) == pytest.approx(3.924)
    # one finger, push along x: joint 0 has a 5 cm lever (0.05 N m per N), joint 1 a 2 cm lever.
    jac = np.array([[0.05, 0.02], [0.0, 0.0], [0.0, 0.0]])
    capacity = finger_force_capacity([jac], [np.array([1.0, 0.0, 0.0])], [np.array([0.9, 0.9])])
    assert capacity == pytest.approx(0.9 / 0.05)
    assert finger_force_capacity([jac], [np.array([0.0, 0.0, 1.0])], [np.array([0.9, 0.9])]) == np.inf
