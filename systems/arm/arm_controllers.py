"""The two papers' arm controllers as Drake systems, vectorised over an ensemble of arms."""

from __future__ import annotations

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.systems.framework import LeafSystem_

from powerassist.core.validation import as_array, positive
from powerassist.systems.arm.arm_control import (
    SINGULAR_MARGIN,
    limit_torques,
    limit_torques_one,
    max_force_activations,
    nonsingular_one_or_raise,
    nonsingular_or_raise,
    operational_space_pd,
    operational_space_torque,
    resolve_with_limit,
)
from powerassist.systems.arm.arm_dynamics import TwoLinkArmParameters
from powerassist.systems.arm.arm_kinematics import check_num_arms
from powerassist.systems.ports import SystemTemplate, errors_named, eval_input
from powerassist.systems.redundancy.resolution import MuscleLimits, resolver_method

#: P and D gains of both papers (Tab. I/II; zeta = D / (2 sqrt(P)) = 0.708, ERRATA 1).
PAPER_GAINS = (39.5, 8.9)


def check_gains(gains, where: str) -> tuple[float, float]:
    """``(P, D)`` in 1/s^2 and 1/s, checked finite and > 0 (``ValueError`` naming them)."""
    P, D = positive(gains, f"{where}: gains (P [1/s^2], D [1/s])", 2)
    return float(P), float(D)


def check_params(params, where: str) -> TwoLinkArmParameters:
    """``params`` or the papers' arm; ``TypeError`` for anything but TwoLinkArmParameters."""
    if params is None:
        return TwoLinkArmParameters()
    if not isinstance(params, TwoLinkArmParameters):
        raise TypeError(
            f"{where}: params must be a TwoLinkArmParameters; got {type(params).__name__}"
        )
    return params


