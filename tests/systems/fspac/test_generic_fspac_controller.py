"""The FSPAC controller for any plant: ports by role, a cart's steady state, n-DOF forms."""

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import Adder, ConstantVectorSource, LinearSystem, MatrixGain

from powerassist.systems.fspac.disturbance_observer import DisturbanceObserver
from powerassist.systems.fspac.fspac_controller import (
    FspacDesign,
    NominalPlant,
    TaskSpace,
    make_fspac_controller,
    set_initial_position,
)
from powerassist.systems.fspac.multi_dof import (
    JointDisturbanceObserver,
    SpeedDependentGain,
    TaskSpaceMap,
    solve,
)
from powerassist.systems.fspac.velocity_dependent_triangular_gain import VdtgParameters

TS = 1e-3
DESIGN = FspacDesign(model_inertia=1.0, model_damping=1.0, observer_time_constant=0.02)
FAST = FspacDesign(model_inertia=0.25, model_damping=1.0, observer_time_constant=0.02)


def _cart(n=1, gain=5.0, push=1.0, mass=3.0, damping=2.0, nominal=None, design=DESIGN):
    """n independent carts (mass kg, damping N s/m) with FSPAC and a constant push (N)."""
    b = DiagramBuilder()
    eye = np.eye(n)
    A = np.block([[np.zeros((n, n)), eye], [np.zeros((n, n)), -damping / mass * eye]])
    B = np.vstack([np.zeros((n, n)), eye / mass])
    cart = b.AddNamedSystem("plant", LinearSystem(A, B, np.eye(2 * n), np.zeros((2 * n, n))))
    nominal = nominal or NominalPlant(
        mass if n == 1 else mass * eye, damping if n == 1 else damping * eye, dof=n
    )
    ctl = b.AddNamedSystem("controller", make_fspac_controller(nominal, design, gain=gain))
    user = b.AddSystem(ConstantVectorSource(push * np.ones(n)))
    add = b.AddSystem(Adder(2, n))
    pos = b.AddSystem(MatrixGain(np.hstack([eye, np.zeros((n, n))])))
    b.Connect(ctl.GetOutputPort("command"), add.get_input_port(0))
    b.Connect(user.get_output_port(), add.get_input_port(1))
    b.Connect(add.get_output_port(), cart.get_input_port())
    b.Connect(cart.get_output_port(), pos.get_input_port())
    b.Connect(pos.get_output_port(), ctl.GetInputPort("position"))
    return b.Build()


def _settle(d, seconds):
    sim = Simulator(d)
    sim.AdvanceTo(seconds)
    ctx = sim.get_context()
    ctl = d.GetSubsystemByName("controller")
    c = ctl.GetMyContextFromRoot(ctx)
    v = (
        d.GetSubsystemByName("plant")
        .get_output_port()
        .Eval(d.GetSubsystemByName("plant").GetMyContextFromRoot(ctx))
    )
    return v, ctl.GetOutputPort("user_force_estimate").Eval(c), ctl, c


def test_ports_are_named_by_role_and_convert_to_autodiff():
    c = make_fspac_controller(NominalPlant(3.0, 2.0), DESIGN, gain=5.0)
    assert [c.get_input_port(i).get_name() for i in range(c.num_input_ports())] == ["position"]
    outs = {c.get_output_port(i).get_name() for i in range(c.num_output_ports())}
    assert {"command", "velocity_estimate", "user_force_estimate", "model_velocity"} <= outs
    assert c.ToAutoDiffXd().num_input_ports() == 1
    broken = make_fspac_controller(NominalPlant(3.0, 2.0), DESIGN, break_loop=True)
    assert broken.HasInputPort("feedback_command") and not broken.HasOutputPort("feedback_gain")


