"""Controller math for the two-link arm papers, vectorised over many arms.

References
----------
Infinity-norm paper eq. (17) (operational-space PD with inertia linearisation) and the
actuator-limit scaling of Sec. V; NLPDC paper eqs. (19)-(20) with the equivalent-force reading
of ERRATA.
"""

from __future__ import annotations

import numpy as np

from powerassist.systems.arm.arm_dynamics import (
    TwoLinkArmParameters,
    forward_kinematics,
    jacobian_dot_qdot,
    mass_matrix,
)
from powerassist.systems.arm.arm_kinematics import check_nonsingular, jacobian
from powerassist.systems.redundancy import resolution as rr

#: Step of the papers' scaling loop: T_inp (1 - 0.001 j), j = 0, 1, ...
SCALING_STEP = 1e-3

#: The closed-loop controllers stop (ValueError) when |sin theta2| falls below this: within
#: 0.06 deg of a singular configuration the commanded torques grow without bound, and an
#: integrator would only fail later with a less clear message.
SINGULAR_MARGIN = 1e-3


def _solve2(A, b):
    det = A[..., 0, 0] * A[..., 1, 1] - A[..., 0, 1] * A[..., 1, 0]
    return np.stack(
        [
            (A[..., 1, 1] * b[..., 0] - A[..., 0, 1] * b[..., 1]) / det,
            (-A[..., 1, 0] * b[..., 0] + A[..., 0, 0] * b[..., 1]) / det,
        ],
        -1,
    )


def end_effector_state(x, p: TwoLinkArmParameters):
    """``(q, qd, X, Xdot, J)`` from plant states ``x`` of shape ``(..., 4)``."""
    q, qd = x[..., :2], x[..., 2:]
    J = jacobian(q, p.lengths)
    return q, qd, forward_kinematics(q, p.lengths), np.einsum("...ij,...j->...i", J, qd), J


def operational_space_pd(x, X_des, p: TwoLinkArmParameters, P: float, D: float) -> np.ndarray:
    """Joint torques of eq. (17): ``T = I(q) J^-1 (P (X_des - X) - D Xdot - Jdot qdot)`` (Nm).

    Coriolis terms are in the plant but not compensated (ERRATA).

    Raises
    ------
    ValueError
        At a singular configuration (theta2 = 0 or 180 deg), naming it.
    """
    q, qd, X, Xd, J = end_effector_state(x, p)
    check_nonsingular(q, p.lengths, where="operational-space controller", tol=SINGULAR_MARGIN)
    a = P * (X_des - X) - D * Xd - jacobian_dot_qdot(q, qd, p.lengths)
    return np.einsum("...ij,...j->...i", mass_matrix(q, p), _solve2(J, a))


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
    resolver = {"two_norm": rr.two_norm_torques, "infinity_norm": rr.infinity_norm_torques}[method]
    w = (1.0, 1.0, 1.0)
    tau = resolver(T, w)
    if mode == "none":
        return tau
    peak = np.max(np.abs(tau), axis=-1)
    tau_max = np.asarray(tau_max, dtype=float)
    if mode == "exact":
        s = np.minimum(1.0, tau_max / np.maximum(peak, 1e-300))
    elif mode == "loop":
        # smallest j with peak (1 - 0.001 j) <= tau_max (the loop tests the resolved torques)
        j = np.where(
            peak > tau_max,
            np.ceil((1.0 - tau_max / np.maximum(peak, 1e-300)) / SCALING_STEP - 1e-9),
            0.0,
        )
        s = np.maximum(1.0 - SCALING_STEP * j, 0.0)
    else:
        raise ValueError(
            f"resolve_with_limit: mode must be 'none', 'loop' or 'exact'; got {mode!r}"
        )
    return tau * s[..., None]


