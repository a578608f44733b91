"""The door apparatus as an FMU plant, swappable for :class:`~powerassist.systems.door.door_plant.DoorPlant`."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from powerassist.systems.door.door_apparatus import DoorPlantParameters
from powerassist.systems.fmi.fmu_co_simulation_system import FmuCoSimulationSystem
from powerassist.systems.fmi.fmu_model_exchange_system import FmuModelExchangeSystem


def door_fmu_parameters(p: DoorPlantParameters) -> dict[str, float]:
    """The FMU's parameters for a :class:`DoorPlantParameters` (fmus/door/readme.md)."""
    g = p.linkage
    expected_branch = -1 if g.rail_axis == "y" else 1
    if g.branch != expected_branch or (g.rail_axis == "y") != (g.rail_offset >= 0):
        raise ValueError(
            "door FMU: the linkage must be an x rail at a negative offset with branch +1 (linear motor) "
            f"or a y rail at a non-negative offset with branch -1 (ballscrew); got {g}"
        )
    f = p.friction
    return {
        "door_inertia": p.door_inertia,
        "hinge_damping": p.hinge_damping,
        "moving_mass": p.moving_mass,
        "viscous": f.viscous,
        "coulomb": f.coulomb,
        "static": f.static,
        "stribeck_velocity": f.stribeck_velocity,
        "smoothing_velocity": f.smoothing_velocity,
        "l1": g.l1,
        "l2": g.l2,
        "rail_offset": g.rail_offset,
    }


class FmuDoorPlant(FmuModelExchangeSystem):
    """The door FMU (Model Exchange) with the ports and ``set_door_state`` of ``DoorPlant``.

    Ports
    -----
    Input ``actuator_force`` (N), ``external_torque`` (N m); outputs ``door_angle`` (rad),
    ``door_velocity`` (rad/s), ``slider_position`` (m), ``drive_torque`` (N m).
    """

    def __init__(self, params: DoorPlantParameters, fmu_path: Path):
        self._params = params
        super().__init__(
            fmu_path,
            inputs=["actuator_force", "external_torque"],
            outputs=["door_angle", "door_velocity", "slider_position", "drive_torque"],
            parameters=door_fmu_parameters(params),
        )

    @property
    def params(self) -> DoorPlantParameters:
        return self._params

    def set_door_state(self, context, angle: float, velocity: float = 0.0) -> None:
        """Set the door angle (rad) and velocity (rad/s), checked inside the workspace."""
        lo, hi = np.radians(self._params.angle_range_deg)
        if not lo <= float(angle) <= hi:
            raise ValueError(
                f"FmuDoorPlant.set_door_state: door angle {np.degrees(angle):.4g} deg is outside {self._params.angle_range_deg} deg"
            )
        self.set_continuous_state(context, [angle, velocity])


class FmuDoorPlantCoSimulation(FmuCoSimulationSystem):
    """The door FMU as Co-Simulation: ``doStep`` every ``step`` s, outputs held in between.

    Same ports as :class:`FmuDoorPlant`. Inputs are sampled at the communication points, so
    the result differs from the native plant by an error that shrinks with ``step`` (tested).
    """

    def __init__(self, params: DoorPlantParameters, fmu_path: Path, step: float):
        self._door_params = params
        super().__init__(
            fmu_path,
            step,
            inputs=["actuator_force", "external_torque"],
            outputs=["door_angle", "door_velocity", "slider_position", "drive_torque"],
            parameters=door_fmu_parameters(params),
        )

    @property
    def params(self) -> DoorPlantParameters:
        return self._door_params

    def set_door_state(self, context, angle: float, velocity: float = 0.0) -> None:
        """Restart the FMU at the door angle (rad) and velocity (rad/s)."""
        lo, hi = np.radians(self._door_params.angle_range_deg)
        if not lo <= float(angle) <= hi:
            raise ValueError(
                f"FmuDoorPlantCoSimulation.set_door_state: door angle {np.degrees(angle):.4g} deg is outside {self._door_params.angle_range_deg} deg"
            )
        self.reinitialize(context, {"theta": angle, "omega": velocity})
