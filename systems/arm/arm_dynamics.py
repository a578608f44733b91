"""Dynamics of the planar two-link arm of both papers (horizontal plane, no gravity, no friction).

Vectorised numpy functions over any number of arms: ``q`` and ``qd`` of shape ``(..., 2)``,
float or AutoDiffXd. The equations are written once, as the kernels ``mass_matrix_entries``,
``bias_torque_entries`` and ``joint_accelerations`` (scalars or arrays elementwise); these numpy
functions, :class:`~powerassist.systems.arm.two_link_arm_plant.TwoLinkArmPlant` (float and
AutoDiffXd) and the compiled batch (:mod:`powerassist.systems.arm.arm_jit`) call them, and the
arm FMU's C model is pinned to them at random points by ``tests/systems/arm/test_arm_fmu_pinned.py``.

References
----------
Salvucci & Koseki, infinity-norm paper and NLPDC paper, Table I/II and Sec. V; ERRATA
("Modelling choices that reproduce the published numbers").
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from powerassist.core.validation import as_array, positive
from powerassist.systems.arm.arm_kinematics import (
    jacobian_dot_qdot_entries,
    position_entries,
)

#: The plant state of one arm, in this order (rad, rad, rad/s, rad/s).
STATE_NAMES = ("theta1", "theta2", "theta1_dot", "theta2_dot")

#: The joint angles ``q`` and the joint velocities ``qd`` in a state ``x``: ``x[..., Q]``.
Q, QD = slice(0, 2), slice(2, 4)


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
        b = as_array(self.joint_damping, "TwoLinkArmParameters.joint_damping [N m s/rad]")
        if b.shape != (2,) or (b < 0).any():
            raise ValueError(
                "TwoLinkArmParameters.joint_damping [N m s/rad] must be 2 numbers >= 0; "
                f"got {self.joint_damping!r}"
            )

    def dynamics_constants(self) -> tuple[float, ...]:
        """``(l1, m1, m2, c1, c2, I1, I2, b1, b2)``: the constants of the dynamics kernels."""
        return (
            float(self.lengths[0]),
            *(float(v) for v in self.masses),
            *(float(v) for v in self.com),
            *(float(v) for v in self.inertias),
            *(float(v) for v in self.joint_damping),
        )


# --------------------------------------------------------------------------------------------
# Kernels (scalars, or arrays elementwise; float or AutoDiffXd; compiled by numba in arm_jit)
# --------------------------------------------------------------------------------------------
def mass_matrix_entries(q2, dyn):
    """``(M11, M12, M22)`` of the joint-space inertia (kg m^2), parallel-axis terms included.

    ``dyn`` is :meth:`TwoLinkArmParameters.dynamics_constants` ``(l1, m1, m2, c1, c2, I1, I2,
    b1, b2)`` (a tuple or an array).
    """
    l1, m1, m2, c1, c2, I1, I2 = dyn[0], dyn[1], dyn[2], dyn[3], dyn[4], dyn[5], dyn[6]
    c = np.cos(q2)
    M11 = I1 + I2 + m1 * c1 * c1 + m2 * (l1 * l1 + c2 * c2 + 2 * l1 * c2 * c)
    M12 = I2 + m2 * (c2 * c2 + l1 * c2 * c)
    M22 = I2 + m2 * c2 * c2 + 0.0 * c  # the same shape and type as the others
    return M11, M12, M22


def bias_torque_entries(q2, w1, w2, dyn):
    """Coriolis and centrifugal torques ``C(q, qd) qd`` (Nm), ``h = -m2 l1 c2 sin q2``."""
    h = -dyn[2] * dyn[0] * dyn[4] * np.sin(q2)
    return h * (2 * w1 * w2 + w2 * w2), -h * w1 * w1


def joint_accelerations(q2, w1, w2, T1, T2, dyn):
    """``qdd = M(q)^-1 (T - C(q, qd) qd - b qd)`` (rad/s^2): the arm's equations of motion."""
    M11, M12, M22 = mass_matrix_entries(q2, dyn)
    C1, C2 = bias_torque_entries(q2, w1, w2, dyn)
    r1 = T1 - C1 - dyn[7] * w1
    r2 = T2 - C2 - dyn[8] * w2
    det = M11 * M22 - M12 * M12
    return (M22 * r1 - M12 * r2) / det, (-M12 * r1 + M11 * r2) / det


def mass_matrix(q, p: TwoLinkArmParameters) -> np.ndarray:
    """Joint-space inertia ``M(q)`` (kg m^2), shape ``(..., 2, 2)``, with the parallel-axis terms."""
    q = as_array(q, "joint_position (theta1, theta2) [rad]", last_dim=2)
    M11, M12, M22 = mass_matrix_entries(q[..., 1], p.dynamics_constants())
    return np.stack([np.stack([M11, M12], -1), np.stack([M12, M22], -1)], -2)


def bias_torque(q, qd, p: TwoLinkArmParameters) -> np.ndarray:
    """Coriolis and centrifugal torques ``C(q, qd) qd`` (Nm), shape ``(..., 2)``."""
    q = as_array(q, "joint_position [rad]", last_dim=2)
    qd = as_array(qd, "joint_velocity [rad/s]", last_dim=2)
    q, qd = np.broadcast_arrays(q, qd)
    return np.stack(
        bias_torque_entries(q[..., 1], qd[..., 0], qd[..., 1], p.dynamics_constants()), -1
    )


def forward_dynamics(q, qd, T, p: TwoLinkArmParameters) -> np.ndarray:
    """Joint accelerations ``M^-1 (T - C qd)`` (rad/s^2), shape ``(..., 2)``."""
    q = as_array(q, "joint_position [rad]", last_dim=2)
    qd = as_array(qd, "joint_velocity [rad/s]", last_dim=2)
    T = as_array(T, "joint_torque [Nm]", last_dim=2)
    q, qd, T = np.broadcast_arrays(q, qd, T)
    return np.stack(
        joint_accelerations(
            q[..., 1], qd[..., 0], qd[..., 1], T[..., 0], T[..., 1], p.dynamics_constants()
        ),
        -1,
    )


def forward_kinematics(q, lengths) -> np.ndarray:
    """End-effector position ``X`` (m), shape ``(..., 2)``."""
    q = as_array(q, "joint_position [rad]", last_dim=2)
    l1, l2 = lengths
    return np.stack(position_entries(q[..., 0], q[..., 1], l1, l2), -1)


def jacobian_dot_qdot(q, qd, lengths) -> np.ndarray:
    """``Jdot(q, qd) qd`` (m/s^2): the velocity-product part of the end-effector acceleration."""
    l1, l2 = lengths
    q, qd = np.broadcast_arrays(q, qd)
    return np.stack(
        jacobian_dot_qdot_entries(q[..., 0], q[..., 1], qd[..., 0], qd[..., 1], l1, l2), -1
    )
