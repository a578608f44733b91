"""Controller math for the two-link arm papers, vectorised over many arms.

References
----------
Infinity-norm paper eq. (17) (operational-space PD with inertia linearisation) and the
actuator-limit scaling of Sec. V; NLPDC paper eqs. (19)-(20) with the equivalent-force reading
of ERRATA.
"""

from __future__ import annotations

import numpy as np

from powerassist.core.validation import as_array, values_of
from powerassist.systems.arm.arm_dynamics import (
    QD,
    Q,
    TwoLinkArmParameters,
    forward_kinematics,
    mass_matrix_entries,
)
from powerassist.systems.arm.arm_kinematics import (
    MAX_JOINT_ANGLE,
    NEAR_SINGULAR_SIN_TOL,
    check_nonsingular,
    end_effector_force,
    jacobian,
    kinematics_entries,
    solve_2x2,
    solve_2x2_transpose,
)
from powerassist.systems.redundancy import resolution as rr

#: Step of the papers' scaling loop: T_inp (1 - 0.001 j), j = 0, 1, ...
SCALING_STEP = 1e-3

#: The closed-loop controllers stop (ValueError) when |sin theta2| falls below this (the
#: near-singularity threshold :data:`~powerassist.systems.arm.arm_kinematics.NEAR_SINGULAR_SIN_TOL`):
#: within 0.06 deg of a singular configuration the commanded torques grow without bound, and an
#: integrator would only fail later with a less clear message.
SINGULAR_MARGIN = NEAR_SINGULAR_SIN_TOL


# --------------------------------------------------------------------------------------------
# Kernels (scalars; float or AutoDiffXd arrays elementwise; numba compiles them in arm_jit)
# --------------------------------------------------------------------------------------------
def operational_space_torque(q1, q2, w1, w2, xd0, xd1, l2, dyn, P, D):
    """Joint torques of eq. (17), ``T = I(q) J^-1 (P (X_des - X) - D Xdot - Jdot qdot)`` (Nm).

    ``dyn`` as :func:`~powerassist.systems.arm.arm_dynamics.mass_matrix_entries` (``l1 = dyn[0]``).
    The same ``T`` carries the inertia compensation of the NLPDC controller (ERRATA). Returns
    ``(T1, T2, a, b, c, d)``: the torques and the Jacobian ``[[a, b], [c, d]]`` (m) they used.
    """
    x, y, a, b, c, d, j0, j1 = kinematics_entries(q1, q2, w1, w2, dyn[0], l2)
    v0 = P * (xd0 - x) - D * (a * w1 + b * w2) - j0
    v1 = P * (xd1 - y) - D * (c * w1 + d * w2) - j1
    u0, u1 = solve_2x2(a, b, c, d, v0, v1)
    M11, M12, M22 = mass_matrix_entries(q2, dyn)
    return M11 * u0 + M12 * u1, M12 * u0 + M22 * u1, a, b, c, d


def max_force_controller(
    q1, q2, w1, w2, xd0, xd1, l2, dyn, P, D, Tv, V, limits6, r, method, act, work
):
    """NLPDC paper eqs. (19)-(20) for one arm: activations (N) into ``act`` (6,); returns F_eq.

    ``F_eq = J^-T T`` with ``T`` of :func:`operational_space_torque` (the equivalent force,
    ERRATA); the maximum-force activations for its direction
    (:func:`~powerassist.systems.redundancy.resolution.max_force_direction_activations`, PDC or
    NLPDC) scaled by ``|F_eq| / |F^max|`` (20). ``Tv``, ``V``, ``limits6``, ``r``, ``method``
    and ``work`` as there.
    """
    T1, T2, a, b, c, d = operational_space_torque(q1, q2, w1, w2, xd0, xd1, l2, dyn, P, D)
    Fe0, Fe1 = solve_2x2_transpose(a, b, c, d, T1, T2)
    sg = 1.0 if np.sin(q2) > 0 else -1.0
    Fm0, Fm1 = rr.max_force_direction_activations(
        np.arctan2(Fe1, Fe0), a, b, c, d, sg, Tv, V, limits6, r, method, act, work
    )
    scale = np.hypot(Fe0, Fe1) / max(np.hypot(Fm0, Fm1), 1e-300)
    for i in range(6):
        act[i] = act[i] * scale
    return Fe0, Fe1


