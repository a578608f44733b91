"""The five redundancy resolvers against the documents' equations and numbers (thesis ch. 5)."""

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from powerassist.systems.arm.arm_kinematics import TRANSMISSION, jacobian
from powerassist.systems.redundancy import resolution as rr

EXAMPLE_Q = np.radians([-45.0, 90.0])  # thesis Fig. 5.4(b): l = 1 m, 1 Nm limits
EXAMPLE_THETA = np.radians(33.75)
UNIT = rr.MuscleLimits.symmetric()

limit = st.floats(0.1, 10.0)
torque = st.floats(-50.0, 50.0)
tau_max_st = st.tuples(limit, limit, limit)
joint_torques = arrays(float, (8, 2), elements=torque)
# Non-singular configurations, elbow up and elbow down: |sin theta2| >= sin(3 deg).
theta2 = st.one_of(st.floats(0.06, np.pi - 0.06), st.floats(-np.pi + 0.06, -0.06))
configs = st.tuples(st.floats(-np.pi, np.pi), theta2).map(np.array)
lengths_st = st.tuples(st.floats(0.05, 2.0), st.floats(0.05, 2.0))
muscle_limits = st.builds(
    rr.MuscleLimits,
    st.tuples(limit, limit, limit),
    st.tuples(limit, limit, limit),
    st.floats(0.01, 1.0),
)
directions = arrays(float, (12,), elements=st.floats(0.0, 2 * np.pi, exclude_max=True))


# ---- 2-norm, eqs. (5.22)-(5.27) --------------------------------------------------------------
@pytest.mark.parametrize("T", [(1.0, 0.0), (0.0, 1.0), (2.0, -3.0), (-0.4, -0.7)])
def test_two_norm_equal_limits_is_eqs_5_25_to_5_27(T):
    T1, T2 = T
    expected = [2 / 3 * T1 - 1 / 3 * T2, -1 / 3 * T1 + 2 / 3 * T2, 1 / 3 * T1 + 1 / 3 * T2]
    # issue #20 audit: no expected entry is 0, so assert_allclose's default rtol=1e-7 governs;
    # both sides are a few roundings of |T| <= 3 (a few ulp, ~1e-15 relative)
    np.testing.assert_allclose(rr.two_norm_torques(T, (2.5, 2.5, 2.5)), expected, atol=1e-15)


@given(joint_torques, tau_max_st)
def test_two_norm_is_weighted_pseudo_inverse(T, tau_max):
    # Appendix A: the minimiser of (A.1) is W^-1 A^T (A W^-1 A^T)^-1 T with W = diag(1/m^2).
    Winv = np.diag(np.square(tau_max))
    P = Winv @ TRANSMISSION.T @ np.linalg.inv(TRANSMISSION @ Winv @ TRANSMISSION.T)
    # issue #20 audit: the closed form vs LAPACK's inverse of M = A W^-1 A^T (another path);
    # backward-stable: error <= c cond(M) u |T| with cond(M) <= 2.0e4 (weights m^2 in
    # [0.01, 100]) and |T| <= 71 -> 1.6e-10 c. The old atol 1e-10 was below that (measured
    # 6.1e-11 here); 1e-9 allows c = 6.
    np.testing.assert_allclose(rr.two_norm_torques(T, tau_max), T @ P.T, rtol=1e-10, atol=1e-9)


# ---- infinity norm, eqs. (5.40)-(5.52) -------------------------------------------------------
@pytest.mark.parametrize(
    ("T", "expected"),
    [  # eqs. (5.50)-(5.52), equal limits (ERRATA 4 for the garbled cases)
        ((1.0, -1.0), (1.0, -1.0, 0.0)),  # T1 T2 <= 0: ((T1-T2)/2, (T2-T1)/2, (T1+T2)/2)
        ((1.0, 2.0), (0.0, 1.0, 1.0)),  # |T1| <= |T2|: (T1 - T2/2, T2/2, T2/2)
        ((2.0, 1.0), (1.0, 0.0, 1.0)),  # |T1| > |T2|: (T1/2, T2 - T1/2, T1/2)
        ((0.0, -2.0), (1.0, -1.0, -1.0)),  # on the T1 = c1 T2 ray with T2 < 0 (ERRATA 5)
    ],
)
def test_infinity_norm_equal_limits(T, expected):
    # exact: equal limits give sums, differences and halves of small integers, each exact
    np.testing.assert_allclose(rr.infinity_norm_torques(T), expected, atol=1e-15)


