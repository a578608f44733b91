"""The bi-articular transmission T = B tau, B = [[1, 0, 1], [0, 1, 1]] (thesis eqs. (5.9)-(5.10))."""

from __future__ import annotations

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.systems.framework import LeafSystem_

from powerassist.systems.arm.arm_kinematics import (
    actuator_to_joint_torque_entries,
    check_num_arms,
)
from powerassist.systems.ports import SystemTemplate, eval_input


@SystemTemplate.define("BiarticularTransmission_", T_list=[float, AutoDiffXd])
def BiarticularTransmission_(T):
    """Joint torques from two mono- and one bi-articular actuator torques, per arm.

    Ports
    -----
    Input ``actuator_torque``: ``(tau1, tau2, tau3)`` per arm, Nm.
    Output ``joint_torque``: ``(T1, T2) = (tau1 + tau3, tau2 + tau3)`` per arm, Nm.

    Instantiated for float and AutoDiffXd.
    """

    class Impl(LeafSystem_[T]):
        def _construct(self, num_arms: int = 1, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self._n = check_num_arms(num_arms, "BiarticularTransmission")
            self._tau = self.DeclareVectorInputPort("actuator_torque", 3 * self._n)
            self.DeclareVectorOutputPort("joint_torque", 2 * self._n, self._calc)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other._n, converter=converter)

        def _calc(self, context, output):
            tau = eval_input(self, self._tau, context).reshape(self._n, 3)
            out = np.empty((self._n, 2), dtype=tau.dtype)
            out[:, 0], out[:, 1] = actuator_to_joint_torque_entries(tau[:, 0], tau[:, 1], tau[:, 2])
            output.SetFromVector(out.ravel())

    return Impl


#: The float instantiation.
BiarticularTransmission = BiarticularTransmission_[None]