def end_effector_state(x, p: TwoLinkArmParameters):
    """``(q, qd, X, Xdot, J)`` from plant states ``x`` of shape ``(..., 4)``."""
    q, qd = x[..., Q], x[..., QD]
    J = jacobian(q, p.lengths)
    return q, qd, forward_kinematics(q, p.lengths), np.einsum("...ij,...j->...i", J, qd), J


def operational_space_pd(x, X_des, p: TwoLinkArmParameters, P: float, D: float) -> np.ndarray:
    """Joint torques of eq. (17): ``T = I(q) J^-1 (P (X_des - X) - D Xdot - Jdot qdot)`` (Nm).

    Vectorised over arms (``x`` (..., 4), ``X_des`` (..., 2)); float or AutoDiffXd. Coriolis
    terms are in the plant but not compensated (ERRATA).

    Raises
    ------
    ValueError
        At a singular configuration (theta2 = 0 or 180 deg), naming it.
    """
    x = as_array(x, "state (theta1, theta2, theta1_dot, theta2_dot) [rad, rad/s]", last_dim=4)
    X_des = as_array(X_des, "desired_position (x, y) [m]", last_dim=2)
    check_nonsingular(
        x[..., Q], p.lengths, where="operational-space controller", tol=SINGULAR_MARGIN
    )
    T = operational_space_torque(
        x[..., 0], x[..., 1], x[..., 2], x[..., 3], X_des[..., 0], X_des[..., 1],
        float(p.lengths[1]), p.dynamics_constants(), P, D,
    )  # fmt: skip
    return np.stack(np.broadcast_arrays(*T[:2]), -1)


def resolve_with_limit(T, method: str, tau_max: float, mode: str) -> np.ndarray:
    """Actuator torques for joint torques ``T`` with the papers' actuator limit.

    Parameters
    ----------
    T : array_like, shape (..., 2)
        Desired joint torques, Nm.
    method : {"two_norm", "infinity_norm"}
        Redundancy resolution (equal limits, so the weights are equal).
    tau_max : float or array_like, shape (...)
        Actuator limit, Nm (one per arm allowed).
    mode : {"none", "loop", "exact"}
        ``"none"``: actuator_lim = 1, no limit. ``"loop"``: actuator_lim = 2 as the paper,
        ``T (1 - 0.001 j)`` for the first j that respects the limit. ``"exact"``: the largest
        scaling ``min(1, tau_max / max |tau|)`` (the resolvers are homogeneous).
    """
    resolver = rr.resolver_method(
        method, "resolve_with_limit", arm_controller="operational_space"
    ).joint_torques
    w = (1.0, 1.0, 1.0)
    tau = resolver(T, w)
    if mode == "none":
        return tau
    if mode not in ("loop", "exact"):
        raise ValueError(
            f"resolve_with_limit: mode must be 'none', 'loop' or 'exact'; got {mode!r}"
        )
    return limit_torques(tau, np.asarray(tau_max, dtype=float), mode)


def limit_torques(tau, tau_max: np.ndarray, mode: str) -> np.ndarray:
    """The limit of :func:`resolve_with_limit` (``mode`` ``"loop"`` or ``"exact"``) on resolved ``tau``.

    ``tau`` (..., 3) float or AutoDiffXd, ``tau_max`` a float array (Nm) broadcasting with
    ``tau[..., 0]``.
    """
    tv = tau if tau.dtype != object else values_of(tau)
    if mode == "exact":
        # float or AutoDiffXd: the largest |tau_i| (by value) carries the derivative
        k = np.argmax(np.abs(tv), axis=-1)
        peak = np.abs(np.take_along_axis(tau, k[..., None], axis=-1)[..., 0])
        peak_v = peak if peak.dtype != object else values_of(peak)
        s = np.where(tau_max < peak_v, tau_max / np.where(peak_v > 0, peak, 1.0), 1.0)
    else:
        # smallest j with peak (1 - 0.001 j) <= tau_max (the loop tests the resolved torques);
        # j is a step count, piecewise constant in T
        peak = np.max(np.abs(tv), axis=-1)
        j = np.where(
            peak > tau_max,
            np.ceil((1.0 - tau_max / np.maximum(peak, 1e-300)) / SCALING_STEP - 1e-9),
            0.0,
        )
        s = np.maximum(1.0 - SCALING_STEP * j, 0.0)
    return tau * s[..., None]