def test_infinity_norm_coefficients_equal_limits():
    # Sec. 5.4.4: equal limits give c1 = c3 = 0 and c2 = 1.
    assert rr.infinity_norm_coefficients((3.0, 3.0, 3.0)) == pytest.approx((0.0, 1.0, 0.0))


@given(joint_torques, tau_max_st)
def test_infinity_norm_closed_form_matches_lp_minimisation(T, tau_max):
    m = np.asarray(tau_max)
    closed = np.max(np.abs(rr.infinity_norm_torques(T, m)) / m, axis=-1)
    lp = np.max(np.abs(rr.lp_min_infinity_norm(T, m)) / m, axis=-1)
    # issue #20 audit: the LP's optimum is a vertex that the simplex method computes by solving
    # its basis system, exact to cond(basis) * u (~1e-14 for these 3x3 transmissions); the
    # solver's tolerances (HiGHS, 1e-10 feasibility) pick the vertex, not its coordinates.
    # 1e-9 holds on any IEEE machine; a wrong vertex would differ by O(1).
    np.testing.assert_allclose(closed, lp, rtol=1e-9, atol=1e-9)


@given(joint_torques, tau_max_st, st.floats(-20.0, 20.0))
def test_infinity_norm_beats_two_norm_and_any_feasible_tau(T, tau_max, t):
    m = np.asarray(tau_max)
    inf = np.max(np.abs(rr.infinity_norm_torques(T, m)) / m, axis=-1)
    two = np.max(np.abs(rr.two_norm_torques(T, m)) / m, axis=-1)
    # any other solution of T = A tau: tau_2norm + t * null(A)
    other = rr.two_norm_torques(T, m) + t * np.array([-1.0, -1.0, 1.0])
    anyn = np.max(np.abs(other) / m, axis=-1)
    # issue #20 audit: two closed forms, each a few roundings of |T| <= 71 divided by
    # m >= 0.1: a few u * 710 ~ 1e-13 absolute, ~1e-15 relative; the slack is 10x that
    assert np.all(inf <= two * (1 + 1e-12) + 1e-12)
    assert np.all(inf <= anyn * (1 + 1e-12) + 1e-12)


@given(joint_torques, tau_max_st)
def test_infinity_norm_pieces_are_continuous(T, tau_max):
    # Sec. 5.4.4: "the three linear piecewise functions ... are continuous": a tiny move of T
    # changes tau by a tiny amount, also across case boundaries.
    d = 1e-7 * np.array([1.0, -0.7])
    a = rr.infinity_norm_torques(T, tau_max)
    b = rr.infinity_norm_torques(T + d, tau_max)
    assert np.max(np.abs(a - b)) < 1e-5


# ---- every resolver satisfies T = B tau exactly ------------------------------------------------
@given(joint_torques, tau_max_st)
def test_joint_torque_resolvers_reproduce_T(T, tau_max):
    # issue #20 audit: closed forms: a few ulp of |T| <= 71 (~1e-14). The LP's tau is a basic
    # solution of A tau = T / max|T| (lp_min_infinity_norm scales), exact to cond(B) u when the
    # equality rows are nonbasic, and within HiGHS' primal_feasibility_tolerance 1e-10 when a
    # degenerate row is basic: 1e-10 * max|T| <= 5e-9 absolute, which 1e-9 did not cover
    for fn in (rr.two_norm_torques, rr.infinity_norm_torques, rr.lp_min_infinity_norm):
        atol = 5e-9 if fn is rr.lp_min_infinity_norm else 1e-9
        np.testing.assert_allclose(fn(T, tau_max) @ TRANSMISSION.T, T, rtol=1e-9, atol=atol)


