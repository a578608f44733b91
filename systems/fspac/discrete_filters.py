"""First-order discrete filters shared by the FSPAC controller's systems.

Every filter is the exact zero-order-hold discretisation of its continuous prototype at the
controller's sample period, and each system's output is a direct function of its current input
and state, so a chain of them at one period has no hidden extra delay.
"""

from __future__ import annotations

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.systems.framework import BasicVector_, EventStatus, LeafSystem_

from powerassist.core.validation import positive
from powerassist.systems.ports import SystemTemplate, eval_input

SCALARS = [float, AutoDiffXd]


def lowpass_pole(time_constant: float, sample_period: float) -> float:
    """``a = exp(-Ts / T)``: the ZOH-discretised pole of ``1 / (T s + 1)``."""
    T, Ts = positive([time_constant, sample_period], "(time constant, sample period) [s]", 2)
    return float(np.exp(-Ts / T))


def observer_template(name: str, output_name: str, doc: str):
    """A disturbance-observer TemplateSystem whose output port is called ``output_name``.

    ``estimate = (J_n s + B_n)/(T s + 1) v_a - 1/(T s + 1) tau``, written as
    ``J_n/T v_a + z`` with ``z' = (-z + (B_n - J_n/T) v_a - tau)/T``.
    """

    def template(T):
        class Impl(LeafSystem_[T]):
            def _construct(
                self, nominal_inertia, nominal_damping, time_constant, sample_period, converter=None
            ):
                LeafSystem_[T].__init__(self, converter)
                vals = positive(
                    [nominal_inertia, nominal_damping, time_constant, sample_period],
                    f"{name} (J_n, B_n, T, sample_period)",
                    4,
                )
                self._args = tuple(float(v) for v in vals)
                Jn, Bn, Tc, Ts = self._args
                self._a = lowpass_pole(Tc, Ts)
                self._direct = Jn / Tc
                self._gain = Bn - Jn / Tc
                self._velocity = self.DeclareVectorInputPort("door_velocity", 1)
                self._torque = self.DeclareVectorInputPort("applied_torque", 1)
                self._z = self.DeclareDiscreteState(BasicVector_[T]([0.0]))
                self.DeclarePeriodicDiscreteUpdateEvent(Ts, 0.0, self._update)
                self.DeclareVectorOutputPort(output_name, 1, self._calc)

            def _construct_copy(self, other, converter=None):
                Impl._construct(self, *other._args, converter=converter)

            def _calc(self, context, output):
                v = eval_input(self, self._velocity, context)[0]
                z = context.get_discrete_state(self._z).GetAtIndex(0)
                output.SetAtIndex(0, z + self._direct * v)

            def _update(self, context, discrete_state):
                v = eval_input(self, self._velocity, context)[0]
                tau = eval_input(self, self._torque, context)[0]
                z = context.get_discrete_state(self._z).GetAtIndex(0)
                u = self._gain * v - tau
                discrete_state.get_mutable_vector(self._z).SetAtIndex(
                    0, self._a * z + (1 - self._a) * u
                )
                return EventStatus.Succeeded()

        return Impl

    template.__doc__ = doc
    template.__name__ = template.__qualname__ = f"{name}_"
    return SystemTemplate.define(f"{name}_", T_list=SCALARS)(template)
