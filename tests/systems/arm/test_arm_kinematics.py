"""Kinematics and statics of the two-link arm (thesis eqs. (5.9)-(5.12))."""

import numpy as np
import pytest

from powerassist.systems.arm.arm_kinematics import (
    check_nonsingular,
    end_effector_force,
    jacobian,
    joint_torque_direction,
    joint_torque_from_actuators,
)


def test_jacobian_hand_computed():
    # theta = (0, 90 deg), l = (1, 2): a = -2, b = -2, c = 1, d = 0 (eq. (5.12)).
    J = jacobian([0.0, np.pi / 2], (1.0, 2.0))
    # d = 2 cos(fl(pi / 2)) = 1.2e-16 (the input's rounding, on any correctly rounded cos);
    # the nonzero entries fall under the default rtol 1e-7
    np.testing.assert_allclose(J, [[-2.0, -2.0], [1.0, 0.0]], atol=1e-15)


def test_jacobian_is_derivative_of_forward_kinematics():
    q = np.array([0.3, 1.1])
    lengths = (0.7, 0.4)

    def fk(q):
        return np.array(
            [
                lengths[0] * np.cos(q[0]) + lengths[1] * np.cos(q[0] + q[1]),
                lengths[0] * np.sin(q[0]) + lengths[1] * np.sin(q[0] + q[1]),
            ]
        )

    h = 1e-6
    num = np.column_stack([(fk(q + h * e) - fk(q - h * e)) / (2 * h) for e in np.eye(2)])
    # central differences: truncation h^2 |f'''| / 6 <= 1e-12 * 1.1 / 6 ~ 2e-13; rounding
    # u |fk| / h ~ 1.1e-16 * 1.1 / 1e-6 = 1.2e-10; 1e-9 leaves 8x
    np.testing.assert_allclose(jacobian(q, lengths), num, atol=1e-9)


def test_statics_round_trip():
    q = np.radians([-45.0, 90.0])
    F = np.array([0.3, -1.2])
    T = jacobian(q).T @ F  # eq. (5.28)
    # J^-T (J^T F) at cond(J) ~ 2.6, |F| <= 1.2: a few u * cond * |F| ~ 1.4e-15 (and the
    # default rtol 1e-7 on top)
    np.testing.assert_allclose(end_effector_force(T, q), F, atol=1e-14)
    np.testing.assert_allclose(joint_torque_direction(0.0, q), jacobian(q).T @ [1.0, 0.0])


def test_transmission():
    np.testing.assert_array_equal(
        joint_torque_from_actuators([1.0, 2.0, 3.0]), [4.0, 5.0]
    )  # (5.9)-(5.10)


@pytest.mark.parametrize("theta2_deg", [0.0, 180.0, -180.0, 360.0])
def test_singular_configuration_raises_naming_it(theta2_deg):
    q = np.radians([30.0, theta2_deg])
    with pytest.raises(ValueError, match=r"singular arm configuration theta = \(30, "):
        end_effector_force([1.0, 1.0], q)
    with pytest.raises(ValueError, match="singular"):
        check_nonsingular(q)


@pytest.mark.parametrize(
    ("q", "match"),
    [
        ([0.1, np.nan], "must be finite; got nan"),
        ([0.1, np.inf], "must be finite; got inf"),
        ([0.1, 0.2, 0.3], r"must have shape \(\.\.\., 2\); got shape \(3,\)"),
        (["a", "b"], "must be real numbers"),
    ],
)
def test_bad_configuration_raises(q, match):
    with pytest.raises(ValueError, match=match):
        jacobian(q)


@pytest.mark.parametrize("lengths", [(0.0, 1.0), (1.0, -0.5), (1.0,)])
def test_bad_lengths_raise(lengths):
    with pytest.raises(ValueError, match="link lengths"):
        jacobian([0.0, 1.0], lengths)
