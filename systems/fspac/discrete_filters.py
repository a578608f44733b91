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
from powerassist.systems.ports import SystemTemplate, eval_scalar

SCALARS = [float, AutoDiffXd]


def lowpass_pole(time_constant: float, sample_period: float) -> float:
    """``a = exp(-Ts / T)``: the ZOH-discretised pole of ``1 / (T s + 1)``."""
    T, Ts = positive([time_constant, sample_period], "(time constant, sample period) [s]", 2)
    return float(np.exp(-Ts / T))


# ---- kernels: plain scalar functions (float, AutoDiffXd; numba via door_jit) --------------
def velocity_estimate(theta, theta_prev, v_prev, a, sample_period):
    """``a v[k-1] + (1 - a) (theta[k] - theta[k-1]) / Ts``: the filtered backward difference."""
    return a * v_prev + (1 - a) * (theta - theta_prev) / sample_period


def observer_output(z, velocity, direct):
    """The observer's estimate ``z + (J_n / T) v_a`` (N m)."""
    return z + direct * velocity


def observer_update(z, velocity, torque, a, gain):
    """``z[k+1] = a z + (1 - a) ((B_n - J_n / T) v_a - tau)``: the observer's state update."""
    u = gain * velocity - torque
    return a * z + (1 - a) * u


def observer_constants(nominal_inertia, nominal_damping, time_constant, sample_period):
    """``(a, direct, gain)`` of the observer kernels: ``exp(-Ts/T)``, ``J_n/T``, ``B_n - J_n/T``."""
    Jn, Bn, Tc, Ts = nominal_inertia, nominal_damping, time_constant, sample_period
    return lowpass_pole(Tc, Ts), Jn / Tc, Bn - Jn / Tc


def impedance_update(vm, force, a, b):
    """``v_m[k+1] = a v_m[k] + b F[k]``: the model impedance's ZOH update."""
    return a * vm + b * force


def impedance_constants(model_inertia, model_damping, sample_period):
    """``(a, b)`` of :func:`impedance_update`: ``exp(-Ts B_M / J_M)`` and ``(1 - a) / B_M``."""
    JM, BM, Ts = model_inertia, model_damping, sample_period
    a = float(np.exp(-Ts * BM / JM))
    return a, (1 - a) / BM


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
                self._a, self._direct, self._gain = observer_constants(*self._args)
                Ts = self._args[3]
                self._velocity = self.DeclareVectorInputPort("door_velocity", 1)
                self._torque = self.DeclareVectorInputPort("applied_torque", 1)
                self._z = self.DeclareDiscreteState(BasicVector_[T]([0.0]))
                self.DeclarePeriodicDiscreteUpdateEvent(Ts, 0.0, self._update)
                self.DeclareVectorOutputPort(output_name, 1, self._calc)

            def _construct_copy(self, other, converter=None):
                Impl._construct(self, *other._args, converter=converter)

            def _calc(self, context, output):
                v = eval_scalar(self, self._velocity, context)
                z = context.get_discrete_state(self._z).GetAtIndex(0)
                output.SetAtIndex(0, observer_output(z, v, self._direct))

            def _update(self, context, discrete_state):
                v = eval_scalar(self, self._velocity, context)
                tau = eval_scalar(self, self._torque, context)
                z = context.get_discrete_state(self._z).GetAtIndex(0)
                discrete_state.get_mutable_vector(self._z).SetAtIndex(
                    0, observer_update(z, v, tau, self._a, self._gain)
                )
                return EventStatus.Succeeded()

        return Impl

    template.__doc__ = doc
    template.__name__ = template.__qualname__ = f"{name}_"
    return SystemTemplate.define(f"{name}_", T_list=SCALARS)(template)
