"""Robust certificate and systematic VD-TG design (powerassist.analysis.design, issue #11).

Small grids (a few plants, two or three velocities) keep the module at a few seconds; the
default grids' figures are measured by the lead's study, not here.
"""

import dataclasses

import numpy as np
import pytest

from powerassist.analysis import design as D
from powerassist.analysis import stability as st
from powerassist.systems.door.door_apparatus import HIGH_FRICTION, LOW_FRICTION
from powerassist.systems.door.door_plant import friction_force
from powerassist.systems.fspac.velocity_dependent_triangular_gain import VdtgParameters

DT = 1e-3

# ---------------------------------------------------------------------------------------------
# (a) a toy loop whose robust gain limit is known in closed form, cut by the generic open_loop
# ---------------------------------------------------------------------------------------------

A_POLE = 0.5
GAINS = (0.5, 0.875, 1.25, 1.625, 2.0)  # plant gains g of g / (z - a), a grid over [0.5, 2]


def _toy_diagram(g: float):
    """``y = g / (z - a) u`` closed by ``u = -y`` (a Gain of -1 named ``controller``)."""
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import Gain, LinearSystem

    b = DiagramBuilder()
    plant = b.AddNamedSystem(
        "plant", LinearSystem([[A_POLE]], [[g]], [[1.0]], [[0.0]], time_period=DT)
    )
    ctl = b.AddNamedSystem("controller", Gain(-1.0, 1))
    b.Connect(plant.get_output_port(), ctl.get_input_port())
    b.Connect(ctl.get_output_port(), plant.get_input_port())
    d = b.Build()
    d.set_name(f"toy_g{g:g}")
    return d


@pytest.fixture(scope="module")
def toy_loops():
    from powerassist.analysis.loops import open_loop

    return {g: open_loop(_toy_diagram(g), "controller.u0") for g in GAINS}


def test_toy_loop_is_g_over_z_minus_a(toy_loops):
    L = toy_loops[2.0].L
    w = np.array([0.1, 100.0, np.pi / DT])
    z = np.exp(1j * w * DT)
    # issue #20 audit: a batched solve of (z - 0.5) x = 2 vs the formula: a few u times
    # |z| / |z - a| <= 3 (a = 0.5, |z| = 1): ~1e-15 relative; 1e-12 leaves 1e3
    np.testing.assert_allclose(st.frequency_response(L, w), 2.0 / (z - A_POLE), rtol=1e-12)


@pytest.mark.parametrize("margin", [1.0, 2.0])
def test_robust_gain_limit_toy_closed_form(toy_loops, margin):
    # closed loop pole a - K g: stable for K < (1 + a) / g; Re g/(e^jw - a) >= -g/(1 + a) (at
    # z = -1): the circle criterion's sector is the same bound; over the set, g = g_hi binds
    res = D.robust_gain_limit(lambda g: toy_loops[g], GAINS, margin)
    exact = (1 + A_POLE) / max(GAINS) / margin
    assert res.k_max == pytest.approx(exact, abs=1e-6)
    assert res.sector == pytest.approx(exact, abs=1e-6)
    assert res.points[res.worst_k_max] == max(GAINS) == res.points[res.worst_sector]
    # the binding frequency is Nyquist, where the toy's Re L is smallest
    assert res.limits[res.worst_sector].circle_frequency == pytest.approx(np.pi / DT)


def test_robust_gain_limit_accepts_state_space_and_refuses_others(toy_loops):
    res = D.robust_gain_limit(lambda g: toy_loops[g].L, [1.25], 1.0)
    assert res.k_max == pytest.approx(1.5 / 1.25, abs=1e-6)
    with pytest.raises(TypeError, match=r"control\.StateSpace"):
        D.robust_gain_limit(lambda g: "not a loop", [1.25])
    with pytest.raises(ValueError, match="margin"):
        D.robust_gain_limit(lambda g: toy_loops[g], [1.25], 0.5)
    with pytest.raises(ValueError, match="empty"):
        D.robust_gain_limit(lambda g: toy_loops[g], [])


def _mimo_toy(a: float, g: float, theta: float):
    """``L = g R(theta) / (z - a)`` (2 x 2, R a rotation): A = a I, B = g R, C = I."""
    import control

    c, s = np.cos(theta), np.sin(theta)
    return control.ss(
        a * np.eye(2), g * np.array([[c, -s], [s, c]]), np.eye(2), np.zeros((2, 2)), DT
    )


