"""The bi-articular transmission T = B tau, B = [[1, 0, 1], [0, 1, 1]] (thesis eqs. (5.9)-(5.10))."""

from __future__ import annotations

from pydrake.systems.framework import LeafSystem

from powerassist.systems.arm.arm_kinematics import TRANSMISSION, check_num_arms
from powerassist.systems.ports import eval_input


class BiarticularTransmission(LeafSystem):
    """Joint torques from two mono- and one bi-articular actuator torques, per arm.

    Ports
    -----
    Input ``actuator_torque``: ``(tau1, tau2, tau3)`` per arm, Nm.
    Output ``joint_torque``: ``(T1, T2) = (tau1 + tau3, tau2 + tau3)`` per arm, Nm.
    """

    def __init__(self, num_arms: int = 1):
        super().__init__()
        self._n = check_num_arms(num_arms, "BiarticularTransmission")
        self._tau = self.DeclareVectorInputPort("actuator_torque", 3 * self._n)
        self.DeclareVectorOutputPort("joint_torque", 2 * self._n, self._calc)

    def _calc(self, context, output):
        tau = eval_input(self, self._tau, context).reshape(self._n, 3)
        output.SetFromVector((tau @ TRANSMISSION.T).ravel())
