"""The closed-loop arm: plant vs MultibodyPlant, controllers, ensembles, settling (both papers)."""

import functools

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from powerassist.diagrams.arm_closed_loop import make_arm_diagram, settling, simulate_arms
from powerassist.systems.arm.arm_control import operational_space_pd, resolve_with_limit
from powerassist.systems.arm.arm_controllers import desired_positions
from powerassist.systems.arm.arm_dynamics import (
    TwoLinkArmParameters,
    bias_torque,
    forward_dynamics,
    mass_matrix,
)
from powerassist.systems.arm.biarticular_transmission import BiarticularTransmission
from powerassist.systems.arm.multibody_arm_plant import MODEL_FILE, MultibodyArmPlant, arm_urdf
from powerassist.systems.arm.muscle_model import MuscleModel
from powerassist.systems.arm.two_link_arm_plant import TwoLinkArmPlant
from powerassist.systems.redundancy.resolution import MuscleLimits, two_norm_torques

P = TwoLinkArmParameters()
STATES = [
    np.array([0.3, 1.1, 0.7, -0.4]),
    np.array([-2.0, 0.2, -1.5, 3.0]),
    np.array([1.0, -2.5, 0.0, 0.9]),
]


def test_shipped_model_file_is_the_generated_one():
    assert MODEL_FILE.read_text() == arm_urdf(P)


@pytest.mark.parametrize("x", STATES, ids=["a", "b", "c"])
def test_mass_matrix_and_bias_match_multibody_plant(x):
    m = MultibodyArmPlant(model_file=MODEL_FILE)
    mbp = m.multibody_plant
    ctx = mbp.CreateDefaultContext()
    mbp.SetPositionsAndVelocities(ctx, x)
    # issue #20 audit: closed form vs Drake's composite-body algorithm: a few u of entries
    # and terms <= ~10 (~1e-15; measured 1.8e-15 M, 4.4e-16 bias, where one bias entry is 0
    # mathematically); the default rtol 1e-7 covers the rest
    np.testing.assert_allclose(mass_matrix(x[:2], P), mbp.CalcMassMatrix(ctx), atol=1e-12)
    np.testing.assert_allclose(bias_torque(x[:2], x[2:], P), mbp.CalcBiasTerm(ctx), atol=1e-12)


def _simulate_plant(plant, x0, torque, t_end):
    ctx = plant.CreateDefaultContext()
    plant.set_arm_states(ctx, x0)
    plant.GetInputPort("joint_torque").FixValue(ctx, torque)
    sim = Simulator(plant, ctx)
    sim.get_mutable_integrator().set_target_accuracy(1e-12)
    sim.AdvanceTo(t_end)
    return plant.GetOutputPort("state").Eval(ctx).copy()


def test_trajectories_match_multibody_plant():
    x0 = STATES[0]
    a = _simulate_plant(TwoLinkArmPlant(P), x0, [0.4, -0.2], 1.0)
    b = _simulate_plant(MultibodyArmPlant(P), x0, [0.4, -0.2], 1.0)
    # issue #20 audit: two RK3 runs at accuracy 1e-12 (~4200 steps of h ~ 2.4e-4 s): each
    # step's estimate (RK2's error) <= 1e-12 |x|, RK3's own error h |lambda| ~ 2.4e-3 times that:
    # <= 1e-11 per run, grown <= e^3 over 1 s; right-hand sides differ by a few u (~1e-15).
    # <= ~2e-10 (measured 9.7e-14)
    np.testing.assert_allclose(a, b, atol=1e-9)


def test_plant_structure_and_ensemble():
    s = TwoLinkArmPlant(P, num_arms=3)
    assert s.num_continuous_states() == 12
    assert s.GetInputPort("joint_torque").size() == 6
    assert [s.get_output_port(i).get_name() for i in range(3)] == [
        "state",
        "end_effector_position",
        "end_effector_velocity",
    ]
    ctx = s.CreateDefaultContext()
    s.set_arm_states(ctx, np.array(STATES))
    s.GetInputPort("joint_torque").FixValue(ctx, np.ravel([[0.1, 0.2], [0.0, 0.0], [-1.0, 0.5]]))
    d = s.EvalTimeDerivatives(ctx).CopyToVector().reshape(3, 4)
    for k, x in enumerate(STATES):
        np.testing.assert_allclose(
            d[k, 2:], forward_dynamics(x[:2], x[2:], [[0.1, 0.2], [0.0, 0.0], [-1.0, 0.5]][k], P)
        )


