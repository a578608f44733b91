"""Stability tools on systems with known answers, and the FSPAC loop from the Drake diagrams."""

import control
import numpy as np
import pytest

from powerassist.analysis import stability as st
from powerassist.analysis.fspac_analysis import validate_by_simulation
from powerassist.diagrams.fspac_linearization import fspac_loop, operating_point
from powerassist.systems.door.door_apparatus import HIGH_FRICTION, LOW_FRICTION
from powerassist.systems.door.door_plant import door_acceleration

DT = 1e-3


def test_stable_gain_limit_first_order():
    # L = b / (z - a); u = -K y: closed-loop pole a - K b leaves the unit circle at K = (1 + a)/b
    a, b = 0.9, 0.05
    L = control.ss([[a]], [[1.0]], [[b]], [[0.0]], DT)
    K, ok = st.stable_gain_limit(L)
    assert ok and K == pytest.approx((1 + a) / b, rel=1e-5)


def test_stable_gain_limit_unstable_open_loop():
    L = control.ss([[1.01]], [[1.0]], [[1.0]], [[0.0]], DT)
    assert st.stable_gain_limit(L) == (0.0, False)


def test_circle_criterion_first_order():
    # Re b/(e^{jw} - a) has its minimum -b/(1 + a) at the Nyquist frequency (z = -1)
    a, b = 0.5, 0.2
    L = control.ss([[a]], [[1.0]], [[b]], [[0.0]], DT)
    res = st.circle_criterion(L, 5.0)
    assert res.min_real_part == pytest.approx(-b / (1 + a), rel=1e-6)
    assert res.max_sector == pytest.approx((1 + a) / b, rel=1e-6)
    assert res.holds  # 5 < 7.5
    assert not st.circle_criterion(L, 8.0).holds
    # for a first-order loop the circle criterion is tight: it equals the constant-gain limit
    assert res.max_sector == pytest.approx(st.stable_gain_limit(L)[0], rel=1e-5)


def test_circle_criterion_rejects_nonpositive_sector():
    with pytest.raises(ValueError, match="must be > 0"):
        st.circle_criterion(control.ss([[0.5]], [[1.0]], [[1.0]], [[0.0]], DT), 0.0)


def test_remove_fixed_modes_keeps_the_response():
    # an unobservable integrator appended to a stable system
    A = np.array([[0.9, 0.0], [0.1, 1.0]])
    B = np.array([[1.0], [0.0]])
    C = np.array([[0.3, 0.0]])
    L = control.ss(A, B, C, [[0.0]], DT)
    assert np.any(np.isclose(st.fixed_modes(L), 1.0))
    R = st.remove_fixed_modes(L)
    assert R.nstates == 1
    w = np.logspace(-1, 3, 50)
    # issue #20 audit: R is L in an orthonormal basis (Q^T A Q, kappa(Q) = 1) minus a mode the
    # output cannot see; both evaluate the same 1-pole response, each to ~n u cond(jwI - A)
    # (~1e-14 here, the pole far from the unit circle's points): 1e-10 holds on any machine
    np.testing.assert_allclose(st.frequency_response(R, w), st.frequency_response(L, w), rtol=1e-10)


def _chain_loop(eps: float):
    """A loop with fixed modes of every hard kind, in a rotated basis (no structural zeros).

    States before the rotation: a plant p (z = 0.5, seen and driven), the door-angle-like
    integrator theta+ = theta + p (z = 1, unseen), a three-sample delay chain of the input
    that the output never sees (a Jordan block at z = 0: its computed eigenvalues spread to
    ~u^(1/3) = 6e-6 and its eigenvectors are nearly parallel) and a slow mode s at z = 1 - 1e-6
    (1e-6 from the integrator), seen with weight ``eps``.
    """
    A = np.zeros((6, 6))
    B = np.zeros((6, 1))
    C = np.zeros((1, 6))
    A[0, 0], B[0, 0], C[0, 0] = 0.5, 1.0, 1.0
    A[1, 1], A[1, 0] = 1.0, 1.0
    A[2, 3], A[3, 4], B[4, 0] = 1.0, 1.0, 1.0
    A[5, 5], A[5, 0], C[0, 5] = 1 - 1e-6, 1.0, eps
    Q, _ = np.linalg.qr(np.random.default_rng(1).standard_normal((6, 6)))
    return control.ss(Q.T @ A @ Q, Q.T @ B, C @ Q, [[0.0]], DT)


