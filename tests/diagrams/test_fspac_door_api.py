"""make_fspac_door_diagram / simulate_fspac as a user meets them: gain names, defaults, logs."""

import json

import numpy as np
import pytest
from mcap.reader import make_reader

from powerassist.core.logs import McapLog, read_mcap
from powerassist.diagrams import make_fspac_door_diagram, simulate_fspac
from powerassist.diagrams.fspac_door import LOG_CHANNELS, SIGNAL_UNITS
from powerassist.systems import (
    HIGH_FRICTION,
    LOW_FRICTION,
    ConstantFeedbackGain,
    VelocityDependentTriangularGain,
)


def test_gain_and_feedback_gain_together_raise():
    with pytest.raises(ValueError, match=r"give gain='vdtg' or feedback_gain=\.\.\., not both"):
        make_fspac_door_diagram(LOW_FRICTION, "vdtg", feedback_gain=ConstantFeedbackGain(0.6))


def test_the_name_follows_the_feedback_system():
    d = make_fspac_door_diagram(LOW_FRICTION, user="none", feedback_gain=ConstantFeedbackGain(0.6))
    assert d.get_name() == "fspac_door_low_ConstantFeedbackGain_none"
    mine = VelocityDependentTriangularGain(LOW_FRICTION.controller.vdtg)
    mine.set_name("my_triangle")
    d = make_fspac_door_diagram(LOW_FRICTION, feedback_gain=mine)
    assert d.get_name() == "fspac_door_low_my_triangle_weight"
    assert make_fspac_door_diagram(HIGH_FRICTION).get_name() == "fspac_door_high_vdtg_weight"


def test_initial_angle_defaults_to_the_release_angle():
    d = make_fspac_door_diagram(HIGH_FRICTION, "constant")
    log = simulate_fspac(d, 0.01)
    assert log["door_angle"][0] == pytest.approx(np.radians(HIGH_FRICTION.release_angle_deg))
    assert HIGH_FRICTION.release_angle_deg == 67.0  # thesis Sec. 4.1.3


def test_initial_angle_needed_without_an_apparatus():
    from pydrake.systems.framework import DiagramBuilder

    b = DiagramBuilder()
    b.AddNamedSystem("closed_loop", make_fspac_door_diagram(LOW_FRICTION))
    wrapped = b.Build()
    with pytest.raises(ValueError, match="give initial_angle"):
        simulate_fspac(wrapped, 0.01)


def _schemas(path):
    with open(path, "rb") as fh:
        summary = make_reader(fh).get_summary()
    by_id = {s.id: json.loads(s.data) for s in summary.schemas.values()}
    return {c.topic: by_id[c.schema_id] for c in summary.channels.values()}


def test_log_to_mcap_reads_back_with_units(tmp_path):
    d = make_fspac_door_diagram(LOW_FRICTION, "vdtg", "hand")
    path = tmp_path / "door.mcap"
    with McapLog(path) as log:
        out = simulate_fspac(d, 0.05, np.radians(50.0), log=log)
    back = read_mcap(path)
    assert set(back) == set(LOG_CHANNELS)
    for topic, fields in LOG_CHANNELS.items():
        # MCAP stores integer nanoseconds: round(t * 1e9) * 1e-9 is within 5e-10 s of t
        np.testing.assert_allclose(back[topic]["time"], out["time"], atol=1e-9)
        for f in fields:
            np.testing.assert_array_equal(back[topic][f], out[f])
    schemas = _schemas(path)
    props = schemas["/door/plant"]["properties"]
    assert props["door_angle"]["description"] == "rad"
    assert props["actuator_force"]["description"] == SIGNAL_UNITS["actuator_force"] == "N"


def test_a_failing_run_keeps_its_log(tmp_path):
    # a 500 N m push drives the door out of its range: the run fails, the log stays readable
    d = make_fspac_door_diagram(LOW_FRICTION, "constant", "none")
    path = tmp_path / "fail.mcap"
    with McapLog(path) as log, pytest.raises(RuntimeError, match="simulation failed"):
        simulate_fspac(d, 5.0, external_torque=500.0, log=log)
    back = read_mcap(path)
    t = back["/door/plant"]["time"]
    assert 0 < t[-1] < 5.0 and len(t) > 10
    assert np.all(np.diff(back["/door/plant"]["door_angle"][-5:]) > 0)  # pushed open


def test_an_fmu_plant_logs_the_units_the_fmu_declares(tmp_path):
    from powerassist.fmus.build import ensure_fmu
    from powerassist.systems import FmuDoorPlant

    plant = FmuDoorPlant(LOW_FRICTION.plant, ensure_fmu("door"))
    d = make_fspac_door_diagram(LOW_FRICTION, "vdtg", plant=plant)
    path = tmp_path / "fmu.mcap"
    with McapLog(path) as log:
        simulate_fspac(d, 0.01, log=log)
    plant.free()
    props = _schemas(path)["/door/plant"]["properties"]
    assert props["drive_torque"]["description"] == "N.m"  # the FMU's spelling (fmus/door)
    assert props["door_angle"]["description"] == "rad"
    assert props["actuator_force"]["description"] == "N"


def test_the_door_study_logs_each_case_as_a_run(tmp_path):
    # `powerassist run fspac_door --log`: one run per case, /CASE/door/..., with units
    from powerassist.core.logs import read_mcap_runs
    from powerassist.studies.fspac_door import _write_logs

    signals = simulate_fspac(make_fspac_door_diagram(LOW_FRICTION, "vdtg", "weight"), 0.02)
    path = tmp_path / "runs.mcap"
    with McapLog(path) as log:
        _write_logs(log, {("low", "vdtg", "weight"): signals}, "native")
    runs = read_mcap_runs(path)
    assert set(runs) == {"low_vdtg_weight"}
    plant = runs["low_vdtg_weight"]["/door/plant"]
    np.testing.assert_array_equal(plant["door_angle"], signals["door_angle"])
    assert _schemas(path)["/low_vdtg_weight/door/plant"]["properties"]["drive_torque"] == {
        "type": "number",
        "description": "N m",
    }
