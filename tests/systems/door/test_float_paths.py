"""The door loop's float fast paths give the general paths' doubles, bit for bit.

The Drake door loop reads its one-element ports as Python floats (``eval_scalar``), checks and
uses one loop closure per angle (``LinkageGeometry``, ``DoorPlant``) and computes the gains and
the weight's torque on scalars. Each is compared here with the array/kernel path it replaces:
equality of the bits (``tobytes``), not a tolerance, since the same IEEE operations run in the
same order. The errors (unconnected, non-finite, out of the workspace) are the same messages.
"""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from powerassist.diagrams.fspac_door import make_fspac_door_diagram
from powerassist.systems.door.door_apparatus import door_apparatus
from powerassist.systems.door.door_linkage import (
    slider_position_entry,
    transmission_ratio_entry,
)
from powerassist.systems.door.door_plant import (
    DoorPlant,
    door_acceleration_entry,
    friction_args,
    plant_args,
)
from powerassist.systems.door.hanging_weight_input import HangingWeightInput, weight_torque
from powerassist.systems.fspac.velocity_dependent_triangular_gain import (
    ConstantFeedbackGain,
    VelocityDependentTriangularGain,
    vdtg_gain,
)
from powerassist.systems.ports import eval_input, eval_scalar

RNG = np.random.default_rng(20240607)


def _bits(x) -> bytes:
    return np.asarray(x, dtype=float).tobytes()


@pytest.mark.parametrize("name", ["low", "high"])
def test_linkage_float_paths_equal_the_kernels(name):
    p = door_apparatus(name).plant
    lk, g = p.linkage, p.linkage.kernel_args()
    lo, hi = np.radians(p.angle_range_deg)
    th = np.concatenate([RNG.uniform(lo, hi, 2000), [lo, hi]])
    for t in th:
        for x in (float(t), np.float64(t)):  # the door loop's Python float, numpy's float64
            assert _bits(lk.transmission_ratio(x)) == _bits(transmission_ratio_entry(t, g))
            assert _bits(lk.slider_position(x)) == _bits(slider_position_entry(t, g))
    # the arrays take the general path: the same values again
    assert _bits(lk.transmission_ratio(th)) == _bits([transmission_ratio_entry(t, g) for t in th])


@pytest.mark.parametrize("name", ["low", "high"])
def test_plant_derivatives_equal_door_acceleration_entry(name):
    """DoorPlant's float derivative (one closure per angle) = the kernel on numpy float64."""
    p = door_apparatus(name).plant
    plant = DoorPlant(p)
    ctx = plant.CreateDefaultContext()
    lo, hi = np.radians(p.angle_range_deg)
    args = (plant_args(p), friction_args(p.friction), p.linkage.kernel_args())
    for _ in range(500):
        th, om = RNG.uniform(lo, hi), RNG.normal(0.0, 1.0)
        F, tau = RNG.normal(0.0, 50.0), RNG.normal(0.0, 5.0)
        plant.set_door_state(ctx, th, om)
        plant.get_input_port(0).FixValue(ctx, [F])
        plant.get_input_port(1).FixValue(ctx, [tau])
        got = plant.EvalTimeDerivatives(ctx).CopyToVector()
        with np.errstate(over="ignore", under="ignore"):
            want = door_acceleration_entry(
                np.float64(th), np.float64(om), np.float64(F), np.float64(tau), *args
            )
        assert got[0] == om
        assert _bits(got[1]) == _bits(want)


def test_plant_derivative_outside_the_workspace_names_the_angle():
    p = door_apparatus("low").plant
    plant = DoorPlant(p)
    ctx = plant.CreateDefaultContext()
    plant.get_input_port(0).FixValue(ctx, [0.0])
    plant.get_input_port(1).FixValue(ctx, [0.0])
    ctx.get_mutable_continuous_state_vector().SetFromVector(
        [np.radians(p.angle_range_deg[1]) + 0.3, 0.0]
    )
    with pytest.raises(ValueError, match="has left the drive's workspace"):
        plant.EvalTimeDerivatives(ctx)


