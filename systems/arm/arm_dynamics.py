"""Dynamics of the planar two-link arm of both papers (horizontal plane, no gravity, no friction).

Vectorised numpy functions over any number of arms: ``q`` and ``qd`` of shape ``(..., 2)``.

References
----------
Salvucci & Koseki, infinity-norm paper and NLPDC paper, Table I/II and Sec. V; ERRATA
("Modelling choices that reproduce the published numbers").
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from powerassist.core.validation import as_array, positive


@dataclass(frozen=True)
class TwoLinkArmParameters:
    """Link parameters of the papers' arm (both papers, Table I / Table II).

    Attributes are per link (1, 2). The moment of inertia is about the link's centre of mass:
    5/3 kg m^2 exactly (ERRATA: the papers print 1.67, which gives 0.7689 Nm instead of 0.7681).
    """

    lengths: tuple[float, float] = (1.0, 1.0)  # m
    masses: tuple[float, float] = (5.0, 5.0)  # kg
    com: tuple[float, float] = (0.5, 0.5)  # m from the proximal joint
    inertias: tuple[float, float] = (5.0 / 3.0, 5.0 / 3.0)  # kg m^2 about the COM
    joint_damping: tuple[float, float] = (
        0.0,
        0.0,
    )  # N m s/rad; the papers have none (thesis Tab. E.1: 0.01)

    def __post_init__(self):
        positive(self.lengths, "TwoLinkArmParameters.lengths [m]", 2)
        positive(self.masses, "TwoLinkArmParameters.masses [kg]", 2)
        positive(self.com, "TwoLinkArmParameters.com [m]", 2)
        positive(
            self.inertias,
            "TwoLinkArmParameters.inertias [kg m^2] (a negative inertia is not physical)",
            2,
        )


def mass_matrix(q, p: TwoLinkArmParameters) -> np.ndarray:
    """Joint-space inertia ``M(q)`` (kg m^2), shape ``(..., 2, 2)``, with the parallel-axis terms."""
    q = as_array(q, "joint_position (theta1, theta2) [rad]", last_dim=2)
    (m1, m2), (l1, _), (c1, c2), (I1, I2) = p.masses, p.lengths, p.com, p.inertias
    c = np.cos(q[..., 1])
    M11 = I1 + I2 + m1 * c1**2 + m2 * (l1**2 + c2**2 + 2 * l1 * c2 * c)
    M12 = I2 + m2 * (c2**2 + l1 * c2 * c)
    M22 = np.full_like(M11, I2 + m2 * c2**2)
    return np.stack([np.stack([M11, M12], -1), np.stack([M12, M22], -1)], -2)


def bias_torque(q, qd, p: TwoLinkArmParameters) -> np.ndarray:
    """Coriolis and centrifugal torques ``C(q, qd) qd`` (Nm), shape ``(..., 2)``."""
    q = as_array(q, "joint_position [rad]", last_dim=2)
    qd = as_array(qd, "joint_velocity [rad/s]", last_dim=2)
    h = -p.masses[1] * p.lengths[0] * p.com[1] * np.sin(q[..., 1])
    return np.stack([h * (2 * qd[..., 0] * qd[..., 1] + qd[..., 1] ** 2), -h * qd[..., 0] ** 2], -1)


def forward_dynamics(q, qd, T, p: TwoLinkArmParameters) -> np.ndarray:
    """Joint accelerations ``M^-1 (T - C qd)`` (rad/s^2), shape ``(..., 2)``."""
    M = mass_matrix(q, p)
    rhs = (
        as_array(T, "joint_torque [Nm]", last_dim=2)
        - bias_torque(q, qd, p)
        - np.asarray(p.joint_damping) * qd
    )
    det = M[..., 0, 0] * M[..., 1, 1] - M[..., 0, 1] ** 2
    a1 = (M[..., 1, 1] * rhs[..., 0] - M[..., 0, 1] * rhs[..., 1]) / det
    a2 = (-M[..., 0, 1] * rhs[..., 0] + M[..., 0, 0] * rhs[..., 1]) / det
    return np.stack([a1, a2], -1)


def forward_kinematics(q, lengths) -> np.ndarray:
    """End-effector position ``X`` (m), shape ``(..., 2)``."""
    q = as_array(q, "joint_position [rad]", last_dim=2)
    l1, l2 = lengths
    t12 = q[..., 0] + q[..., 1]
    return np.stack(
        [l1 * np.cos(q[..., 0]) + l2 * np.cos(t12), l1 * np.sin(q[..., 0]) + l2 * np.sin(t12)], -1
    )


def jacobian_dot_qdot(q, qd, lengths) -> np.ndarray:
    """``Jdot(q, qd) qd`` (m/s^2): the velocity-product part of the end-effector acceleration."""
    l1, l2 = lengths
    t12 = q[..., 0] + q[..., 1]
    w1, w12 = qd[..., 0], qd[..., 0] + qd[..., 1]
    return np.stack(
        [
            -l1 * np.cos(q[..., 0]) * w1**2 - l2 * np.cos(t12) * w12**2,
            -l1 * np.sin(q[..., 0]) * w1**2 - l2 * np.sin(t12) * w12**2,
        ],
        -1,
    )
