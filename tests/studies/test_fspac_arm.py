"""fspac_arm: the distribution, the arm model the observer uses, the certificate's tools.

The study's quick run and its checks are in test_document_checks (slow); these are the parts,
fast, each against a hand computation.
"""

import numpy as np
import pytest

from powerassist.diagrams.fspac_arm import (
    DISTRIBUTIONS,
    ArmFspacParameters,
    ArmModel,
    distribute,
    make_fspac_arm_diagram,
    minimum_jerk,
)
from powerassist.studies.fspac_arm import _limits_of, _limits_row, range_holding, run_metrics
from powerassist.systems.arm.arm_dynamics import bias_torque, mass_matrix
from powerassist.systems.arm.arm_kinematics import TRANSMISSION, jacobian

P = ArmFspacParameters()
Q = np.radians([-20.0, 95.0])


@pytest.mark.parametrize("method", DISTRIBUTIONS)
def test_inside_the_limits_every_distribution_realises_the_command(method):
    T = np.array([0.03, -0.02])  # N m, well inside the 0.06 N m actuators
    tau, util = distribute(method, T, Q, P)
    assert util < 1.0
    # A tau = T exactly: closed forms a few u of |T| = 0.03; NLPDC through J^-T and back,
    # cond(J) u |T| ~ 1e-17 (and the default rtol 1e-7 of |T| applies on top)
    np.testing.assert_allclose(TRANSMISSION @ tau, T, atol=1e-12)
    assert np.max(np.abs(tau)) <= P.tau_max


@pytest.mark.parametrize("method", DISTRIBUTIONS)
def test_beyond_the_limits_the_command_is_scaled_along_its_direction(method):
    T = np.array([2.0, -1.0])  # N m, far beyond
    tau, util = distribute(method, T, Q, P)
    assert util > 1.0
    # tau / (max|tau| / tau_max): max|tau| = tau_max to two roundings (2u)
    assert np.max(np.abs(tau)) == pytest.approx(P.tau_max, rel=1e-12)
    applied = TRANSMISSION @ tau
    assert applied @ T / (np.linalg.norm(applied) * np.linalg.norm(T)) == pytest.approx(1.0)


def test_unknown_distribution_is_refused():
    with pytest.raises(ValueError, match="method must be one of"):
        distribute("pdc", [0.1, 0.1], Q, P)


def test_arm_model_is_the_arm_packages_model():
    arm = P.arm()
    m = ArmModel(arm)
    # same code path: both evaluate mass_matrix_entries and kinematics_entries on the same
    # constants; bit-identical on any IEEE machine
    np.testing.assert_allclose(m.inertia(Q), mass_matrix(Q, arm), rtol=1e-14)
    np.testing.assert_allclose(m.jacobian(Q), jacobian(Q, P.lengths), rtol=1e-14)


def test_momentum_bias_is_mdot_v_minus_coriolis():
    # beta = dM/dt v - c(q, v), dM/dt = dM/dq2 * w2 by central differences
    arm = P.arm()
    m = ArmModel(arm)
    v = np.array([0.7, -1.3])
    dq = np.array([0.0, 1e-6])
    dM = (mass_matrix(Q + dq, arm) - mass_matrix(Q - dq, arm)) / (2 * dq[1]) * v[1]
    expected = dM @ v - bias_torque(Q, v, arm)
    # central differences of cos: truncation ~ h^2 / 6 ~ 2e-13 relative; rounding (a few u of
    # |M| <= 0.033 kg m^2) / h ~ 1e-11, times |v| <= 1.3: ~1e-11, under 1e-10
    np.testing.assert_allclose(m.momentum_bias(Q, v), expected, atol=1e-10)


def test_payload_moves_link_twos_centre_of_mass():
    arm = P.arm()
    # 0.5 kg uniform link + 1 kg at its tip: COM at (0.5*0.056 + 1*0.112) / 1.5 m
    assert arm.masses[1] == pytest.approx(1.5)
    assert arm.com[1] == pytest.approx((0.5 * 0.056 + 0.112) / 1.5)


def test_minimum_jerk_starts_and_ends_at_rest():
    a, b = np.array(P.start), np.array(P.end)
    x0, v0 = minimum_jerk(0.0, a, b, 1.0)
    x1, _ = minimum_jerk(1.0, a, b, 1.0)
    xm, vm = minimum_jerk(0.5, a, b, 1.0)
    np.testing.assert_allclose(x0, a)
    np.testing.assert_allclose(x1, b)
    np.testing.assert_allclose(v0, 0.0, atol=1e-15)  # exact: every term of dp(0) is 0
    np.testing.assert_allclose(xm, (a + b) / 2)
    np.testing.assert_allclose(vm, 1.875 * (b - a))  # peak of 30 s^2 (1 - s)^2 at s = 1/2


def test_range_holding():
    r = [(0.0, 2.1), (5.0, 700.0)]
    assert range_holding(r, 1.0) == (0.0, 2.1)
    assert range_holding(r, 3.0) is None
    assert range_holding(r, 20.0) == (5.0, 700.0)
    assert range_holding([(0.0, 9.0)], 0.0) == (0.0, 9.0)


def test_loop_limits_survive_the_sweep_store():
    # the loop cases return robust_gain_limit's LoopLimits as JSON (inf as None) and the
    # study rebuilds them for robust_gain_limit's cache: the same values, exactly
    from powerassist.analysis.design import LoopLimits

    lim = LoopLimits(694.8, True, np.inf, 3141.6, ((0.0, 694.8), (900.0, np.inf)))
    row = _limits_row(lim)
    assert row["circle_sector"] is None and row["ranges"][1][1] is None
    assert _limits_of(row) == lim


def test_run_metrics_on_a_hand_made_run():
    t = np.linspace(0.0, 1.5, 1501)
    F = np.column_stack([np.ones_like(t), np.zeros_like(t)])  # 1 N along x for 1.5 s
    s = {
        "time": t,
        "hand_force": F,
        "user_force_estimate": F.copy(),
        "end_effector_position": np.tile(P.end, (len(t), 1)),
        "reference_position": np.tile(P.end, (len(t), 1)),
        "actuator_torque": np.zeros((len(t), 3)),
    }
    m = run_metrics(s, P)
    assert m["hand_effort_N2s"] == pytest.approx(1.5)  # int 1 N^2 dt over 1.5 s
    assert m["tracking_error_max_m"] == 0.0 and m["overshoot_m"] == 0.0
    assert m["saturated_fraction"] == 0.0
    assert m["force_estimate_error_hold_N"] == 0.0


def test_bad_arm_diagram_arguments():
    with pytest.raises(ValueError, match="user must be"):
        make_fspac_arm_diagram(P, "constant", "nlpdc", "robot")
    with pytest.raises(ValueError, match="gain must be"):
        make_fspac_arm_diagram(P, "pid", "nlpdc")