@given(directions, configs, muscle_limits, lengths_st)
def test_max_force_methods_produce_their_force_exactly(theta, q, limits, lengths):
    # T = A tau and F = J^-T T for the muscle-level methods (NLPDC, PDC, LP).
    for method in ("pdc", "nlpdc", "lp"):
        sol = rr.max_force(method, theta, q, limits, lengths)
        T = sol.actuator_torque @ TRANSMISSION.T
        # issue #20 audit: F solves J^T F = T (Cramer, backward stable), so the residual is
        # <= c u cond(J) |T| with cond(J) <= 1.4e3 here and |T| <= 20: ~1e-11 c. LP: its
        # rows A tau - F b = 0 hold within HiGHS' primal_feasibility_tolerance 1e-10 (absolute,
        # unscaled rows), under atol 1e-9
        np.testing.assert_allclose(T, sol.force @ jacobian(q, lengths), rtol=1e-8, atol=1e-9)


# ---- NLPDC = LP = infinity norm -------------------------------------------------------------
@given(directions, configs, tau_max_st, lengths_st)
def test_nlpdc_lp_infinity_norm_same_max_force(theta, q, tau_max, lengths):
    # thesis Secs. 6.3.1 and 6.5.2: the three methods give the same F^m.
    limits = rr.MuscleLimits.symmetric(tau_max)
    F_inf = rr.max_force("infinity_norm", theta, q, limits, lengths).magnitude
    F_lp = rr.max_force("lp", theta, q, limits, lengths).magnitude
    F_nl = rr.max_force("nlpdc", theta, q, limits, lengths).magnitude
    # issue #20 audit: closed forms and an LP vertex (see the test above): each exact to a few
    # ulp times cond ~ 1e2 of the 2x3 Jacobian and transmission; 1e-9 leaves 1e5 of margin
    np.testing.assert_allclose(F_lp, F_inf, rtol=1e-9)
    np.testing.assert_allclose(F_nl, F_inf, rtol=1e-9)


@given(directions, configs, muscle_limits, lengths_st)
def test_nlpdc_matches_lp_with_unequal_antagonists(theta, q, limits, lengths):
    nl = rr.max_force("nlpdc", theta, q, limits, lengths)
    lp = rr.max_force("lp", theta, q, limits, lengths)
    # issue #20 audit: closed form through J^-T (cond(J) <= 1.4e3: ~1e-12 relative) vs an LP
    # vertex (see the LP-vs-closed-form test above); 1e-9 leaves 1e3 of margin
    np.testing.assert_allclose(nl.magnitude, lp.magnitude, rtol=1e-9)
    # NLPDC's force points exactly along theta_f (Sec. 5.4.5); the direction of J^-T T is
    # exact to ~cond(J) u = 1.6e-13 rad, and (5.57)-(5.62)'s quotients stay bounded by the
    # limits' ratios (<= 100): 1e-9 rad leaves >= 1e3 of margin
    ang = np.arctan2(nl.force[:, 1], nl.force[:, 0])
    np.testing.assert_allclose(np.angle(np.exp(1j * (ang - theta))), 0.0, atol=1e-9)


@given(directions, configs, tau_max_st, lengths_st)
def test_simplified_nlpdc_table_5_4_equals_table_5_3(theta, q, tau_max, lengths):
    limits = rr.MuscleLimits.symmetric(tau_max)
    full = rr.activations_to_torques(rr.nlpdc_activations(theta, q, limits, lengths))
    simple = rr.nlpdc_simplified_torques(theta, q, tau_max, lengths)
    # same code path: with e = f = tau^m and r = 1 both evaluate (5.57)-(5.62) on the same b
    # and sector in the same order, and f - e = max(v, 0) - max(-v, 0) = v is exact;
    # bit-identical on any IEEE machine (measured 0 over 3000 cases)
    np.testing.assert_allclose(simple, full, rtol=1e-10, atol=1e-12)


