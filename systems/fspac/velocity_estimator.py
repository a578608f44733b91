"""Door velocity from the encoder: backward difference and a first-order low-pass filter."""

from __future__ import annotations

from pydrake.systems.framework import BasicVector_, EventStatus, LeafSystem_

from powerassist.systems.fspac.discrete_filters import SCALARS, lowpass_pole, velocity_estimate
from powerassist.systems.ports import SystemTemplate, eval_scalar


@SystemTemplate.define("VelocityEstimator_", T_list=SCALARS)
def VelocityEstimator_(T):
    """``v[k] = a v[k-1] + (1 - a) (theta[k] - theta[k-1]) / Ts`` from the measured angle.

    Encoders are the only sensors (thesis Sec. 4.1), so the velocity the controller uses is this
    estimate. State ``(theta[k-1], v[k-1])``; the output uses the current input (feedthrough).

    Ports
    -----
    Input ``measured_door_angle``: rad. Output ``door_velocity``: rad/s.

    Parameters
    ----------
    filter_time_constant : float
        s, of the low-pass filter on the backward difference.
    sample_period : float
        s.
    """

    class Impl(LeafSystem_[T]):
        def _construct(self, filter_time_constant, sample_period, converter=None):
            LeafSystem_[T].__init__(self, converter)
            self._args = (float(filter_time_constant), float(sample_period))
            self._a = lowpass_pole(*self._args)
            self._Ts = self._args[1]
            self._angle = self.DeclareVectorInputPort("measured_door_angle", 1)
            self._x = self.DeclareDiscreteState(BasicVector_[T]([0.0, 0.0]))
            self.DeclarePeriodicDiscreteUpdateEvent(self._Ts, 0.0, self._update)
            self.DeclareVectorOutputPort("door_velocity", 1, self._calc)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, *other._args, converter=converter)

        def set_initial_angle(self, context, angle, velocity=0.0) -> None:
            """Start at ``angle`` (rad) moving at ``velocity`` (rad/s): no jump at the first sample."""
            context.get_mutable_discrete_state(self._x).SetFromVector(
                [angle - velocity * self._Ts, velocity]
            )

        def _estimate(self, context):
            th = eval_scalar(self, self._angle, context)
            x = context.get_discrete_state(self._x)
            return th, velocity_estimate(th, x.GetAtIndex(0), x.GetAtIndex(1), self._a, self._Ts)

        def _calc(self, context, output):
            output.SetAtIndex(0, self._estimate(context)[1])

        def _update(self, context, discrete_state):
            th, v = self._estimate(context)
            x = discrete_state.get_mutable_vector(self._x)
            x.SetAtIndex(0, th)  # element by element: SetFromVector of a list costs 6 us
            x.SetAtIndex(1, v)
            return EventStatus.Succeeded()

    return Impl


#: The float instantiation.
VelocityEstimator = VelocityEstimator_[None]
