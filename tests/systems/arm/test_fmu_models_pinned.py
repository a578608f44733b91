"""The FMUs' C models and XML defaults are copies of the Python models: pinned here.

Each C function of ``fmus/two_link_arm/model.c`` and ``fmus/door/model.c`` (derivatives and
outputs) is compared with its Python kernel at random states, inputs and parameters, and every
default (the XML start values and the C ``model_defaults``) with the dataclass defaults
(issue #13 part 1: "a test pins every C function and every default to its Python twin").
"""

import math

import numpy as np
import pytest
from fmpy import read_model_description

from powerassist.fmus.build import ensure_fmu
from powerassist.systems.arm.arm_dynamics import TwoLinkArmParameters, joint_accelerations
from powerassist.systems.arm.arm_kinematics import kinematics_entries
from powerassist.systems.arm.fmu_arm_plant import FMU_STATES, arm_fmu_parameters
from powerassist.systems.door.door_apparatus import (
    HIGH_FRICTION,
    LOW_FRICTION,
    DoorPlantParameters,
    FrictionParameters,
)
from powerassist.systems.door.door_linkage import LinkageGeometry
from powerassist.systems.door.door_plant import door_acceleration
from powerassist.systems.door.fmu_door_plant import door_fmu_parameters
from powerassist.systems.fmi.fmu_model_exchange_system import FmuModelExchangeSystem

ARM_OUT = ["x", "y", "xdot", "ydot"]
DOOR_OUT = ["door_angle", "door_velocity", "slider_position", "drive_torque"]


@pytest.fixture(scope="module")
def arm_fmu():
    return ensure_fmu("two_link_arm")


@pytest.fixture(scope="module")
def door_fmu():
    return ensure_fmu("door")


def _evaluate(system, states, inputs):
    """Derivatives and outputs of an FMU system at each (state, input)."""
    ctx = system.CreateDefaultContext()
    der, out = [], []
    for x, u in zip(states, inputs, strict=True):
        system.set_continuous_state(ctx, x)
        for name, v in u.items():
            system.GetInputPort(name).FixValue(ctx, [v])
        der.append(system.EvalTimeDerivatives(ctx).CopyToVector())
        out.append([system.GetOutputPort(n).Eval(ctx)[0] for n in system.output_names])
    return np.array(der), np.array(out)


def _random_arm(rng):
    return TwoLinkArmParameters(
        lengths=tuple(rng.uniform(0.2, 2.0, 2)),
        masses=tuple(rng.uniform(0.5, 10.0, 2)),
        com=tuple(rng.uniform(0.05, 1.0, 2)),
        inertias=tuple(rng.uniform(0.01, 3.0, 2)),
        joint_damping=tuple(rng.uniform(0.0, 0.5, 2)),
    )


@pytest.mark.parametrize("seed", range(4))
def test_arm_c_model_equals_the_python_kernels(arm_fmu, seed):
    rng = np.random.default_rng(seed)
    p = _random_arm(rng) if seed else TwoLinkArmParameters()
    n = 25
    x = np.column_stack(
        [rng.uniform(-np.pi, np.pi, n), rng.uniform(-3.0, 3.0, n), rng.normal(0, 2, (n, 2))]
    )
    T = rng.normal(0, 5, (n, 2))
    fmu = FmuModelExchangeSystem(
        arm_fmu, inputs=["T1", "T2"], outputs=ARM_OUT, parameters=arm_fmu_parameters(p)
    )
    fmu.output_names = ARM_OUT
    try:
        der, out = _evaluate(fmu, x, [{"T1": a, "T2": b} for a, b in T])
    finally:
        fmu.free()
    a1, a2 = joint_accelerations(
        x[:, 1], x[:, 2], x[:, 3], T[:, 0], T[:, 1], p.dynamics_constants()
    )
    # issue #20 audit: the C model and the numpy kernel are the same formulas in the same
    # order (measured 0 here: glibc's sin/cos on both sides). Where numpy's sin/cos take a SIMD
    # path (a few ulp apart), |M^-1| (4u |M| |qdd| + 4u |terms|) is at most 1.6% of
    # 1e-12 + 1e-12 |qdd| over these samples (cond(M) <= 38)
    np.testing.assert_allclose(der, np.column_stack([x[:, 2:], a1, a2]), rtol=1e-12, atol=1e-12)
    X, Y, ja, jb, jc, jd, _, _ = kinematics_entries(x[:, 0], x[:, 1], 0.0, 0.0, *p.lengths)
    Xd = ja * x[:, 2] + jb * x[:, 3]
    Yd = jc * x[:, 2] + jd * x[:, 3]
    # the same kinematics expressions: a few ulp of |X| <= 4 m (measured 0)
    np.testing.assert_allclose(out, np.column_stack([X, Y, Xd, Yd]), rtol=1e-12, atol=1e-12)


