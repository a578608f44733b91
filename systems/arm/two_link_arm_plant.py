"""The two-link arm of both papers as a Drake system, vectorised over an ensemble of arms."""

from __future__ import annotations

from math import isfinite

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.systems.framework import BasicVector_, LeafSystem_

from powerassist.core.validation import values_of
from powerassist.systems.arm.arm_dynamics import (
    STATE_NAMES,
    TwoLinkArmParameters,
    joint_accelerations,
)
from powerassist.systems.arm.arm_kinematics import check_num_arms, kinematics_entries
from powerassist.systems.ports import SystemTemplate, eval_input


@SystemTemplate.define("TwoLinkArmPlant_", T_list=[float, AutoDiffXd])
def TwoLinkArmPlant_(T):
    """Planar two-link arm, horizontal plane, no gravity, no friction (papers' Table I/II).

    ``num_arms`` independent arms share one system (ports of size ``num_arms x k``, arm-major),
    so a sweep of many cases is one simulation; ``num_arms = 1`` is the ordinary arm.

    State per arm :data:`~powerassist.systems.arm.arm_dynamics.STATE_NAMES`
    ``(theta1, theta2, theta1_dot, theta2_dot)`` (rad, rad/s).

    Ports
    -----
    Input ``joint_torque``: ``(T1, T2)`` per arm, Nm.
    Output ``state``: per arm, as above.
    Output ``end_effector_position``: ``(x, y)`` per arm, m.
    Output ``end_effector_velocity``: ``(xdot, ydot)`` per arm, m/s.

    Instantiated for float and AutoDiffXd (``ToAutoDiffXd()``, so a loop with this plant
    linearises by AutoDiff). The equations are the kernels of
    :mod:`~powerassist.systems.arm.arm_dynamics` and
    :mod:`~powerassist.systems.arm.arm_kinematics`. A non-finite joint torque or state stops the
    simulation with an error naming the signal, the arm and the time.

    References
    ----------
    Infinity-norm paper Sec. V, Tab. I; NLPDC paper Sec. V, Tab. II; ERRATA (I = 5/3 kg m^2).
    """

    class Impl(LeafSystem_[T]):
        def _construct(
            self, params: TwoLinkArmParameters | None = None, num_arms: int = 1, converter=None
        ):
            LeafSystem_[T].__init__(self, converter)
            if params is not None and not isinstance(params, TwoLinkArmParameters):
                raise TypeError(
                    f"TwoLinkArmPlant: params must be a TwoLinkArmParameters; got {type(params).__name__}"
                )
            self._p = params or TwoLinkArmParameters()
            self._n = check_num_arms(num_arms, "TwoLinkArmPlant")
            n = self._n
            x0 = BasicVector_[T](np.tile([0.0, np.pi / 2, 0.0, 0.0], n))
            self._state = self.DeclareContinuousState(x0, 2 * n, 2 * n, 0)
            self._torque = self.DeclareVectorInputPort("joint_torque", 2 * n)
            self.DeclareStateOutputPort("state", self._state)
            ticket = {self.all_state_ticket()}
            self.DeclareVectorOutputPort(
                "end_effector_position", 2 * n, self._calc_position, prerequisites_of_calc=ticket
            )
            self.DeclareVectorOutputPort(
                "end_effector_velocity", 2 * n, self._calc_velocity, prerequisites_of_calc=ticket
            )
            self._float = T is float
            self._dyn = self._p.dynamics_constants()

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other._p, other._n, converter=converter)

        @property
        def params(self) -> TwoLinkArmParameters:
            return self._p

        @property
        def num_arms(self) -> int:
            return self._n

        def arm_states(self, context) -> np.ndarray:
            """The states as an array of shape ``(num_arms, 4)`` (columns :data:`STATE_NAMES`)."""
            return context.get_continuous_state_vector().CopyToVector().reshape(self._n, 4)

        def set_arm_states(self, context, x) -> None:
            """Set the states from an array of shape ``(num_arms, 4)`` (or ``(4,)`` for every arm)."""
            x = np.asarray(x)
            if x.shape not in ((4,), (self._n, 4)) or not np.all(np.isfinite(values_of(x))):
                raise ValueError(
                    f"TwoLinkArmPlant.set_arm_states: states must be finite, shape (4,) or "
                    f"({self._n}, 4) ({', '.join(STATE_NAMES)}); got shape {x.shape}"
                )
            x = np.broadcast_to(x, (self._n, 4))
            context.get_mutable_continuous_state_vector().SetFromVector(x.ravel())

        def _kinematics(self, context):
            x = self.arm_states(context)
            l1, l2 = self._p.lengths
            return kinematics_entries(x[:, 0], x[:, 1], x[:, 2], x[:, 3], l1, l2), x

        def _calc_position(self, context, output):
            (X, Y, *_), _ = self._kinematics(context)
            output.SetFromVector(np.column_stack([X, Y]).ravel())

        def _calc_velocity(self, context, output):
            (_, _, a, b, c, d, _, _), x = self._kinematics(context)
            w1, w2 = x[:, 2], x[:, 3]
            output.SetFromVector(np.column_stack([a * w1 + b * w2, c * w1 + d * w2]).ravel())

        def DoCalcTimeDerivatives(self, context, derivatives):
            x = self.arm_states(context)
            Tq = eval_input(self, self._torque, context).reshape(self._n, 2)
            if self._float and self._n == 1:
                # one float arm: the same kernel on Python floats, its constants computed once
                q1, q2, w1, w2 = x[0].tolist()
                if isfinite(q1) and isfinite(q2) and isfinite(w1) and isfinite(w2):
                    T1, T2 = Tq[0].tolist()
                    a1, a2 = joint_accelerations(q2, w1, w2, T1, T2, self._dyn)
                    derivatives.get_mutable_vector().SetFromVector(np.array([w1, w2, a1, a2]))
                    return
            elif self._float and np.isfinite(x).all():
                # float arms: the same kernel, its constants computed once
                xdot = np.empty((self._n, 4))
                xdot[:, :2] = x[:, 2:]
                xdot[:, 2], xdot[:, 3] = joint_accelerations(
                    x[:, 1], x[:, 2], x[:, 3], Tq[:, 0], Tq[:, 1], self._dyn
                )
                derivatives.get_mutable_vector().SetFromVector(xdot.ravel())
                return
            finite = np.all(np.isfinite(values_of(x)), axis=1)
            if not finite.all():
                k = int(np.argmax(~finite))
                t = float(values_of(context.get_time()))
                raise ValueError(
                    f"TwoLinkArmPlant: state of arm {k} is not finite at t = {t:.6g} s: "
                    f"{values_of(x[k])}"
                )
            a1, a2 = joint_accelerations(x[:, 1], x[:, 2], x[:, 3], Tq[:, 0], Tq[:, 1], self._dyn)
            xdot = np.column_stack([x[:, 2], x[:, 3], a1, a2])
            derivatives.get_mutable_vector().SetFromVector(xdot.ravel())

    return Impl


#: The float instantiation.
TwoLinkArmPlant = TwoLinkArmPlant_[None]
