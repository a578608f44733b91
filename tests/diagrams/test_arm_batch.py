"""The compiled per-arm batch integrator of the closed-loop sweeps (issue #3, speed)."""

import numpy as np
import pytest
from numba import njit

from powerassist.diagrams.arm_batch import (
    METHODS,
    closed_loop_derivatives,
    pack_constants,
    simulate_settling,
)
from powerassist.diagrams.arm_closed_loop import make_arm_diagram, settling, simulate_arms
from powerassist.systems.arm import arm_jit
from powerassist.systems.arm.arm_control import operational_space_pd
from powerassist.systems.arm.arm_controllers import PAPER_GAINS, desired_positions
from powerassist.systems.arm.arm_dynamics import (
    TwoLinkArmParameters,
    forward_dynamics,
    forward_kinematics,
)
from powerassist.systems.arm.arm_jit import closed_loop_rhs_into
from powerassist.systems.arm.arm_kinematics import end_effector_force
from powerassist.systems.redundancy.resolution import (
    TRANSMISSION,
    MuscleLimits,
    activations_to_torques,
    nlpdc_activations,
    pdc_activations,
)

arm_jit.drop_stale_cache([__file__])  # _rk4_samples below is cached and calls the kernels

P = TwoLinkArmParameters()
LIM = MuscleLimits.symmetric((1000.0, 1000.0, 1000.0))
DIST = 0.01


def _reference_derivatives(method, x, Xd, limits):
    """The diagram's chain from the general, vectorised functions (resolution.py's Tab. 5.2 /
    Tab. 5.3 implementation, not the scalar kernels the compiled path uses)."""
    q = x[:, :2]
    T = operational_space_pd(x, Xd, P, *PAPER_GAINS)
    F_eq = end_effector_force(T, q)
    theta = np.arctan2(F_eq[:, 1], F_eq[:, 0])
    fn = pdc_activations if method == "pdc" else nlpdc_activations
    act = np.stack([fn(theta[k], q[k], limits) for k in range(len(x))])
    F_max = end_effector_force(activations_to_torques(act, limits.moment_arm) @ TRANSMISSION.T, q)
    act = act * (np.hypot(*F_eq.T) / np.hypot(*F_max.T))[:, None]
    upper = np.ravel(np.column_stack([limits.e, limits.f]))
    act = np.clip(act, 0.0, upper)  # the muscles (MuscleModel)
    T = activations_to_torques(act, limits.moment_arm) @ TRANSMISSION.T
    return np.column_stack([x[:, 2:], forward_dynamics(q, x[:, 2:], T, P)])


def _random_states(n, seed=1):
    rng = np.random.default_rng(seed)
    x = np.column_stack(
        [
            rng.uniform(-3, 3, n),
            rng.uniform(0.05, 3.1, n) * rng.choice([-1, 1], n),
            rng.normal(size=(n, 2)),
        ]
    )
    return x, rng.uniform(-1.2, 1.2, (n, 2))


@pytest.mark.parametrize("method", ["pdc", "nlpdc"])
def test_derivatives_equal_the_general_resolution_functions(method):
    x, Xd = _random_states(300)
    got = closed_loop_derivatives(method, x, Xd)
    # issue #20 audit: the numba kernel vs numpy's vectorised functions: the same formulas, so
    # only libm/SIMD roundings (a few u), amplified by cond(J) (<= ~60 for |sin q2| >= 0.05),
    # PDC's 1 / span and M^-1: ~1e-13 relative (measured 2.3e-13 absolute of |f| <= 1122,
    # 2.5e-4 of the bound); rtol 1e-11 leaves >= 100x
    np.testing.assert_allclose(
        got, _reference_derivatives(method, x, Xd, LIM), rtol=1e-11, atol=1e-11
    )


@pytest.mark.parametrize("method", ["pdc", "nlpdc"])
def test_derivatives_with_binding_muscle_limits(method):
    # unequal antagonists, small enough that the activations are clipped in most states
    lim = MuscleLimits((0.3, 0.5, 0.2), (0.4, 0.25, 0.35), moment_arm=0.5)
    x, Xd = _random_states(200, seed=2)
    got = closed_loop_derivatives(method, x, Xd, limits=lim)
    ref = _reference_derivatives(method, x, Xd, lim)
    # as above; clipping to the limits is exact (measured 0)
    np.testing.assert_allclose(got, ref, rtol=1e-11, atol=1e-11)