@given(directions, configs, tau_max_st)
def test_max_force_search_matches_closed_form(theta, q, tau_max):
    # appendix C done exactly (bisection) vs the homogeneous closed form
    for method in ("two_norm", "infinity_norm"):
        F_s, _ = rr.max_force_search(method, theta, q, (1.0, 1.0), tau_max)
        F_c, _ = rr.max_force_closed_form(method, theta, q, (1.0, 1.0), tau_max)
        # issue #20 audit: bisection to rtol 1e-14, and its feasibility test |tau(F b)| <= m
        # flips within a few u times the cancellation in tau (<= the limits' ratio 100):
        # ~1e-13 relative (measured 9.7e-15); 1e-12 leaves 10x
        np.testing.assert_allclose(F_s, F_c, rtol=1e-12)


# ---- the worked example, thesis Figs. 5.4(b) and 5.6(b) -------------------------------------
def test_example_vertex_angles():
    # Fig. 5.4(b): the hexagon vertices at alpha..zeta = 0, 45, 135, 180, 225, 315 deg.
    ang = np.degrees(rr.vertex_angles(EXAMPLE_Q, UNIT))
    # issue #20 audit: nonzero angles fall under the default rtol 1e-7 (their error is a few
    # u * cond(J) ~ 1e-15 rad). The 0 is exact: J[0, 0] = -sin(-45 deg) - sin(45 deg) = 0 by
    # sin's odd symmetry (radians(90) - radians(45) = radians(45) exactly), so Fy = +-0
    np.testing.assert_allclose(ang, [0, 45, 135, 180, 225, 315], atol=1e-12)


def test_example_pdc_activations():
    # thesis eq. (5.14): F^m = F_f1 + F_e2 + 0.25 F_e3 + 0.75 F_f3  (e1, f1, e2, f2, e3, f3)
    act = rr.pdc_activations(EXAMPLE_THETA, EXAMPLE_Q, UNIT)
    # issue #20 audit: frac = dist / span of angles exact to ~1e-15 rad (above); the zeros
    # and ones are vertex values copied exactly; 1e-12 leaves 1e3 of margin
    np.testing.assert_allclose(act, [0, 1, 1, 0, 0.25, 0.75], atol=1e-12)


def test_example_pdc_torques():
    # thesis eqs. (5.15)-(5.17): tau = (f1^m, -e2^m, 0.75 f3^m - 0.25 e3^m) r
    tau = rr.activations_to_torques(rr.pdc_activations(EXAMPLE_THETA, EXAMPLE_Q, UNIT))
    # differences of the activations above (error ~1e-15); default rtol 1e-7 governs
    np.testing.assert_allclose(tau, [1.0, -1.0, 0.5], atol=1e-12)


def test_example_nlpdc_tau3():
    # thesis eq. (5.67) and NLPDC paper eq. (16) print 0.6; re-derived 0.602 (issue #2)
    tau = rr.activations_to_torques(rr.nlpdc_activations(EXAMPLE_THETA, EXAMPLE_Q, UNIT))
    assert tau[2] == pytest.approx(0.602, abs=5e-4)
    # eqs. (5.65)-(5.66): vertex limits copied exactly (rtol 1e-7 governs anyway)
    np.testing.assert_allclose(tau[:2], [1.0, -1.0], atol=1e-12)


def test_example_nlpdc_sum_mode_range():
    # eq. (5.70): s3 = K (0.6 f3^m + [0, min(e3^m, 0.4 f3^m)]) r, sigma1 = sigma2 = 0
    upper = rr.nlpdc_sigma_range(EXAMPLE_THETA, EXAMPLE_Q, UNIT)
    tau3 = 0.602175265240684
    # issue #20 audit: tau3 is (5.57)-(5.62) at cond(J) ~ 3 (error a few u), printed to 15
    # digits (5e-16); zeros are exact (held pairs); 1e-12 leaves >= 1e3 of margin
    np.testing.assert_allclose(upper, [0.0, 0.0, 1 - tau3], atol=1e-12)
    act = rr.nlpdc_activations(EXAMPLE_THETA, EXAMPLE_Q, UNIT, sigma=[0, 0, 0.3])
    np.testing.assert_allclose(act[4:], [0.3, tau3 + 0.3], atol=1e-12)
    np.testing.assert_allclose(rr.activations_to_torques(act)[2], tau3, atol=1e-12)