@pytest.mark.parametrize(
    ("eps", "n_fixed"),
    [(0.0, 5), (1e-14, 5), (1e-9, 4), (1e-3, 4)],
    ids=["slow-mode-unseen", "seen-below-resolution", "seen-weakly", "seen"],
)
def test_fixed_modes_of_a_delay_chain_beside_an_integrator(eps, n_fixed):
    L = _chain_loop(eps)
    A, B, C, _ = st._abcd(L)
    fs = st.fixed_mode_structure(A, B, C)
    z = np.sort_complex(fs.modes)
    assert len(z) == n_fixed
    # the delay chain's three (perturbed by rounding: |z| ~ u^(1/3)) and the integrator
    assert np.all(np.abs(z[:3]) < 1e-4) and np.isclose(z[-1], 1.0, atol=1e-9)
    # the gap the threshold sits in: an exactly fixed mode's PBH value is the SVD's own error
    # (~n u = 1e-15; measured <= 3.4e-16), >= 100x below FIXED_MODE_TOL; the smallest value of
    # a mode it calls movable is the weight eps = 1e-9 itself, scaled (measured 4.1e-10: 1500x
    # above), or the plant's own (2.8e-7). A weight eps = 1e-14 is below the test's resolution:
    # its PBH value is ~0.4 eps (measured 4.2e-15, 60x below the threshold), so it is fixed.
    # (the eigenvector test this replaced, |C v| <= 1e-9 |C|, called the eps = 1e-9 mode fixed)
    exact = eps == 0.0 or eps >= 1e-9
    assert fs.largest_fixed <= st.FIXED_MODE_TOL / (100 if exact else 10)
    assert fs.smallest_free >= 100 * st.FIXED_MODE_TOL
    # removing them keeps the response: p, and s where it is seen
    R = st.remove_fixed_modes(L)
    assert R.nstates == 6 - n_fixed
    w = np.logspace(-1, 3, 50)
    # R is L in an orthonormal basis minus what the output cannot see: both evaluate the same
    # response to ~n u cond(e^jwT I - A) (poles 0.5 and 1 - 1e-6: cond <= ~1e6 at 0.1 rad/s
    # for the slow one): 1e-8 relative holds with ~100x to spare on any machine
    np.testing.assert_allclose(st.frequency_response(R, w), st.frequency_response(L, w), rtol=1e-8)


def test_high_friction_vdtg_closed_loop_drops_the_door_angle():
    # fspac_stability --quick's second velocity of the high-friction door: the eigenvector test
    # left the door angle's z = 1 (unseen by the closed loop) in the VD-TG closed loop here, on
    # this machine, so vdtg_linearised_stable_all_high read False (spectral radius 1.0); the
    # PBH test removes it with the margins of FIXED_MODE_TOL's note
    from powerassist.analysis.fspac_analysis import _velocity_grid

    p = HIGH_FRICTION.controller.vdtg
    grid = _velocity_grid(p.v1, p.v3, 12)
    lp = fspac_loop(HIGH_FRICTION, float(grid[np.searchsorted(grid, p.v1) + 1]))  # 0.01346 rad/s
    assert st.spectral_radius(np.asarray(lp.closed_loop_vdtg.A)) < 1 - 1e-3  # measured 0.99613
    A, B, C, _ = st._abcd(lp.L_full)
    fs = st.fixed_mode_structure(A, B, C)
    assert np.any(np.abs(fs.modes - 1.0) < 1e-9)  # the door angle, in L too
    # measured: largest fixed 5.4e-17, smallest not fixed 8.0e-9
    assert fs.largest_fixed <= st.FIXED_MODE_TOL / 10 and fs.smallest_free >= 10 * st.FIXED_MODE_TOL


def test_margins_from_response():
    # L = b / (z (z - a)): z^2 - a z + K b = 0 reaches |z| = 1 (complex pair) at K b = 1
    a, b = 0.9, 0.05
    L = control.ss(control.tf([b], [1.0, -a, 0.0], DT))
    w = st.unit_circle_frequencies(DT)
    gm, pm, wpc, _ = st.margins_from_response(st.frequency_response(L, w), w)
    assert gm == pytest.approx(1 / b, rel=1e-3)
    assert gm == pytest.approx(st.stable_gain_limit(L)[0], rel=1e-3)
    assert np.cos(wpc * DT) == pytest.approx(a / 2, abs=1e-3)  # the pair's angle at K b = 1
    assert np.isinf(pm)  # |L| < 1 everywhere: no gain crossover


