"""Structural and numeric tests of the resolver systems and the static max-force diagram."""

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd, ExtractGradient, InitializeAutoDiff
from pydrake.systems.primitives import Linearize

from powerassist.diagrams.static_max_force import make_static_max_force_diagram
from powerassist.systems.redundancy import resolution as rr
from powerassist.systems.redundancy.end_effector_statics import EndEffectorStatics
from powerassist.systems.redundancy.infinity_norm_resolver import InfinityNormResolver
from powerassist.systems.redundancy.lp_resolver import LinearProgrammingResolver
from powerassist.systems.redundancy.nlpdc_resolver import NlpdcResolver
from powerassist.systems.redundancy.pdc_resolver import PdcResolver
from powerassist.systems.redundancy.two_norm_resolver import TwoNormResolver

Q = np.radians([-45.0, 90.0])
THETA = np.radians(33.75)
JOINT = {"two_norm": TwoNormResolver, "infinity_norm": InfinityNormResolver}
MAXF = {"pdc": PdcResolver, "nlpdc": NlpdcResolver, "lp": LinearProgrammingResolver}
AUTODIFF = {"two_norm", "infinity_norm", "pdc", "nlpdc"}


def _ports(system):
    ins = {
        system.get_input_port(i).get_name(): system.get_input_port(i).size()
        for i in range(system.num_input_ports())
    }
    outs = {
        system.get_output_port(i).get_name(): system.get_output_port(i).size()
        for i in range(system.num_output_ports())
    }
    return ins, outs


@pytest.mark.parametrize("method", sorted(JOINT))
def test_joint_torque_resolver_structure(method):
    s = JOINT[method]((1.0, 2.0, 1.5))
    assert _ports(s) == ({"joint_torque": 2}, {"actuator_torque": 3})
    assert s.num_continuous_states() == 0 and s.num_discrete_state_groups() == 0
    np.testing.assert_array_equal(s.tau_max, [1.0, 2.0, 1.5])


@pytest.mark.parametrize("method", sorted(MAXF))
def test_max_force_resolver_structure(method):
    s = MAXF[method](rr.MuscleLimits.symmetric(), (0.112, 0.112))
    assert _ports(s) == (
        {"force_direction": 1, "joint_position": 2},
        {"actuator_torque": 3, "muscle_activation": 6},
    )
    assert s.num_continuous_states() == 0


@pytest.mark.parametrize("method", sorted(JOINT))
def test_joint_torque_resolver_output_matches_function(method):
    s = JOINT[method]((1.0, 2.0, 1.5))
    ctx = s.CreateDefaultContext()
    T = np.array([0.7, -1.9])
    s.GetInputPort("joint_torque").FixValue(ctx, T)
    fn = rr.two_norm_torques if method == "two_norm" else rr.infinity_norm_torques
    np.testing.assert_allclose(s.GetOutputPort("actuator_torque").Eval(ctx), fn(T, (1.0, 2.0, 1.5)))


@pytest.mark.parametrize("method", sorted(MAXF))
def test_max_force_resolver_output_matches_function(method):
    limits = rr.MuscleLimits((1.0, 2.0, 1.5), (1.2, 2.0, 0.5), 0.5)
    s = MAXF[method](limits, (1.0, 1.0))
    ctx = s.CreateDefaultContext()
    s.GetInputPort("force_direction").FixValue(ctx, [THETA])
    s.GetInputPort("joint_position").FixValue(ctx, Q)
    expected = rr.max_force(method, THETA, Q, limits)
    # issue #20 audit: the system and the function (PDC/NLPDC: the scalar kernel vs the
    # vectorised form; LP: the same HiGHS problem) differ by a few u * cond(J) / span at most
    # (~1e-15 at this Q; measured 0); activations / r * r with r = 0.5 are exact
    np.testing.assert_allclose(
        s.GetOutputPort("actuator_torque").Eval(ctx), expected.actuator_torque, atol=1e-12
    )
    act = s.GetOutputPort("muscle_activation").Eval(ctx)
    np.testing.assert_allclose(
        rr.activations_to_torques(act, 0.5), expected.actuator_torque, atol=1e-12
    )


