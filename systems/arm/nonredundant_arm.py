"""Systems of the non-redundant arm study (thesis appendix E): saturation, path, disturbance."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import LeafSystem

from powerassist.core.validation import as_array, positive
from powerassist.systems.arm.arm_kinematics import (
    check_elbow,
    check_lengths,
    inverse_kinematics,
    inverse_kinematics_entries,
    jacobian_entries,
    joint_torque_direction,
)
from powerassist.systems.ports import eval_input

__all__ = [
    "CONFIGURATIONS",
    "CartesianCubicPathSource",
    "NonRedundantSaturation",
    "TipForceDisturbance",
    "cubic_path",
    "inverse_kinematics",
    "max_force_two_actuators",
    "saturate",
]

CONFIGURATIONS = ("mono-mono", "mono-bi")


def saturate(T_des, configuration: str, tau_max=(1.0, 1.0)):
    """Actuator torques and the joint torques they give, thesis eqs. (E.11)-(E.12).

    mono-mono: ``tau_i = sat(T_i)``, ``T = (tau1, tau2)`` (E.1)-(E.2). mono-bi:
    ``tau3 = sat(T2)``, ``tau1 = sat(T1 - tau3)``, ``T = (tau1 + tau3, tau3)`` (E.3)-(E.4).
    ``tau_max`` is the pair of limits of the two actuators (Nm).
    """
    T_des = as_array(T_des, "saturate: T_des (T1*, T2*) [Nm]", last_dim=2)
    m_a, m_b = positive(tau_max, "saturate: tau_max (two actuator limits) [Nm]", 2)
    if configuration not in CONFIGURATIONS:
        raise ValueError(f"configuration must be one of {CONFIGURATIONS}; got {configuration!r}")
    tau, T = saturate_entries(T_des[..., 0], T_des[..., 1], configuration, m_a, m_b)
    tau = np.stack(tau, -1)
    return (tau, tau) if configuration == "mono-mono" else (tau, np.stack(T, -1))


def clip_float(v: float, lo: float, hi: float) -> float:
    """``np.clip`` of one finite float: the same value, without numpy's per-call cost."""
    return min(max(v, lo), hi)


def saturate_entries(T1, T2, configuration: str, m_a, m_b, clip=np.clip):
    """Kernel of (E.11)/(E.12): ``((tau_a, tau_b), (T1, T2))`` (Nm) of checked inputs.

    ``configuration`` one of :data:`CONFIGURATIONS`, ``m_a, m_b`` the checked limits; ``clip``
    ``np.clip`` (arrays, :func:`saturate`) or :func:`clip_float` (one float pair, the system).
    """
    if configuration == "mono-mono":
        tau = (clip(T1, -m_a, m_a), clip(T2, -m_b, m_b))
        return tau, tau
    t3 = clip(T2, -m_b, m_b)
    t1 = clip(T1 - t3, -m_a, m_a)
    return (t1, t3), (t1 + t3, t3)


def max_force_two_actuators(theta_f, q, lengths, limit: float, configuration: str):
    """Largest force (N) in direction ``theta_f`` (rad) with two actuators of ``limit`` Nm.

    mono-mono: ``|T1| <= tau1^m``, ``|T2| <= tau2^m`` (thesis (E.7)-(E.8)); mono-bi:
    ``|T2| <= tau3^m``, ``|T1 - T2| <= tau1^m`` (E.9)-(E.10).
    """
    if configuration not in CONFIGURATIONS:
        raise ValueError(f"configuration must be one of {CONFIGURATIONS}; got {configuration!r}")
    b = joint_torque_direction(theta_f, q, lengths)
    with np.errstate(divide="ignore"):
        if configuration == "mono-mono":
            return np.minimum(limit / np.abs(b[..., 0]), limit / np.abs(b[..., 1]))
        return np.minimum(limit / np.abs(b[..., 1]), limit / np.abs(b[..., 0] - b[..., 1]))


class NonRedundantSaturation(LeafSystem):
    """Two actuators, mono-mono or mono-bi, with the saturation algorithms (E.11)/(E.12).

    Ports
    -----
    Input ``desired_joint_torque`` ``(T1*, T2*)``, Nm.
    Output ``actuator_torque`` ``(tau1, tau2)`` or ``(tau1, tau3)``, Nm; ``joint_torque``, Nm.
    """

    def __init__(self, configuration: str, tau_max=(1.0, 1.0)):
        super().__init__()
        saturate(np.zeros(2), configuration, tau_max)  # validates the configuration
        self._cfg, self._lim = configuration, tuple(float(v) for v in tau_max)
        self._m = positive(self._lim, "saturate: tau_max (two actuator limits) [Nm]", 2)
        self._T = self.DeclareVectorInputPort("desired_joint_torque", 2)
        self.DeclareVectorOutputPort(
            "actuator_torque", 2, lambda c, o: o.SetFromVector(self._sat(c)[0])
        )
        self.DeclareVectorOutputPort(
            "joint_torque", 2, lambda c, o: o.SetFromVector(self._sat(c)[1])
        )

    def _sat(self, context):
        # saturate() of the checked input, its limits checked once, on Python floats
        T1, T2 = eval_input(self, self._T, context).tolist()
        tau, T = saturate_entries(T1, T2, self._cfg, *self._m, clip=clip_float)
        return np.array(tau), np.array(T)