def test_loop_limits_mimo_diagonal_closed_form():
    # theta = 0: two decoupled loops g / (z - a); the common gain K I is limited by the
    # channel with the largest g: K_max = (1 + a) / g, and Re L >= -g / (1 + a) (at z = -1)
    # makes the MIMO circle sector the same bound, at Nyquist (on the grid: no grid error)
    a, g = 0.5, 2.0
    lim = D.loop_limits(_mimo_toy(a, g, 0.0))
    # K_max by bisection to rtol 1e-6 (loops.stable_gain_ranges): 2e-6 relative
    assert lim.k_max == pytest.approx((1 + a) / g, rel=2e-6)
    assert lim.open_loop_stable and lim.gain_ranges[0][0] == 0.0
    # the sector from the exact Nyquist point: a batched 2 x 2 solve, a few u: 1e-12 relative
    assert lim.circle_sector == pytest.approx((1 + a) / g, rel=1e-12)
    assert lim.circle_frequency == pytest.approx(np.pi / DT)


def test_loop_limits_mimo_rotation_coupled_closed_form():
    # theta = 30 deg: det(I + K L) = 0 at z = a - K g e^{+-j theta}; |z| = 1 when
    # K g = a cos(theta) + sqrt(1 - a^2 sin^2(theta)). The Hermitian part of l(z) R is
    # [[c Re l, -j s Im l], [j s Im l, c Re l]]: lambda_min = c Re l - s |Im l|, so the sector
    # is -1 / min_w (c Re l - s |Im l|), with l = g / (e^{jw} - a) (not the Nyquist point now).
    a, g, th = 0.5, 1.0, np.radians(30.0)
    L = _mimo_toy(a, g, th)
    lim = D.loop_limits(L)
    k_exact = (a * np.cos(th) + np.sqrt(1 - a**2 * np.sin(th) ** 2)) / g
    assert lim.k_max == pytest.approx(k_exact, rel=2e-6)  # bisection to rtol 1e-6

    def lam_min(w):
        ell = g / (np.exp(1j * w * DT) - a)
        return np.cos(th) * ell.real - np.sin(th) * np.abs(ell.imag)

    # on loop_limits' own grid the formula and the batched MIMO response agree to rounding
    w = st.loop_frequencies(L, 4000)
    i = int(np.argmin(lam_min(w)))
    assert lim.circle_sector == pytest.approx(-1.0 / lam_min(w[i]), rel=1e-12)
    assert lim.circle_frequency == w[i]
    # against the true minimum (a 10^6-point grid of the formula): the 4000-point log grid
    # steps by a factor (w_ny / 1e-3)^(1/4000) = 1.0039 and lambda_min is smooth at its
    # minimum, so the grid's minimum is high by <= f'' dw^2 / 8 ~ 1e-5 relative (measured
    # 6.5e-7); 1e-4 leaves 10x on the bound
    fine = np.linspace(1.0, np.pi / DT, 1_000_000)
    assert lim.circle_sector == pytest.approx(-1.0 / np.min(lam_min(fine)), rel=1e-4)
    # the circle sector (any time-varying k(t) I) is below the constant-gain K_max
    assert lim.circle_sector <= lim.k_max


def test_robust_gain_limit_over_mimo_loops_and_its_errors():
    # over two rotation angles the coupled one binds; a non-square L is refused
    import control

    res = D.robust_gain_limit(lambda th: _mimo_toy(0.5, 1.0, np.radians(th)), [0.0, 30.0])
    assert res.worst_k_max == 1 and res.worst_sector == 1
    assert res.k_max == pytest.approx(res.limits[1].k_max)
    with pytest.raises(ValueError, match="square L"):
        D.loop_limits(control.ss(np.eye(2) * 0.5, np.ones((2, 1)), np.eye(2), np.zeros((2, 1)), DT))