def test_eval_scalar_is_eval_input_element_0_with_its_errors():
    plant = DoorPlant(door_apparatus("low").plant)
    ctx = plant.CreateDefaultContext()
    port = plant.get_input_port(0)
    with pytest.raises(
        ValueError, match=r"^DoorPlant: input port 'actuator_force' is not connected$"
    ):
        eval_scalar(plant, port, ctx)
    for v in (1.25, -0.0, 1e-300, -3.5e7):
        port.FixValue(ctx, [v])
        got = eval_scalar(plant, port, ctx)
        assert type(got) is float
        assert _bits(got) == _bits(eval_input(plant, port, ctx)[0])
    for bad in (np.nan, np.inf):
        port.FixValue(ctx, [bad])
        with pytest.raises(ValueError) as a:
            eval_scalar(plant, port, ctx)
        with pytest.raises(ValueError) as b:
            eval_input(plant, port, ctx)
        assert str(a.value) == str(b.value)
        assert "is not finite at t = 0 s" in str(a.value)
    # AutoDiffXd: the general path
    ad = plant.ToAutoDiffXd()
    actx = ad.CreateDefaultContext()
    ad.get_input_port(0).FixValue(actx, [2.0])
    assert eval_scalar(ad, ad.get_input_port(0), actx).value() == 2.0


def test_gains_on_scalars_equal_the_array_kernels():
    vd = door_apparatus("low").controller.vdtg
    edges = [0.0, -0.0, vd.v1, -vd.v1, vd.v2, -vd.v2, vd.v3, -vd.v3, 5.0, -5.0]
    velocities = np.concatenate([edges, RNG.uniform(-1.5 * vd.v3, 1.5 * vd.v3, 300)])
    for gain, law in (
        (VelocityDependentTriangularGain(vd), lambda v: vdtg_gain(np.array([v]), vd)),
        (ConstantFeedbackGain(0.6), lambda v: 0.0 * np.array([v]) + 0.6),
    ):
        ctx = gain.CreateDefaultContext()
        for v in velocities:
            e = float(RNG.normal())
            gain.GetInputPort("door_velocity").FixValue(ctx, [v])
            gain.GetInputPort("velocity_error").FixValue(ctx, [e])
            k = law(float(v))
            got_k = gain.GetOutputPort("feedback_gain").Eval(ctx)
            got_u = gain.GetOutputPort("feedback_torque").Eval(ctx)
            assert _bits(got_k) == _bits(k)
            assert _bits(got_u) == _bits(k * np.array([e]))


def test_weight_input_on_a_float_equals_weight_torque():
    app = door_apparatus("high")
    home = np.radians(app.home_angle_deg)
    w = HangingWeightInput(app.weight_mass, app.plant.door_length, app.pulley_position, home)
    ctx = w.CreateDefaultContext()
    lo, hi = np.radians(app.plant.angle_range_deg)
    for th in np.concatenate([[home], RNG.uniform(lo, hi, 300)]):
        w.get_input_port(0).FixValue(ctx, [th])
        want = float(
            weight_torque(
                np.float64(th), app.weight_mass, app.plant.door_length, app.pulley_position, home
            )
        )
        assert _bits(w.get_output_port(0).Eval(ctx)) == _bits([want])


def test_mid_run_derivative_equals_the_kernel():
    """The loop's derivative at a mid-run state: the plant's float path = the kernel."""
    app = door_apparatus("low")
    d = make_fspac_door_diagram(app, "vdtg", "hand")
    sim = Simulator(d)
    ctx = sim.get_mutable_context()
    plant = d.GetSubsystemByName("plant")
    pctx = plant.GetMyMutableContextFromRoot(ctx)
    plant.set_door_state(pctx, np.radians(50.0), 0.0)
    sim.AdvanceTo(0.8)  # inside the first push
    th, om = pctx.get_continuous_state_vector().CopyToVector()
    F = plant.get_input_port(0).Eval(pctx)[0]
    tau = plant.get_input_port(1).Eval(pctx)[0]
    p = app.plant
    with np.errstate(over="ignore", under="ignore"):
        want = door_acceleration_entry(
            th,
            om,
            F,
            tau,
            plant_args(p),
            friction_args(p.friction),
            p.linkage.kernel_args(),
        )
    assert tau != 0.0  # the hand pushes
    got = plant.EvalTimeDerivatives(pctx).CopyToVector()[1]
    assert _bits(got) == _bits(want)