def test_negative_inertia_raises():
    with pytest.raises(ValueError, match=r"inertias .* must be > 0; got -1"):
        TwoLinkArmParameters(inertias=(-1.0, 1.0))


def test_transmission_and_muscles():
    t = BiarticularTransmission(2)
    ctx = t.CreateDefaultContext()
    t.GetInputPort("actuator_torque").FixValue(ctx, [1, 2, 3, -1, 0, 1])
    np.testing.assert_array_equal(t.GetOutputPort("joint_torque").Eval(ctx), [4, 5, 0, 1])
    m = MuscleModel(MuscleLimits.symmetric((1.0, 1.0, 1.0), moment_arm=0.5))
    c = m.CreateDefaultContext()
    m.GetInputPort("muscle_activation").FixValue(
        c, [0.0, 1.0, 3.0, 0.0, 0.5, 0.25]
    )  # e2 above its 2 N limit
    np.testing.assert_allclose(m.GetOutputPort("actuator_torque").Eval(c), [0.5, -1.0, -0.125])
    assert m.GetOutputPort("saturated").Eval(c)[0] == 1.0


def test_eq_17_peak_torques_infinity_norm_paper():
    # infinity-norm paper Sec. VI.A: tau_max 0.7681 (2-norm) and 0.5760 (infinity norm) at the step
    q = np.radians([0.0, 90.0])
    T = operational_space_pd(np.array([*q, 0, 0]), desired_positions(q, 0.0, 0.01)[0], P, 39.5, 8.9)
    assert np.max(np.abs(two_norm_torques(T))) == pytest.approx(0.7681, abs=5e-5)
    assert np.max(np.abs(resolve_with_limit(T, "infinity_norm", 1.0, "none"))) == pytest.approx(
        0.5760, abs=5e-5
    )


@pytest.mark.parametrize("mode", ["loop", "exact"])
def test_limit_modes_respect_the_limit(mode):
    T = np.array([[-1.152, -1.152], [0.3, -2.0]])
    tau = resolve_with_limit(T, "two_norm", 0.576, mode)
    # tau scaled by limit / max|tau|: within a few u of 0.576 (1e-12 >> 2e-16)
    assert np.all(np.abs(tau) <= 0.576 + 1e-12)
    if mode == "exact":
        assert np.max(np.abs(tau[0])) == pytest.approx(0.576)


@functools.cache
def _fig7_native_settling(method):
    """Settling of the NLPDC paper's Fig. 7 step on the native plant (one run per method, shared
    by test_nlpdc_paper_fig7 and test_multibody_plant_selectable_for_a_single_run)."""
    q0 = np.radians([0.0, 15.0])
    r = simulate_arms(
        make_arm_diagram(method, 1), q0, desired_positions(q0, np.radians(90.0), 0.01), 3.0
    )
    return settling(r, 0.01)


@pytest.mark.parametrize(
    ("method", "st", "errtot"),
    [
        ("pdc", 1.22, 0.0045),
        ("nlpdc", 0.95, 0.0025),
    ],  # NLPDC paper Fig. 7 (theta_des = 90 deg, ERRATA 9)
)
def test_nlpdc_paper_fig7(method, st, errtot):
    s, e = _fig7_native_settling(method)
    assert s[0] == pytest.approx(st, abs=5e-3)
    assert e[0] == pytest.approx(errtot, abs=5e-5)


