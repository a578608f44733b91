"""The Velocity-Dependent Triangular Gain (VD-TG) of FSPAC with variable impedance.

References
----------
Salvucci thesis (2011), Sec. 3.2, Fig. 3.3, eq. (3.2), Tab. 3.1; Tabs. 4.4 and 4.6; Sec. 4.3.1
with ERRATA 8.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.systems.framework import LeafSystem_

from powerassist.core.validation import as_array
from powerassist.systems.ports import SystemTemplate, eval_input, eval_scalar


@dataclass(frozen=True)
class VdtgParameters:
    """The four VD-TG parameters (thesis Sec. 3.2).

    Attributes
    ----------
    vg_max : float
        Peak gain VD-TGmax at ``|v| = v2``, N m s/rad.
    v1 : float
        Disturbance-rejection velocity: zero gain below it, rad/s.
    v2 : float
        Velocity of maximum assistance, rad/s.
    v3 : float
        Maximum allowed velocity: zero gain above it, rad/s.
    """

    vg_max: float
    v1: float
    v2: float
    v3: float

    def __post_init__(self):
        vals = as_array(
            [self.vg_max, self.v1, self.v2, self.v3], "VdtgParameters (vg_max, v1, v2, v3)"
        )
        if vals[0] <= 0:
            raise ValueError(
                f"VdtgParameters: vg_max must be > 0 (a negative gain destabilises); got {self.vg_max}"
            )
        if self.v1 < 0:
            raise ValueError(f"VdtgParameters: v1 must be >= 0 rad/s; got {self.v1}")
        if not self.v1 < self.v2:
            raise ValueError(
                f"VdtgParameters: inconsistent VD-TG, need v1 < v2; got v1 = {self.v1} >= v2 = {self.v2} rad/s"
            )
        if not self.v2 < self.v3:
            raise ValueError(
                f"VdtgParameters: inconsistent VD-TG, need v2 < v3; got v2 = {self.v2} >= v3 = {self.v3} rad/s"
            )


def vdtg_gain(velocity, params: VdtgParameters):
    """VD-TG value (N m s/rad) at door velocity ``velocity`` (rad/s), Fig. 3.3.

    Zero for ``|v| < v1``, rising linearly to ``vg_max`` at ``v2``, falling linearly to zero at
    ``v3``, and zero beyond. Vectorised; float or AutoDiffXd (the piece from the values).
    """
    v = as_array(velocity, "door velocity v_a [rad/s]")
    p = params
    return triangle_gain(np.abs(v), p.vg_max, p.v1, p.v2, p.v3)


def triangle_gain(a, vg_max, v1, v2, v3):
    """The VD-TG at speed ``a = |v|`` (rad/s), branch-free: a kernel (numba via door_jit).

    ``max(0, min(vg (a - v1)/(v2 - v1), vg (v3 - a)/(v3 - v2)))``: zero below ``v1`` and above
    ``v3``. Scalars or arrays, float or AutoDiffXd (the zero keeps the type: ``0 a``).
    """
    rise = vg_max * (a - v1) / (v2 - v1)
    fall = vg_max * (v3 - a) / (v3 - v2)
    return np.maximum(0.0 * a, np.minimum(rise, fall))


def constant_gain_value(velocity, gain):
    """The constant gain ``K`` (N m s/rad) at any velocity, of the velocity's type (a kernel)."""
    return 0.0 * velocity + gain


def vdtg_crossings(params: VdtgParameters, constant_gain: float) -> tuple[float, float]:
    """Velocities (rad/s) where the triangle crosses a constant gain: rising and falling edge.

    Between them the VD-TG exceeds the constant gain (thesis Sec. 4.3.1, ERRATA 8: 0.0368 and
    0.388 rad/s for the low-friction apparatus, 0.0390 and 0.443 rad/s for the high-friction one).
    """
    if not 0 < constant_gain < params.vg_max:
        raise ValueError(
            f"vdtg_crossings: the constant gain {constant_gain} must lie in (0, vg_max = {params.vg_max}) to cross the triangle"
        )
    r = constant_gain / params.vg_max
    return params.v1 + r * (params.v2 - params.v1), params.v3 - r * (params.v3 - params.v2)