@SystemTemplate.define("OperationalSpacePdController_", T_list=[float, AutoDiffXd])
def OperationalSpacePdController_(T):
    """Infinity-norm paper eq. (17) with a redundancy resolver and the actuator limit.

    ``T = I(q) J^-1 (P (X_des - X) - D Xdot - Jdot qdot)``, resolved into three actuator
    torques by the 2-norm or the infinity norm, and limited to ``tau_max`` (Nm; a scalar or one
    per arm): ``limit_mode="none"``
    (actuator_lim = 1), ``"loop"`` (actuator_lim = 2, the paper's ``T (1 - 0.001 j)`` loop) or
    ``"exact"`` (the exact largest scaling).

    Ports
    -----
    Input ``state``: arm states (per arm: q, qdot), rad, rad/s.
    Input ``desired_position``: ``X_des`` per arm, m.
    Output ``actuator_torque``: per arm, Nm.
    Output ``desired_joint_torque``: ``T`` of eq. (17) before the limit, per arm, Nm.

    Instantiated for float and AutoDiffXd, so a loop of this controller, the transmission and
    :class:`~powerassist.systems.arm.two_link_arm_plant.TwoLinkArmPlant` linearises by AutoDiff.
    """

    class Impl(LeafSystem_[T]):
        def _construct(
            self,
            method: str,
            params: TwoLinkArmParameters | None = None,
            gains=PAPER_GAINS,
            tau_max: float = 0.5760,
            limit_mode: str = "none",
            num_arms: int = 1,
            converter=None,
        ):
            LeafSystem_[T].__init__(self, converter)
            resolver_method(
                method, "OperationalSpacePdController", arm_controller="operational_space"
            )
            if limit_mode not in ("none", "loop", "exact"):
                raise ValueError(
                    "OperationalSpacePdController: limit_mode must be 'none', 'loop' or 'exact'; "
                    f"got {limit_mode!r}"
                )
            self._method, self._mode = method, limit_mode
            self._n = check_num_arms(num_arms, "OperationalSpacePdController")
            tau = positive(
                np.ravel(tau_max), "OperationalSpacePdController: tau_max [Nm] (actuator limit)"
            )
            if tau.size not in (1, self._n):
                raise ValueError(
                    "OperationalSpacePdController: tau_max [Nm] must be one number or one per arm "
                    f"({self._n}); got {tau.size}"
                )
            self._tau_max = np.broadcast_to(tau, (self._n,)).copy()
            self._p = check_params(params, "OperationalSpacePdController")
            self._P, self._D = check_gains(gains, "OperationalSpacePdController")
            self._x = self.DeclareVectorInputPort("state", 4 * self._n)
            self._xd = self.DeclareVectorInputPort("desired_position", 2 * self._n)
            self.DeclareVectorOutputPort("actuator_torque", 3 * self._n, self._calc_tau)
            self.DeclareVectorOutputPort("desired_joint_torque", 2 * self._n, self._calc_T)
            # the float path: constants of eq. (17) and of the resolver computed once, inputs
            # already checked finite by eval_input (the same operations as the functions)
            self._float = T is float
            self._l2 = float(self._p.lengths[1])
            self._dyn = self._p.dynamics_constants()
            self._resolve, self._resolve_one = resolver_method(
                method, "OperationalSpacePdController", arm_controller="operational_space"
            ).prepared((1.0, 1.0, 1.0))
            self._tau_max_one = float(self._tau_max[0])

        def _construct_copy(self, other, converter=None):
            Impl._construct(
                self,
                other._method,
                other._p,
                (other._P, other._D),
                other._tau_max,
                other._mode,
                other._n,
                converter=converter,
            )

        def _T(self, context):
            x = eval_input(self, self._x, context).reshape(self._n, 4)
            Xd = eval_input(self, self._xd, context).reshape(self._n, 2)
            with errors_named(self, context, "computing eq. (17)"):
                if not self._float:
                    return operational_space_pd(x, Xd, self._p, self._P, self._D)
                # operational_space_pd of checked float inputs
                nonsingular_or_raise(
                    x, self._p.lengths, "operational-space controller", SINGULAR_MARGIN
                )
                T1, T2, *_ = operational_space_torque(
                    x[:, 0], x[:, 1], x[:, 2], x[:, 3], Xd[:, 0], Xd[:, 1],
                    self._l2, self._dyn, self._P, self._D,
                )  # fmt: skip
                out = np.empty((self._n, 2))
                out[:, 0], out[:, 1] = T1, T2
                return out

        def _T_one(self, context):
            """``(T1, T2)`` of one float arm: :meth:`_T` on scalars, the same operations."""
            q1, q2, w1, w2 = eval_input(self, self._x, context).tolist()
            xd0, xd1 = eval_input(self, self._xd, context).tolist()
            with errors_named(self, context, "computing eq. (17)"):
                nonsingular_one_or_raise(
                    q1, q2, self._p.lengths, "operational-space controller", SINGULAR_MARGIN
                )
                return operational_space_torque(
                    q1, q2, w1, w2, xd0, xd1, self._l2, self._dyn, self._P, self._D
                )[:2]

        def _calc_T(self, context, output):
            output.SetFromVector(self._T(context).ravel())

        def _calc_tau(self, context, output):
            if self._float and self._n == 1:
                tau = limit_torques_one(
                    *self._resolve_one(*self._T_one(context)), self._tau_max_one, self._mode
                )
                output.SetFromVector(np.array(tau))
                return
            if not self._float:
                tau = resolve_with_limit(self._T(context), self._method, self._tau_max, self._mode)
            else:
                tau = self._resolve(self._T(context))
                if self._mode != "none":
                    tau = limit_torques(tau, self._tau_max, self._mode)
            output.SetFromVector(tau.ravel())

    return Impl


#: The float instantiation.
OperationalSpacePdController = OperationalSpacePdController_[None]


