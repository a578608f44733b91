"""An FMI 2.0 or 3.0 Co-Simulation FMU as a Drake system: a periodic doStep at the communication step."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, EventStatus, LeafSystem

from powerassist.systems.fmi.fmu_model_exchange_system import (
    FmuError,
    FmuInstanceOwner,
    interface_attributes,
    load_fmu,
    open_fmi_interface,
    port_name,
    select_variables,
)
from powerassist.systems.ports import eval_input


class FmuCoSimulationSystem(FmuInstanceOwner, LeafSystem):
    """Run an FMI 2.0 or 3.0 Co-Simulation FMU inside a Drake diagram.

    Ports
    -----
    One input port per FMU input and one output port per FMU output, named after the variable,
    in the units the FMU declares (``powerassist fmu info FMU`` lists them).

    Every ``step`` seconds a periodic update sets the inputs and calls ``doStep``; the
    outputs are held between communication points (named ports of size 1).

    The FMU's own state is kept consistent with the Drake Context: where the FMU can serialise
    its state (``canSerializeFMUstate``), the serialised state lives in the Context (abstract
    state), is restored before each ``doStep`` and saved after it, so contexts can be cloned,
    reset or rewound. Where it cannot, the system tracks the time the instance has reached and
    re-instantiates the FMU if a Context asks for a step from any other time (documented guard;
    a run that only moves forward never re-instantiates).

    Parameters
    ----------
    fmu_path : path-like
    step : float
        Communication step, s.
    inputs, outputs : list of str, optional
        Variables exposed as ports (default: all inputs / outputs).
    parameters : dict, optional
        ``{name: value}`` set before initialisation.
    """

    def __init__(self, fmu_path, step: float, inputs=None, outputs=None, parameters=None):
        super().__init__()
        from powerassist.systems.fmi.fmi_versions import fmpy_class

        self._path = Path(fmu_path)
        md = open_fmi_interface(self._path, "coSimulation", "FmuCoSimulationSystem")
        if not step > 0:
            raise ValueError(f"FmuCoSimulationSystem: step must be > 0 s; got {step}")
        self._md, self._h = md, float(step)
        self._vars, self._inputs, self._outputs = select_variables(
            self._path, md, inputs, outputs, parameters
        )
        self._params = dict(parameters or {})
        # capability flags from the XML ourselves (FMI 2.0 spells ...FMUstate, 3.0 ...FMUState)
        flags = {
            k.lower(): v.lower()
            for k, v in interface_attributes(self._path, "CoSimulation").items()
        }
        self._serialize = (
            flags.get("canserializefmustate") == "true"
            and flags.get("cangetandsetfmustate") == "true"
        )
        self._fmu, self._tmp = load_fmu(
            self._path,
            md,
            fmpy_class(md.fmiVersion, "coSimulation"),
            md.coSimulation.modelIdentifier,
        )
        self._freed = False
        self._init_instance()
        y0 = self._read_outputs()
        self._y = self.DeclareDiscreteState(BasicVector(y0)) if len(y0) else None
        self._fmu_state = self.DeclareAbstractState(AbstractValue.Make(self._save_state()))
        self._in_ports = {n: self.DeclareVectorInputPort(port_name(n), 1) for n in self._inputs}
        for k, n in enumerate(self._outputs):
            self.DeclareVectorOutputPort(
                port_name(n),
                1,
                lambda c, o, k=k: o.SetAtIndex(0, c.get_discrete_state(self._y).GetAtIndex(k)),
                prerequisites_of_calc={self.all_state_ticket()},
            )
        self.DeclarePeriodicUnrestrictedUpdateEvent(self._h, 0.0, self._update)

    def reinitialize(self, context, start: dict) -> None:
        """Re-initialise the instance with extra start values (e.g. states) and store it in ``context``."""
        self._params.update({k: float(v) for k, v in start.items()})
        for n in start:
            if n not in self._vars:
                raise FmuError(f"FMU {self._path.name}: unknown variable {n!r}")
        self._call("reset")
        self._init_instance()
        if self._y is not None:
            context.get_mutable_discrete_state(self._y).SetFromVector(self._read_outputs())
        context.get_mutable_abstract_state(self._fmu_state).set_value(self._save_state())

    def _init_instance(self):
        self._call("instantiate")
        self._call("setupExperiment", startTime=0.0)
        for name, value in self._params.items():
            self._call("setReal", [self._vars[name].valueReference], [float(value)], variable=name)
        self._call("enterInitializationMode")
        self._call("exitInitializationMode")
        self._time = 0.0

    def _read_outputs(self) -> np.ndarray:
        if not self._outputs:
            return np.zeros(0)
        y = np.array(
            self._call("getReal", [self._vars[n].valueReference for n in self._outputs]),
            dtype=float,
        )
        if not np.all(np.isfinite(y)):
            bad = self._outputs[int(np.argmax(~np.isfinite(y)))]
            raise FmuError(
                f"FMU {self._path.name}: output {bad!r} is not finite at t = {self._time:.6g} s"
            )
        return y

    def _save_state(self):
        if not self._serialize:
            return ("time", self._time)
        st = self._call("getFMUstate")
        data = bytes(self._call("serializeFMUstate", st))
        self._call("freeFMUstate", st)
        return ("bytes", data)

    def _restore(self, saved, t: float):
        kind, value = saved
        if kind == "bytes":
            st = self._call("deSerializeFMUstate", value)
            self._call("setFMUstate", st)
            self._call("freeFMUstate", st)
            self._time = t
        elif abs(t - self._time) > 1e-9 * max(1.0, abs(t)):
            if abs(t) > 1e-12:
                raise FmuError(
                    f"FMU {self._path.name}: cannot get/set its state, and a Context asks for a step "
                    f"from t = {t:.6g} s while the instance is at {self._time:.6g} s"
                )
            self._call("reset")  # a context restarting at 0: re-initialise the instance
            self._init_instance()

    def _update(self, context, state):
        t = float(context.get_time())
        self._restore(context.get_abstract_state(self._fmu_state).get_value(), t)
        if self._inputs:
            vals = [float(eval_input(self, self._in_ports[n], context)[0]) for n in self._inputs]
            self._call("setReal", [self._vars[n].valueReference for n in self._inputs], vals)
        self._call("doStep", currentCommunicationPoint=t, communicationStepSize=self._h)
        self._time = t + self._h
        if self._y is not None:
            state.get_mutable_discrete_state(self._y).SetFromVector(self._read_outputs())
        state.get_mutable_abstract_state(self._fmu_state).set_value(self._save_state())
        return EventStatus.Succeeded()
