"""Static end-effector force of a bi-articularly actuated arm as a Drake system."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import LeafSystem_

from powerassist.systems.arm.arm_kinematics import (
    check_lengths,
    end_effector_force,
    joint_torque_from_actuators,
)
from powerassist.systems.ports import SystemTemplate, errors_named, eval_input
from powerassist.systems.redundancy.resolver_templates import SCALARS


@SystemTemplate.define("EndEffectorStatics_", T_list=list(SCALARS))
def EndEffectorStatics_(T):
    """Joint torques and end-effector force produced by the three actuator torques (statics).

    ``T = A tau`` (eqs. (5.9)-(5.10)) and ``F = J(q)^-T T`` (eq. (5.11)).

    Ports
    -----
    Input ``actuator_torque``: ``(tau1, tau2, tau3)``, Nm.
    Input ``joint_position``: ``(theta1, theta2)``, rad.
    Output ``joint_torque``: ``(T1, T2)``, Nm.
    Output ``end_effector_force``: ``(Fx, Fy)``, N. A singular ``joint_position`` (theta2 = 0
    or 180 deg) raises ``ValueError`` naming it.

    Parameters
    ----------
    lengths : array_like, shape (2,)
        Link lengths ``(l1, l2)`` in m.

    References
    ----------
    Salvucci thesis (2011), Sec. 5.3, eqs. (5.9)-(5.12).
    """

    class Impl(LeafSystem_[T]):
        def _construct(self, lengths=(1.0, 1.0), converter=None):
            LeafSystem_[T].__init__(self, converter)
            self._lengths = np.array(check_lengths(lengths), dtype=float)
            self._actuator_torque = self.DeclareVectorInputPort("actuator_torque", 3)
            self._joint_position = self.DeclareVectorInputPort("joint_position", 2)
            self.DeclareVectorOutputPort("joint_torque", 2, self._calc_joint_torque)
            self.DeclareVectorOutputPort("end_effector_force", 2, self._calc_force)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other._lengths, converter=converter)

        def _calc_joint_torque(self, context, output):
            tau = eval_input(self, self._actuator_torque, context)
            output.SetFromVector(joint_torque_from_actuators(tau))

        def _calc_force(self, context, output):
            tau = eval_input(self, self._actuator_torque, context)
            q = eval_input(self, self._joint_position, context)
            with errors_named(self, context, "computing end_effector_force"):
                output.SetFromVector(
                    end_effector_force(joint_torque_from_actuators(tau), q, self._lengths)
                )

    return Impl


#: The float instantiation.
EndEffectorStatics = EndEffectorStatics_[None]
