"""The drive amplifier: door torque reference to rail force, with the force limit."""

from __future__ import annotations

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.systems.framework import LeafSystem_

from powerassist.systems.door.door_apparatus import DoorPlantParameters
from powerassist.systems.ports import SystemTemplate, errors_named, eval_scalar


def drive_force(torque, h, limit):
    """Rail force (N) ``sat(T1_ref / h)`` at the force limit ``limit`` (N); float or AutoDiffXd.

    Saturated, the force keeps its type with zero derivatives (``+- limit + 0 F``). A kernel
    (numba via door_jit).
    """
    F = torque / h
    if abs(F) <= limit:
        return F
    return (limit if F > 0 else -limit) + 0.0 * F


def drive_lag_force(force0, force_command, elapsed, time_constant):
    """The rail force (N) of the drive lag ``tau_c F' = F_cmd - F`` after ``elapsed`` s.

    The exact response of the first-order lag (``FirstOrderLowPassFilter`` in the Drake
    diagram) from ``force0`` with the command held: ``F_cmd + (F0 - F_cmd) exp(-t / tau_c)``.
    A kernel (numba via door_jit).
    """
    return force_command + (force0 - force_command) * np.exp(-elapsed / time_constant)


@SystemTemplate.define("DoorDrive_", T_list=[float, AutoDiffXd])
def DoorDrive_(T):
    """Rail force that realises a door torque: ``F = sat(T1_ref / h(theta1_measured))``.

    Inverse of eqs. (4.2)-(4.3) at the measured angle; saturated at the drive's peak force
    (220 N for the linear motor, Tab. 4.1).

    Ports
    -----
    Input ``torque_reference``: door torque reference T1, N m.
    Input ``measured_door_angle``: rad.
    Output ``actuator_force``: N.
    """

    class Impl(LeafSystem_[T]):
        def _construct(self, params: DoorPlantParameters, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self._p = params
            self._torque = self.DeclareVectorInputPort("torque_reference", 1)
            self._angle = self.DeclareVectorInputPort("measured_door_angle", 1)
            self.DeclareVectorOutputPort("actuator_force", 1, self._calc)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other._p, converter=converter)

        def _calc(self, context, output):
            tau = eval_scalar(self, self._torque, context)
            th = eval_scalar(self, self._angle, context)
            with errors_named(self, context, "converting torque_reference to actuator_force"):
                h = self._p.linkage.transmission_ratio(th)
            output.SetAtIndex(0, drive_force(tau, h, self._p.force_limit))

    return Impl


#: The float instantiation.
DoorDrive = DoorDrive_[None]