@pytest.mark.parametrize("sigma", [(0.0, 0.0, 0.5), (0.1, 0.0, 0.0), (0.0, -0.1, 0.0)])
def test_nlpdc_sigma_outside_range_raises(sigma):
    with pytest.raises(ValueError, match=r"sigma\d"):
        rr.nlpdc_activations(EXAMPLE_THETA, EXAMPLE_Q, UNIT, sigma=sigma)


@pytest.mark.parametrize("theta_deg", [90.0, 270.0, 0.0, 360.0 - 1e-12])
def test_nlpdc_no_singularity_at_90_and_270_deg(theta_deg):
    # ERRATA: (5.57)-(5.62) multiplied through by cos theta_f*, so tan(90 deg) is harmless.
    q = np.radians([-30.0, 60.0])
    F = rr.max_force("nlpdc", np.radians(theta_deg), q, UNIT).force
    assert np.all(np.isfinite(F))
    # issue #20 audit: the direction of J^-T T is exact to a few u * cond(J) (cond ~ 4 at
    # q = (-30, 60) deg): ~1e-15 rad = 6e-14 deg. 360 - 1e-12 deg lies 1.7e-14 rad below 0,
    # 10x that error, so it does not wrap to 0; 1e-9 deg leaves 1e4 of margin
    assert np.degrees(np.arctan2(F[1], F[0])) % 360 == pytest.approx(theta_deg % 360, abs=1e-9)


def test_pdc_matches_table_5_2_inside_each_sector():
    # Table 5.2 written out for the alpha-beta and delta-epsilon columns at l = 1 m example.
    ang = rr.vertex_angles(EXAMPLE_Q, UNIT)
    for k, cols in ((0, (4, 5)), (3, (4, 5))):
        th = ang[k] + 0.3 * (ang[(k + 1) % 6] - ang[k])
        act = rr.pdc_activations(th, EXAMPLE_Q, UNIT)
        # frac = wrap(th - ang_k) / span = 0.3 to a few u (same angles, two roundings)
        if k == 0:  # e3 = e3m - 0.3 e3m, f3 = 0.3 f3m
            np.testing.assert_allclose(act[list(cols)], [0.7, 0.3], atol=1e-12)
        else:  # delta-epsilon: e3 = 0.3 e3m, f3 = f3m - 0.3 f3m
            np.testing.assert_allclose(act[list(cols)], [0.3, 0.7], atol=1e-12)


def test_sector_lookup_wraps_through_zero():
    # ERRATA: the zeta-alpha sector wraps through 0 deg; configuration I has alpha != 0.
    q = np.radians([-60.0, 120.0])
    ang = rr.vertex_angles(q, UNIT, (0.112, 0.112))
    assert ang[5] > ang[0]  # zeta above alpha in [0, 2 pi): the sector wraps
    th = np.array([ang[5] + 1e-3, (ang[0] - 1e-3) % (2 * np.pi)])
    sector, frac = rr.hexagon_sector(th, q, UNIT, (0.112, 0.112))
    np.testing.assert_array_equal(sector, [5, 5])
    assert frac[0] < 0.01 < 0.99 < frac[1]


# ---- unequal limits and bad input -----------------------------------------------------------
UNEQUAL = rr.MuscleLimits((1.0, 2.0, 1.5), (1.2, 2.0, 0.5))


@pytest.mark.parametrize("method", ["two_norm", "infinity_norm"])
def test_methods_without_unequal_antagonists_raise(method):
    with pytest.raises(ValueError, match=r"needs equal antagonists \(e_i\^m = f_i\^m"):
        rr.max_force(method, 0.3, EXAMPLE_Q, UNEQUAL)


def test_simplified_nlpdc_needs_equal_antagonists_by_signature():
    # Table 5.4 takes one tau^m per actuator; non-positive limits are rejected.
    with pytest.raises(ValueError, match="tau_max"):
        rr.nlpdc_simplified_torques(0.3, EXAMPLE_Q, (1.0, 0.0, 1.0))