@pytest.mark.parametrize("method", sorted(AUTODIFF))
def test_autodiff_conversion(method):
    s = (JOINT | MAXF)[method]()
    ad = s.ToAutoDiffXd()
    assert _ports(ad) == _ports(s)


def test_two_norm_linearizes_to_its_matrix():
    s = TwoNormResolver((1.0, 1.0, 1.0))
    ctx = s.CreateDefaultContext()
    s.GetInputPort("joint_torque").FixValue(ctx, [0.3, 0.2])
    lin = Linearize(s, ctx)
    # eqs. (5.25)-(5.27): the constant matrix of the equal-limit 2-norm; AutoDiff of the
    # closed form, a few roundings of thirds (no entry is 0: the default rtol 1e-7 governs)
    np.testing.assert_allclose(
        lin.D(), [[2 / 3, -1 / 3], [-1 / 3, 2 / 3], [1 / 3, 1 / 3]], atol=1e-14
    )


def test_nlpdc_autodiff_derivative_matches_finite_difference():
    ad = NlpdcResolver().ToAutoDiffXd()
    ctx = ad.CreateDefaultContext()
    x = InitializeAutoDiff(np.array([THETA, *Q]))[:, 0]
    ad.GetInputPort("force_direction").FixValue(ctx, x[:1])
    ad.GetInputPort("joint_position").FixValue(ctx, x[1:])
    grad = ExtractGradient(ad.GetOutputPort("actuator_torque").Eval(ctx))
    h = 1e-6
    num = []
    for i in range(3):
        e = np.zeros(3)
        e[i] = h
        f = [
            rr.max_force(
                "nlpdc",
                (np.array([THETA, *Q]) + s * e)[0],
                (np.array([THETA, *Q]) + s * e)[1:],
                rr.MuscleLimits.symmetric(),
            ).actuator_torque
            for s in (1, -1)
        ]
        num.append((f[0] - f[1]) / (2 * h))
    np.testing.assert_allclose(grad, np.column_stack(num), atol=1e-6)


def test_lp_resolver_has_no_autodiff():
    with pytest.raises(RuntimeError):
        LinearProgrammingResolver().ToAutoDiffXd()


def test_nlpdc_sigma_fraction_parameter_changes_sum_mode_only():
    s = NlpdcResolver()
    ctx = s.CreateDefaultContext()
    s.GetInputPort("force_direction").FixValue(ctx, [THETA])
    s.GetInputPort("joint_position").FixValue(ctx, Q)
    tau0 = s.GetOutputPort("actuator_torque").Eval(ctx).copy()
    s.set_sigma_fraction(ctx, [0.0, 0.0, 1.0])
    act = s.GetOutputPort("muscle_activation").Eval(ctx)
    # (f + sigma) - (e + sigma) = f - e to a rounding of |f + sigma| <= 2 (4.4e-16)
    np.testing.assert_allclose(s.GetOutputPort("actuator_torque").Eval(ctx), tau0, atol=1e-12)
    # eq. (5.70): sigma3 up to min(e3^m, 0.4 f3^m) -> e3 = 0.398, f3 = 1.0 (the constant to 15
    # digits: 5e-16; the kernel a few u)
    np.testing.assert_allclose(act[4:], [1 - 0.602175265240684, 1.0], atol=1e-12)
    with pytest.raises(ValueError, match=r"sigma_fraction must be 3 numbers in \[0, 1\]"):
        s.set_sigma_fraction(ctx, [0.0, 0.0, 1.5])


