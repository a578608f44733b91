"""The door's FSPAC controller is the generic controller behind a thin adapter (issue #19)."""

import gc

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from powerassist.diagrams.fspac_door import (
    door_fspac_design,
    door_nominal_plant,
    make_fspac_controller,
    make_fspac_door_controller,
    make_fspac_door_diagram,
    simulate_fspac,
)
from powerassist.systems.door.door_apparatus import HIGH_FRICTION, LOW_FRICTION
from powerassist.systems.door.door_drive import DoorDrive
from powerassist.systems.fspac.fspac_controller import make_fspac_controller as generic


def _run(ctl, angle_port, t_end=0.05):
    ctx = ctl.CreateDefaultContext()
    ctl.GetInputPort(angle_port).FixValue(ctx, [np.radians(60.0)])
    Simulator(ctl, ctx).AdvanceTo(t_end)
    return ctx


@pytest.mark.parametrize("app", [LOW_FRICTION, HIGH_FRICTION], ids=["low", "high"])
def test_adapter_is_the_generic_controller_with_the_door_drive(app):
    door = make_fspac_door_controller(app, "vdtg")
    mine = generic(
        door_nominal_plant(app),
        door_fspac_design(app),
        app.controller.vdtg,
        drive=DoorDrive(app.plant),
    )
    cd = _run(door, "measured_door_angle")
    cg = _run(mine, "position")
    for door_name, role in (
        ("actuator_force", "command"),
        ("torque_reference", "reference"),
        ("measured_velocity", "velocity_estimate"),
        ("estimated_disturbance", "user_force_estimate"),
        ("model_velocity", "model_velocity"),
    ):
        a = door.GetOutputPort(door_name).Eval(cd)
        b = mine.GetOutputPort(role).Eval(cg)
        np.testing.assert_array_equal(a, b)  # the same systems in the same order: bit-equal


def test_make_fspac_controller_takes_a_door_or_a_nominal_plant():
    d = make_fspac_controller(LOW_FRICTION, "constant")
    assert d.HasInputPort("measured_door_angle") and d.HasOutputPort("actuator_force")
    g = make_fspac_controller(
        door_nominal_plant(LOW_FRICTION), door_fspac_design(LOW_FRICTION), 0.6
    )
    assert g.HasInputPort("position") and g.HasOutputPort("command")
    assert door_nominal_plant(LOW_FRICTION).units["force"] == "N m"  # rotary: torques


def test_the_door_keeps_its_extra_delay_in_the_generic_design():
    from dataclasses import replace

    app = replace(LOW_FRICTION, controller=replace(LOW_FRICTION.controller, extra_delay_samples=2))
    assert door_fspac_design(app).delay_samples == 3


@pytest.mark.slow
def test_fresh_diagrams_simulated_and_dropped_are_freed(rss_mb, leaf_systems_freed):
    # the _SIMULATORS cache keyed by id(diagram) kept every simulated diagram: 3.4 MB each
    for _ in range(2):
        simulate_fspac(make_fspac_door_diagram(LOW_FRICTION, "vdtg", "weight"), 0.002)
    gc.collect()
    before = rss_mb()
    for _ in range(20):
        simulate_fspac(make_fspac_door_diagram(LOW_FRICTION, "vdtg", "weight"), 0.002)
    gc.collect()
    grown = rss_mb() - before
    # 20 x 3.4 MB = 68 MB with the cache; allocator noise here is a few MB. drake 1.51.1 (the
    # Python 3.11 fallback) never frees Python leaf systems (drake#22515): 1.0 MB a diagram of
    # its own (measured there: 20.1 MB over 20), so the bound there is 20 x (1.0 + 1.0) MB,
    # still far below the cache's 68 MB
    bound = 20.0 if leaf_systems_freed else 40.0
    assert grown < bound, f"RSS grew by {grown:.1f} MB over 20 fresh diagrams"
