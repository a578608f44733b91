"""make_plant: every (model, kind) of the one plant registry builds a swappable plant."""

import numpy as np
import pytest

from powerassist.diagrams.arm_closed_loop import make_arm_diagram, settling, simulate_arms
from powerassist.diagrams.plants import PLANTS, make_plant, plant_fmu
from powerassist.systems.arm.arm_controllers import desired_positions

PORTS = {
    "arm": (["joint_torque"], ["state", "end_effector_position", "end_effector_velocity"]),
    "door": (
        ["actuator_force", "external_torque"],
        ["door_angle", "door_velocity", "slider_position", "drive_torque"],
    ),
}


@pytest.mark.parametrize("model, kind", list(PLANTS), ids=[f"{m}-{k}" for m, k in PLANTS])
def test_every_plant_has_its_models_ports(model, kind):
    plant = make_plant(model, kind)
    inputs, outputs = PORTS[model]
    for name in inputs:
        assert plant.HasInputPort(name)
    for name in outputs:
        assert plant.HasOutputPort(name)


def test_an_fmu_path_is_a_kind():
    path = plant_fmu("arm", "fmu")
    plant = make_plant("arm", str(path))
    assert plant.HasOutputPort("state")


@pytest.mark.parametrize(
    "args, match",
    [
        (("robot", "native"), r"model must be one of \('arm', 'door'\); got 'robot'"),
        (("door", "multibody"), r"kind must be one of \('native', 'fmu', 'fmu3', 'cs'\)"),
        (("arm", "/no/such.fmu"), r"FMU file '/no/such.fmu' does not exist"),
    ],
)
def test_bad_model_or_kind_is_named(args, match):
    with pytest.raises(ValueError, match=match):
        make_plant(*args)


def test_one_arm_plants_refuse_an_ensemble():
    with pytest.raises(ValueError, match=r"holds one arm; got num_arms = 3"):
        make_plant("arm", "multibody", num_arms=3)
    assert make_plant("arm", "native", num_arms=3).num_arms == 3


def test_arm_co_simulation_is_first_order_in_the_step():
    # the NLPDC Fig. 7 step on the arm FMU as Co-Simulation: its settling time approaches the
    # native plant's as the communication step shrinks
    q0 = np.radians([0.0, 15.0])
    Xd = desired_positions(q0, np.radians(90.0), 0.01)
    ref = settling(simulate_arms(make_arm_diagram("nlpdc"), q0, Xd, 1.5), 0.01)[0][0]
    err = {}
    for h in (2e-3, 5e-4):
        d = make_arm_diagram("nlpdc", plant=make_plant("arm", "cs", step=h))
        err[h] = abs(settling(simulate_arms(d, q0, Xd, 1.5), 0.01)[0][0] - ref)
    assert err[5e-4] < err[2e-3] / 2  # shrinks at least linearly (ratio 4 in the step)
    assert err[5e-4] < 5e-3