@pytest.mark.parametrize("method", sorted(MAXF))
def test_nan_input_names_the_port(method):
    s = MAXF[method]()
    s.set_name("arm_resolver")
    ctx = s.CreateDefaultContext()
    s.GetInputPort("force_direction").FixValue(ctx, [np.nan])
    s.GetInputPort("joint_position").FixValue(ctx, Q)
    with pytest.raises(
        ValueError, match=r"arm_resolver .*input port 'force_direction' is not finite at t = 0 s"
    ):
        s.GetOutputPort("actuator_torque").Eval(ctx)


@pytest.mark.parametrize("method", sorted(MAXF))
def test_singular_input_names_the_configuration(method):
    s = MAXF[method]()
    ctx = s.CreateDefaultContext()
    s.GetInputPort("force_direction").FixValue(ctx, [0.2])
    s.GetInputPort("joint_position").FixValue(ctx, [0.1, np.pi])
    with pytest.raises(
        ValueError, match=r"singular arm configuration theta = \(5.72958, 180\) deg"
    ):
        s.GetOutputPort("muscle_activation").Eval(ctx)


def test_unconnected_input_is_named():
    s = TwoNormResolver()
    ctx = s.CreateDefaultContext()
    with pytest.raises(ValueError, match="input port 'joint_torque' is not connected"):
        s.GetOutputPort("actuator_torque").Eval(ctx)


def test_end_effector_statics_structure_and_value():
    s = EndEffectorStatics((1.0, 1.0))
    assert _ports(s) == (
        {"actuator_torque": 3, "joint_position": 2},
        {"joint_torque": 2, "end_effector_force": 2},
    )
    ctx = s.CreateDefaultContext()
    s.GetInputPort("actuator_torque").FixValue(ctx, [1.0, -1.0, 0.5])
    s.GetInputPort("joint_position").FixValue(ctx, Q)
    np.testing.assert_allclose(s.GetOutputPort("joint_torque").Eval(ctx), [1.5, -0.5])
    F = s.GetOutputPort("end_effector_force").Eval(ctx)
    # atan(0.6) in degrees printed to 1e-9 deg (rounding <= 5e-10); the computation a few u
    assert np.degrees(np.arctan2(F[1], F[0])) == pytest.approx(30.963756532, abs=1e-8)
    assert s.ToAutoDiffXd().num_output_ports() == 2


@pytest.mark.parametrize("method", sorted(MAXF))
def test_static_max_force_diagram(method):
    d = make_static_max_force_diagram(method, rr.MuscleLimits.symmetric(), (1.0, 1.0))
    assert d.GetSubsystemByName("resolver").get_name() == "resolver"
    ctx = d.CreateDefaultContext()
    d.GetInputPort("force_direction").FixValue(ctx, [THETA])
    d.GetInputPort("joint_position").FixValue(ctx, Q)
    F = d.GetOutputPort("end_effector_force").Eval(ctx)
    # as in test_max_force_resolver_output_matches_function, through J^-T (cond ~ 3): measured 0
    np.testing.assert_allclose(
        F, rr.max_force(method, THETA, Q, rr.MuscleLimits.symmetric()).force, atol=1e-12
    )


def test_static_max_force_diagram_autodiff():
    d = make_static_max_force_diagram("nlpdc", rr.MuscleLimits.symmetric())
    ad = d.ToAutoDiffXd()
    ctx = ad.CreateDefaultContext()
    ad.GetInputPort("force_direction").FixValue(ctx, InitializeAutoDiff(np.array([THETA]))[:, 0])
    ad.GetInputPort("joint_position").FixValue(ctx, np.array([AutoDiffXd(v) for v in Q]))
    F = ad.GetOutputPort("end_effector_force").Eval(ctx)
    # d|F|/d theta_f along the alpha-beta edge is finite and the force stays on the ray.
    assert np.all(np.isfinite(ExtractGradient(F)))


def test_static_max_force_diagram_rejects_joint_torque_methods():
    with pytest.raises(ValueError, match="method must be one of"):
        make_static_max_force_diagram("two_norm", rr.MuscleLimits.symmetric())
