"""powerassist.linearize and open_loop on diagrams with known answers, and the FSPAC loop through
the generic path against its piecewise construction (issue #10 items 1-2, issue #9 item 9)."""

from pathlib import Path

import control
import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Adder, Gain, LinearSystem, ZeroOrderHold

import powerassist
from powerassist.analysis import stability as st
from powerassist.analysis.linearization import DirectionalDerivativeWarning
from powerassist.diagrams.fspac_linearization import (
    fspac_loop,
    linearize_controller,
    linearize_plant,
    operating_point,
)
from powerassist.fmus import reference
from powerassist.systems.door.door_apparatus import HIGH_FRICTION, LOW_FRICTION
from powerassist.systems.fspac.velocity_dependent_triangular_gain import vdtg_gain

T = 0.01  # s, the sample period of the hand-built loops
A_P, B_P, K_I = 3.0, 2.0, 5.0  # plant x' = -a x + b u; integrator gain


def _sampled_loop():
    """First-order plant, zero-order hold, discrete integrator of r - y (sample period T)."""
    b = DiagramBuilder()
    plant = b.AddNamedSystem("plant", LinearSystem([[-A_P]], [[B_P]], [[1.0]], [[0.0]]))
    integ = b.AddNamedSystem(
        "integrator", LinearSystem([[1.0]], [[T * K_I]], [[1.0]], [[0.0]], time_period=T)
    )
    hold = b.AddNamedSystem("hold", ZeroOrderHold(T, 1))
    neg = b.AddNamedSystem("negate", Gain(-1.0, 1))
    add = b.AddNamedSystem("error", Adder(2, 1))
    b.ExportInput(add.get_input_port(0), "reference")
    b.Connect(plant.get_output_port(), neg.get_input_port())
    b.Connect(neg.get_output_port(), add.get_input_port(1))
    b.Connect(add.get_output_port(), integ.get_input_port())
    b.Connect(integ.get_output_port(), hold.get_input_port())
    b.Connect(hold.get_output_port(), plant.get_input_port())
    b.ExportOutput(plant.get_output_port(), "y")
    return b.Build()