def cubic_path(t, x0, xf, tf):
    """Thesis eq. (E.13): position, velocity and acceleration along x (m, m/s, m/s^2)."""
    return cubic_path_entries(t, x0, xf, positive([tf], "cubic_path: tf [s]", 1)[0])


def cubic_path_entries(t, x0, xf, tf):
    """Kernel of :func:`cubic_path` for a checked duration ``tf`` (s, > 0)."""
    t = np.clip(t, 0.0, tf)
    d = xf - x0
    return (
        x0 + 3 * d * t**2 / tf**2 - 2 * d * t**3 / tf**3,
        6 * d * t / tf**2 - 6 * d * t**2 / tf**3,
        6 * d / tf**2 - 12 * d * t / tf**3,
    )


class CartesianCubicPathSource(LeafSystem):
    """Desired joint state ``(q*, qdot*)`` along the straight cubic path of eq. (E.13), y = 0.

    Ports
    -----
    Output ``desired_state``: ``(theta1*, theta2*, theta1_dot*, theta2_dot*)``, rad and rad/s.

    Parameters
    ----------
    x0, xf : float
        Start and end of the path along x, m.
    tf : float
        Duration of the path, s.
    lengths : (float, float)
        Link lengths, m.
    elbow : float
        +1 or -1, the inverse-kinematics branch.
    """

    def __init__(self, x0: float, xf: float, tf: float, lengths, elbow: float = 1.0):
        super().__init__()
        self._args = (x0, xf, tf)
        self._lengths, self._elbow = tuple(lengths), elbow
        check_elbow(elbow)
        # checked once: what cubic_path, inverse_kinematics and jacobian check at every call
        self._checked = (x0, xf, positive([tf], "cubic_path: tf [s]", 1)[0])
        self._l1, self._l2 = check_lengths(lengths)
        self.DeclareVectorOutputPort("desired_state", 4, self._calc)

    def _calc(self, context, output):
        x, xd, _ = cubic_path_entries(context.get_time(), *self._checked)
        X = np.array([x, 0.0])  # inverse_kinematics, jacobian and solve as before, unchecked
        q1, q2 = inverse_kinematics_entries(X, X[0], X[1], self._l1, self._l2, self._elbow)
        a, b, c, d = jacobian_entries(q1, q2, self._l1, self._l2)
        qd = np.linalg.solve(np.array([[a, b], [c, d]]), [xd, 0.0])
        output.SetFromVector(np.array([q1, q2, qd[0], qd[1]]))


class TipForceDisturbance(LeafSystem):
    """Joint torques ``J^T F`` of a force ``F`` (N) at the end effector during ``[t_on, t_off)``.

    Ports
    -----
    Input ``state``: the arm's ``(theta1, theta2, theta1_dot, theta2_dot)``, rad and rad/s.
    Output ``joint_torque``: ``(T1, T2)``, N m (zero outside ``[t_on, t_off)``, s).
    """

    def __init__(self, force, t_on: float, t_off: float, lengths):
        super().__init__()
        self._F = as_array(force, "TipForceDisturbance: force (Fx, Fy) [N]", last_dim=2)
        t_on, t_off = as_array([t_on, t_off], "TipForceDisturbance: (t_on, t_off) [s]")
        if not t_on <= t_off:
            raise ValueError(f"TipForceDisturbance: t_on {t_on} s must be <= t_off {t_off} s")
        self._t = (float(t_on), float(t_off))
        self._lengths = tuple(lengths)
        self._l1, self._l2 = check_lengths(lengths)
        self._x = self.DeclareVectorInputPort("state", 4)
        self.DeclareVectorOutputPort("joint_torque", 2, self._calc)

    def _calc(self, context, output):
        t = context.get_time()
        if self._t[0] <= t < self._t[1]:
            q1, q2 = eval_input(self, self._x, context)[:2].tolist()
            a, b, c, d = jacobian_entries(q1, q2, self._l1, self._l2)  # jacobian(q), unchecked
            output.SetFromVector(np.array([[a, b], [c, d]]).T @ self._F)
        else:
            output.SetFromVector(np.zeros(2))