# ---------------------------------------------------------------------------------------------
# (c) the uncertainty set: validation, apply(), off axes
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"inertia_ratio": (1.2, 0.8)}, "inertia_ratio must be increasing"),
        ({"inertia_ratio": (0.8, 1.0, 1.2)}, "range \\(lo, hi\\) of two numbers"),
        ({"inertia_ratio": -1.0}, "inertia_ratio must be a finite number"),
        ({"friction_scale": float("nan")}, "friction_scale must be a finite number"),
        ({"friction_scale": "big"}, "friction_scale"),
        ({"drive_time_constant": (0.0, 0.5)}, "drive_time_constant\\[1\\] must be .* s"),
        ({"extra_delay_samples": -1}, "extra_delay_samples\\[0\\] must be >= 0"),
        ({"extra_delay_samples": 1.5}, "extra_delay_samples"),
        ({"extra_delay_samples": ()}, "must not be empty"),
        ({"extra_delay_samples": (0, 20)}, "<= 10 samples"),
    ],
)
def test_uncertainty_set_refuses_bad_axes(kwargs, match):
    with pytest.raises(ValueError, match=match):
        D.UncertaintySet(**kwargs)


def test_grid_and_sample():
    u = D.UncertaintySet(
        inertia_ratio=(0.8, 1.2), friction_scale=1.0, drive_time_constant=None,
        extra_delay_samples=(0, 2),
    )  # fmt: skip
    pts = u.grid(3)
    assert len(pts) == 3 * 1 * 1 * 2
    assert {p.inertia_ratio for p in pts} == {0.8, 1.0, 1.2}
    assert all(p.drive_time_constant is None and p.friction_scale == 1.0 for p in pts)
    assert u.active_axes == ("inertia_ratio", "extra_delay_samples")
    # a step gives ceil(range / step) + 1 points, ends included
    assert u.axis_values(step={"inertia_ratio": 0.15})["inertia_ratio"] == pytest.approx(
        (0.8, 0.9333333, 1.0666667, 1.2)
    )
    s1, s2 = u.sample(50, seed=3), u.sample(50, seed=3)
    assert s1 == s2 and all(u.contains(p) for p in s1)
    assert {p.extra_delay_samples for p in s1} == {0, 2}
    assert not u.contains(D.UncertaintyPoint(inertia_ratio=1.5, friction_scale=1.0))


@pytest.mark.parametrize("app", [LOW_FRICTION, HIGH_FRICTION], ids=["low", "high"])
def test_apply_maps_a_point_to_the_plant(app):
    u = D.UncertaintySet()
    pt = D.UncertaintyPoint(0.9, 0.7, 5e-4, 1)
    a = u.apply(app, pt)
    # (r J_n - m h^2) + m h^2 over J_n: a few u, amplified by m h^2 / J < 1 (1e-12 >> that);
    # the frictions are one multiplication (0.7 x: a single rounding)
    assert D.inertia_ratio(a) == pytest.approx(0.9, rel=1e-12)
    f0, f = app.plant.friction, a.plant.friction
    for name in ("viscous", "coulomb", "static"):
        assert getattr(f, name) == pytest.approx(0.7 * getattr(f0, name), rel=1e-12)
    assert (f.stribeck_velocity, f.smoothing_velocity) == (
        f0.stribeck_velocity,
        f0.smoothing_velocity,
    )
    assert a.plant.hinge_damping == pytest.approx(0.7 * app.plant.hinge_damping)
    assert a.plant.drive_time_constant == 5e-4
    assert a.controller.extra_delay_samples == 1
    # the controller's nominal model is untouched (the mismatch is the point)
    assert dataclasses.replace(a.controller, extra_delay_samples=0) == app.controller
    assert a.plant.moving_mass == app.plant.moving_mass and a.plant.linkage == app.plant.linkage


def test_off_axes_reproduce_the_apparatus_exactly():
    off = D.UncertaintySet.off()
    assert off.grid() == [D.UncertaintyPoint()]
    assert off.apply(LOW_FRICTION, D.UncertaintyPoint()) is LOW_FRICTION
    # a set with every axis off certifies the apparatus itself: K_max at v2 as fspac_loop's
    from powerassist.diagrams.fspac_linearization import fspac_loop

    v = LOW_FRICTION.controller.vdtg
    cert = D.certify(
        LOW_FRICTION, None, off, 2.0, velocities=[v.v1, v.v2], below_v1=(), angles=None
    )
    k_ref, _ = st.stable_gain_limit(fspac_loop(LOW_FRICTION, v.v2, with_vdtg=False).L)
    assert cert.plants[0].k_max[1] == k_ref
    # over the angle range (the default): the smallest K_max of fspac_loop at those angles
    ends = D.certify(LOW_FRICTION, None, off, 2.0, velocities=[v.v1, v.v2], below_v1=())
    lo, hi = np.radians(LOW_FRICTION.plant.angle_range_deg)
    ks = [
        st.stable_gain_limit(fspac_loop(LOW_FRICTION, v.v2, angle=a, with_vdtg=False).L)[0]
        for a in np.linspace(lo, hi, D.DEFAULT_ANGLES)
    ]
    assert ends.plants[0].k_max[1] == min(ks) < k_ref