def test_sampled_data_loop_is_the_analytic_discrete_model():
    # z = (x(t_n), w(t_n^-), h(t_n^-)): w+ = w + T k (r - x), h+ = w (the hold samples the
    # integrator's output before its update), x(t_n+1) = Phi x + Gamma h+ (Franklin-Powell-Workman
    # Sec. 4.3.3), so A = [[Phi, Gamma, 0], [-T k, 1, 0], [0, 1, 0]], B = [0, T k, 0]^T
    d = _sampled_loop()
    ctx = d.CreateDefaultContext()
    d.get_input_port(0).FixValue(ctx, [0.3])
    ctx.get_mutable_continuous_state_vector().SetFromVector([0.2])
    sys = powerassist.linearize(d, ctx)
    phi = np.exp(-A_P * T)
    gam = B_P * (1 - phi) / A_P
    A = [[phi, gam, 0.0], [-T * K_I, 1.0, 0.0], [0.0, 1.0, 0.0]]
    # issue #20 audit: scipy's expm of [[A, B], [0, 0]] T (backward stable, ||.|| = 0.03) vs
    # np.exp and B (1 - phi) / a: few u each, and 1 - phi = 0.03 amplifies u 34x: ~4e-15
    # relative (measured 1e-17 abs); zeros and B, C, D are structural (AutoDiff of linear
    # maps: exact)
    np.testing.assert_allclose(sys.A, A, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(sys.B, [[0.0], [T * K_I], [0.0]], atol=1e-14)
    np.testing.assert_allclose(sys.C, [[1.0, 0.0, 0.0]], atol=1e-14)
    np.testing.assert_allclose(sys.D, [[0.0]], atol=1e-14)
    assert sys.dt == T
    assert sys.input_labels == ["reference"] and sys.output_labels == ["y"]
    assert sys.state_labels == ["plant:x[0]", "integrator:xd[0]", "hold:xd[0]"]


def test_sampled_data_model_predicts_the_simulation():
    # the closed loop's response to a reference step, sampled at t_n, equals the discrete model's
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.primitives import LogVectorOutput

    b = DiagramBuilder()
    loop = b.AddSystem(_sampled_loop())
    b.ExportInput(loop.get_input_port(0), "reference")
    log = LogVectorOutput(loop.get_output_port(0), b, T)
    root = b.Build()
    sim = Simulator(root)
    ctx = sim.get_mutable_context()
    root.get_input_port(0).FixValue(ctx, [1.0])
    sim.get_mutable_integrator().set_target_accuracy(1e-10)
    sim.AdvanceTo(20 * T + 1e-9)
    y_sim = log.FindLog(ctx).data()[0]
    lin = powerassist.linearize(_sampled_loop())  # default context: zero state, zero input
    resp = control.forced_response(lin, np.arange(21) * T, np.ones(21))
    # issue #20 audit: RK3 with error control vs the exact discrete model: each accepted step's
    # embedded-RK2 estimate is <= 1e-10 (absolute: |y| < 1), and RK3's own local error is
    # h |lambda| <= 0.03 times that; over the 465 steps taken: <= 1.4e-9 (measured 8.4e-12)
    np.testing.assert_allclose(y_sim[:21], resp.outputs, atol=1e-8)


def test_continuous_system_with_a_period_is_its_zoh_discretisation():
    A = [[0.0, 1.0], [-4.0, -0.5]]
    sysd = LinearSystem(A, [[0.0], [1.0]], [[1.0, 0.0]], [[0.0]])
    cont = powerassist.linearize(sysd)
    assert cont.dt == 0
    np.testing.assert_allclose(cont.A, A)
    zoh = powerassist.linearize(sysd, period=0.05)
    ref = control.c2d(control.ss(A, [[0.0], [1.0]], [[1.0, 0.0]], [[0.0]]), 0.05, "zoh")
    # same code path: both take scipy's expm of the same [[A, B], [0, 0]] * 0.05 (c2d's zoh);
    # bit-identical on any IEEE machine (measured 0)
    for m in "ABCD":
        np.testing.assert_allclose(getattr(zoh, m), getattr(ref, m), rtol=1e-12, atol=1e-15)


def test_discrete_system_and_a_wrong_period():
    lin = powerassist.linearize(LinearSystem([[0.5]], [[1.0]], [[2.0]], [[0.1]], time_period=0.1))
    assert lin.dt == 0.1
    np.testing.assert_allclose(
        [lin.A[0, 0], lin.B[0, 0], lin.C[0, 0], lin.D[0, 0]], [0.5, 1, 2, 0.1]
    )
    with pytest.raises(ValueError, match=r"updates every 0\.1 s; period 0\.2 s differs"):
        powerassist.linearize(
            LinearSystem([[0.5]], [[1.0]], [[2.0]], [[0.1]], time_period=0.1), period=0.2
        )


def test_no_input_and_no_output_ports():
    # issue #9 item 9: "linearize fails on any diagram without an input port"
    b = DiagramBuilder()
    osc = b.AddNamedSystem(
        "oscillator",
        LinearSystem([[0.0, 1.0], [-1.0, 0.0]], np.zeros((2, 0)), [[1.0, 0.0]], np.zeros((1, 0))),
    )
    b.ExportOutput(osc.get_output_port(), "position")
    no_input = b.Build()
    lin = powerassist.linearize(no_input)
    assert lin.ninputs == 0 and lin.noutputs == 1
    np.testing.assert_allclose(lin.A, [[0.0, 1.0], [-1.0, 0.0]])
    b = DiagramBuilder()
    sink = b.AddNamedSystem(
        "sink", LinearSystem([[-1.0]], [[1.0]], np.zeros((0, 1)), np.zeros((0, 1)))
    )
    b.ExportInput(sink.get_input_port(), "u")
    lin = powerassist.linearize(b.Build())
    assert lin.ninputs == 1 and lin.noutputs == 0
    np.testing.assert_allclose(lin.B, [[1.0]])


def test_unknown_ports_and_methods_are_named():
    d = _sampled_loop()
    with pytest.raises(ValueError, match="no input port 'force'"):
        powerassist.linearize(d, inputs="force")
    with pytest.raises(ValueError, match="method must be"):
        powerassist.linearize(d, method="magic")


# ---- open_loop ---------------------------------------------------------------------------------


def _continuous_loop(k: float):
    """u = -k y around the plant 1 / (s (s + 1)^2) (a Gain and an Adder-free negative feedback)."""
    b = DiagramBuilder()
    plant = b.AddNamedSystem("plant", LinearSystem(*_abcd(control.tf([1.0], [1.0, 2.0, 1.0, 0.0]))))
    gain = b.AddNamedSystem("gain", Gain(-k, 1))
    b.Connect(plant.get_output_port(), gain.get_input_port())
    b.Connect(gain.get_output_port(), plant.get_input_port())
    return b.Build()


def _abcd(tf):
    s = control.ss(tf)
    return s.A, s.B, s.C, s.D


def test_open_loop_sign_convention_and_margins():
    # L = k / (s (s + 1)^2) for the negative feedback: the gain margin is 2 / k (phase -180 deg
    # at w = 1 rad/s, |L| = k / 2 there), the same at the gain's input or output
    k = 0.5
    for at in ("gain.u0", "gain.y0", "plant.u0"):
        lp = powerassist.open_loop(_continuous_loop(k), at)
        w = np.logspace(-2, 2, 200)
        H = st.frequency_response(lp.L_full, w)
        np.testing.assert_allclose(H, k / (1j * w * (1j * w + 1) ** 2), rtol=1e-6)
        m = lp.margins()
        assert m["gain_margin"] == pytest.approx(2 / k, rel=1e-4)
        assert m["phase_crossover_rad_s"] == pytest.approx(1.0, rel=1e-4)
    K, _ = powerassist.open_loop(_continuous_loop(k), "gain.y0").gain_limit()
    assert K == pytest.approx(2 / k, rel=1e-5)
    d = _continuous_loop(k)  # the cut as (system, port) and the diagram from a factory
    K2, _ = powerassist.open_loop(d, (d.GetSubsystemByName("gain"), "y0")).gain_limit()
    K3, _ = powerassist.open_loop(lambda: _continuous_loop(k), ("gain", "u0")).gain_limit()
    # same code path: the same diagram and cut named two ways; bit-identical on any IEEE machine
    assert K2 == pytest.approx(K, rel=1e-9) and K3 == pytest.approx(K, rel=1e-9)
    dm = lp.disk_margins()
    # disk margins are more conservative than the gain margin; balanced disk of radius alpha:
    # gain factor (1 + alpha/2) / (1 - alpha/2) (Seiler, Packard, Gahinet 2020)
    assert 1 < dm.gain_margin < 2 / k
    assert dm.gain_margin == pytest.approx((1 + dm.disk_margin / 2) / (1 - dm.disk_margin / 2))


def test_open_loop_refuses_what_it_cannot_cut():
    with pytest.raises(ValueError, match="no port 'force'"):
        powerassist.open_loop(_continuous_loop(1.0), "gain.force")
    with pytest.raises(ValueError, match="no leaf system 'nope'"):
        powerassist.open_loop(_continuous_loop(1.0), "nope.u0")
    with pytest.raises(ValueError, match=r"SYSTEM\.PORT"):
        powerassist.open_loop(_continuous_loop(1.0), "gain")


def test_sampled_data_cut_on_the_continuous_side_reads_the_held_value():
    # cutting the hold -> plant connection (continuous consumer) and the integrator -> hold one
    # (discrete consumer) give the same loop up to the hold's one sample: both close the same loop
    d = _sampled_loop()
    for at in ("plant.u0", "hold.u", "integrator.u0"):
        lp = powerassist.open_loop(d, at)
        K, _ = lp.gain_limit()  # the integrator makes L marginal: open_loop_stable is False
        assert K > 1  # the diagram's own loop (K = 1) is stable
        # the loop closed at K = 1 is the diagram itself: its eigenvalues are the linearisation's
        full = powerassist.linearize(d)
        lam = np.sort_complex(np.linalg.eigvals(st.closed_loop_matrix(lp.L_full, 1.0)))
        # issue #20 audit: two 3x3 matrices equal up to the interconnection's roundings (u |A|,
        # |A| ~ 1); LAPACK's eigenvalues move by kappa(lambda) u |A|, kappa <= ~40 (the complex
        # pair is 0.055 apart): ~1e-14 (measured 0); 1e-10 leaves 1e4
        np.testing.assert_allclose(lam, np.sort_complex(np.linalg.eigvals(full.A)), atol=1e-10)


# ---- the FSPAC loop: generic path vs the piecewise construction ------------------------------


def fspac_loop_by_parts(app, velocity, plant=None):
    """The loop as this project built it before the generic path: the plant linearised alone,
    discretised with control.c2d (ZOH), the controller linearised alone (its force read after
    the update), joined by control.interconnect."""
    c = app.controller
    Ts = c.sample_period
    op = operating_point(app, velocity, float(vdtg_gain(velocity, c.vdtg)))
    P = linearize_plant(app, op, plant)
    continuous = P.dt == 0  # else a Co-Simulation plant, discrete at its step
    if continuous:
        P = control.c2d(P, Ts, "zoh")
    P = control.ss(P.A, P.B, P.C, P.D, Ts, inputs=["F"], outputs=["theta"])
    # a continuous plant sees the force after the controller's update; a Co-Simulation
    # plant's doStep (run first by Drake) the force before it
    C = linearize_controller(app, op, "constant", break_loop=True, force_after_update=continuous)
    G = control.interconnect(
        [P, C], inplist=["u"], outlist=["e"], inputs=["u"], outputs=["e"], dt=Ts
    )
    return control.ss(-G)


def _assert_same_matrices(a, b, rtol):
    for m in "ABCD":
        x, y = np.asarray(getattr(a, m)), np.asarray(getattr(b, m))
        assert x.shape == y.shape, m
        scale = max(float(np.max(np.abs(y))) if y.size else 0.0, 1.0)
        np.testing.assert_allclose(x, y, rtol=0, atol=rtol * scale, err_msg=m)


@pytest.fixture(scope="module")
def door_fmu(tmp_path_factory):
    from powerassist.fmus.build import ensure_fmu

    return ensure_fmu("door")


def _door_plant(kind, app, fmu):
    from powerassist.systems.door.fmu_door_plant import FmuDoorPlant, FmuDoorPlantCoSimulation

    if kind == "native":
        return None
    if kind == "fmu_me":
        return FmuDoorPlant(app.plant, fmu)
    return FmuDoorPlantCoSimulation(app.plant, fmu, app.controller.sample_period)


# Tolerances of the generic-vs-piecewise comparison (issue #20: a bound below the method's own
# error tests the CPU, not the code).
#
# Native and Model Exchange plants: exact derivatives (AutoDiffXd; the FMU's directional
# derivatives), discretised by two algorithms (control.c2d's scipy expm; Drake's sampled-data
# step), each backward stable: they agree to a few ulp times the norm of A*T and the loop's gains
# (measured 4e-16 of the largest entry). 1e-9 (~4.5e6 ulp) is far above that on any IEEE machine
# and still far below any error of composition (a wrong sign or a sample of delay changes
# entries by O(T * gain) ~ 1e-2 of the largest).
EXACT_PATH_RTOL = 1e-9
#
# Co-Simulation plant: both paths differentiate the FMU's 1 ms doStep (10 RK4 substeps of
# 0.1 ms, fmus/door/readme.md) by central differences at the relative step h = 1e-6. Their error
# is eps_f |f| / h (rounding) + h^2 |f'''| / 6 (truncation, ~1e-12 here). eps_f is the rounding
# of one doStep: a priori at most gamma_n = n u with n ~ 1000 operations (10 substeps x 4 stages
# x ~25 flops), u = 2^-53; |f| <= 2 (door angle in rad, velocity in rad/s at v2). That bounds
# the error of each O(1) entry of the step's Jacobian; the loop's largest entries are the
# controller's gains times those rows, so the same bound holds relative to the largest entry.
# The paths evaluate the step at operating points that agree only to rounding, so their
# rounding errors are independent: twice the bound. (Measured: rounding noise 1.4e-10 to
# 2.8e-10 between h = 1e-6 and 1.1e-6 here; 2.9e-8 between the two paths on another machine.)
_CS_FD_STEP = 1e-6
CS_FD_RTOL = 2 * (1000 * 2.0**-53) * 2.0 / _CS_FD_STEP  # = 4.4e-7


@pytest.mark.parametrize("app", [LOW_FRICTION, HIGH_FRICTION], ids=["low", "high"])
@pytest.mark.parametrize("plant", ["native", "fmu_me", "fmu_cs"])
def test_fspac_generic_path_equals_the_piecewise_loop(app, plant, door_fmu, monkeypatch):
    # issue #10 Tests: the FSPAC loop through the generic path equals fspac_loop's (piecewise)
    # matrices, native, FMU ME and FMU CS plants, to the tolerances derived above

    def make():
        return _door_plant(plant, app, door_fmu)

    v = app.controller.vdtg.v2
    rtol = CS_FD_RTOL if plant == "fmu_cs" else EXACT_PATH_RTOL
    generic = fspac_loop(app, v, with_vdtg=False, plant=make())
    ref = fspac_loop_by_parts(app, v, make())
    _assert_same_matrices(generic.L_full, ref, rtol)
    n = np.asarray(ref.A).shape[0]
    reduced = st.remove_fixed_modes(ref)
    Ts = app.controller.sample_period
    w = st.unit_circle_frequencies(Ts, 500)
    H = st.frequency_response(reduced, w)
    # The reduced models may keep different fixed modes (eigenvectors of repeated eigenvalues).
    # First order: entry errors of at most rtol of the largest entry (n of them in a row) move
    # the frequency response by n * rtol relative, except near z = 1, where the frozen door
    # angle's integrator and the velocity estimator's differencing nearly cancel: a shift delta
    # of that pole-zero pair changes L by delta / |e^{j w T} - 1| relative (measured: 1e-10 of
    # FD noise in the CS matrices moved H by 4e-5 at w = 1e-3 rad/s, where |z - 1| = 1e-5).
    amplification = 1.0 + 1.0 / np.abs(np.exp(1j * w * Ts) - 1.0)
    bound = n * rtol * amplification * np.max(np.abs(H))
    err = np.abs(st.frequency_response(generic.L, w) - H)
    assert np.all(err <= bound), f"worst err/bound {np.max(err / bound):.3g}"
    k_generic = st.stable_gain_limit(generic.L)[0]
    k_ref = st.stable_gain_limit(reduced)[0]
    if plant != "fmu_cs":
        # exact-derivative paths: K_max is a root of a smooth function of the matrices, moved
        # relatively by their relative difference times its condition; 1e-6 leaves a condition
        # number of 1e3 at the 1e-9 bound
        assert k_generic == pytest.approx(k_ref, rel=1e-6)
        return
    # Co-Simulation: K_max is set by the near cancellation at z = 1, so it is known only to the
    # finite differences' error (measured: K_max moves 1.2e-3 to 1.7e-3 relative when h changes
    # by 10 %; and the fixed-mode reduction, which decides near-fixed modes by a threshold,
    # moved it 1.8e-4 between matrices equal to 3e-16). That error is measured here: the
    # reference again at h' = 2h (rounding independent of the first, truncation still ~1e-11);
    # the paths' K_max agree within 4 times the change it makes (a sample of the FD error, not
    # its bound). The CS loop's K_max is ill-conditioned in its finite differences (issue #20).
    import powerassist.analysis.fmu_cosimulation as fc

    orig = fc.cosimulation_jacobians
    monkeypatch.setattr(
        fc,
        "cosimulation_jacobians",
        lambda leaf, sub, step, who: orig(leaf, sub, 2 * _CS_FD_STEP, who),
    )
    ref2 = fspac_loop_by_parts(app, v, make())
    monkeypatch.undo()
    k2 = st.stable_gain_limit(st.remove_fixed_modes(ref2))[0]
    assert abs(k_generic - k_ref) <= 4 * abs(k2 - k_ref) + 1e-9 * k_ref


# ---- FMU directional derivatives checked against finite differences -----------------------------


@pytest.mark.parametrize("fmi", ["2.0", "3.0"])
def test_wrong_directional_derivatives_are_replaced_by_finite_differences(fmi):
    # issue #9 item 9: the Reference VanDerPol reports d(x0)/d(x0) = 0 for its output x0
    fmu = reference.need(fmi, "VanDerPol.fmu")
    from powerassist.systems.fmi.fmu_model_exchange_system import FmuModelExchangeSystem

    s = FmuModelExchangeSystem(fmu)
    ctx = s.CreateDefaultContext()
    x0 = ctx.get_continuous_state_vector().CopyToVector()
    assert s.jacobians(ctx)[2][0, 0] == 0.0  # the FMU's own answer, wrong
    with pytest.warns(DirectionalDerivativeWarning, match="disagree with central differences"):
        lin = powerassist.linearize(s, ctx, outputs=["x0", "x1"])
    # issue #20 audit: central differences (relative step 1e-6) of y = x: no truncation
    # (f''' = 0), rounding u |x| / h ~ 1.1e-16 * 2 / 2e-6 ~ 1e-10; 1e-8 leaves 100x
    np.testing.assert_allclose(lin.C, np.eye(2), atol=1e-8)
    mu = 1.0  # VanDerPol's default: x0' = x1, x1' = mu (1 - x0^2) x1 - x0
    A = [[0.0, 1.0], [-2 * mu * x0[0] * x0[1] - 1.0, mu * (1 - x0[0] ** 2)]]
    np.testing.assert_allclose(lin.A, A, atol=1e-7)
    # checked once: the second linearisation takes finite differences without a new check
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        powerassist.linearize(s, ctx, outputs=["x0", "x1"])
    s.free()


# ---- the user-gain example ---------------------------------------------------------------------


def test_own_gain_example_predicts_k_max_confirmed_by_simulation(tmp_path, monkeypatch):
    # issue #10 Tests: a bell-shaped gain LeafSystem in a user-built FSPAC loop; its K_max and
    # gain margin from the linear analysis, confirmed by simulating 0.9 and 1.1 times the limit
    import importlib.util

    path = Path(__file__).parents[2] / "examples" / "own_gain_bode.py"
    spec = importlib.util.spec_from_file_location("own_gain_bode", path)
    example = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(example)
    monkeypatch.chdir(tmp_path)
    out = example.main(simulate=True)
    assert out["gain_margin"] == pytest.approx(out["k_max_factor"], rel=2e-3)
    # the bell at its peak is the constant-gain loop there: the same K_max as fspac_loop's
    k_const, _ = st.stable_gain_limit(fspac_loop(LOW_FRICTION, example.V_PEAK, with_vdtg=False).L)
    assert out["k_max_factor"] * example.K_PEAK == pytest.approx(k_const, rel=1e-6)
    assert (out["sim_0.9"], out["sim_1.1"]) == ("settled", "oscillating")
    assert (tmp_path / "own_gain_bode.png").stat().st_size > 10_000


# ---- powerassist analyze MODULE:FACTORY ---------------------------------------------------------


def test_analyze_your_own_factory_cli(tmp_path, monkeypatch, capsys):
    import json

    from powerassist.app.cli import main

    monkeypatch.syspath_prepend(str(Path(__file__).parent))
    argv = [
        "analyze",
        "user_loop_factory:make_loop",
        "--break-at",
        "negate.y0",
        "--operating-point",
        "user_loop_factory:operating_points",
        "--gain",
        "2",
        "--out",
        str(tmp_path),
    ]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "loop cut at negate.y0" in out and "x = 1" in out
    m = json.loads((tmp_path / "margins.json").read_text())
    assert [p["label"] for p in m["operating_points"]] == ["x = 0", "x = 1"]
    # a linear loop: the same K_max at both points, and the margins of 2 L are half of L's
    k = m["operating_points"][0]["k_max"]
    # same code path: AutoDiff of linear systems gives the same matrices at any state (exact
    # products by unit gradients), so the two K_max are bit-identical
    assert m["operating_points"][1]["k_max"] == pytest.approx(k, rel=1e-9)
    assert m["operating_points"][0]["gain_margin"] == pytest.approx(k / 2, rel=2e-3)
    assert (tmp_path / "bode.png").exists() and (tmp_path / "nyquist.png").exists()
    # bad input: clear one-line errors, exit status 2
    assert main(["analyze", "user_loop_factory:make_loop"]) == 2
    assert "needs --break-at" in capsys.readouterr().err
    assert main(["analyze", "user_loop_factory:make_loop", "--break-at", "negate.nope"]) == 2
    assert "no port 'nope'" in capsys.readouterr().err
    assert main(["analyze", "no_such_module:f", "--break-at", "a.b"]) == 2
    assert "cannot import module 'no_such_module'" in capsys.readouterr().err


def test_cosimulation_loop_k_max_is_confirmed_by_simulation(door_fmu):
    # the FSPAC loop with the door FMU as Co-Simulation (1 ms steps): its doStep runs before the
    # controller's update, so the loop's K_max is close to the native plant's (3383 vs 3379 N m
    # s/rad at v2, high friction, measured), and simulating the non-linear loop at 0.9 and 1.1
    # times it settles and oscillates
    from powerassist.analysis.fspac_analysis import validate_by_simulation

    app, v = HIGH_FRICTION, HIGH_FRICTION.controller.vdtg.v2
    K, ok = st.stable_gain_limit(
        fspac_loop(app, v, with_vdtg=False, plant=_door_plant("fmu_cs", app, door_fmu)).L
    )
    K_native, _ = st.stable_gain_limit(fspac_loop(app, v, with_vdtg=False).L)
    assert ok and K == pytest.approx(K_native, rel=5e-3)
    for factor, verdict in ((0.9, "settled"), (1.1, "oscillating")):
        res = validate_by_simulation(app, factor * K, v, plant=_door_plant("fmu_cs", app, door_fmu))
        assert res["verdict"] == verdict, res


def test_two_cuts_give_a_mimo_loop_with_disk_margins():
    # cutting the same loop in two places: a 2 x 2 L; python-control's MIMO disk margins (the
    # simultaneous margin is at most the SISO one), and K_max asks for SISO
    lp2 = powerassist.open_loop(_continuous_loop(0.5), ["gain.u0", "plant.u0"])
    assert (lp2.L.noutputs, lp2.L.ninputs) == (2, 2)
    dm2 = lp2.disk_margins()
    dm1 = powerassist.open_loop(_continuous_loop(0.5), "gain.u0").disk_margins()
    # issue #20 audit: an inequality that may hold with equality; the MIMO margin (singular
    # values) and the SISO one (|.|) on the same grid differ by cond * u ~ 1e-15 relative
    assert 1 < dm2.gain_margin <= dm1.gain_margin * (1 + 1e-9)
    with pytest.raises(ValueError, match="must be SISO"):
        lp2.gain_limit()


def test_a_cut_read_by_both_continuous_and_discrete_parts_is_refused():
    # the hold's output feeds the plant (continuous) and a discrete copy: no exact discrete L
    b = DiagramBuilder()
    plant = b.AddNamedSystem("plant", LinearSystem([[-A_P]], [[B_P]], [[1.0]], [[0.0]]))
    hold = b.AddNamedSystem("hold", ZeroOrderHold(T, 1))
    copy = b.AddNamedSystem("copy", LinearSystem([[0.0]], [[1.0]], [[1.0]], [[0.0]], time_period=T))
    neg = b.AddNamedSystem("negate", Gain(-1.0, 1))
    b.Connect(plant.get_output_port(), neg.get_input_port())
    b.Connect(neg.get_output_port(), hold.get_input_port())
    b.Connect(hold.get_output_port(), plant.get_input_port())
    b.Connect(hold.get_output_port(), copy.get_input_port())
    with pytest.raises(ValueError, match="feeds both continuous dynamics and discrete updates"):
        powerassist.open_loop(b.Build(), "hold.y")


def test_system_exit_becomes_a_value_error():
    # pydrake raises SystemExit on some bad arguments, which `except Exception` misses
    from pydrake.systems.framework import LeafSystem

    class Exits(LeafSystem):
        def __init__(self):
            super().__init__()
            self.DeclareVectorInputPort("u", 1)
            self.DeclareVectorOutputPort("y", 1, self._calc)

        def _calc(self, context, out):
            raise SystemExit("a bad argument")

    with pytest.raises(ValueError, match="Drake refused Exits: a bad argument"):
        powerassist.linearize(Exits())


def test_describing_function_and_gain_limits_through_open_loop():
    # L = 4 / (s (s + 1)^2) with a unit saturation at the cut: the describing function predicts
    # the limit cycle at w = 1 rad/s where N(a) = 1/2, i.e. a = 2.475 (Khalil Sec. 7.2)
    from scipy.optimize import brentq

    lp = powerassist.open_loop(_continuous_loop(4.0), "gain.u0")
    inter, _ = lp.describing_function(
        control.saturation_nonlinearity(1.0), np.linspace(1.01, 10, 200)
    )

    def n_sat(a):
        return 2 / np.pi * (np.arcsin(1 / a) + np.sqrt(1 - 1 / a**2) / a)

    a_expected = brentq(lambda a: n_sat(a) - 0.5, 1.01, 10)
    assert len(inter) == 1
    assert inter[0][0] == pytest.approx(a_expected, rel=1e-2)
    assert inter[0][1] == pytest.approx(1.0, rel=1e-2)
    # K_max over operating points (a linear loop: the same at every point)
    d = _continuous_loop(1.0)

    def at(x):
        return lambda diagram, ctx: ctx.get_mutable_continuous_state_vector().SetFromVector(
            [x, 0, 0]
        )

    from powerassist.analysis.loops import gain_limits

    rows = gain_limits(d, "gain.u0", {"rest": at(0.0), "moved": at(1.0)})
    assert [r["label"] for r in rows] == ["rest", "moved"]
    assert all(r["k_max"] == pytest.approx(2.0, rel=1e-5) for r in rows)
