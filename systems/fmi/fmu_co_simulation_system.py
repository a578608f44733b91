"""An FMI 2.0 or 3.0 Co-Simulation FMU as a Drake system: a periodic doStep at the communication step."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, EventStatus, LeafSystem

from powerassist.systems.fmi.fmu_common import (
    FmuError,
    FmuInstanceOwner,
    FmuLog,
    instantiate,
    interface_attributes,
    is_fmi3,
    load_fmu,
    open_fmi_interface,
    port_name,
    port_variable,
    select_variables,
    start_value_phases,
)
from powerassist.systems.ports import eval_input


class FmuCoSimulationSystem(FmuInstanceOwner, LeafSystem):
    """Run an FMI 2.0 or 3.0 Co-Simulation FMU inside a Drake diagram.

    Every ``step`` seconds from ``start_time`` a periodic update sets the inputs and calls
    ``doStep``; the outputs are held between communication points (named vector ports of each
    variable's size; the same types as :class:`FmuModelExchangeSystem`).

    The FMU is initialised with the start values when the system is built and again by an
    initialization event at ``Simulator.Initialize()``, with the input ports' values applied
    in Initialization Mode, so the outputs at the start time already see the inputs (as fmpy
    does). A termination request from ``doStep`` (FMI 3.0 ``terminateSimulation``; FMI 2.0
    ``fmi2Discard`` with ``fmi2Terminated``) keeps the outputs at the last successful time and
    ends the simulation with ``EventStatus.ReachedTermination``; ``terminated_at`` gives that
    time.

    The FMU's own state is kept consistent with the Drake Context: where the FMU can serialise
    its state (``canSerializeFMUstate``), the serialised state lives in the Context (abstract
    state), is restored before each ``doStep`` and saved after it, so contexts can be cloned,
    reset or rewound. Where it cannot, the system tracks the time the instance has reached and
    re-initialises the FMU if a Context asks for a step from its start time, and refuses any
    other rewind.

    Parameters
    ----------
    fmu_path : path-like
    step : float
        Communication step, s.
    inputs, outputs : list of str, optional
        Variables exposed as ports (default: every numeric input / output).
    parameters : dict, optional
        ``{name: value}`` start values, set in the phase the standard allows (fmpy's rule).
    start_time : float
        The start time, s (first communication point).
    """

    def __init__(
        self, fmu_path, step: float, inputs=None, outputs=None, parameters=None, start_time=0.0
    ):
        super().__init__()
        from powerassist.systems.fmi.fmi_versions import fmpy_class

        self._path = Path(fmu_path)
        md = open_fmi_interface(self._path, "coSimulation", "FmuCoSimulationSystem")
        if not (np.isfinite(step) and step > 0):
            raise ValueError(f"FmuCoSimulationSystem: step must be > 0 s and finite; got {step}")
        if not (np.isfinite(start_time) and start_time >= 0):
            raise ValueError(
                f"FmuCoSimulationSystem: start_time must be finite and >= 0 s; got {start_time}"
            )
        self._md, self._h, self._t0 = md, float(step), float(start_time)
        self._fmi3 = is_fmi3(md)
        self._vars, self._inputs, self._outputs, self.skipped_variables = select_variables(
            self._path, md, inputs, outputs, parameters
        )
        self._params = dict(parameters or {})
        self._pin = {n: port_variable(md, self._vars[n]) for n in self._inputs}
        self._pout = {n: port_variable(md, self._vars[n]) for n in self._outputs}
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
        self._log = FmuLog()
        self._freed = False
        self._mode = "none"
        self.terminated_at = None
        try:
            instantiate(self._fmu, self._fmi3, self._log)
        except Exception as err:
            raise self._error("instantiate", err) from err
        self._mode = "instantiated"
        self._init_instance(self._t0, None)
        y0 = self._read_outputs()
        self._sizes = [self._pout[n].size for n in self._outputs]
        self._offsets = np.concatenate([[0], np.cumsum(self._sizes)]).astype(int)
        self._y = self.DeclareDiscreteState(BasicVector(y0)) if len(y0) else None
        self._fmu_state = self.DeclareAbstractState(AbstractValue.Make(self._save_state()))
        self._in_ports = {
            n: self.DeclareVectorInputPort(port_name(n), self._pin[n].size) for n in self._inputs
        }
        for k, n in enumerate(self._outputs):
            a, b = int(self._offsets[k]), int(self._offsets[k + 1])
            self.DeclareVectorOutputPort(
                port_name(n),
                b - a,
                lambda c, o, a=a, b=b: o.SetFromVector(
                    c.get_discrete_state(self._y).get_value()[a:b]
                ),
                prerequisites_of_calc={self.all_state_ticket()},
            )
        self.DeclarePeriodicUnrestrictedUpdateEvent(self._h, self._t0, self._update)
        self.DeclareInitializationUnrestrictedUpdateEvent(self._on_initialize)

    def reinitialize(self, context, start: dict) -> None:
        """Re-initialise the instance with extra start values (e.g. states) and store it in ``context``."""
        for n in start:
            if n not in self._vars:
                raise FmuError(f"FMU {self._path.name}: unknown variable {n!r}")
        self._params.update({k: float(v) for k, v in start.items()})
        self._init_instance(float(context.get_time()), None)
        self._store(context)

    def _store(self, context):
        if self._y is not None:
            context.get_mutable_discrete_state(self._y).SetFromVector(self._read_outputs())
        context.get_mutable_abstract_state(self._fmu_state).set_value(self._save_state())

    def _init_instance(self, t0: float, context):
        """(Re-)initialise at ``t0``: start values by phase, inputs of ``context`` in Initialization Mode."""
        if self._mode != "instantiated":
            self._call("reset")
            self._mode = "instantiated"
            self.terminated_at = None
        first, second = start_value_phases(self._path, self._md, self._params)
        self._call("setupExperiment", startTime=float(t0))
        for v, value in first:
            self._set_start(v, value)
        self._call("enterInitializationMode")
        self._mode = "init"
        for v, value in second:
            self._set_start(v, value)
        if context is not None:
            self._set_inputs(context)
        self._call("exitInitializationMode")
        self._mode = "step"  # FMI 3.0 without event mode: Step Mode; FMI 2.0: slaveInitialized
        self._time = float(t0)

    def _set_inputs(self, context):
        for n in self._inputs:
            p = self._pin[n]
            value = np.asarray(eval_input(self, self._in_ports[n], context), dtype=float)
            try:
                p.set(self._fmu, value, self._path.name)
            except ValueError as err:
                raise ValueError(f"{err} (input at t = {context.get_time():.6g} s)") from err
            except Exception as err:
                raise self._error(p.setter, err, n) from err

    def _read_outputs(self) -> np.ndarray:
        if not self._outputs:
            return np.zeros(0)
        parts = []
        for n in self._outputs:
            p = self._pout[n]
            try:
                v = p.get(self._fmu)
            except Exception as err:
                raise self._error(p.getter, err, n) from err
            if p.is_float and not np.all(np.isfinite(v)):
                raise FmuError(
                    f"FMU {self._path.name}: output {n!r} is not finite at t = {self._time:.6g} s"
                )
            parts.append(v)
        return np.concatenate(parts)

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
            if self._mode == "terminated":
                self._mode = "step"
        elif abs(t - self._time) > 1e-9 * max(1.0, abs(t)):
            if abs(t - self._t0) > 1e-12:
                raise FmuError(
                    f"FMU {self._path.name}: cannot get/set its state, and a Context asks for a step "
                    f"from t = {t:.6g} s while the instance is at {self._time:.6g} s"
                )
            self._init_instance(t, None)  # a context restarting at the start time

    def _on_initialize(self, context, state):
        t0 = float(context.get_time())
        self._init_instance(t0, context)
        if self._y is not None:
            state.get_mutable_discrete_state(self._y).SetFromVector(self._read_outputs())
        state.get_mutable_abstract_state(self._fmu_state).set_value(self._save_state())
        return EventStatus.Succeeded()

    def _update(self, context, state):
        t = float(context.get_time())
        if self._mode == "terminated" and not self._serialize:
            return EventStatus.DidNothing()
        self._restore(context.get_abstract_state(self._fmu_state).get_value(), t)
        if self._inputs:
            self._set_inputs(context)
        _, terminate, early, last = self._call(
            "doStep", currentCommunicationPoint=t, communicationStepSize=self._h
        )
        if early and not terminate:
            raise FmuError(
                f"FMU {self._path.name}: doStep returned early at t = {last:.6g} s (early return not requested)"
            )
        self._time = float(last) if terminate else t + self._h
        if self._y is not None:
            state.get_mutable_discrete_state(self._y).SetFromVector(self._read_outputs())
        if terminate:
            self.terminated_at = self._time
            state.get_mutable_abstract_state(self._fmu_state).set_value(("time", self._time))
            self._call("terminate")
            self._mode = "terminated"
            return EventStatus.ReachedTermination(
                self, f"FMU {self._path.name} requested termination at t = {self._time:g} s"
            )
        state.get_mutable_abstract_state(self._fmu_state).set_value(self._save_state())
        return EventStatus.Succeeded()