def test_cart_reaches_the_hand_computed_steady_state():
    # steady state: observer d = c v - u = F; v_m = F / B_M; u = K (v_m - v):
    # v = (K F / B_M + F) / (c + K) = 11/12 m/s for K = 10, F = 1 N, B_M = 1, c = 2
    v, f, _, _ = _settle(_cart(gain=10.0, design=FAST), 3.0)
    # J_M / B_M and m / (c + K) are 0.25 s each; coupled, the slowest pole is ~0.34 s, which
    # leaves ~1.6e-4 of the step at 3 s (measured): 1e-3 bounds it
    assert v[1] == pytest.approx(11.0 / 12.0, rel=1e-3)
    assert f[0] == pytest.approx(1.0, rel=1e-3)  # the push, estimated without a force sensor


def test_two_dof_with_constant_inertia_is_two_one_dof_controllers():
    one, f1, _, _ = _settle(_cart(1, push=1.0), 0.3)
    two, f2, _, _ = _settle(_cart(2, push=1.0), 0.3)
    # the same arithmetic per coordinate, up to the order of additions in the momentum form;
    # identical coordinates give the integrator the same error norms, hence the same steps, so
    # the runs differ by roundings (a few u per update) carried by a stable loop over ~300
    # updates: ~1e-13 relative; rtol 1e-9 leaves >= 1e3
    np.testing.assert_allclose(two[2:], [one[1], one[1]], rtol=1e-9)
    np.testing.assert_allclose(f2, [f1[0], f1[0]], rtol=1e-9)


def test_a_user_gain_law_with_role_port_names():
    class HalfGain(LeafSystem):
        def __init__(self):
            super().__init__()
            self.DeclareVectorInputPort("velocity", 1)
            self._e = self.DeclareVectorInputPort("velocity_error", 1)
            self.DeclareVectorOutputPort("feedback_command", 1, self._calc)

        def _calc(self, context, output):
            output.SetFromVector(5.0 * self._e.Eval(context))

    v, _, _, _ = _settle(_cart(gain=HalfGain()), 0.3)
    ref, _, _, _ = _settle(_cart(gain=5.0), 0.3)
    assert v[1] == ref[1]


