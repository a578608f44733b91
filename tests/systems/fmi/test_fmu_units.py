"""Units an FMU declares, by port name, and the MCAP channels of `fmu simulate` that carry them."""

import json

from mcap.reader import make_reader

from powerassist.app.cli import main
from powerassist.fmus import reference
from powerassist.fmus.build import ensure_fmu
from powerassist.systems import LOW_FRICTION, FmuDoorPlant
from powerassist.systems.fmi.fmu_units import declared_units, port_units


def test_declared_units_of_the_door_fmu():
    units = declared_units(ensure_fmu("door"))
    assert units["drive_torque"] == "N.m" and units["door_velocity"] == "rad/s"
    assert units["der_theta_"] == "rad/s"  # port names, as the wrappers name the ports


def test_port_units_cover_the_ports_only():
    plant = FmuDoorPlant(LOW_FRICTION.plant, ensure_fmu("door"))
    try:
        units = port_units(plant)
    finally:
        plant.free()
    assert units == {
        "actuator_force": "N",
        "external_torque": "N.m",
        "door_angle": "rad",
        "door_velocity": "rad/s",
        "slider_position": "m",
        "drive_torque": "N.m",
    }
    assert port_units(LOW_FRICTION) == {}


def test_fmu_simulate_mcap_channels_carry_units(tmp_path):
    out = tmp_path / "door.mcap"
    fmu = str(ensure_fmu("door"))
    assert main(["fmu", "simulate", fmu, "--stop-time", "0.05", "--mcap", str(out)]) == 0
    with open(out, "rb") as fh:
        (schema,) = make_reader(fh).get_summary().schemas.values()
    props = json.loads(schema.data)["properties"]
    assert props["door_angle"]["description"] == "rad"
    assert props["drive_torque"]["description"] == "N.m"


def test_units_of_a_reference_fmu():
    assert declared_units(reference.need("3.0", "BouncingBall.fmu"))["v"] == "m/s"
