"""The FSPAC model impedance 1/(J_M s + B_M) (thesis Fig. 3.1)."""

from __future__ import annotations

from pydrake.systems.framework import BasicVector_, EventStatus, LeafSystem_

from powerassist.core.validation import positive
from powerassist.systems.fspac.discrete_filters import (
    SCALARS,
    impedance_constants,
    impedance_update,
)
from powerassist.systems.ports import SystemTemplate, eval_scalar


@SystemTemplate.define("ModelImpedance_", T_list=SCALARS)
def ModelImpedance_(T):
    """Desired door dynamics: ``model_velocity = estimated_force / (J_M s + B_M)``.

    Exact zero-order-hold discretisation: ``v_m[k+1] = a v_m[k] + (1 - a) F[k] / B_M`` with
    ``a = exp(-Ts B_M / J_M)``. The output is the state (no feedthrough).

    Ports
    -----
    Input ``estimated_force``: N m. Output ``model_velocity``: rad/s.

    Parameters
    ----------
    model_inertia, model_damping : float
        J_M (kg m^2), B_M (N m s/rad); smaller than J_n, B_n so that the user is assisted.
    sample_period : float
        s.

    References
    ----------
    Salvucci thesis (2011), Sec. 3.1; Tabs. 4.3, 4.5.
    """

    class Impl(LeafSystem_[T]):
        def _construct(self, model_inertia, model_damping, sample_period, converter=None):
            LeafSystem_[T].__init__(self, converter)
            vals = positive(
                [model_inertia, model_damping, sample_period],
                "ModelImpedance (J_M, B_M, sample_period)",
                3,
            )
            self._args = tuple(float(v) for v in vals)
            self._a, self._b = impedance_constants(*self._args)
            Ts = self._args[2]
            self._force = self.DeclareVectorInputPort("estimated_force", 1)
            self._vm = self.DeclareDiscreteState(BasicVector_[T]([0.0]))
            self.DeclarePeriodicDiscreteUpdateEvent(Ts, 0.0, self._update)
            self.DeclareStateOutputPort("model_velocity", self._vm)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, *other._args, converter=converter)

        def _update(self, context, discrete_state):
            F = eval_scalar(self, self._force, context)
            vm = context.get_discrete_state(self._vm).GetAtIndex(0)
            discrete_state.get_mutable_vector(self._vm).SetAtIndex(
                0, impedance_update(vm, F, self._a, self._b)
            )
            return EventStatus.Succeeded()

    return Impl


#: The float instantiation.
ModelImpedance = ModelImpedance_[None]