def _random_door(rng, high: bool):
    base = HIGH_FRICTION.plant if high else LOW_FRICTION.plant
    coulomb = rng.uniform(1.0, 20.0)
    g = base.linkage
    return DoorPlantParameters(
        door_inertia=rng.uniform(1.0, 10.0),
        hinge_damping=rng.uniform(0.1, 2.0),
        moving_mass=rng.uniform(0.5, 6.0),
        friction=FrictionParameters(
            viscous=rng.uniform(5.0, 100.0),
            coulomb=coulomb,
            static=coulomb * rng.uniform(1.0, 2.0),
            stribeck_velocity=rng.uniform(1e-4, 1e-3),
            smoothing_velocity=rng.uniform(1e-5, 1e-4),
        ),
        linkage=LinkageGeometry(
            g.l1 * rng.uniform(0.95, 1.05), g.l2, g.rail_axis, g.rail_offset, g.branch
        ),
        force_limit=base.force_limit,
        continuous_force=base.continuous_force,
        encoder_resolution=base.encoder_resolution,
        angle_range_deg=base.angle_range_deg,
    )


@pytest.mark.parametrize("high", [False, True], ids=["low", "high"])
@pytest.mark.parametrize("seed", range(3))
def test_door_c_model_equals_the_python_plant(door_fmu, seed, high):
    rng = np.random.default_rng(10 + seed)
    p = _random_door(rng, high) if seed else (HIGH_FRICTION if high else LOW_FRICTION).plant
    n = 25
    lo, hi = np.radians(p.angle_range_deg)
    theta = rng.uniform(lo, hi, n)
    # velocities from stick (|h omega| ~ v_eps) to fast motion
    omega = rng.choice([-1, 1], n) * 10.0 ** rng.uniform(-5, 0.5, n)
    F = rng.normal(0, 50, n)
    tau = rng.normal(0, 5, n)
    fmu = FmuModelExchangeSystem(
        door_fmu,
        inputs=["actuator_force", "external_torque"],
        outputs=DOOR_OUT,
        parameters=door_fmu_parameters(p),
    )
    fmu.output_names = DOOR_OUT
    try:
        der, out = _evaluate(
            fmu,
            np.column_stack([theta, omega]),
            [{"actuator_force": a, "external_torque": b} for a, b in zip(F, tau, strict=True)],
        )
    finally:
        fmu.free()
    acc = np.array([door_acceleration(*args, p) for args in zip(theta, omega, F, tau, strict=True)])
    np.testing.assert_allclose(der[:, 0], omega, rtol=0, atol=0)
    # issue #20 audit: both take dh as a central difference (step 1e-6) of the same h; with h
    # 4 ulp apart in each evaluation (another libm), dh moves by 4u |h| / 1e-6 and the
    # acceleration by m |h| omega^2 / M times that: <= 6.1e-10 over these samples, 6% of the
    # bound (measured 3e-16 here)
    np.testing.assert_allclose(der[:, 1], acc, rtol=1e-9, atol=1e-9)
    g = p.linkage
    ref = np.column_stack([theta, omega, g.slider_position(theta), g.transmission_ratio(theta) * F])
    # copies and the same closed forms (s, h F): a few ulp (measured 0)
    np.testing.assert_allclose(out, ref, rtol=1e-12, atol=1e-12)


def _xml_starts(path):
    return {v.name: v.start for v in read_model_description(str(path)).modelVariables}


def _c_defaults(path, names):
    """The values the C model_defaults gives (an FMU instantiated with no value set)."""
    from fmpy import extract
    from fmpy.fmi2 import FMU2Model

    md = read_model_description(str(path))
    tmp = extract(str(path))
    try:
        fmu = FMU2Model(
            guid=md.guid,
            unzipDirectory=tmp,
            modelIdentifier=md.modelExchange.modelIdentifier,
            instanceName="defaults",
        )
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()  # values may be read from Initialization Mode on
        vr = {v.name: v.valueReference for v in md.modelVariables}
        values = dict(zip(names, fmu.getReal([vr[n] for n in names]), strict=True))
        fmu.freeInstance()
    finally:
        import shutil

        shutil.rmtree(tmp, ignore_errors=True)
    return values


def test_arm_defaults_xml_and_c_equal_the_dataclass(arm_fmu):
    want = arm_fmu_parameters(TwoLinkArmParameters())
    want.update(dict(zip(FMU_STATES, (0.0, math.pi / 2, 0.0, 0.0), strict=True)))  # the plant's
    xml = _xml_starts(arm_fmu)
    c = _c_defaults(arm_fmu, list(want))
    for name, value in want.items():
        assert float(xml[name]) == value, name
        assert c[name] == value, name


def test_door_defaults_xml_and_c_equal_the_low_friction_apparatus(door_fmu):
    p = LOW_FRICTION.plant
    want = door_fmu_parameters(p)
    want["theta"] = math.radians(float(np.mean(p.angle_range_deg)))  # DoorPlant's initial angle
    want["omega"] = 0.0
    xml = _xml_starts(door_fmu)
    c = _c_defaults(door_fmu, list(want))
    # exact: the XML and the C literals carry 17 significant digits (a correctly rounded
    # round trip); rel 1e-15 is a few ulp
    for name, value in want.items():
        assert float(xml[name]) == pytest.approx(value, rel=1e-15, abs=0), name
        assert c[name] == pytest.approx(value, rel=1e-15, abs=0), name