@pytest.mark.parametrize("method", ["pdc", "nlpdc", "lp"])
def test_muscle_level_methods_accept_unequal_antagonists(method):
    sol = rr.max_force(method, np.linspace(0, 6, 7), EXAMPLE_Q, UNEQUAL)
    # issue #20 audit: PDC interpolates between vertex limits and NLPDC clips max(v, 0) of a
    # bounded v (a few u of |limits| <= 2, ~1e-15); LP's basic variables may leave their
    # bounds by HiGHS' primal_feasibility_tolerance 1e-10 (_HIGHS_OPTIONS), which the old
    # 1e-12 did not allow
    slack = 1e-10 if method == "lp" else 1e-12
    assert np.all(sol.actuator_torque <= UNEQUAL.torque_upper + slack)
    assert np.all(sol.actuator_torque >= UNEQUAL.torque_lower - slack)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (
            {"extensor_max": (1, 0, 1), "flexor_max": (1, 1, 1)},
            r"extensor_max .* must be > 0; got 0",
        ),
        (
            {"extensor_max": (1, 1, 1), "flexor_max": (1, -2, 1)},
            r"flexor_max .* must be > 0; got -2",
        ),
        ({"extensor_max": (1, 1, np.nan), "flexor_max": (1, 1, 1)}, "must be finite; got nan"),
        ({"extensor_max": (1, 1), "flexor_max": (1, 1, 1)}, r"must have shape \(3,\)"),
        ({"extensor_max": (1, 1, 1), "flexor_max": (1, 1, 1), "moment_arm": 0.0}, "moment_arm"),
    ],
)
def test_bad_limits_raise(kwargs, match):
    with pytest.raises(ValueError, match=match):
        rr.MuscleLimits(**kwargs)


@pytest.mark.parametrize(
    ("T", "tau_max", "match"),
    [
        ([1.0, np.nan], (1, 1, 1), "joint_torque .* must be finite; got nan"),
        ([1.0, 2.0, 3.0], (1, 1, 1), r"joint_torque .* must have shape \(\.\.\., 2\)"),
        ([1.0, 2.0], (1, -1, 1), "tau_max .* must be > 0"),
        ([1.0, 2.0], (1, 1), r"tau_max .* must have shape \(3,\)"),
        ([1.0, 2.0], (1, np.inf, 1), "tau_max .* must be finite"),
    ],
)
@pytest.mark.parametrize("fn", [rr.two_norm_torques, rr.infinity_norm_torques])
def test_bad_joint_torque_input_raises(fn, T, tau_max, match):
    with pytest.raises(ValueError, match=match):
        fn(T, tau_max)


@pytest.mark.parametrize("method", rr.METHODS)
@pytest.mark.parametrize("theta2_deg", [0.0, 180.0])
def test_singular_configuration_raises_for_every_method(method, theta2_deg):
    with pytest.raises(ValueError, match=r"singular arm configuration theta = \(-20, "):
        rr.max_force(method, 0.5, np.radians([-20.0, theta2_deg]), UNIT)


@pytest.mark.parametrize("method", rr.METHODS)
def test_nan_direction_raises(method):
    with pytest.raises(ValueError, match=r"force_direction theta_f .* must be finite"):
        rr.max_force(method, [0.1, np.nan], EXAMPLE_Q, UNIT)


def test_unknown_method_raises():
    with pytest.raises(ValueError, match="unknown method 'pinv'"):
        rr.max_force("pinv", 0.1, EXAMPLE_Q, UNIT)


@given(configs, muscle_limits)
def test_vertex_angles_bound_sectors_in_orientation(q, limits):
    # The six sectors tile the circle: spans measured along the hexagon's orientation add to 2 pi.
    ang = rr.vertex_angles(q, limits)
    s = np.sign(np.sin(q[1]))
    span = np.mod(s * (np.roll(ang, -1) - ang), 2 * np.pi)
    assume(np.all(span > 1e-9))
    # issue #20 audit: six wrapped differences of angles exact to ~cond(J) u (cond(J) <= 1.4e3
    # here: ~2e-13 rad each), mod 2 pi adding a few u * 2 pi; 1e-9 leaves >= 1e3 of margin
    assert np.sum(span) == pytest.approx(2 * np.pi, abs=1e-9)
