"""One calling convention for fmpy's FMI 2.0 and FMI 3.0 classes, used by the FMU wrappers.

The wrappers call the FMI 2.0 names of fmpy's ``FMU2Model`` / ``FMU2Slave`` (``setReal``,
``newDiscreteStates``, ``getDerivatives``, ...). For FMI 3.0 the subclasses below map them onto
``FMU3Model`` / ``FMU3Slave`` (``setFloat64``, ``updateDiscreteStates``,
``getContinuousStateDerivatives``, ...); fmpy's exceptions name the FMI 3.0 C function that
failed. Only Float64 variables are exchanged (FMI 2.0 Real).
"""

from __future__ import annotations

from fmpy.fmi2 import FMU2Model, FMU2Slave
from fmpy.fmi3 import FMU3Model, FMU3Slave


class _Fmi3Common:
    """FMI 2.0 names on an fmpy FMI 3.0 object (mixin)."""

    _start_time = 0.0

    def setupExperiment(self, startTime=0.0, **_):
        # FMI 3.0 passes the start time to fmi3EnterInitializationMode
        self._start_time = float(startTime)

    def enterInitializationMode(self, *args, **kwargs):
        return super().enterInitializationMode(startTime=self._start_time)

    def setReal(self, vr, values):
        return self.setFloat64(vr, values)

    def getReal(self, vr):
        return self.getFloat64(vr)

    def getFMUstate(self):
        return self.getFMUState()

    def setFMUstate(self, state):
        return self.setFMUState(state)

    def freeFMUstate(self, state):
        return self.freeFMUState(state)

    def serializeFMUstate(self, state):
        return self.serializeFMUState(state)

    def deSerializeFMUstate(self, data):
        return self.deserializeFMUState(data)


class Fmu3Model(_Fmi3Common, FMU3Model):
    """fmpy's FMI 3.0 Model Exchange FMU with the FMI 2.0 names the wrappers use."""

    def newDiscreteStates(self):
        # (discreteStatesNeedUpdate, terminateSimulation, nominalsChanged, valuesChanged,
        #  nextEventTimeDefined, nextEventTime): the order of FMI 2.0's fmi2EventInfo
        return self.updateDiscreteStates()

    def getDerivatives(self, dx, nx):
        return self.getContinuousStateDerivatives(dx, nx)


class Fmu3Slave(_Fmi3Common, FMU3Slave):
    """fmpy's FMI 3.0 Co-Simulation FMU with the FMI 2.0 names the wrappers use."""

    def doStep(self, currentCommunicationPoint, communicationStepSize, **_):
        event, terminate, early, last = super().doStep(
            currentCommunicationPoint, communicationStepSize
        )
        if terminate:
            raise RuntimeError(f"fmi3DoStep asked to terminate the simulation at t = {last:.6g} s")
        if early:
            raise RuntimeError(
                f"fmi3DoStep returned early at t = {last:.6g} s (early return not requested)"
            )
        return event


def fmpy_class(fmi_version: str, interface: str):
    """fmpy's class (FMI 2.0) or the adapted one (FMI 3.0) for ``interface``."""
    me = interface == "modelExchange"
    if fmi_version.startswith("3."):
        return Fmu3Model if me else Fmu3Slave
    return FMU2Model if me else FMU2Slave
