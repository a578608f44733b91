"""Door plant, linkage, encoder, drive and their parameters (thesis Sec. 4.1)."""

import dataclasses

import numpy as np
import pytest

from powerassist.systems.door.door_apparatus import (
    HIGH_FRICTION,
    LOW_FRICTION,
    FrictionParameters,
    door_apparatus,
)
from powerassist.systems.door.door_drive import DoorDrive
from powerassist.systems.door.door_encoder import DoorEncoder
from powerassist.systems.door.door_linkage import LinkageGeometry
from powerassist.systems.door.door_plant import DoorPlant, door_acceleration, friction_force

APPARATUS = {"low": LOW_FRICTION, "high": HIGH_FRICTION}
ANGLES = np.radians(np.linspace(30, 90, 13))


@pytest.mark.parametrize("name", ["low", "high"])
def test_transmission_is_ds_dtheta_and_eq_4_2_4_3(name):
    g = APPARATUS[name].plant.linkage
    h = g.transmission_ratio(ANGLES)
    num = (g.slider_position(ANGLES + 1e-7) - g.slider_position(ANGLES - 1e-7)) / 2e-7
    np.testing.assert_allclose(h, num, rtol=1e-6)
    # J^T F with the rail reaction that makes the door-link pin torque-free (eqs. (4.2)-(4.3))
    # issue #20 audit: two formulas (loop-closure sqrt vs link angle, arctan2, sin/cos), both
    # well conditioned here: each within 3.9e-16 relative of a long-double evaluation
    # (measured, both apparatus); 1e-12 leaves 1e3 of margin
    np.testing.assert_allclose(h, g.eq_4_2_3_ratio(ANGLES), rtol=1e-12)


@pytest.mark.parametrize("name", ["low", "high"])
def test_inverse_kinematics_round_trip(name):
    g = APPARATUS[name].plant.linkage
    # issue #20 audit: forward (error <= 9e-17 m vs long double) and inverse kinematics
    # (arccos, far from |c| = 1 on 30-90 deg): round trip measured 4.4e-16 rad; 1e-12 >> that
    np.testing.assert_allclose(
        g.door_angle(g.slider_position(ANGLES), np.radians(60)), ANGLES, atol=1e-12
    )


def test_unreachable_angle_raises():
    g = LinkageGeometry(0.3, 0.1, "y", 0.35, -1)
    with pytest.raises(ValueError, match="outside the drive's workspace"):
        g.slider_position(np.radians(60))


@pytest.mark.parametrize(
    ("field", "value", "match"),
    [
        ("door_inertia", -5.0, r"door_inertia must be a finite number > 0 kg m\^2; got -5"),
        ("moving_mass", np.nan, "moving_mass must be a finite number > 0 kg; got nan"),
        ("force_limit", 0.0, "force_limit must be a finite number > 0 N; got 0"),
    ],
)
def test_bad_plant_parameters_raise(field, value, match):
    with pytest.raises(ValueError, match=match):
        dataclasses.replace(LOW_FRICTION.plant, **{field: value})


def test_static_friction_below_coulomb_raises():
    with pytest.raises(
        ValueError, match=r"static friction 1\.0 N must be >= Coulomb friction 4\.0 N"
    ):
        FrictionParameters(20.0, 4.0, 1.0, 5e-4, 5e-5)


def test_unknown_apparatus():
    with pytest.raises(ValueError, match="unknown apparatus 'medium'"):
        door_apparatus("medium")


def test_friction_is_viscous_plus_coulomb_beyond_stribeck():
    f = LOW_FRICTION.plant.friction
    v = 0.02  # m/s, far beyond the Stribeck and smoothing velocities
    # issue #20 audit: there exp(-(v / v_s)^2) = exp(-1600) underflows to 0 and tanh(400) = 1
    # exactly, so both sides are b v + F_c up to operation order: a few u (1e-9 >> that)
    assert friction_force(v, f) == pytest.approx(f.viscous * v + f.coulomb, rel=1e-9)
    assert friction_force(-v, f) == pytest.approx(-(f.viscous * v + f.coulomb), rel=1e-9)
    assert friction_force(f.smoothing_velocity * 3, f) == pytest.approx(
        f.viscous * 3 * f.smoothing_velocity
        + (
            f.coulomb
            + (f.static - f.coulomb)
            * np.exp(-((3 * f.smoothing_velocity / f.stribeck_velocity) ** 2))
        )
        * np.tanh(3),
    )


def test_plant_structure_and_autodiff():
    s = DoorPlant(LOW_FRICTION.plant)
    assert s.num_continuous_states() == 2
    ins = [s.get_input_port(i).get_name() for i in range(s.num_input_ports())]
    outs = [s.get_output_port(i).get_name() for i in range(s.num_output_ports())]
    assert ins == ["actuator_force", "external_torque"]
    assert outs == ["door_angle", "door_velocity", "slider_position", "drive_torque", "state"]
    assert s.ToAutoDiffXd().num_continuous_states() == 2