def _gain_template(name: str, doc: str, gain_of, scalar_gain_of):
    """The gain system: ``gain_of(v, params)`` on the ports' arrays (AutoDiffXd), and for float
    ``scalar_gain_of(v, params)``, the same arithmetic on the one float velocity (no arrays)."""

    def template(T):
        class Impl(LeafSystem_[T]):
            def _construct(self, params, converter=None):
                LeafSystem_[T].__init__(self, converter)
                self._params = params
                self._velocity = self.DeclareVectorInputPort("door_velocity", 1)
                self._error = self.DeclareVectorInputPort("velocity_error", 1)
                self.DeclareVectorOutputPort("feedback_torque", 1, self._calc_torque)
                self.DeclareVectorOutputPort("feedback_gain", 1, self._calc_gain)

            def _construct_copy(self, other, converter=None):
                Impl._construct(self, other._params, converter=converter)

            @property
            def params(self):
                """The gain's parameters."""
                return self._params

            def _gain(self, context):
                v = eval_input(self, self._velocity, context)
                return gain_of(v, self._params)

            def _scalar_gain(self, context):
                v = eval_scalar(self, self._velocity, context)
                if type(v) is float:
                    return scalar_gain_of(v, self._params)
                return self._gain(context)[0]

            def _calc_gain(self, context, output):
                if T is float:
                    output.SetAtIndex(0, self._scalar_gain(context))
                else:
                    output.SetFromVector(self._gain(context))

            def _calc_torque(self, context, output):
                if T is float:
                    e = eval_scalar(self, self._error, context)
                    output.SetAtIndex(0, self._scalar_gain(context) * e)
                else:
                    e = eval_input(self, self._error, context)
                    output.SetFromVector(self._gain(context) * e)

        return Impl

    template.__doc__ = doc
    template.__name__ = template.__qualname__ = f"{name}_"
    return SystemTemplate.define(f"{name}_", T_list=[float, AutoDiffXd])(template)


VelocityDependentTriangularGain_ = _gain_template(
    "VelocityDependentTriangularGain",
    """FSPAC feedback with the VD-TG: ``feedback_torque = VDTG(|v_a|) (v_m - v_a)`` (eq. (3.2)).

    Ports
    -----
    Input ``door_velocity``: measured ``v_a``, rad/s.
    Input ``velocity_error``: ``v_m - v_a``, rad/s.
    Output ``feedback_torque``: N m.
    Output ``feedback_gain``: the VD-TG value, N m s/rad.

    Parameters
    ----------
    params : VdtgParameters
        VD-TGmax, v1, v2, v3 (thesis Tabs. 4.4, 4.6); inconsistent values raise ``ValueError``.
    """,
    lambda v, p: vdtg_gain(v, p),
    lambda v, p: triangle_gain(abs(v), p.vg_max, p.v1, p.v2, p.v3),
)

ConstantFeedbackGain_ = _gain_template(
    "ConstantFeedbackGain",
    """FSPAC feedback with constant impedance: ``feedback_torque = K (v_m - v_a)`` (eq. (3.1)).

    The thesis' "PID" with its P gain only (0.6 low friction, 1.7 high friction; no I or D gains
    are given). Same ports as :class:`VelocityDependentTriangularGain`, so the two swap.

    Parameters
    ----------
    params : float
        The gain K, N m s/rad (>= 0).
    """,
    constant_gain_value,
    constant_gain_value,
)

#: Float instantiations.
VelocityDependentTriangularGain = VelocityDependentTriangularGain_[None]


def ConstantFeedbackGain(gain: float):
    """The float instance of :data:`ConstantFeedbackGain_` with gain ``gain`` (N m s/rad, >= 0).

    Ports
    -----
    Input ``door_velocity`` (rad/s) and ``velocity_error`` (``v_m - v_a``, rad/s).
    Output ``feedback_torque`` (N m) and ``feedback_gain`` (the constant K, N m s/rad).
    """
    g = float(as_array([gain], "ConstantFeedbackGain gain [N m s/rad]")[0])
    if g < 0:
        raise ValueError(f"ConstantFeedbackGain: gain must be >= 0 N m s/rad; got {g}")
    return ConstantFeedbackGain_[float](g)