@SystemTemplate.define("MaxForceArmController_", T_list=[float, AutoDiffXd])
def MaxForceArmController_(T):
    """NLPDC paper controller: PD virtual force, equivalent force direction, PDC or NLPDC.

    Eq. (19) gives ``F^v``; with the inertia compensation of Fig. 6 the equivalent force is
    ``F_eq = J^-T I J^-1 (F^v - Jdot qdot)`` (ERRATA); the maximum-force activations for its
    direction (PDC Tab. I / NLPDC) are scaled by ``|F_eq| / |F^max|`` (eq. (20)).

    Ports
    -----
    Input ``state``, ``desired_position`` as :class:`OperationalSpacePdController`.
    Output ``muscle_activation``: per arm, N.
    Output ``equivalent_force``: ``F_eq`` per arm, N.

    Instantiated for float (the compiled kernels) and AutoDiffXd (the vectorised resolution
    functions, the same equations: tested equal to 1e-11).
    """

    class Impl(LeafSystem_[T]):
        def _construct(
            self,
            method: str,
            params: TwoLinkArmParameters | None = None,
            limits: MuscleLimits | None = None,
            gains=PAPER_GAINS,
            num_arms: int = 1,
            converter=None,
        ):
            LeafSystem_[T].__init__(self, converter)
            resolver_method(method, "MaxForceArmController", arm_controller="max_force")
            self._method = method
            self._p = check_params(params, "MaxForceArmController")
            if limits is not None and not isinstance(limits, MuscleLimits):
                raise TypeError(
                    f"MaxForceArmController: limits must be a MuscleLimits; got {type(limits).__name__}"
                )
            self._limits = limits or MuscleLimits.symmetric()
            self._P, self._D = check_gains(gains, "MaxForceArmController")
            self._n = check_num_arms(num_arms, "MaxForceArmController")
            self._x = self.DeclareVectorInputPort("state", 4 * self._n)
            self._xd = self.DeclareVectorInputPort("desired_position", 2 * self._n)
            self._packed = None
            if T is float:  # the compiled kernels' method code and constants, packed once
                from powerassist.systems.arm import arm_jit

                self._code = arm_jit.method_code(method, "MaxForceArmController")
                self._packed = arm_jit.pack(self._p, (self._P, self._D), self._limits, 0.0)
                self._activations = arm_jit.max_force_activations_packed
            self.DeclareVectorOutputPort(
                "muscle_activation",
                6 * self._n,
                lambda c, o: o.SetFromVector(self._solve(c)[0].ravel()),
            )
            self.DeclareVectorOutputPort(
                "equivalent_force",
                2 * self._n,
                lambda c, o: o.SetFromVector(self._solve(c)[1].ravel()),
            )

        def _construct_copy(self, other, converter=None):
            Impl._construct(
                self,
                other._method,
                other._p,
                other._limits,
                (other._P, other._D),
                other._n,
                converter=converter,
            )

        def _solve(self, context):
            x = eval_input(self, self._x, context).reshape(self._n, 4)
            Xd = eval_input(self, self._xd, context).reshape(self._n, 2)
            with errors_named(self, context, f"computing the {self._method} activations"):
                if self._packed is None:
                    return max_force_activations(
                        x, Xd, self._p, self._P, self._D, self._method, self._limits
                    )
                # max_force_activations of checked float inputs, with the constants packed once
                nonsingular_or_raise(
                    x, self._p.lengths, f"{self._method} arm controller", SINGULAR_MARGIN
                )
                return self._activations(self._code, x, Xd, *self._packed)

    return Impl


#: The float instantiation.
MaxForceArmController = MaxForceArmController_[None]


def desired_positions(
    q0, theta_des, dist: float, params: TwoLinkArmParameters | None = None
) -> np.ndarray:
    """``X_des = X_ini + dist (cos theta_des, sin theta_des)`` (papers' eq. (14)/(18)), per arm.

    ``q0`` in rad (``(N, 2)`` or ``(2,)``), ``theta_des`` in rad, ``dist`` in m (> 0).
    """
    from powerassist.systems.arm.arm_dynamics import forward_kinematics

    p = check_params(params, "desired_positions")
    q0 = np.atleast_2d(as_array(q0, "desired_positions: q0 [rad]", last_dim=2))
    th = np.atleast_1d(as_array(theta_des, "desired_positions: theta_des [rad]"))
    dist = positive([dist], "desired_positions: dist [m]", 1)[0]
    X0 = forward_kinematics(q0, p.lengths)
    return X0 + dist * np.stack([np.cos(th), np.sin(th)], -1)