@pytest.mark.parametrize("name", ["low", "high"])
def test_plant_dynamics_at_rest(name):
    # At rest friction vanishes (tanh(0) = 0): J(theta) omega' = h F + tau_ext.
    p = APPARATUS[name].plant
    s = DoorPlant(p)
    ctx = s.CreateDefaultContext()
    th = np.radians(60)
    s.set_door_state(ctx, th, 0.0)
    s.GetInputPort("actuator_force").FixValue(ctx, [10.0])
    s.GetInputPort("external_torque").FixValue(ctx, [2.0])
    deriv = s.EvalTimeDerivatives(ctx).CopyToVector()
    h = p.linkage.transmission_ratio(th)
    assert deriv[0] == 0.0
    # same expression: h (F - 0) + tau - 0 over J + m h h, the same h (a few u at most)
    assert deriv[1] == pytest.approx(
        (h * 10.0 + 2.0) / (p.door_inertia + p.moving_mass * h * h), rel=1e-12
    )
    assert s.GetOutputPort("drive_torque").Eval(ctx)[0] == pytest.approx(h * 10.0)


def test_plant_real_inertia_differs_from_nominal():
    # the controller's nominal model is not the plant (thesis Sec. 3.1)
    # (the real inertia varies with the door angle through the reflected drive mass)
    for app in APPARATUS.values():
        J = app.plant.inertia(np.radians(np.linspace(40.0, 80.0, 41)))  # where the studies run
        dev = np.abs(J / app.controller.nominal_inertia - 1)
        assert dev.max() > 0.03  # differs
        assert 0.9 * J.min() <= app.controller.nominal_inertia <= 1.1 * J.max()  # but is close


def test_energy_balance_of_coriolis_term():
    # d/dt (1/2 M omega^2) = omega * (generalised force) for the Lagrangian model.
    p = HIGH_FRICTION.plant
    th, om = np.radians(50), 0.4
    acc = door_acceleration(
        th,
        om,
        0.0,
        0.0,
        dataclasses.replace(
            p, hinge_damping=1e-12, friction=FrictionParameters(1e-12, 1e-12, 1e-12, 1.0, 1.0)
        ),
    )
    h = p.linkage.transmission_ratio(th)
    dh = p.linkage.transmission_ratio_derivative(th)
    M = p.door_inertia + p.moving_mass * h * h
    dE = M * om * acc + 0.5 * (2 * p.moving_mass * h * dh) * om**3
    # issue #20 audit: both sides use the same central-difference h' (DH_STEP), so dE is the
    # power of the 1e-12 damping and friction (~2.5e-13) plus u |M omega acc| ~ 3e-19
    # (measured -1.9e-13); 1e-9 leaves 1e3 of margin
    assert dE == pytest.approx(0.0, abs=1e-9)


def test_set_door_state_outside_range_raises():
    s = DoorPlant(HIGH_FRICTION.plant)
    ctx = s.CreateDefaultContext()
    with pytest.raises(ValueError, match="outside the usable range"):
        s.set_door_state(ctx, np.radians(120))


def test_encoder_quantises_to_its_resolution():
    p = LOW_FRICTION.plant
    enc = DoorEncoder(p)
    ctx = enc.CreateDefaultContext()
    s0 = float(p.linkage.slider_position(np.radians(60)))
    enc.GetInputPort("slider_position").FixValue(ctx, [s0 + 0.4 * p.encoder_resolution])
    a = enc.GetOutputPort("measured_door_angle").Eval(ctx)[0]
    q = np.round(s0 / p.encoder_resolution) * p.encoder_resolution
    # same code path: the encoder runs quantize_entry and door_angle on the same float:
    # bit-identical on any IEEE machine
    assert a == pytest.approx(float(p.linkage.door_angle(q, np.radians(60))), abs=1e-15)
    exact = DoorEncoder(p, quantize=False)
    c2 = exact.CreateDefaultContext()
    exact.GetInputPort("slider_position").FixValue(c2, [s0])
    # the kinematics round trip above (measured 4.4e-16 rad) under 1e-12
    assert exact.GetOutputPort("measured_door_angle").Eval(c2)[0] == pytest.approx(
        np.radians(60), abs=1e-12
    )


def test_drive_saturates_at_peak_force():
    # Tab. 4.1: linear motor peak force 220 N
    d = DoorDrive(LOW_FRICTION.plant)
    ctx = d.CreateDefaultContext()
    d.GetInputPort("measured_door_angle").FixValue(ctx, [np.radians(60)])
    d.GetInputPort("torque_reference").FixValue(ctx, [1e4])
    assert abs(d.GetOutputPort("actuator_force").Eval(ctx)[0]) == pytest.approx(220.0)
    d.GetInputPort("torque_reference").FixValue(ctx, [1.0])
    h = LOW_FRICTION.plant.linkage.transmission_ratio(np.radians(60))
    assert d.GetOutputPort("actuator_force").Eval(ctx)[0] == pytest.approx(1.0 / h)