def test_apply_refuses_an_impossible_inertia():
    # the drive alone reflects m h^2: a ratio below it would need a negative door inertia
    with pytest.raises(ValueError, match=r"inertia_ratio .* door inertia"):
        D.UncertaintySet().apply(HIGH_FRICTION, D.UncertaintyPoint(inertia_ratio=0.1))
    with pytest.raises(TypeError, match="UncertaintyPoint"):
        D.UncertaintySet().apply(LOW_FRICTION, (1.0, 1.0))


# ---------------------------------------------------------------------------------------------
# The FSPAC certificate on a small grid (module fixture: 4 plants x 2 velocities)
# ---------------------------------------------------------------------------------------------

SMALL = D.UncertaintySet(
    inertia_ratio=(0.8, 1.2), friction_scale=(0.6, 1.4), drive_time_constant=None,
    extra_delay_samples=None,
)  # fmt: skip


@pytest.fixture(scope="module")
def low_cert():
    v = LOW_FRICTION.controller.vdtg
    # the thesis' [v1, v3] at the middle of the angle range (at the range's ends the thesis' v1
    # lies in the Stribeck region of the slower slider: some L is unstable there)
    return D.certified_vg_max(
        LOW_FRICTION, (v.v1, v.v2, v.v3), SMALL, 2.0, grid=2, n_velocities=2, angles=None
    )


def test_certified_vg_max_is_the_smallest_sector_over_the_margin(low_cert):
    vg, cert = low_cert
    sectors = np.concatenate([p.circle_sector for p in cert.plants])
    # by construction: vg = min(sector) / 2 * (1 - 1e-9) (certified_vg_max steps just inside
    # the bound) from the same sectors; rel 1e-8 is 10x that shrink
    assert vg == pytest.approx(np.min(sectors) / 2.0, rel=1e-8)
    assert cert.certified and cert.fraction_certified == 1.0
    assert len(cert.plants) == 4 and cert.plants[0].velocities.size == 2
    # the circle sector never exceeds K_max (a constant gain is one of the time-varying ones)
    kmax = np.concatenate([p.k_max for p in cert.plants])
    assert np.all(sectors <= kmax * (1 + 1e-6))
    # a VD-TG above it is not certified on the worst plant
    worst = cert.worst()
    law = VdtgParameters(vg * 1.01, cert.v1, cert.v2, cert.v3)
    over = D.certify(
        LOW_FRICTION, law, SMALL, 2.0, grid=2, velocities=2, loops=cert.loops, angles=None
    )
    assert not over.certified
    assert not next(p for p in over.plants if p.point == worst.point).certified


def test_mismatch_binds_at_low_frequency(low_cert):
    # the worst plant is a mismatched one (lowest inertia ratio), its Re L minimum far below
    # the Nyquist frequency (3142 rad/s): the observers' model error, not a delay
    _, cert = low_cert
    b = cert.binding()
    assert b["worst"]["point"]["inertia_ratio"] == 0.8
    assert b["worst"]["frequency_rad_s"] < 50.0
    assert b["per_axis"]["inertia_ratio"]["0.8"] < b["per_axis"]["inertia_ratio"]["1.2"]


def test_margins_at_v2_use_the_law_gain(low_cert):
    vg, cert = low_cert
    m = cert.worst().margins()
    assert m["gain"] == pytest.approx(vg) and m["velocity_rad_s"] == cert.v2
    # a gain margin of VGmax L can not exceed K_max(v2) / VGmax
    L2 = cert.loops.loop(cert.worst().point, cert.v2)
    k2 = st.stable_gain_limit(L2)[0]
    # same code path: margins() runs the same stable_gain_limit on the same L2 and stores
    # k2 / vg; times vg: two roundings (2u)
    assert m["k_max_over_gain"] * vg == pytest.approx(k2, rel=1e-12)
    assert m["gain_margin"] * vg <= k2 * (1 + 1e-3)