def test_ensemble_equals_single_runs():
    q0 = np.radians([0.0, 45.0])
    th = np.radians([10.0, 130.0, 250.0])
    Xd = desired_positions(np.tile(q0, (3, 1)), th, 0.01)
    ens = settling(simulate_arms(make_arm_diagram("pdc", 3), q0, Xd, 3.0), 0.01)[0]
    for k in range(3):
        one = settling(simulate_arms(make_arm_diagram("pdc", 1), q0, Xd[k], 3.0), 0.01)[0][0]
        assert ens[k] == pytest.approx(one, abs=1e-3)  # 1 ms: the settling-time accuracy target


def test_settling_time_against_fine_fixed_step_reference():
    # dense output + interpolation vs a fixed-step RK4 at 0.1 ms with 0.1 ms evaluation
    from scipy.integrate import solve_ivp

    from powerassist.systems.arm.arm_control import max_force_activations
    from powerassist.systems.redundancy.resolution import TRANSMISSION, activations_to_torques

    q0 = np.radians([0.0, 60.0])
    Xd = desired_positions(q0, np.radians(200.0), 0.01)
    lim = MuscleLimits.symmetric((1000.0, 1000.0, 1000.0))
    s_dense = settling(simulate_arms(make_arm_diagram("pdc", 1), q0, Xd, 3.0, accuracy=1e-6), 0.01)[
        0
    ][0]

    def f(t, y):
        act, _ = max_force_activations(y[None], Xd, P, 39.5, 8.9, "pdc", lim)
        T = activations_to_torques(act) @ TRANSMISSION.T
        return np.r_[y[2:], forward_dynamics(y[None, :2], y[None, 2:], T, P)[0]]

    ts = np.arange(0, 3.0, 1e-4)
    sol = solve_ivp(
        f, (0, 3.0), np.r_[q0, 0, 0], t_eval=ts, rtol=1e-10, atol=1e-12, method="DOP853"
    )
    from powerassist.systems.arm.arm_dynamics import forward_kinematics

    err = np.hypot(*(Xd[0] - forward_kinematics(sol.y[:2].T, P.lengths)).T)
    out = np.nonzero(err > 0.02 * 0.01)[0]
    s_ref = ts[out[-1] + 1]
    assert s_dense == pytest.approx(s_ref, abs=1e-3)


def test_target_outside_workspace_raises():
    q0 = np.radians([0.0, 20.0])
    with pytest.raises(ValueError, match="outside the workspace"):
        simulate_arms(make_arm_diagram("two_norm", 1), q0, [[2.5, 0.0]], 1.0)


def test_path_through_singularity_stops_clearly(tmp_path):
    from powerassist.core.logs import McapLog, read_mcap
    from powerassist.systems.arm.arm_dynamics import forward_kinematics

    q0 = np.radians([0.0, 20.0])
    X0 = forward_kinematics(q0, P.lengths)
    Xd = 2.0 * X0 / np.linalg.norm(X0)  # on the boundary: reaching it needs theta2 = 0
    path = tmp_path / "fail.mcap"
    with pytest.raises(RuntimeError, match="singular arm configuration"):
        with McapLog(path) as log:
            simulate_arms(make_arm_diagram("two_norm", 1), q0, Xd[None], 3.0, log=log)
    logged = read_mcap(path)  # a valid file holding what was logged before the stop
    assert logged["/arm0/joint"]["time"][-1] > 0.1
    assert np.all(np.isfinite(logged["/arm0/torque"]["T1"]))


def test_multibody_plant_selectable_for_a_single_run():
    q0 = np.radians([0.0, 15.0])
    Xd = desired_positions(q0, np.radians(90.0), 0.01)
    a = _fig7_native_settling("nlpdc")[0][0]  # the same run as test_nlpdc_paper_fig7's
    b = settling(
        simulate_arms(make_arm_diagram("nlpdc", 1, plant=MultibodyArmPlant(P)), q0, Xd, 3.0), 0.01
    )[0][0]
    assert a == pytest.approx(b, abs=1e-6)


