"""The six-muscle model: activations to actuator torques, tau_i = (f_i - e_i) r."""

from __future__ import annotations

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.systems.framework import LeafSystem_

from powerassist.core.validation import values_of
from powerassist.systems.arm.arm_kinematics import check_num_arms
from powerassist.systems.ports import SystemTemplate, eval_input
from powerassist.systems.redundancy.resolution import (
    MuscleLimits,
    activations_to_torques,
    actuator_torque_entries,
    saturate_activation,
)


@SystemTemplate.define("MuscleModel_", T_list=[float, AutoDiffXd])
def MuscleModel_(T):
    """Three antagonistic pairs per arm; activations are clipped to ``[0, e_i^m]``, ``[0, f_i^m]``.

    Ports
    -----
    Input ``muscle_activation``: ``(e1, f1, e2, f2, e3, f3)`` per arm, N.
    Output ``actuator_torque``: ``(tau1, tau2, tau3)`` per arm, Nm (thesis eqs. (5.1)-(5.3)).
    Output ``saturated``: 1 per arm where an activation hit its limit, else 0.

    Instantiated for float and AutoDiffXd.
    """

    class Impl(LeafSystem_[T]):
        def _construct(self, limits: MuscleLimits, num_arms: int = 1, converter=None):
            LeafSystem_[T].__init__(self, converter)
            if not isinstance(limits, MuscleLimits):
                raise TypeError(
                    f"MuscleModel: limits must be a MuscleLimits; got {type(limits).__name__}"
                )
            self._limits = limits
            self._n = check_num_arms(num_arms, "MuscleModel")
            self._upper = np.tile(np.ravel(np.column_stack([limits.e, limits.f])), (self._n, 1))
            self._act = self.DeclareVectorInputPort("muscle_activation", 6 * self._n)
            self._float = T is float
            self.DeclareVectorOutputPort("actuator_torque", 3 * self._n, self._calc)
            self.DeclareVectorOutputPort("saturated", self._n, self._calc_sat)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other._limits, other._n, converter=converter)

        def _activations(self, context):
            return eval_input(self, self._act, context).reshape(self._n, 6)

        def _calc(self, context, output):
            a = saturate_activation(self._activations(context), self._upper)
            if self._float:  # activations_to_torques of the checked, clipped float activations
                tau = np.empty((self._n, 3))
                tau[:, 0], tau[:, 1], tau[:, 2] = actuator_torque_entries(
                    *(a[:, i] for i in range(6)), self._limits.moment_arm
                )
                output.SetFromVector(tau.ravel())
                return
            output.SetFromVector(activations_to_torques(a, self._limits.moment_arm).ravel())

        def _calc_sat(self, context, output):
            a = values_of(self._activations(context))
            output.SetFromVector(
                np.any((a < 0) | (a > self._upper * (1 + 1e-12)), axis=1).astype(float)
            )

    return Impl


#: The float instantiation.
MuscleModel = MuscleModel_[None]