def test_constant_gain_certificate_uses_k_max(low_cert):
    _, cert = low_cert
    K = LOW_FRICTION.controller.constant_gain
    c = D.certify(LOW_FRICTION, K, SMALL, 2.0, grid=2, velocities=2, loops=cert.loops, angles=None)
    assert c.certified_gain == pytest.approx(min(p.k_max.min() for p in c.plants) / 2.0)
    assert c.certified == (2.0 * K <= min(p.k_max.min() for p in c.plants))


# (e) certified plants' closed loops at VGmax: every eigenvalue inside the unit circle
def test_certified_plants_closed_loops_stable_at_vg_max(low_cert):
    vg, cert = low_cert
    n = 0
    for p in cert.plants:
        assert p.certified
        for v in p.velocities:
            L = cert.loops.loop(p.point, v)
            for K in (vg, cert.margin * vg * (1 - 1e-6)):
                assert np.max(np.abs(np.linalg.eigvals(st.closed_loop_matrix(L, K)))) < 1.0
                n += 1
    assert n == 2 * 4 * 2


# (b) grid density: halving the grid step changes the certified VGmax by less than 1 % (stated
# tolerance). Measured on the default set (5 x 5 x 2 x 2 plants, 6 velocities) with each axis'
# step halved in turn (9 inertia ratios, 9 friction scales, 3 lags, 11 velocities): 0 change
# for low, at most 9e-7 relative for high (the bound sits at a corner of the grid and at v1);
# this test halves the inertia step of a small set (0 measured)
GRID_DENSITY_RTOL = 0.01


def test_certified_vg_max_stable_to_grid_density():
    u = D.UncertaintySet(inertia_ratio=(0.8, 1.2), friction_scale=None,
                         drive_time_constant=None, extra_delay_samples=None)  # fmt: skip
    v = LOW_FRICTION.controller.vdtg
    loops = D.PlantLoops(LOW_FRICTION, u)
    coarse, _ = D.certified_vg_max(
        LOW_FRICTION, (v.v1, v.v2, v.v3), u, 2.0, step={"inertia_ratio": 0.2},
        n_velocities=2, loops=loops, angles=None,
    )  # fmt: skip
    fine, _ = D.certified_vg_max(
        LOW_FRICTION, (v.v1, v.v2, v.v3), u, 2.0, step={"inertia_ratio": 0.1},
        n_velocities=2, loops=loops, angles=None,
    )  # fmt: skip
    # a finer grid only adds plants: linspace's points for n - 1 = 2 and 4 (steps 0.2 = 2 x 0.1,
    # exact) coincide bit for bit, so the minimum over the superset is <= exactly
    assert fine <= coarse * (1 + 1e-12)
    assert abs(fine - coarse) <= GRID_DENSITY_RTOL * coarse


# ---------------------------------------------------------------------------------------------
# (d) v1 from the friction model; v3 from the safety limit; the design
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("app", [LOW_FRICTION, HIGH_FRICTION], ids=["low", "high"])
def test_v1_is_where_friction_becomes_linear(app):
    tol = 0.05
    u = D.UncertaintySet(friction_scale=(0.5, 1.5))
    v1 = D.linear_friction_velocity(app, tol, u)
    # the friction function itself, at the slowest slider (smallest |h| of the angle range)
    p = app.plant
    th = np.radians(np.linspace(*p.angle_range_deg, 61))
    h = np.min(np.abs(p.linkage.transmission_ratio(th)))
    f = p.friction

    def force_dev(v):
        x = h * v
        return abs(float(friction_force(x, f)) - (f.viscous * x + f.coulomb)) / f.coulomb

    def slope_dev(v):
        x, dx = h * v, h * v * 1e-5
        slope = (float(friction_force(x + dx, f)) - float(friction_force(x - dx, f))) / (2 * dx)
        return abs(slope - f.viscous) / f.viscous

    # the Stribeck slope binds (the force is within 5 % of F_c well below v1)
    assert slope_dev(0.99 * v1) > tol >= slope_dev(1.01 * v1)
    assert slope_dev(1.01 * v1) > 0.8 * tol  # just above: close to the tolerance
    assert force_dev(0.99 * v1) < tol and force_dev(1.01 * v1) < tol
    # past v1 it stays linear
    assert all(slope_dev(v) <= tol for v in np.geomspace(1.01 * v1, 10.0, 50))
    # the friction scale multiplies F_c, F_s and b alike: v1 does not move with it
    assert D.linear_friction_velocity(app, tol, None) == pytest.approx(v1, rel=1e-6)