@pytest.mark.parametrize("method", ["pdc", "nlpdc"])
def test_scalar_kernel_equals_the_general_resolvers(method):
    # resolution.max_force_direction_activations (the scalar Tab. 5.2 / Tab. 5.3 kernel that the
    # controller and the compiled batch run) against the vectorised pdc/nlpdc_activations
    from powerassist.systems.arm.arm_kinematics import jacobian_entries
    from powerassist.systems.redundancy import resolution as rr

    rng = np.random.default_rng(7)
    n = 400
    q = np.column_stack(
        [rng.uniform(-np.pi, np.pi, n), rng.choice([-1, 1], n) * rng.uniform(0.05, np.pi - 0.05, n)]
    )
    th = rng.uniform(0, 2 * np.pi, n)
    lim = rr.MuscleLimits((1.0, 2.0, 1.5), (1.2, 2.0, 0.5), 0.5)
    V = rr.vertex_activations(lim)
    Tv = rr.activations_to_torques(V, lim.moment_arm) @ rr.TRANSMISSION.T
    limits6 = np.ravel(np.column_stack([lim.e, lim.f]))
    code = {"pdc": rr.PDC, "nlpdc": rr.NLPDC}[method]
    act, F = np.empty((n, 6)), np.empty((n, 2))
    for i in range(n):
        a, b, c, d = jacobian_entries(q[i, 0], q[i, 1], 1.0, 0.8)
        sg = np.sign(np.sin(q[i, 1]))
        F[i] = rr.max_force_direction_activations(
            th[i], a, b, c, d, sg, Tv, V, limits6, lim.moment_arm, code, act[i], np.empty((3, 6))
        )
    fn = rr.pdc_activations if method == "pdc" else rr.nlpdc_activations
    ref = np.array([fn(th[i], q[i], lim, (1.0, 0.8)) for i in range(n)])
    # issue #20 audit: the same expressions, on scalars vs arrays (numpy's sin/cos may take a
    # SIMD path for arrays): vertex angles within ~cond(J) u (cond(J) <= ~50 here), PDC's
    # frac = dist / span amplifies that by 1 / span (min span 0.0125 in this sample), times
    # activations <= 2: <= ~1e-12 (measured 0); NLPDC's (5.57)-(5.62) a few u of the limits
    np.testing.assert_allclose(act, ref, atol=1e-10)
    Fref = rr.max_force(method, th, q, lim, (1.0, 0.8)).force
    # interpolated vertex forces vs J^-T of interpolated torques: cond(J) u |F| <= 1.6e-13
    # (|F| <= 29; measured 5.3e-15)
    np.testing.assert_allclose(F, Fref, rtol=1e-9, atol=1e-9)


def test_plant_converts_to_autodiff_and_linearises():
    # TwoLinkArmPlant is a TemplateSystem: its AutoDiffXd copy gives the exact Jacobian of the
    # dynamics (checked against central differences of the float plant)
    from pydrake.systems.primitives import FirstOrderTaylorApproximation

    plant = TwoLinkArmPlant(P)
    assert plant.ToAutoDiffXd().num_continuous_states() == 4
    ctx = plant.CreateDefaultContext()
    x0, u0 = STATES[0], np.array([0.4, -0.2])
    plant.set_arm_states(ctx, x0)
    plant.GetInputPort("joint_torque").FixValue(ctx, u0)
    lin = FirstOrderTaylorApproximation(plant, ctx)

    def f(x, u):
        c = plant.CreateDefaultContext()
        plant.set_arm_states(c, x)
        plant.GetInputPort("joint_torque").FixValue(c, u)
        return plant.EvalTimeDerivatives(c).CopyToVector()

    h = 1e-6
    A = np.column_stack([(f(x0 + h * e, u0) - f(x0 - h * e, u0)) / (2 * h) for e in np.eye(4)])
    B = np.column_stack([(f(x0, u0 + h * e) - f(x0, u0 - h * e)) / (2 * h) for e in np.eye(2)])
    np.testing.assert_allclose(lin.A(), A, atol=1e-7)
    np.testing.assert_allclose(lin.B(), B, atol=1e-7)
    np.testing.assert_allclose(lin.A()[:2], np.c_[np.zeros((2, 2)), np.eye(2)])