def test_start_position_gives_no_velocity_jump():
    c = make_fspac_controller(NominalPlant(3.0, 2.0), DESIGN, gain=5.0)
    ctx = c.CreateDefaultContext()
    set_initial_position(c, ctx, [0.7], [0.2])
    c.GetInputPort("position").FixValue(ctx, [0.7])
    assert c.GetOutputPort("velocity_estimate").Eval(ctx)[0] == pytest.approx(0.2)


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda: NominalPlant(3.0, 2.0, kind="hydraulic"), "kind must be one of"),
        (lambda: NominalPlant(-3.0, 2.0), "inertia must be one number > 0"),
        (lambda: NominalPlant(3.0, 2.0, dof=0), "dof must be an integer >= 1"),
        (lambda: FspacDesign(1.0, 1.0, 0.02, delay_samples=0), "delay_samples"),
        (lambda: FspacDesign(1.0, 1.0, 0.001), "must exceed two sample periods"),
        (lambda: make_fspac_controller(NominalPlant(3.0, 2.0), DESIGN), "give gain="),
    ],
)
def test_bad_arguments_say_what_is_wrong(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_a_gain_that_is_not_a_law_is_refused():
    with pytest.raises(TypeError, match="gain must be a number"):
        make_fspac_controller(NominalPlant(3.0, 2.0), DESIGN, gain="pid")


def test_joint_observer_with_constant_inertia_matches_the_thesis_observer():
    # one coordinate of the momentum form is the 1-DOF observer of thesis Fig. 3.1
    a = DisturbanceObserver(5.6, 4.4, 0.15, TS)
    b = JointDisturbanceObserver(2, np.diag([5.6, 1.0]), np.diag([4.4, 1.0]), 0.15, TS)
    ca, cb = a.CreateDefaultContext(), b.CreateDefaultContext()
    a.GetInputPort("door_velocity").FixValue(ca, [0.2])
    a.GetInputPort("applied_torque").FixValue(ca, [0.3])
    b.GetInputPort("position").FixValue(cb, [0.0, 0.0])
    b.GetInputPort("velocity").FixValue(cb, [0.2, 0.0])
    b.GetInputPort("applied_command").FixValue(cb, [0.3, 0.0])
    sa, sb = Simulator(a, ca), Simulator(b, cb)
    sa.AdvanceTo(0.4)
    sb.AdvanceTo(0.4)
    ya = a.get_output_port(0).Eval(ca)[0]
    yb = b.get_output_port(0).Eval(cb)[0]
    # round-off of (B - J/T) v vs B v - J v / T: terms ~8 for y ~ 0.6 (14x cancellation,
    # ~3e-15 per update), kept by the observer filter for 1 / (1 - a) = 150 updates: <= 4.6e-13
    assert yb == pytest.approx(ya, rel=1e-12)


def test_task_map_estimates_the_end_effector_force():
    J = np.array([[0.3, -0.1], [0.2, 0.4]])
    m = TaskSpaceMap(lambda q: J, 2)
    ctx = m.CreateDefaultContext()
    F = np.array([1.5, -2.0])
    m.GetInputPort("position").FixValue(ctx, [0.1, 0.2])
    m.GetInputPort("joint_velocity").FixValue(ctx, [1.0, 2.0])
    m.GetInputPort("joint_disturbance").FixValue(ctx, J.T @ F)  # tau_ext = J^T F
    # J^-T (J^T F): cond(J) = 2.3, a few u (~1e-15); rtol 1e-12 leaves 1e3
    np.testing.assert_allclose(m.GetOutputPort("task_force").Eval(ctx), F, rtol=1e-12)
    np.testing.assert_allclose(m.GetOutputPort("task_velocity").Eval(ctx), J @ [1.0, 2.0])
    assert m.ToAutoDiffXd() is not None


def test_solve_handles_autodiff_and_pivoting():
    A = np.array([[0.0, 2.0], [3.0, 1.0]])
    np.testing.assert_allclose(solve(A, [4.0, 5.0]), np.linalg.solve(A, [4.0, 5.0]))
    Aad = np.array([[AutoDiffXd(0.0, [1.0]), AutoDiffXd(2.0)], [AutoDiffXd(3.0), AutoDiffXd(1.0)]])
    x = solve(Aad, np.array([AutoDiffXd(4.0), AutoDiffXd(5.0)]))
    assert [float(v.value()) for v in x] == pytest.approx(list(np.linalg.solve(A, [4.0, 5.0])))


def test_speed_gain_is_the_vdtg_of_the_speed():
    p = VdtgParameters(4.0, 0.01, 0.1, 0.5)
    g = SpeedDependentGain(2, p)
    ctx = g.CreateDefaultContext()
    g.GetInputPort("velocity").FixValue(ctx, [0.06, 0.08])  # |v| = 0.1: the peak
    g.GetInputPort("velocity_error").FixValue(ctx, [1.0, -0.5])
    assert g.GetOutputPort("feedback_gain").Eval(ctx)[0] == pytest.approx(4.0)
    np.testing.assert_allclose(g.GetOutputPort("feedback_command").Eval(ctx), [4.0, -2.0])
    assert g.ToAutoDiffXd() is not None


def test_task_space_controller_builds_and_converts():
    J = lambda q: np.array([[np.cos(q[0]), 0.0 * q[1]], [0.0 * q[0], 1.0 + 0.0 * q[1]]])  # noqa: E731
    c = make_fspac_controller(
        NominalPlant(lambda q: np.eye(2) + 0.0 * q[0], np.eye(2), dof=2, kind="rotary"),
        DESIGN,
        gain=2.0,
        task=TaskSpace(J),
    )
    assert c.get_input_port(0).size() == 2 and c.GetOutputPort("user_force_estimate").size() == 2
    assert c.ToAutoDiffXd().num_output_ports() == c.num_output_ports()
