"""FSPAC observers, model impedance, velocity estimator and the closed-loop diagram (thesis ch. 3)."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from powerassist.diagrams.fspac_door import (
    SIGNALS,
    make_fspac_controller,
    make_fspac_door_diagram,
    simulate_fspac,
)
from powerassist.systems.door.door_apparatus import HIGH_FRICTION, LOW_FRICTION
from powerassist.systems.door.door_plant import DoorPlant
from powerassist.systems.fspac.disturbance_observer import DisturbanceObserver
from powerassist.systems.fspac.force_observer import ForceObserver
from powerassist.systems.fspac.model_impedance import ModelImpedance
from powerassist.systems.fspac.velocity_estimator import VelocityEstimator

TS = 1e-3


def _run(system, inputs, t_end):
    ctx = system.CreateDefaultContext()
    for name, value in inputs.items():
        system.GetInputPort(name).FixValue(ctx, [value])
    sim = Simulator(system, ctx)
    sim.AdvanceTo(t_end)
    return ctx


@pytest.mark.parametrize("cls", [DisturbanceObserver, ForceObserver])
def test_observer_converges_to_inverse_nominal_model(cls):
    # DC: (J_n s + B_n)/(T s + 1) v - tau/(T s + 1) -> B_n v - tau (thesis Fig. 3.1)
    s = cls(5.6, 4.4, 0.15, TS)
    ctx = _run(s, {"door_velocity": 0.2, "applied_torque": 0.3}, 3.0)
    out = s.get_output_port(0).Eval(ctx)[0]
    assert out == pytest.approx(4.4 * 0.2 - 0.3, abs=1e-6)


def test_observer_step_response_is_first_order():
    s = DisturbanceObserver(5.6, 4.4, 0.15, TS)
    ctx = _run(s, {"door_velocity": 0.0, "applied_torque": -1.0}, 0.15)
    # 1/(T s + 1) step, sampled exactly: 1 - a^n after the n = 150 updates at t = 0 .. 0.149 s
    expected = 1 - np.exp(-TS / 0.15) ** 150
    # issue #20 audit: 150 updates x+ = a x + (1 - a) u vs the closed form: <= 150 * 2u =
    # 3.3e-14 relative (1 - a^n = 0.63, no cancellation); rel 1e-9 leaves >= 1e4
    assert s.GetOutputPort("estimated_disturbance").Eval(ctx)[0] == pytest.approx(
        expected, rel=1e-9
    )


def test_force_and_disturbance_observer_agree_when_T0_equals_T1():
    # thesis Sec. 3.1: the two combine when T0 = T1
    a, b = DisturbanceObserver(5.3, 29.15, 0.15, TS), ForceObserver(5.3, 29.15, 0.15, TS)
    ca = _run(a, {"door_velocity": 0.07, "applied_torque": 0.5}, 0.4)
    cb = _run(b, {"door_velocity": 0.07, "applied_torque": 0.5}, 0.4)
    assert (
        a.GetOutputPort("estimated_disturbance").Eval(ca)[0]
        == b.GetOutputPort("estimated_force").Eval(cb)[0]
    )


def test_model_impedance_steady_state_and_time_constant():
    s = ModelImpedance(0.56, 2.86, TS)
    ctx = _run(s, {"estimated_force": 1.0}, 5.0)
    # after 5000 updates the transient a^n = exp(-25.5) = 8e-12 and the rounding
    # (<= 5000 * 2u = 1.1e-12) are both below rel 1e-9
    assert s.GetOutputPort("model_velocity").Eval(ctx)[0] == pytest.approx(1 / 2.86, rel=1e-9)
    t_end = 0.56 / 2.86  # one time constant J_M / B_M
    ctx = _run(s, {"estimated_force": 1.0}, t_end)
    n = int(np.ceil(t_end / TS))  # updates at t = 0, Ts, ... < t_end
    # n = 196 updates: <= 196 * 2u = 4.4e-14 relative of (1 - a^n) / B = 0.22; rel 1e-12 is 20x
    assert s.GetOutputPort("model_velocity").Eval(ctx)[0] == pytest.approx(
        (1 - np.exp(-TS * 2.86 / 0.56) ** n) / 2.86, rel=1e-12
    )


def test_velocity_estimator_on_a_ramp():
    s = VelocityEstimator(0.005, TS)
    ctx = s.CreateDefaultContext()
    s.set_initial_angle(ctx, 1.0, 0.3)
    s.GetInputPort("measured_door_angle").FixValue(ctx, [1.0])
    # at steady ramp input the estimate stays at the slope (the initial slope copied through
    # a few roundings of the filter state: a few u)
    assert s.GetOutputPort("door_velocity").Eval(ctx)[0] == pytest.approx(0.3, rel=1e-12)


@pytest.mark.parametrize("cls", [DisturbanceObserver, ModelImpedance])
def test_observer_parameters_checked(cls):
    args = (5.6, -4.4, 0.15, TS) if cls is DisturbanceObserver else (0.56, -2.86, TS)
    with pytest.raises(ValueError, match="must be > 0"):
        cls(*args)


def test_controller_structure():
    c = make_fspac_controller(LOW_FRICTION, "vdtg")
    names = {c.get_output_port(i).get_name() for i in range(c.num_output_ports())}
    assert {
        "actuator_force",
        "torque_reference",
        "estimated_disturbance",
        "model_velocity",
        "feedback_gain",
    } <= names
    for sub in (
        "velocity_estimator",
        "disturbance_observer",
        "model_impedance",
        "feedback_gain",
        "drive",
        "delay",
    ):
        assert c.GetSubsystemByName(sub).get_name() == sub
    assert c.ToAutoDiffXd().num_input_ports() == 1
    broken = make_fspac_controller(LOW_FRICTION, break_loop=True)
    assert broken.HasInputPort("feedback_torque") and broken.HasOutputPort("velocity_error")


def test_unknown_gain_or_input_raise():
    with pytest.raises(ValueError, match="gain must be one of"):
        make_fspac_controller(LOW_FRICTION, "pid")
    with pytest.raises(ValueError, match="user must be one of"):
        make_fspac_door_diagram(LOW_FRICTION, "vdtg", "robot")


def test_one_sample_delay_from_reference_to_force():
    # thesis Sec. 4 setting of the issue: the controller output is applied one sample later
    d = make_fspac_door_diagram(HIGH_FRICTION, "constant", "weight")
    log = simulate_fspac(d, 0.05, np.radians(67.0))
    T1, ref = log["drive_torque"], log["torque_reference"]
    assert np.isclose(ref[0], 0.0)  # nothing applied before the first sample
    # the 1e-9 terms only guard an all-zero reference; the bound is the 2 % relative one
    assert np.max(np.abs(T1 - ref)) < 0.02 * max(np.max(np.abs(ref)), 1e-9) + 1e-9


def test_plant_is_a_swappable_part():
    d = make_fspac_door_diagram(LOW_FRICTION, "vdtg", "weight", plant=DoorPlant(LOW_FRICTION.plant))
    log = simulate_fspac(d, 0.2, np.radians(67.0))
    assert set(SIGNALS) <= set(log)


def test_hand_input_reports_contact():
    d = make_fspac_door_diagram(HIGH_FRICTION, "vdtg", "hand")
    log = simulate_fspac(d, 1.2, np.radians(50.0))
    assert log["hand_contact"].max() == 1.0 and log["hand_contact"][0] == 0.0
    assert np.all(log["hand_force"] >= 0.0)
    assert log["door_angle"][-1] > np.radians(50.0)  # the push opens the door


def test_none_input_needs_external_torque():
    d = make_fspac_door_diagram(LOW_FRICTION, "vdtg", "none")
    with pytest.raises(ValueError, match="give external_torque"):
        simulate_fspac(d, 0.1, np.radians(60.0))
