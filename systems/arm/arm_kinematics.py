"""Planar two-link arm kinematics and statics (thesis eqs. (5.9)-(5.12), (5.28)-(5.30)).

Plain, vectorised numpy functions: every function accepts arrays of float or of AutoDiffXd,
with any leading batch shape.

The equations themselves are the *kernels* (``*_entries``, ``solve_2x2``,
``solve_2x2_transpose``): plain functions of scalars that work alike on floats, numpy arrays of
float or AutoDiffXd (elementwise) and, compiled by numba, inside the per-arm integrator of
:mod:`powerassist.systems.arm.arm_jit`. Every other form (these numpy functions, the Drake systems,
the batch) calls them; the FMU's C copy is pinned to them by ``tests/systems/arm/test_arm_fmu_pinned.py``.

References
----------
Salvucci, "Power Assist Robot Design Inspired by Biological Control and Actuation Mechanisms",
PhD thesis, Univ. of Tokyo, 2011, Sec. 5.3, eqs. (5.9)-(5.12) and (5.28)-(5.30).
"""

from __future__ import annotations

import numpy as np

from powerassist.core.validation import as_array, positive, values_of

#: Transmission matrix ``A`` of eq. (5.30): joint torques ``T = A tau``.
TRANSMISSION = np.array([[1.0, 0.0, 1.0], [0.0, 1.0, 1.0]])

#: Null-space direction of ``TRANSMISSION``: ``A @ NULL_DIRECTION == 0``.
NULL_DIRECTION = np.array([-1.0, -1.0, 1.0])

#: A configuration with ``|sin(theta2)|`` below this is treated as singular (``det J = l1 l2 sin
#: theta2``); there the end-effector force is not determined by the joint torques.
SINGULAR_SIN_TOL = 1e-9

#: The near-singularity threshold on ``|sin(theta2)|`` (0.057 deg from theta2 = 0 or 180 deg).
#: Below it PDC (thesis Tab. 5.2) and the closed-loop controllers refuse the configuration:
#: PDC's force leaves the desired direction by a factor that grows like ``0.7 / |sin theta2|``
#: (measured against the exact maximum force of NLPDC, LP and the infinity norm: 7x at
#: theta2 = 0.1 rad, 700x at 1e-3 rad, 3.6e8x at 2e-9 rad, where it gives 1e9 N for 300 N),
#: and the controllers' torques ``I J^-1 (...)`` grow without bound. NLPDC, LP, the 2-norm and
#: the infinity norm solve for the direction exactly and stay accurate down to
#: :data:`SINGULAR_SIN_TOL`.
NEAR_SINGULAR_SIN_TOL = 1e-3

#: Largest accepted ``|theta1|``, ``|theta2|`` (rad). Beyond ~1e15 rad the spacing of doubles
#: exceeds 2 pi and ``theta1 + theta2`` loses ``theta2`` entirely (``max_force`` returned inf
#: or NaN at theta1 = 1e300); 1e6 rad keeps theta2 to 1e-10 rad.
MAX_JOINT_ANGLE = 1e6


def check_num_arms(num_arms, where: str) -> int:
    """``num_arms`` as an int >= 1; ``ValueError`` naming ``where``, the value and the range."""
    ok = isinstance(num_arms, (int, np.integer)) and not isinstance(num_arms, bool)
    if not ok or num_arms < 1:
        raise ValueError(f"{where}: num_arms must be an integer >= 1; got {num_arms!r}")
    return int(num_arms)


# --------------------------------------------------------------------------------------------
# Kernels: scalars (or arrays elementwise), no validation, no numpy calls beyond ufuncs
# --------------------------------------------------------------------------------------------
def kinematics_entries(q1, q2, w1, w2, l1, l2):
    """Position, Jacobian and ``Jdot qd`` of the end effector from one evaluation of sin/cos.

    Returns ``(x, y, a, b, c, d, jd0, jd1)``: the position ``(x, y)`` in m, ``J(q) = [[a, b],
    [c, d]]`` of eq. (5.12) in m, and ``Jdot(q, qd) qd = (jd0, jd1)`` in m/s^2, for joint angles
    ``(q1, q2)`` (rad) and velocities ``(w1, w2)`` (rad/s).
    """
    s1, c1 = np.sin(q1), np.cos(q1)
    s12, c12 = np.sin(q1 + q2), np.cos(q1 + q2)
    w12 = w1 + w2
    return (
        l1 * c1 + l2 * c12,
        l1 * s1 + l2 * s12,
        -l1 * s1 - l2 * s12,
        -l2 * s12,
        l1 * c1 + l2 * c12,
        l2 * c12,
        -l1 * c1 * w1 * w1 - l2 * c12 * w12 * w12,
        -l1 * s1 * w1 * w1 - l2 * s12 * w12 * w12,
    )