def limit_torques_one(t1, t2, t3, tau_max: float, mode: str):
    """:func:`limit_torques` of one arm's float torques: ``(tau1, tau2, tau3)``, the same operations."""
    if mode == "none":
        return t1, t2, t3
    peak = max(abs(t1), abs(t2), abs(t3))  # the largest |tau_i|: argmax then abs in limit_torques
    if mode == "exact":
        s = tau_max / peak if tau_max < peak else 1.0
    else:
        j = (
            np.ceil((1.0 - tau_max / max(peak, 1e-300)) / SCALING_STEP - 1e-9)
            if peak > tau_max
            else 0.0
        )
        s = max(1.0 - SCALING_STEP * j, 0.0)
    return t1 * s, t2 * s, t3 * s


def nonsingular_or_raise(x, lengths, where: str, tol: float) -> None:
    """:func:`~powerassist.systems.arm.arm_kinematics.check_nonsingular` of ``x[..., Q]`` for finite
    float states ``x`` (..., 4) that need no conversion: the same tests, its error when one fails."""
    q = x[..., Q]
    if (np.abs(q) > MAX_JOINT_ANGLE).any() or (np.abs(np.sin(q[..., 1])) < tol).any():
        check_nonsingular(q, lengths, where=where, tol=tol)


def nonsingular_one_or_raise(q1: float, q2: float, lengths, where: str, tol: float) -> None:
    """:func:`nonsingular_or_raise` of one arm's float joint angles (rad)."""
    if abs(q1) > MAX_JOINT_ANGLE or abs(q2) > MAX_JOINT_ANGLE or abs(np.sin(q2)) < tol:
        check_nonsingular(np.array([q1, q2]), lengths, where=where, tol=tol)


def max_force_activations(
    x, X_des, p: TwoLinkArmParameters, P: float, D: float, method: str, limits: rr.MuscleLimits
):
    """NLPDC paper controller: muscle activations (N) for PDC or NLPDC, eqs. (19)-(20).

    ``F^v = P (X_des - X) - D Xdot`` (19); the equivalent end-effector force that also carries the
    inertia compensation of Fig. 6 is ``F_eq = J^-T I(q) J^-1 (F^v - Jdot qdot)`` (ERRATA); its
    direction selects the maximum-force activations (Tab. I), scaled by ``|F_eq| / |F^max|`` (20).

    Parameters
    ----------
    x : array_like, shape (N, 4) or (4,)
        Arm states.
    X_des : array_like, shape (N, 2) or (2,)
        Targets, m.

    Returns
    -------
    activations : numpy.ndarray, shape (N, 6)
    F_eq : numpy.ndarray, shape (N, 2)
    """
    from powerassist.systems.arm import arm_jit

    x = np.atleast_2d(as_array(x, "state [rad, rad/s]", last_dim=4))
    check_nonsingular(x[:, Q], p.lengths, where=f"{method} arm controller", tol=SINGULAR_MARGIN)
    X_des = np.broadcast_to(as_array(X_des, "desired_position [m]", last_dim=2), (len(x), 2))
    if x.dtype == object or X_des.dtype == object:  # AutoDiffXd: the vectorised functions
        return _max_force_activations_vectorised(x, X_des, p, P, D, method, limits)
    return arm_jit.max_force_activations(method, x, X_des, p, (P, D), limits)


def _max_force_activations_vectorised(x, X_des, p, P, D, method, limits):
    """Eqs. (19)-(20) through the general, vectorised resolution functions (float or AutoDiffXd).

    The AutoDiffXd path of :func:`max_force_activations`; the same equations as the compiled
    kernels (tests/diagrams/test_arm_batch.py compares them to 1e-11).
    """
    q = x[:, Q]
    F_eq = end_effector_force(operational_space_pd(x, X_des, p, P, D), q, p.lengths)
    theta = np.arctan2(F_eq[:, 1], F_eq[:, 0])
    entry = rr.resolver_method(method, "max_force_activations", arm_controller="max_force")
    act = entry.activations(theta, q, limits, p.lengths)
    F_max = end_effector_force(
        rr.activations_to_torques(act, limits.moment_arm) @ rr.TRANSMISSION.T, q, p.lengths
    )
    scale = np.sqrt(np.sum(F_eq * F_eq, axis=-1) / np.sum(F_max * F_max, axis=-1))
    return act * scale[:, None], F_eq
