"""One calling convention for fmpy's FMI 2.0 and FMI 3.0 classes, used by the FMU wrappers.

The wrappers call the FMI 2.0 names of fmpy's ``FMU2Model`` / ``FMU2Slave`` for the life cycle
(``setupExperiment``, ``newDiscreteStates``, ``getDerivatives``, ``getFMUstate``, ...). For
FMI 3.0 the subclasses below map them onto ``FMU3Model`` / ``FMU3Slave``
(``updateDiscreteStates``, ``getContinuousStateDerivatives``, ...); fmpy's exceptions name the
FMI 3.0 C function that failed. Variable values go through the typed accessors of
:class:`~powerassist.systems.fmi.fmu_common.PortVariable` (``getFloat64``, ``getInt32``, ...).

``doStep`` returns ``(event_handling_needed, terminate, early_return, last_successful_time)``
for both versions: an FMI 2.0 ``fmi2Discard`` with ``fmi2Terminated`` set becomes a
termination request at ``fmi2LastSuccessfulTime``, as fmpy's ``simulateCS`` reads it.

The class names keep fmpy's ``FMU2`` / ``FMU3`` prefix: fmpy picks the C function prefix from it.
"""

from __future__ import annotations

from fmpy.fmi2 import FMU2Model, FMU2Slave
from fmpy.fmi3 import FMU3Model, FMU3Slave


class _Fmi3Common:
    """FMI 2.0 names on an fmpy FMI 3.0 object (mixin)."""

    _experiment: dict | None = None

    def setupExperiment(self, startTime=0.0, stopTime=None, tolerance=None):
        # FMI 3.0 passes the experiment to fmi3EnterInitializationMode
        self._experiment = {
            "startTime": float(startTime),
            "stopTime": stopTime,
            "tolerance": tolerance,
        }

    def enterInitializationMode(self, *args, **kwargs):
        return super().enterInitializationMode(**(self._experiment or {"startTime": 0.0}))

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


class FMU3ModelAdapter(_Fmi3Common, FMU3Model):
    """fmpy's FMI 3.0 Model Exchange FMU with the FMI 2.0 names the wrappers use."""

    def newDiscreteStates(self):
        # (discreteStatesNeedUpdate, terminateSimulation, nominalsChanged, valuesChanged,
        #  nextEventTimeDefined, nextEventTime): the order of FMI 2.0's fmi2EventInfo
        return self.updateDiscreteStates()

    def getDerivatives(self, dx, nx):
        return self.getContinuousStateDerivatives(dx, nx)


class FMU3SlaveAdapter(_Fmi3Common, FMU3Slave):
    """fmpy's FMI 3.0 Co-Simulation FMU with the FMI 2.0 names the wrappers use."""


class FMU2SlaveAdapter(FMU2Slave):
    """fmpy's FMI 2.0 Co-Simulation FMU whose ``doStep`` returns what FMI 3.0's does."""

    def doStep(self, currentCommunicationPoint, communicationStepSize, **_):
        from fmpy.fmi1 import FMICallException
        from fmpy.fmi2 import fmi2Discard, fmi2LastSuccessfulTime, fmi2Terminated

        try:
            super().doStep(currentCommunicationPoint, communicationStepSize)
        except FMICallException as err:
            if err.status != fmi2Discard or not self.getBooleanStatus(fmi2Terminated):
                raise
            return False, True, False, float(self.getRealStatus(fmi2LastSuccessfulTime))
        return False, False, False, currentCommunicationPoint + communicationStepSize


def fmpy_class(fmi_version: str, interface: str):
    """fmpy's class (FMI 2.0) or the adapted one for ``interface``."""
    me = interface == "modelExchange"
    if fmi_version.startswith("3."):
        return FMU3ModelAdapter if me else FMU3SlaveAdapter
    return FMU2Model if me else FMU2SlaveAdapter