def jacobian_entries(q1, q2, l1, l2):
    """``J(q) = [[a, b], [c, d]]`` of the end-effector position, eq. (5.12), in m."""
    return kinematics_entries(q1, q2, 0.0, 0.0, l1, l2)[2:6]


def position_entries(q1, q2, l1, l2):
    """End-effector position ``(x, y)`` in m (forward kinematics)."""
    return kinematics_entries(q1, q2, 0.0, 0.0, l1, l2)[0:2]


def jacobian_dot_qdot_entries(q1, q2, w1, w2, l1, l2):
    """``Jdot(q, qd) qd`` in m/s^2: the velocity-product part of the end-effector acceleration."""
    return kinematics_entries(q1, q2, w1, w2, l1, l2)[6:8]


def solve_2x2(a, b, c, d, v0, v1):
    """``[[a, b], [c, d]]^-1 (v0, v1)`` by Cramer's rule (e.g. ``J^-1 v``)."""
    det = a * d - b * c
    return (d * v0 - b * v1) / det, (-c * v0 + a * v1) / det


def solve_2x2_transpose(a, b, c, d, v0, v1):
    """``[[a, b], [c, d]]^-T (v0, v1)`` (e.g. ``F = J^-T T``, eq. (5.11))."""
    det = a * d - b * c
    return (d * v0 - c * v1) / det, (-b * v0 + a * v1) / det


def actuator_to_joint_torque_entries(tau1, tau2, tau3):
    """``T = A tau``: ``(tau1 + tau3, tau2 + tau3)``, eqs. (5.9)-(5.10), Nm."""
    return tau1 + tau3, tau2 + tau3


def check_lengths(lengths) -> np.ndarray:
    """Return the link lengths ``(l1, l2)`` in m as a float array, checked positive."""
    return positive(lengths, "link lengths (l1, l2) [m]", size=2)


def check_in_workspace(X, lengths=(1.0, 1.0), where: str = "") -> None:
    """Raise ``ValueError`` naming the first target ``X`` (``(N, 2)``, m) outside the workspace.

    The workspace of the two-link arm is the annulus ``|l1 - l2| <= |X| <= l1 + l2``.
    """
    X = np.atleast_2d(np.asarray(X, dtype=float))
    l1, l2 = lengths
    r = np.hypot(X[:, 0], X[:, 1])
    bad = (r > l1 + l2) | (r < abs(l1 - l2))
    if bad.any():
        k = int(np.argmax(bad))
        raise ValueError(
            f"{where}: target {k} at ({X[k, 0]:.4g}, {X[k, 1]:.4g}) m is outside the workspace "
            f"({abs(l1 - l2):g} <= |X| <= {l1 + l2:g} m)"
        )


def check_nonsingular(
    q, lengths=(1.0, 1.0), where: str = "", tol: float = SINGULAR_SIN_TOL, why: str = ""
) -> np.ndarray:
    """Raise ``ValueError`` if any configuration ``q`` is singular (theta2 = 0 or 180 deg).

    Also refuses joint angles beyond :data:`MAX_JOINT_ANGLE` (round-off loses theta2).

    Parameters
    ----------
    q : array_like, shape (..., 2)
        Joint angles (theta1, theta2) in rad.
    lengths : array_like, shape (2,)
        Link lengths (l1, l2) in m.
    where : str
        Context for the error message (e.g. ``"PDC resolver"``).
    tol : float
        Threshold on ``|sin theta2|`` (default :data:`SINGULAR_SIN_TOL`; see also
        :data:`NEAR_SINGULAR_SIN_TOL`).
    why : str
        Why the threshold applies, appended to the message (default: the Jacobian's
        singularity).

    Returns
    -------
    numpy.ndarray
        ``q`` as an array.
    """
    q = as_array(q, "joint_position (theta1, theta2) [rad]", last_dim=2)
    check_lengths(lengths)
    prefix = f"{where}: " if where else ""
    qv = values_of(q)
    big = np.abs(qv) > MAX_JOINT_ANGLE
    if big.any():
        v = qv.ravel()[int(np.argmax(big.ravel()))]
        raise ValueError(
            f"{prefix}joint_position (theta1, theta2) must lie in [-{MAX_JOINT_ANGLE:g}, "
            f"{MAX_JOINT_ANGLE:g}] rad; got {v:.6g} rad (beyond it round-off loses theta2 "
            "in theta1 + theta2)"
        )
    s2 = np.sin(qv[..., 1])
    bad = np.abs(s2) < tol
    if bad.any():
        qb = qv.reshape(-1, 2)[int(np.argmax(bad.ravel()))]
        reason = why or (
            "theta2 = 0 or 180 deg makes the Jacobian singular, so the end-effector force is "
            "not determined by the joint torques"
        )
        raise ValueError(
            f"{prefix}singular arm configuration theta = ({np.degrees(qb[0]):.6g}, "
            f"{np.degrees(qb[1]):.6g}) deg: |sin theta2| = {abs(np.sin(qb[1])):.3g} < "
            f"{tol:.3g}; {reason}"
        )
    return q