@pytest.mark.parametrize("method", ["pdc", "nlpdc"])
def test_batch_equals_drake_when_the_muscle_limits_bind(method):
    # issue #12 item 4: 0.3 Nm limits at theta = (0, 90 deg), theta_des = 45 deg; the batch
    # gave PDC st = 0.9102 s against the diagram's 0.9904 s (it ignored the limits)
    lim = MuscleLimits.symmetric((0.3, 0.3, 0.3))
    q0 = np.radians([[0.0, 90.0]])
    Xd = desired_positions(q0, np.radians([45.0]), DIST)
    drake = settling(
        simulate_arms(make_arm_diagram(method, 1, limits=lim), q0, Xd, 3.0, 1e-8), DIST
    )
    ours = simulate_settling(method, q0, Xd, 3.0, DIST, limits=lim)
    np.testing.assert_allclose(ours.st, drake[0], atol=1e-5, rtol=0)
    np.testing.assert_allclose(ours.errtot, drake[1], rtol=1e-4)
    unlimited = simulate_settling(method, q0, Xd, 3.0, DIST)
    assert ours.st[0] > unlimited.st[0] + 0.03  # the limits do slow the arm down


@njit(cache=True)
def _rk4_samples(y0, Xd, par, Tv, V, method, h, n_steps, per_sample):
    """Classical RK4 at a fixed step ``h`` on the compiled right-hand side; every per_sample-th state.

    The right-hand side's scratch space and the stages are allocated once (the 4 x 150,000
    evaluations per arm allocated two arrays each before, and every stage's sum another).
    """
    n = y0.shape[0]
    out = np.empty((n_steps // per_sample + 1, n, 4))
    k1, k2, k3, k4, yt, y = (
        np.empty(4),
        np.empty(4),
        np.empty(4),
        np.empty(4),
        np.empty(4),
        np.empty(4),
    )
    work, act = np.empty((3, 6)), np.empty(6)
    for a in range(n):
        y[:] = y0[a]
        out[0, a] = y
        xd0, xd1 = Xd[a, 0], Xd[a, 1]
        for k in range(n_steps):
            closed_loop_rhs_into(y, xd0, xd1, par, Tv, V, method, k1, work, act)
            for i in range(4):
                yt[i] = y[i] + 0.5 * h * k1[i]
            closed_loop_rhs_into(yt, xd0, xd1, par, Tv, V, method, k2, work, act)
            for i in range(4):
                yt[i] = y[i] + 0.5 * h * k2[i]
            closed_loop_rhs_into(yt, xd0, xd1, par, Tv, V, method, k3, work, act)
            for i in range(4):
                yt[i] = y[i] + h * k3[i]
            closed_loop_rhs_into(yt, xd0, xd1, par, Tv, V, method, k4, work, act)
            for i in range(4):
                y[i] += h / 6 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i])
            if (k + 1) % per_sample == 0:
                out[(k + 1) // per_sample, a] = y
    return out


def _fixed_step_settling(method, q0, Xd, h=1e-4, t_final=3.0):
    """RK4 at ``h`` (s); settling from the 1 ms samples with settling()'s interpolation.

    The reference's own error at h = 1e-4 s, measured against h = 2e-5 s on the cases below:
    at most 1.6e-6 s in a settling time (PDC; it falls as h^4: 1e-7 s at 5e-5) and 2e-11 s
    (NLPDC), 600 times below the 1 ms the test allows.
    """
    n = len(Xd)
    y0 = np.column_stack([q0, np.zeros((n, 2))])
    par, Tv, V = pack_constants()
    per_ms = round(1e-3 / h)
    samples = _rk4_samples(y0, Xd, par, Tv, V, METHODS[method], h, round(t_final / h), per_ms)
    ts = np.arange(len(samples)) * 1e-3
    e = np.array([np.hypot(*(Xd - forward_kinematics(s[:, :2], P.lengths)).T) for s in samples])
    lim = 0.02 * DIST
    st = np.full(n, np.nan)
    for j in range(n):
        out = np.nonzero(e[:, j] > lim)[0]
        i = out[-1]  # last sample outside the band; the crossing lies in [ts[i], ts[i + 1]]
        frac = (e[i, j] - lim) / (e[i, j] - e[i + 1, j])
        st[j] = ts[i] + frac * 1e-3
    return st


def test_settling_times_within_1ms_of_a_fine_fixed_step_reference():
    # A sample over configurations and directions, including the cases found most sensitive
    # (theta2 = 15 deg, theta_des = 48, 225, 307 deg: err grazes the band; a loose tolerance
    # moves their settling time by up to 0.33 s).
    cases = [
        (15, 48),
        (15, 225),
        (15, 307),
        (15, 87),
        (60, 200),
        (90, 291),
        (120, 10),
        (165, 128),
        (165, 274),
    ]
    for method, rtol in (("pdc", 1e-8), ("nlpdc", 1e-7)):  # the study's tolerances
        q0 = np.radians([[0.0, t2] for t2, _ in cases])
        Xd = desired_positions(q0, np.radians([d for _, d in cases]), DIST)
        got = simulate_settling(method, q0, Xd, 3.0, DIST, rtol=rtol, atol=rtol * 1e-2)
        ref = _fixed_step_settling(method, q0, Xd)
        np.testing.assert_allclose(got.st, ref, atol=1e-3, rtol=0)  # the 1 ms target of issue #3


def test_batch_equals_the_drake_ensemble_diagram():
    q0 = np.tile(np.radians([0.0, 40.0]), (12, 1))
    Xd = desired_positions(q0, np.radians(np.arange(0, 360, 30.0)), DIST)
    for method in ("pdc", "nlpdc"):
        drake = settling(simulate_arms(make_arm_diagram(method, 12), q0, Xd, 3.0, 1e-8), DIST)
        ours = simulate_settling(method, q0, Xd, 3.0, DIST)
        np.testing.assert_allclose(ours.st, drake[0], atol=1e-3, rtol=0)
        np.testing.assert_allclose(ours.errtot, drake[1], rtol=1e-3)


def test_nlpdc_paper_fig7_numbers_from_the_batch():
    # NLPDC paper Fig. 7 / Sec. VI (ERRATA 9: theta_des = 90 deg at theta = (0, 15) deg)
    q0 = np.radians([[0.0, 15.0]])
    Xd = desired_positions(q0, np.radians([90.0]), DIST)
    pdc = simulate_settling("pdc", q0, Xd, 3.0, DIST)
    nl = simulate_settling("nlpdc", q0, Xd, 3.0, DIST)
    assert pdc.st[0] == pytest.approx(1.22, abs=5e-3)
    assert pdc.errtot[0] == pytest.approx(0.0045, abs=5e-5)
    assert nl.st[0] == pytest.approx(0.95, abs=5e-3)
    assert nl.errtot[0] == pytest.approx(0.0025, abs=5e-5)


def test_per_arm_steps_adapt_independently():
    # each arm's steps are its own: in a batch or alone, the same steps and the same result;
    # PDC's kinks cost steps only in the arm that has them (NLPDC, smooth, needs fewer)
    q0 = np.tile(np.radians([0.0, 15.0]), (36, 1))
    Xd = desired_positions(q0, np.radians(np.arange(0, 360, 10.0)), DIST)
    pdc = simulate_settling("pdc", q0, Xd, 3.0, DIST, rtol=1e-8)
    nl = simulate_settling("nlpdc", q0, Xd, 3.0, DIST, rtol=1e-8)
    assert np.all(pdc.evaluations > nl.evaluations)
    for k in (0, 7, 22):
        alone = simulate_settling("pdc", q0[k], Xd[k], 3.0, DIST, rtol=1e-8)
        assert alone.evaluations[0] == pdc.evaluations[k]
        assert alone.st[0] == pdc.st[k] and alone.errtot[0] == pdc.errtot[k]


def test_bad_input_names_what_was_wrong():
    q0 = np.radians([0.0, 20.0])
    with pytest.raises(ValueError, match="outside the workspace"):
        simulate_settling("pdc", q0, [2.5, 0.0], 1.0, DIST)
    with pytest.raises(ValueError, match="X_des must be finite"):
        simulate_settling("pdc", q0, [np.nan, 0.0], 1.0, DIST)
    with pytest.raises(ValueError, match="method must be one of"):
        simulate_settling("lp", q0, [1.0, 1.0], 1.0, DIST)
    X0 = forward_kinematics(q0, P.lengths)
    with pytest.raises(ValueError, match=r"arm 0 .*singular configuration.* at t = "):
        simulate_settling("nlpdc", q0, 1.999 * X0 / np.linalg.norm(X0), 3.0, DIST)
    with pytest.raises(ValueError, match=r"arm 1 at state .*singular"):
        closed_loop_derivatives("pdc", [[0, 0.5, 0, 0], [0, 0.0, 0, 0]], [1.0, 1.0])