@pytest.mark.parametrize("mode", ["none", "exact"])
@pytest.mark.parametrize("method", ["two_norm", "infinity_norm"])
def test_infinity_norm_paper_loop_linearises_by_autodiff(method, mode):
    # plant, eq. (17) controller and transmission are templates: the closed loop converts to
    # AutoDiffXd and its Taylor approximation equals central differences of the float loop
    from pydrake.systems.primitives import FirstOrderTaylorApproximation

    d = make_arm_diagram(method, limit_mode=mode, tau_max=0.2)
    assert d.ToAutoDiffXd().num_continuous_states() == 4
    x0 = np.array([0.1, 1.2, 0.3, -0.2])
    Xd = desired_positions(x0[:2], np.radians(30.0), 0.05)[0]

    def context(x):
        c = d.CreateDefaultContext()
        plant = d.GetSubsystemByName("plant")
        plant.set_arm_states(plant.GetMyMutableContextFromRoot(c), x)
        d.GetInputPort("desired_position").FixValue(c, Xd)
        return c

    lin = FirstOrderTaylorApproximation(d, context(x0))

    def f(x):
        return d.EvalTimeDerivatives(context(x)).CopyToVector()

    h = 1e-6
    A = np.column_stack([(f(x0 + h * e) - f(x0 - h * e)) / (2 * h) for e in np.eye(4)])
    np.testing.assert_allclose(lin.A(), A, rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize("limit", [2.0, 1000.0], ids=["clipped", "free"])
@pytest.mark.parametrize("method", ["pdc", "nlpdc"])
def test_nlpdc_paper_loop_linearises_by_autodiff(method, limit):
    # the controller's AutoDiffXd instantiation runs the vectorised resolution functions; its
    # values equal the float (compiled kernel) path and the loop's Taylor approximation equals
    # central differences (inside one PDC sector, where the loop is smooth)
    from pydrake.autodiffutils import InitializeAutoDiff
    from pydrake.systems.primitives import FirstOrderTaylorApproximation

    from powerassist.systems.arm.arm_controllers import MaxForceArmController

    lim = MuscleLimits.symmetric((limit,) * 3)  # 2 Nm binds: the muscles clip
    x0 = np.array([0.1, 1.2, 0.3, -0.2])
    Xd = desired_positions(x0[:2], np.radians(30.0), 0.05)[0]
    ctl = MaxForceArmController(method, limits=lim)
    ad = ctl.ToAutoDiffXd()
    c, cad = ctl.CreateDefaultContext(), ad.CreateDefaultContext()
    for sys_, ctx, xv in ((ctl, c, x0), (ad, cad, InitializeAutoDiff(x0).ravel())):
        sys_.GetInputPort("state").FixValue(ctx, xv)
        sys_.GetInputPort("desired_position").FixValue(ctx, Xd)
    got = ad.GetOutputPort("muscle_activation").Eval(cad)
    want = ctl.GetOutputPort("muscle_activation").Eval(c)
    # issue #20 audit: AutoDiff values (numpy, vectorised resolvers) vs the numba-compiled
    # kernel (LLVM's libm): the same formulas, a few u * cond(J) (~3) of activations ~10:
    # ~1e-14 (measured 1.8e-15); rtol 1e-11 leaves 1e3
    np.testing.assert_allclose([v.value() for v in got], want, rtol=1e-11, atol=1e-11)

    d = make_arm_diagram(method, limits=lim)

    def context(x):
        ctx = d.CreateDefaultContext()
        plant = d.GetSubsystemByName("plant")
        plant.set_arm_states(plant.GetMyMutableContextFromRoot(ctx), x)
        d.GetInputPort("desired_position").FixValue(ctx, Xd)
        return ctx

    lin = FirstOrderTaylorApproximation(d, context(x0))
    h = 1e-6

    def f(x):
        return d.EvalTimeDerivatives(context(x)).CopyToVector()

    A = np.column_stack([(f(x0 + h * e) - f(x0 - h * e)) / (2 * h) for e in np.eye(4)])
    np.testing.assert_allclose(lin.A(), A, rtol=1e-6, atol=1e-6)