def jacobian(q, lengths=(1.0, 1.0)) -> np.ndarray:
    """Jacobian ``J(q)`` of the end-effector position, eq. (5.12).

    Parameters
    ----------
    q : array_like, shape (..., 2)
        Joint angles (theta1, theta2) in rad.
    lengths : array_like, shape (2,)
        Link lengths (l1, l2) in m.

    Returns
    -------
    numpy.ndarray, shape (..., 2, 2)
        ``[[a, b], [c, d]]`` in m.
    """
    q = as_array(q, "joint_position (theta1, theta2) [rad]", last_dim=2)
    l1, l2 = check_lengths(lengths)
    a, b, c, d = jacobian_entries(q[..., 0], q[..., 1], l1, l2)
    return np.stack([np.stack([a, b], axis=-1), np.stack([c, d], axis=-1)], axis=-2)


def direction_vector(theta_f) -> np.ndarray:
    """Unit vector ``(cos theta_f, sin theta_f)``, shape ``(..., 2)``, for angles in rad."""
    theta_f = as_array(theta_f, "force_direction theta_f [rad]")
    return np.stack([np.cos(theta_f), np.sin(theta_f)], axis=-1)


def joint_torque_direction(theta_f, q, lengths=(1.0, 1.0)) -> np.ndarray:
    """``b(theta_f, q) = J(q)^T (cos theta_f, sin theta_f)``, eq. (5.36), shape ``(..., 2)``.

    The joint torques that produce a force of magnitude ``F`` in direction ``theta_f`` are
    ``T = F b``.
    """
    J = jacobian(q, lengths)
    u = direction_vector(theta_f)
    return np.einsum("...ji,...j->...i", J, u)


def end_effector_force(joint_torque, q, lengths=(1.0, 1.0)) -> np.ndarray:
    """End-effector force ``F = J(q)^-T T`` (eq. (5.11)) in N for joint torques ``T`` in Nm.

    Raises
    ------
    ValueError
        If ``q`` is singular, or the inputs are not finite or mis-shaped.
    """
    T = as_array(joint_torque, "joint_torque (T1, T2) [Nm]", last_dim=2)
    q = check_nonsingular(q, lengths, where="end_effector_force")
    J = jacobian(q, lengths)
    a, b, c, d = J[..., 0, 0], J[..., 0, 1], J[..., 1, 0], J[..., 1, 1]
    return np.stack(solve_2x2_transpose(a, b, c, d, T[..., 0], T[..., 1]), axis=-1)


def joint_torque_from_actuators(actuator_torque) -> np.ndarray:
    """Joint torques ``T = A tau`` (eqs. (5.9)-(5.10)) for actuator torques ``(tau1, tau2, tau3)``."""
    tau = as_array(actuator_torque, "actuator_torque (tau1, tau2, tau3) [Nm]", last_dim=3)
    return np.stack(
        actuator_to_joint_torque_entries(tau[..., 0], tau[..., 1], tau[..., 2]), axis=-1
    )


def check_elbow(elbow):
    """``elbow`` if it is +1 or -1 (the branch of :func:`inverse_kinematics`), else ValueError."""
    if elbow not in (1, -1):
        raise ValueError(f"inverse_kinematics: elbow must be +1 or -1; got {elbow!r}")
    return elbow


def inverse_kinematics(X, lengths=(1.0, 1.0), elbow: float = 1.0):
    """Joint angles (rad) for end-effector ``X`` (m, shape ``(..., 2)``); ``elbow`` +1 or -1 picks the branch."""
    X = as_array(X, "inverse_kinematics: X [m]", last_dim=2)
    check_elbow(elbow)
    l1, l2 = check_lengths(lengths)
    return np.stack(inverse_kinematics_entries(X, X[..., 0], X[..., 1], l1, l2, elbow), -1)


def inverse_kinematics_entries(X, x, y, l1, l2, elbow):
    """Kernel of :func:`inverse_kinematics`: ``(theta1, theta2)`` (rad) of checked inputs.

    ``(x, y)`` the target ``X`` (m; ``X`` only names it in the error), ``l1, l2`` checked
    lengths (m), ``elbow`` +1 or -1. ``ValueError`` if the target is outside the workspace.
    """
    c2 = (x * x + y * y - l1 * l1 - l2 * l2) / (2 * l1 * l2)
    if np.any(np.abs(c2) > 1):
        raise ValueError(f"inverse_kinematics: target {X} is outside the workspace")
    t2 = elbow * np.arccos(c2)
    t1 = np.arctan2(y, x) - np.arctan2(l2 * np.sin(t2), l1 + l2 * np.cos(t2))
    return t1, t2
