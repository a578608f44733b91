"""The units an FMU declares for its variables, by Drake port name (for logs and plots)."""

from __future__ import annotations

from pathlib import Path

from powerassist.systems.fmi.fmu_common import FmuInstanceOwner, open_model_description, port_name


def variable_unit(variable) -> str:
    """An fmpy model variable's unit: its own, else its declared type's, else ``""``."""
    declared = getattr(variable, "declaredType", None)
    return variable.unit or (declared.unit if declared is not None else None) or ""


def declared_units(fmu_path) -> dict[str, str]:
    """``{port name: unit}`` of every variable of the FMU at ``fmu_path`` that declares one."""
    md = open_model_description(Path(fmu_path))
    units = {}
    for v in md.modelVariables:
        unit = variable_unit(v)
        if unit:
            units[port_name(v.name)] = unit
    return units


def port_units(system) -> dict[str, str]:
    """The declared units of an FMU wrapper's ports (``{}`` for a system without FMUs).

    Works for :class:`~powerassist.systems.fmi.fmu_model_exchange_system.FmuModelExchangeSystem`,
    :class:`~powerassist.systems.fmi.fmu_co_simulation_system.FmuCoSimulationSystem` and their
    subclasses (``FmuDoorPlant``); a Diagram wrapping an FMU (``FmuArmPlant``) is searched for
    its FMU subsystems.
    """
    from pydrake.systems.framework import Diagram

    if isinstance(system, FmuInstanceOwner):
        units = declared_units(system._path)  # FmuInstanceOwner's contract: subclasses set _path
        ports = [system.get_input_port(i) for i in range(system.num_input_ports())]
        ports += [system.get_output_port(i) for i in range(system.num_output_ports())]
        return {p.get_name(): units[p.get_name()] for p in ports if p.get_name() in units}
    if isinstance(system, Diagram):
        units = {}
        for sub in system.GetSystems():
            units.update(port_units(sub))
        return units
    return {}