def _ray_activations(theta, q, lengths, limits: rr.MuscleLimits, method: str):
    """Maximum-force activations for directions ``theta`` (N,) at configurations ``q`` (N, 2).

    The ensemble fast path of :func:`redundancy.pdc_activations` and
    :func:`redundancy.nlpdc_activations` (same equations: Tab. 5.2 / Tab. 5.3 with (5.57)-(5.62)),
    for float arrays, without per-call validation (the callers check configurations once).
    Tested equal to the general functions. Returns activations (N, 6) and the force they give
    (N, 2).
    """
    l1, l2 = lengths
    s1, c1 = np.sin(q[:, 0]), np.cos(q[:, 0])
    s12, c12 = np.sin(q[:, 0] + q[:, 1]), np.cos(q[:, 0] + q[:, 1])
    a, b = -l1 * s1 - l2 * s12, -l2 * s12
    c, d = l1 * c1 + l2 * c12, l2 * c12
    det = a * d - b * c
    V = rr.vertex_activations(limits)  # (6, 6)
    Tv = rr.activations_to_torques(V, limits.moment_arm) @ rr.TRANSMISSION.T  # (6, 2), constant
    Fx = (d[:, None] * Tv[:, 0] - c[:, None] * Tv[:, 1]) / det[:, None]
    Fy = (-b[:, None] * Tv[:, 0] + a[:, None] * Tv[:, 1]) / det[:, None]
    ang = np.mod(np.arctan2(Fy, Fx), 2 * np.pi)
    sg = np.sign(np.sin(q[:, 1]))[:, None]
    dist = np.mod(sg * (theta[:, None] - ang), 2 * np.pi)
    span = np.mod(sg * (np.roll(ang, -1, axis=1) - ang), 2 * np.pi)
    inside = dist < span
    k = np.where(inside.any(axis=1), np.argmax(inside, axis=1), np.argmin(dist - span, axis=1))
    rows = np.arange(len(k))
    kn = (k + 1) % 6
    if method == "pdc":
        frac = dist[rows, k] / span[rows, k]
        act = V[k] + (V[kn] - V[k]) * frac[:, None]
        F = np.stack(
            [
                Fx[rows, k] + frac * (Fx[rows, kn] - Fx[rows, k]),
                Fy[rows, k] + frac * (Fy[rows, kn] - Fy[rows, k]),
            ],
            -1,
        )
        return act, F
    ct, st = np.cos(theta), np.sin(theta)
    b1, b2 = a * ct + c * st, b * ct + d * st
    e1, e2, e3 = limits.e
    f1, f2, f3 = limits.f
    value = np.select(
        [k == 0, k == 1, k == 2, k == 3, k == 4],
        [
            (-f1 - e2) * b1 / np.where(k == 0, b2 - b1, 1.0) - f1,  # (5.58)
            (f1 + f3) * b2 / np.where(k == 1, b1, 1.0) - f3,  # (5.59)
            (f2 + f3) * b1 / np.where(k == 2, b2, 1.0) - f3,  # (5.60)
            (e1 + f2) * b1 / np.where(k == 3, b2 - b1, 1.0) + e1,  # (5.61)
            (-e1 - e3) * b2 / np.where(k == 4, b1, 1.0) + e3,  # (5.62)
        ],
        (-e2 - e3) * b1 / np.where(k == 5, b2, 1.0) + e3,  # (5.57)
    )
    act = V[k].copy()
    pair = np.array([2, 1, 0, 2, 1, 0])[k]
    act[rows, 2 * pair] = np.maximum(-value, 0.0)
    act[rows, 2 * pair + 1] = np.maximum(value, 0.0)
    T = rr.activations_to_torques(act, limits.moment_arm) @ rr.TRANSMISSION.T
    F = np.stack([(d * T[:, 0] - c * T[:, 1]) / det, (-b * T[:, 0] + a * T[:, 1]) / det], -1)
    return act, F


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
    x = np.atleast_2d(np.asarray(x, dtype=float))
    q, qd, X, Xd, J = end_effector_state(x, p)
    check_nonsingular(q, p.lengths, where=f"{method} arm controller", tol=SINGULAR_MARGIN)
    Fv = P * (np.broadcast_to(X_des, X.shape) - X) - D * Xd
    T = np.einsum(
        "...ij,...j->...i", mass_matrix(q, p), _solve2(J, Fv - jacobian_dot_qdot(q, qd, p.lengths))
    )
    F_eq = _solve2(np.swapaxes(J, -1, -2), T)
    mag = np.hypot(F_eq[:, 0], F_eq[:, 1])
    theta = np.arctan2(F_eq[:, 1], F_eq[:, 0])
    act_max, F_max = _ray_activations(theta, q, p.lengths, limits, method)
    scale = mag / np.maximum(np.hypot(F_max[:, 0], F_max[:, 1]), 1e-300)
    return act_max * scale[:, None], F_eq