@pytest.mark.parametrize("app", [LOW_FRICTION, HIGH_FRICTION], ids=["low", "high"])
def test_operating_point_is_a_steady_state(app):
    v = app.controller.vdtg.v2
    op = operating_point(app, v, 1.0)
    acc = door_acceleration(op.angle, op.velocity, op.actuator_force, op.external_torque, app.plant)
    # issue #20 audit: the force is solved from the same expression (same central-difference
    # h'), so the residual is the rounding of terms <= ~10 N m over M ~ 5: a few u * 2
    # (~1e-15; measured 6e-17); 1e-12 leaves 1e3
    assert acc == pytest.approx(0.0, abs=1e-12)
    c = app.controller
    assert op.estimated_disturbance == pytest.approx(c.nominal_damping * v - op.torque_reference)
    assert op.torque_reference == pytest.approx(
        1.0 * (op.model_velocity - v) - c.disturbance_gain * op.estimated_disturbance
    )


@pytest.mark.parametrize("app", [LOW_FRICTION, HIGH_FRICTION], ids=["low", "high"])
def test_k_max_equals_gain_margin(app):
    lp = fspac_loop(app, app.controller.vdtg.v2, with_vdtg=False)
    K, ok = st.stable_gain_limit(lp.L)
    w = st.unit_circle_frequencies(DT, 4000)
    gm, *_ = st.margins_from_response(st.frequency_response(lp.L, w), w)
    assert ok
    assert K == pytest.approx(gm, rel=2e-3)


@pytest.mark.parametrize("app", [LOW_FRICTION, HIGH_FRICTION], ids=["low", "high"])
def test_vdtg_inside_circle_criterion_sector(app):
    # thesis Sec. 4.3.1 could not prove VD-TG stability by the gain margin; the circle criterion
    # covers any time-varying gain in [0, VGmax] (for |v| >= v1, where the VD-TG acts)
    lp = fspac_loop(app, app.controller.vdtg.v2, with_vdtg=True)
    res = st.circle_criterion(lp.L, app.controller.vdtg.vg_max)
    assert res.linear_part_stable and res.holds
    assert st.spectral_radius(np.asarray(lp.closed_loop_vdtg.A)) < 1.0


def test_stribeck_region_is_open_loop_unstable():
    # negative friction slope below v1: the linearised loop is unstable at K = 0 (stick-slip)
    lp = fspac_loop(HIGH_FRICTION, 0.002, with_vdtg=False)
    assert st.stable_gain_limit(lp.L) == (0.0, False)


def test_simulation_confirms_k_max():
    # a constant gain just below K_max settles, just above it oscillates (non-linear diagram)
    app = LOW_FRICTION
    v = app.controller.vdtg.v2
    K, _ = st.stable_gain_limit(fspac_loop(app, v, with_vdtg=False).L)
    assert validate_by_simulation("low", 0.9 * K, v)["verdict"] == "settled"
    assert validate_by_simulation("low", 1.1 * K, v)["verdict"] == "oscillating"
    assert validate_by_simulation("low", "vdtg", v)["verdict"] == "settled"


@pytest.mark.parametrize("dt", [0.0, DT], ids=["continuous", "discrete"])
def test_frequency_response_equals_python_control(dt):
    L = control.ss(control.tf([1.0, 0.5], [1.0, 1.2, 0.8, 0.1]))
    if dt:
        L = control.c2d(L, dt)
    w = np.logspace(-2, np.log10(np.pi / DT), 300)
    ref = np.asarray(control.frequency_response(L, w).complex).reshape(-1)
    # issue #20 audit: two evaluations of C (zI - A)^-1 B + D (ours batched, python-control's
    # per frequency), backward stable, for a 3-state system whose poles lie 0.1-1 from the
    # evaluation points: ~cond * u ~ 1e-13 relative; 1e-10 holds on any IEEE machine
    np.testing.assert_allclose(st.frequency_response(L, w), ref, rtol=1e-10)


def test_configure_apparatus_gain_and_vdtg():
    # analyze fspac --gain K --vdtg v1,v2,v3,VGmax
    from powerassist.analysis.fspac_analysis import configure_apparatus

    app = configure_apparatus("high", 2.5, (0.01, 0.1, 0.7, 5.0))
    assert app.controller.constant_gain == 2.5
    v = app.controller.vdtg
    assert (v.v1, v.v2, v.v3, v.vg_max) == (0.01, 0.1, 0.7, 5.0)
    assert configure_apparatus("low") is LOW_FRICTION
    with pytest.raises(ValueError, match="four numbers"):
        configure_apparatus("low", vdtg=(0.01, 0.1))
    with pytest.raises(ValueError, match="need v1 < v2"):
        configure_apparatus("low", vdtg=(0.2, 0.1, 0.7, 1.0))
    with pytest.raises(ValueError, match="positive number of N m s/rad"):
        configure_apparatus("low", gain=-1.0)