def test_v1_refuses_a_bad_tolerance():
    with pytest.raises(ValueError, match="tolerance"):
        D.linear_friction_velocity(LOW_FRICTION, 0.0)


def test_v3_from_the_kinetic_energy_limit():
    u = D.UncertaintySet(inertia_ratio=(0.8, 1.2))
    v3 = D.SafetyLimit().max_velocity(LOW_FRICTION, u)
    big = u.apply(LOW_FRICTION, D.UncertaintyPoint(inertia_ratio=1.2)).plant
    th = np.radians(np.linspace(*big.angle_range_deg, 61))
    J = float(np.max(big.inertia(th)))
    # the same J (same grid and plant); 0.5 J sqrt(2 E / J)^2 = E to a few roundings (~5u)
    assert 0.5 * J * v3**2 == pytest.approx(D.DOOR_KINETIC_ENERGY_LIMIT, rel=1e-12)
    assert D.DOOR_KINETIC_ENERGY_LIMIT == pytest.approx(1.69, abs=0.01)  # A156.19 Sec. 4.5
    tip = D.SafetyLimit(kinetic_energy=None, tip_speed=0.25).max_velocity(LOW_FRICTION)
    assert tip == pytest.approx(0.25 / LOW_FRICTION.plant.door_length)
    with pytest.raises(ValueError, match="kinetic_energy"):
        D.SafetyLimit(kinetic_energy=None, tip_speed=None)


@pytest.fixture(scope="module")
def designs():
    """The design on the small set with the simulation-free objective, at two v2 densities."""
    out = {}
    loops = D.PlantLoops(LOW_FRICTION, SMALL)
    for n in (6, 11):
        out[n] = D.design_vdtg(
            LOW_FRICTION, SMALL, 2.0, D.ReferenceAssist(), n_v2=n, refine_rounds=7,
            refine_points=1, grid=2, n_velocities=2, loops=loops,
        )  # fmt: skip
    return out


def test_design_vdtg(designs, low_cert):
    d = designs[6]
    assert d.certificate.certified
    assert d.v1 == pytest.approx(D.linear_friction_velocity(LOW_FRICTION, 0.05, SMALL))
    assert d.v3 == pytest.approx(D.SafetyLimit().max_velocity(LOW_FRICTION, SMALL))
    assert d.v1 < d.v2 < d.v3
    assert not d.v2_at_edge
    # VGmax is the certified one for the designed [v1, v3]
    vg, _ = D.certified_vg_max(
        LOW_FRICTION, (d.v1, d.v2, d.v3), SMALL, 2.0, grid=2, n_velocities=2,
        loops=d.certificate.loops,
    )  # fmt: skip
    # same code path: certified_vg_max on the same loops and (v1, v2, v3) as design_vdtg's
    assert d.vg_max == pytest.approx(vg, rel=1e-9)
    # the chosen v2 is the best evaluated, and no point of a dense scan is much better
    cost = D.ReferenceAssist()([D.with_vdtg(LOW_FRICTION, d.params)])[0]
    assert cost == np.min(d.v2_costs)
    dense = np.geomspace(d.v1, d.v3, 402)[1:-1]
    scan = D.ReferenceAssist()(
        [D.with_vdtg(LOW_FRICTION, VdtgParameters(d.vg_max, d.v1, v, d.v3)) for v in dense]
    )
    assert cost <= np.min(scan) + 1e-3 * abs(np.min(scan))


# (b) the designed v2 with the v2 grid step halved (log-spaced: 6 -> 11 candidates, then 7
# refinement rounds of one point a side) moves by less than 2 % (the refinement's resolution:
# the grid's log step 0.70 x 0.5^7 = 0.55 %; measured: 0.32 %, 0.2167 -> 0.2160 rad/s)
DESIGN_V2_RTOL = 0.02


def test_design_stable_to_grid_density(designs):
    a, b = designs[6], designs[11]
    assert (a.v1, a.v3, a.vg_max) == (b.v1, b.v3, b.vg_max)
    assert b.v2 == pytest.approx(a.v2, rel=DESIGN_V2_RTOL)


