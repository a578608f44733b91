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
