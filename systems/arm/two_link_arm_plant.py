"""The two-link arm of both papers as a Drake system, vectorised over an ensemble of arms."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from powerassist.systems.arm.arm_dynamics import (
    TwoLinkArmParameters,
    forward_dynamics,
    forward_kinematics,
)
from powerassist.systems.arm.arm_kinematics import jacobian
from powerassist.systems.ports import eval_input


class TwoLinkArmPlant(LeafSystem):
    """Planar two-link arm, horizontal plane, no gravity, no friction (papers' Table I/II).

    ``num_arms`` independent arms share one system (ports of size ``num_arms x k``, arm-major),
    so a sweep of many cases is one simulation; ``num_arms = 1`` is the ordinary arm.

    State per arm ``(theta1, theta2, theta1_dot, theta2_dot)`` (rad, rad/s).

    Ports
    -----
    Input ``joint_torque``: ``(T1, T2)`` per arm, Nm.
    Output ``state``: per arm, as above.
    Output ``end_effector_position``: ``(x, y)`` per arm, m.
    Output ``end_effector_velocity``: ``(xdot, ydot)`` per arm, m/s.

    A non-finite joint torque or state stops the simulation with an error naming the signal,
    the arm and the time.

    References
    ----------
    Infinity-norm paper Sec. V, Tab. I; NLPDC paper Sec. V, Tab. II; ERRATA (I = 5/3 kg m^2).
    """

    def __init__(self, params: TwoLinkArmParameters | None = None, num_arms: int = 1):
        super().__init__()
        self._p = params or TwoLinkArmParameters()
        if int(num_arms) < 1:
            raise ValueError(f"TwoLinkArmPlant: num_arms must be >= 1; got {num_arms}")
        self._n = int(num_arms)
        n = self._n
        self._state = self.DeclareContinuousState(
            BasicVector(np.tile([0.0, np.pi / 2, 0.0, 0.0], n)), 2 * n, 2 * n, 0
        )
        self._torque = self.DeclareVectorInputPort("joint_torque", 2 * n)
        self.DeclareStateOutputPort("state", self._state)
        ticket = {self.all_state_ticket()}
        self.DeclareVectorOutputPort(
            "end_effector_position", 2 * n, self._calc_position, prerequisites_of_calc=ticket
        )
        self.DeclareVectorOutputPort(
            "end_effector_velocity", 2 * n, self._calc_velocity, prerequisites_of_calc=ticket
        )

    @property
    def params(self) -> TwoLinkArmParameters:
        return self._p

    @property
    def num_arms(self) -> int:
        return self._n

    def arm_states(self, context) -> np.ndarray:
        """The states as an array of shape ``(num_arms, 4)``."""
        return context.get_continuous_state_vector().CopyToVector().reshape(self._n, 4)

    def set_arm_states(self, context, x) -> None:
        """Set the states from an array of shape ``(num_arms, 4)`` (or ``(4,)`` for every arm)."""
        x = np.broadcast_to(np.asarray(x, dtype=float), (self._n, 4))
        if not np.all(np.isfinite(x)):
            raise ValueError("TwoLinkArmPlant.set_arm_states: states must be finite")
        context.get_mutable_continuous_state_vector().SetFromVector(x.ravel())

    def _calc_position(self, context, output):
        x = self.arm_states(context)
        output.SetFromVector(forward_kinematics(x[:, :2], self._p.lengths).ravel())

    def _calc_velocity(self, context, output):
        x = self.arm_states(context)
        J = jacobian(x[:, :2], self._p.lengths)
        output.SetFromVector(np.einsum("nij,nj->ni", J, x[:, 2:]).ravel())

    def DoCalcTimeDerivatives(self, context, derivatives):
        x = self.arm_states(context)
        T = eval_input(self, self._torque, context).reshape(self._n, 2)
        if not np.all(np.isfinite(x)):
            k = int(np.argmax(~np.all(np.isfinite(x), axis=1)))
            raise ValueError(
                f"TwoLinkArmPlant: state of arm {k} is not finite at t = {context.get_time():.6g} s: {x[k]}"
            )
        acc = forward_dynamics(x[:, :2], x[:, 2:], T, self._p)
        derivatives.get_mutable_vector().SetFromVector(np.column_stack([x[:, 2:], acc]).ravel())
