"""The arm systems' float fast paths give the general functions' doubles, bit for bit.

The Drake systems evaluate their float instantiation without re-validating what eval_input has
checked, with constants computed once and, for one arm, on Python floats; the operations are the
same, so the results must be equal (``array_equal``, not a tolerance).
"""

import numpy as np
import pytest

from powerassist.diagrams.arm_closed_loop import make_arm_diagram, simulate_arms
from powerassist.systems.arm.arm_control import (
    max_force_activations,
    operational_space_pd,
    resolve_with_limit,
)
from powerassist.systems.arm.arm_controllers import (
    PAPER_GAINS,
    MaxForceArmController,
    OperationalSpacePdController,
    desired_positions,
)
from powerassist.systems.arm.arm_dynamics import TwoLinkArmParameters, forward_dynamics
from powerassist.systems.arm.biarticular_transmission import BiarticularTransmission
from powerassist.systems.arm.muscle_model import MuscleModel
from powerassist.systems.arm.two_link_arm_plant import TwoLinkArmPlant
from powerassist.systems.redundancy.resolution import (
    MuscleLimits,
    activations_to_torques,
    saturate_activation,
)

P = TwoLinkArmParameters()
RNG = np.random.default_rng(11)


def _states(n):
    return np.column_stack(
        [RNG.uniform(-3, 3, n), RNG.uniform(0.2, 2.9, n), RNG.normal(0, 2, (n, 2))]
    )


def _eval(system, port, inputs):
    ctx = system.CreateDefaultContext()
    for name, value in inputs.items():
        system.GetInputPort(name).FixValue(ctx, np.ravel(value))
    return system.GetOutputPort(port).Eval(ctx)


@pytest.mark.parametrize("n", [1, 3])
@pytest.mark.parametrize("mode", ["none", "loop", "exact"])
@pytest.mark.parametrize("method", ["two_norm", "infinity_norm"])
def test_operational_space_controller_equals_the_functions(method, mode, n):
    for _ in range(10):
        x = _states(n)
        Xd = desired_positions(x[:, :2], RNG.uniform(0, 2 * np.pi, n), 0.3)
        tau_max = RNG.uniform(0.05, 2.0, n)
        ctl = OperationalSpacePdController(method, P, PAPER_GAINS, tau_max, mode, n)
        got = _eval(ctl, "actuator_torque", {"state": x, "desired_position": Xd})
        T = operational_space_pd(x, Xd, P, *PAPER_GAINS)
        want = resolve_with_limit(T, method, tau_max, mode)
        assert np.array_equal(got, want.ravel())
        got_T = _eval(ctl, "desired_joint_torque", {"state": x, "desired_position": Xd})
        assert np.array_equal(got_T, T.ravel())


@pytest.mark.parametrize("n", [1, 3])
@pytest.mark.parametrize("method", ["pdc", "nlpdc"])
def test_max_force_controller_and_muscles_equal_the_functions(method, n):
    lim = MuscleLimits((1.0, 2.0, 1.5), (1.2, 2.0, 0.5), 0.5)
    upper = np.tile(np.ravel(np.column_stack([lim.e, lim.f])), (n, 1))
    for _ in range(10):
        x = _states(n)
        Xd = desired_positions(x[:, :2], RNG.uniform(0, 2 * np.pi, n), 0.3)
        ctl = MaxForceArmController(method, P, lim, PAPER_GAINS, n)
        got = _eval(ctl, "muscle_activation", {"state": x, "desired_position": Xd})
        act, F = max_force_activations(x, Xd, P, *PAPER_GAINS, method, lim)
        assert np.array_equal(got, act.ravel())
        got_F = _eval(ctl, "equivalent_force", {"state": x, "desired_position": Xd})
        assert np.array_equal(got_F, F.ravel())
        tau = _eval(MuscleModel(lim, n), "actuator_torque", {"muscle_activation": act})
        want = activations_to_torques(saturate_activation(act, upper), lim.moment_arm)
        assert np.array_equal(tau, want.ravel())


@pytest.mark.parametrize("n", [1, 3])
def test_plant_and_transmission_equal_the_functions(n):
    for _ in range(10):
        x = _states(n)
        tau = RNG.normal(0, 3, (n, 3))
        T = _eval(BiarticularTransmission(n), "joint_torque", {"actuator_torque": tau})
        assert np.array_equal(
            T, np.column_stack([tau[:, 0] + tau[:, 2], tau[:, 1] + tau[:, 2]]).ravel()
        )
        plant = TwoLinkArmPlant(P, n)
        ctx = plant.CreateDefaultContext()
        plant.set_arm_states(ctx, x)
        plant.GetInputPort("joint_torque").FixValue(ctx, T)
        d = plant.EvalTimeDerivatives(ctx).CopyToVector().reshape(n, 4)
        assert np.array_equal(d[:, :2], x[:, 2:])
        assert np.array_equal(d[:, 2:], forward_dynamics(x[:, :2], x[:, 2:], T.reshape(n, 2), P))


def test_states_at_equals_states_one_by_one():
    q0 = np.tile(np.radians([0.0, 60.0]), (3, 1))
    Xd = desired_positions(q0, np.radians([10.0, 130.0, 250.0]), 0.05)
    run = simulate_arms(make_arm_diagram("infinity_norm", 3), q0, Xd, 0.3)
    ts = np.arange(0.0, 0.3005, 1e-3)
    assert np.array_equal(run.states_at(ts), np.stack([run.states(t) for t in ts]))


def test_the_fast_paths_keep_the_errors():
    # a singular configuration and a non-finite plant state still name what was wrong
    ctl = OperationalSpacePdController("two_norm")
    with pytest.raises(ValueError, match="singular arm configuration"):
        _eval(ctl, "actuator_torque", {"state": [0.3, 0.0, 0.0, 0.0], "desired_position": [1, 1]})
    mf = MaxForceArmController("pdc")
    with pytest.raises(ValueError, match="singular arm configuration"):
        _eval(
            mf, "muscle_activation", {"state": [0.3, np.pi, 0.0, 0.0], "desired_position": [1, 1]}
        )
    plant = TwoLinkArmPlant(P)
    ctx = plant.CreateDefaultContext()
    ctx.get_mutable_continuous_state_vector().SetFromVector([0.0, np.inf, 0.0, 0.0])
    plant.GetInputPort("joint_torque").FixValue(ctx, [0.0, 0.0])
    with pytest.raises(ValueError, match="state of arm 0 is not finite"):
        plant.EvalTimeDerivatives(ctx)


@pytest.mark.parametrize("configuration", ["mono-mono", "mono-bi"])
def test_nonredundant_saturation_equals_saturate(configuration):
    # the system clips Python floats (clip_float), saturate() numpy arrays: the same kernel
    from powerassist.systems.arm.nonredundant_arm import NonRedundantSaturation, saturate

    lim = (0.7, 1.3)
    sys_ = NonRedundantSaturation(configuration, lim)
    ctx = sys_.CreateDefaultContext()
    T_des = np.vstack([RNG.normal(0, 2, (40, 2)), [[0.7, -1.3], [-0.0, 0.0], [5.0, -5.0]]])
    for T in T_des:
        sys_.get_input_port(0).FixValue(ctx, T)
        tau, joint = saturate(T, configuration, lim)
        assert np.array_equal(sys_.GetOutputPort("actuator_torque").Eval(ctx), tau)
        assert np.array_equal(sys_.GetOutputPort("joint_torque").Eval(ctx), joint)