def test_compare_with_thesis(designs):
    d = designs[6]
    cmp = D.compare_with_thesis(d, LOW_FRICTION)
    assert cmp["v1"]["thesis"] == 0.005 and cmp["vg_max"]["thesis"] == 0.85  # thesis Tab. 4.4
    assert cmp["v1"]["recovered"] == (abs(d.v1 / 0.005 - 1) <= 0.25)
    assert cmp["v2_over_v1"]["designed"] == pytest.approx(d.v2 / d.v1)
    assert cmp["v2_over_v1"]["thesis_values"] == pytest.approx(10.0)  # 0.05 / 0.005
    assert cmp["vg_max_over_p"]["thesis_values"] == pytest.approx(0.85 / 0.6)
    assert cmp["vg_max_over_p"]["recovered"] == (1.4 <= d.vg_max / 0.6 <= 2.4)


def test_mechanism_limits_show_what_binds_and_where():
    # low friction: the inertia mismatch alone binds at a low frequency (the observers'
    # bandwidth 1/T = 6.7 rad/s); a 3 ms force lag alone lowers the nominal bound much less and
    # binds at tens of rad/s (measured: 16.6 at 2.5 rad/s; 265 at 64 rad/s; alone 402)
    u = D.UncertaintySet(inertia_ratio=(0.8, 1.0), friction_scale=None,
                         drive_time_constant=(0.0, 3e-3), extra_delay_samples=None)  # fmt: skip
    r = D.mechanism_limits(LOW_FRICTION, u, 2.0, grid=2, velocities=2, angles=None)
    mis, lag, alone = r["inertia_ratio"], r["drive_time_constant"], r["apparatus_alone"]
    assert mis["certified_gain"] < lag["certified_gain"] < alone["certified_gain"]
    assert mis["worst"] == "rJ=0.8" and lag["worst"] == "tau_ms=3"
    assert mis["frequency_rad_s"] < 10.0 < 30.0 < lag["frequency_rad_s"]


def test_certify_on_an_executor_matches_serial():
    # the pool path (run_sweep, one case per plant) through an in-process executor
    from concurrent.futures import ThreadPoolExecutor

    u = D.UncertaintySet(inertia_ratio=(0.8, 1.2), friction_scale=None,
                         drive_time_constant=None, extra_delay_samples=None)  # fmt: skip
    with ThreadPoolExecutor(1) as ex:
        # the pool path linearises at the middle of the angle range (angles=None)
        pooled = D.certify(
            LOW_FRICTION, None, u, 2.0, grid=2, velocities=2, executor=ex, angles=None
        )
    serial = D.certify(LOW_FRICTION, None, u, 2.0, grid=2, velocities=2, angles=None)
    assert pooled.certified_gain == serial.certified_gain
    for a, b in zip(pooled.plants, serial.plants, strict=True):
        np.testing.assert_array_equal(a.k_max, b.k_max)
        np.testing.assert_array_equal(a.circle_sector, b.circle_sector)
        assert a.below_v1 == b.below_v1


def test_certified_vg_max_over_the_angle_range_stable_to_grid_density():
    """The default certificate (door angles over the range) on the binding axis of the
    high-friction door (friction scale): halving the step moves the certified VGmax by less
    than GRID_DENSITY_RTOL, and the bound sits at a DC crossing (a real pole through z = 1)."""
    u = D.UncertaintySet(inertia_ratio=None, friction_scale=(0.5, 1.5),
                         drive_time_constant=None, extra_delay_samples=None)  # fmt: skip
    v1 = D.linear_friction_velocity(HIGH_FRICTION, 0.05, u)
    v3 = D.SafetyLimit().max_velocity(HIGH_FRICTION, u)
    loops = D.PlantLoops(HIGH_FRICTION, u)
    got = {}
    for step in (0.5, 0.25):
        got[step], cert = D.certified_vg_max(
            HIGH_FRICTION, (v1, (v1 * v3) ** 0.5, v3), u, 2.0, step={"friction_scale": step},
            n_velocities=2, loops=loops,
        )  # fmt: skip
    # superset of bit-identical points (linspace, n - 1 = 2 and 4): <= holds exactly
    assert got[0.25] <= got[0.5] * (1 + 1e-12)
    assert abs(got[0.25] - got[0.5]) <= GRID_DENSITY_RTOL * got[0.5]
    assert cert.binding()["worst"]["point"]["friction_scale"] == 0.5
    assert cert.binding()["worst"]["frequency_rad_s"] < 0.01
