"""Actuator redundancy resolution for bi-articularly actuated two-link arms (thesis ch. 5).

Plain, vectorised numpy functions: joint torques ``T`` of shape ``(..., 2)``, force directions
``theta_f`` of shape ``(...)`` (rad) and configurations ``q`` of shape ``(2,)`` or ``(..., 2)``
broadcast together. Arrays of AutoDiffXd are accepted wherever a Drake system promises AutoDiff
conversion (2-norm, infinity norm, PDC, NLPDC); branch selection uses the values.

Units: torques in Nm, forces in N, muscle activations in N of muscle force (so that
``tau_i = (f_i - e_i) r``, eqs. (5.1)-(5.3)), angles in rad, lengths in m.

The six hexagon vertices of the maximum-force polygon, in counter-clockwise order for
``0 < theta2 < 180 deg``, are (ERRATA 7 for A and B)::

    A = (f1, -e2, -e3)   B = (f1, -e2, f3)   Γ = (f1, f2, f3)
    Δ = (-e1, f2, f3)    E = (-e1, f2, -e3)  Z = (-e1, -e2, -e3)      (x r, actuator torques)

and the angles alpha..zeta of Table 5.2 are the directions of these vertices at the end effector.

References
----------
Salvucci, PhD thesis (2011): eqs. (5.1)-(5.3), (5.21)-(5.27) (2-norm), (5.39) (LP), (5.40)-(5.49)
(infinity norm, with ERRATA 3 and 5), Tab. 5.2 (PDC), Tab. 5.3 and eqs. (5.57)-(5.63) (NLPDC),
Tab. 5.4 and eqs. (5.71)-(5.73) (simplified NLPDC), appendices A-D.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from powerassist.core.validation import as_array, positive, values_of
from powerassist.systems.arm.arm_kinematics import (
    NEAR_SINGULAR_SIN_TOL,
    TRANSMISSION,
    actuator_to_joint_torque_entries,
    check_nonsingular,
    direction_vector,
    end_effector_force,
    jacobian,
    joint_torque_direction,
    solve_2x2_transpose,
)
from powerassist.systems.redundancy.highs_lp import HighsLp

#: Order of the muscle activation vector.
MUSCLES = ("e1", "f1", "e2", "f2", "e3", "f3")

#: Names of the hexagon vertex angles, Table 5.2.
VERTEX_NAMES = ("alpha", "beta", "gamma", "delta", "epsilon", "zeta")

#: Names of the six sectors; sector k lies between vertex k and vertex k + 1.
SECTOR_NAMES = (
    "alpha-beta",
    "beta-gamma",
    "gamma-delta",
    "delta-epsilon",
    "epsilon-zeta",
    "zeta-alpha",
)


# Vertex muscle states: +1 = flexor at maximum, -1 = extensor at maximum, per pair (1, 2, 3).
_VERTEX_SIGNS = np.array(
    [
        [+1, -1, -1],  # A
        [+1, -1, +1],  # B
        [+1, +1, +1],  # Γ
        [-1, +1, +1],  # Δ
        [-1, +1, -1],  # E
        [-1, -1, -1],  # Z
    ]
)


# --------------------------------------------------------------------------------------------
# Kernels: the equations of the muscle model, the hexagon sectors, PDC and NLPDC on scalars
# (numpy arrays elementwise where no loop is involved). The vectorised functions below call
# them; numba compiles them for the closed-loop controller and the per-arm integrator
# (systems/arm/arm_jit.py).
# --------------------------------------------------------------------------------------------
#: Method codes of :func:`max_force_direction_activations` (PDC, Tab. 5.2; NLPDC, Tab. 5.3).
PDC, NLPDC = 0, 1


def actuator_torque_entries(e1, f1, e2, f2, e3, f3, r):
    """``tau_i = (f_i - e_i) r`` (eqs. (5.1)-(5.3)) in Nm from muscle activations in N."""
    return (f1 - e1) * r, (f2 - e2) * r, (f3 - e3) * r


def saturate_activation(a, upper):
    """A muscle activation clipped to what the muscle can give, ``[0, upper]`` (N)."""
    return np.minimum(np.maximum(a, 0.0), upper)


def sector_pair(k):
    """The antagonistic pair (0, 1, 2) that varies along sector ``k``'s edge: 2, 1, 0, 2, 1, 0."""
    return 2 - k % 3


def wrap_angle(x):
    """``x mod 2 pi`` in ``[0, 2 pi)`` (rad); float, numpy arrays or AutoDiffXd (floor has no slope)."""
    return x - 2.0 * np.pi * np.floor(x / (2.0 * np.pi))


def vertex_angle(Fx, Fy):
    """The direction (rad, in ``[0, 2 pi)``) of a hexagon vertex's force ``(Fx, Fy)``, Tab. 5.2."""
    return wrap_angle(np.arctan2(Fy, Fx))


def sector_dist_span(theta, angle, next_angle, sg):
    """How far ``theta`` lies into the sector from ``angle`` to ``next_angle`` (rad), and its span.

    Both measured along the hexagon's orientation ``sg`` (+1 for ``sin theta2 > 0``); ``theta``
    is in the sector when ``dist < span`` (Tab. 5.2).
    """
    return wrap_angle(sg * (theta - angle)), wrap_angle(sg * (next_angle - angle))


def nlpdc_difference_mode(k, b1, b2, e1, e2, e3, f1, f2, f3):
    """NLPDC's ``m_i^{kl} = f_i - e_i`` (N) of the pair varying in sector ``k`` (0..5).

    Eqs. (5.57)-(5.62) multiplied through by ``cos theta_f^*`` (ERRATA), with
    ``(b1, b2) = J^T (cos theta_f^*, sin theta_f^*)``.
    """
    if k == 0:
        return (-f1 - e2) * b1 / (b2 - b1) - f1  # (5.58) m3^{alpha beta}
    if k == 1:
        return (f1 + f3) * b2 / b1 - f3  # (5.59) m2^{beta gamma}
    if k == 2:
        return (f2 + f3) * b1 / b2 - f3  # (5.60) m1^{gamma delta}
    if k == 3:
        return (e1 + f2) * b1 / (b2 - b1) + e1  # (5.61) m3^{delta epsilon}
    if k == 4:
        return (-e1 - e3) * b2 / b1 + e3  # (5.62) m2^{epsilon zeta}
    return (-e2 - e3) * b1 / b2 + e3  # (5.57) m1^{zeta alpha}


def hexagon_sector_of(theta, work, sg):
    """Sector ``k`` holding direction ``theta`` (rad), its ``dist`` and ``span`` (rad), Tab. 5.2.

    ``work[2]`` holds the six vertex angles (rad), ``sg`` is the hexagon's orientation (+1 for
    ``sin theta2 > 0``). Round-off at a boundary can leave a direction in no sector: the
    nearest one is taken. Scalar form of :func:`hexagon_sector`, tested equal.
    """
    k = 0
    best = np.inf
    dist_k = 0.0
    span_k = 1.0
    for j in range(6):
        dist, span = sector_dist_span(theta, work[2, j], work[2, (j + 1) % 6], sg)
        if dist < span:
            return j, dist, span
        if dist - span < best:
            best = dist - span
            k, dist_k, span_k = j, dist, span
    return k, dist_k, span_k


def max_force_direction_activations(theta, a, b, c, d, sg, Tv, V, limits6, r, method, act, work):
    """PDC or NLPDC activations (N) for the largest force in direction ``theta`` (rad).

    ``J = [[a, b], [c, d]]`` (m), ``sg`` the sign of ``sin theta2``, ``Tv`` (6, 2) the joint
    torques of the hexagon vertices (Nm), ``V`` (6, 6) their activations, ``limits6`` the
    maxima ``(e1, f1, e2, f2, e3, f3)`` (N), ``r`` the moment arm (m), ``method`` :data:`PDC` or
    :data:`NLPDC`. Writes the activations into ``act`` (6,) and returns the force ``(Fx, Fy)``
    (N) they produce; ``work`` (3, 6) is scratch space (the vertices' forces and angles). Scalar form of :func:`pdc_activations` /
    :func:`nlpdc_activations`.
    """
    for j in range(6):  # the vertices' forces (work[0], work[1]) and angles (work[2])
        work[0, j], work[1, j] = solve_2x2_transpose(a, b, c, d, Tv[j, 0], Tv[j, 1])
        work[2, j] = vertex_angle(work[0, j], work[1, j])
    k, dist, span = hexagon_sector_of(theta, work, sg)
    kn = (k + 1) % 6
    if method == PDC:  # linear interpolation between the vertices (Tab. 5.2)
        frac = dist / span
        for i in range(6):
            act[i] = V[k, i] + (V[kn, i] - V[k, i]) * frac
        return (
            work[0, k] + frac * (work[0, kn] - work[0, k]),
            work[1, k] + frac * (work[1, kn] - work[1, k]),
        )
    e1, f1, e2, f2, e3, f3 = limits6
    ct, st = np.cos(theta), np.sin(theta)
    value = nlpdc_difference_mode(k, a * ct + c * st, b * ct + d * st, e1, e2, e3, f1, f2, f3)
    for i in range(6):
        act[i] = V[k, i]
    pair = sector_pair(k)
    act[2 * pair] = max(-value, 0.0)
    act[2 * pair + 1] = max(value, 0.0)
    t1, t2, t3 = actuator_torque_entries(act[0], act[1], act[2], act[3], act[4], act[5], r)
    T1, T2 = actuator_to_joint_torque_entries(t1, t2, t3)
    return solve_2x2_transpose(a, b, c, d, T1, T2)


@dataclass(frozen=True)
class MuscleLimits:
    """Maximum forces of the three antagonistic muscle pairs (thesis Sec. 5.3).

    Attributes
    ----------
    extensor_max : tuple of float
        ``(e1^m, e2^m, e3^m)``, maximum extensor forces in N.
    flexor_max : tuple of float
        ``(f1^m, f2^m, f3^m)``, maximum flexor forces in N.
    moment_arm : float
        ``r`` in m, the same for all muscles (eq. (5.1)). Actuator torque limits are
        ``-e_i^m r <= tau_i <= f_i^m r``.
    """

    extensor_max: tuple[float, float, float]
    flexor_max: tuple[float, float, float]
    moment_arm: float = 1.0

    def __post_init__(self):
        e = positive(self.extensor_max, "MuscleLimits.extensor_max (e1^m, e2^m, e3^m) [N]", 3)
        f = positive(self.flexor_max, "MuscleLimits.flexor_max (f1^m, f2^m, f3^m) [N]", 3)
        r = positive([self.moment_arm], "MuscleLimits.moment_arm r [m]", 1)
        object.__setattr__(self, "extensor_max", tuple(float(v) for v in e))
        object.__setattr__(self, "flexor_max", tuple(float(v) for v in f))
        object.__setattr__(self, "moment_arm", float(r[0]))

    @classmethod
    def symmetric(cls, tau_max=(1.0, 1.0, 1.0), moment_arm: float = 1.0) -> MuscleLimits:
        """Limits with equal antagonists, ``e_i^m r = f_i^m r = tau_i^m`` (Nm)."""
        tau = positive(tau_max, "tau_max (tau1^m, tau2^m, tau3^m) [Nm]", 3)
        m = tuple(float(t) / moment_arm for t in tau)
        return cls(m, m, moment_arm)

    @property
    def e(self) -> np.ndarray:
        """Maximum extensor forces as an array, N."""
        return np.asarray(self.extensor_max)

    @property
    def f(self) -> np.ndarray:
        """Maximum flexor forces as an array, N."""
        return np.asarray(self.flexor_max)

    @property
    def torque_upper(self) -> np.ndarray:
        """Upper actuator torque limits ``f_i^m r``, Nm."""
        return self.f * self.moment_arm

    @property
    def torque_lower(self) -> np.ndarray:
        """Lower actuator torque limits ``-e_i^m r``, Nm."""
        return -self.e * self.moment_arm

    @property
    def is_symmetric(self) -> bool:
        """True when every antagonistic pair has equal maxima (``e_i^m = f_i^m``)."""
        return bool(np.allclose(self.e, self.f, rtol=1e-12, atol=0.0))

    def symmetric_torque_limits(self, method: str) -> np.ndarray:
        """``tau^m`` for methods defined on symmetric limits; ``ValueError`` otherwise.

        The 2-norm (5.21) and infinity-norm (5.40) problems and the simplified NLPDC (Tab. 5.4)
        bound each actuator by a single ``|tau_i| <= tau_i^m``; they cannot represent
        antagonists with ``e_i^m != f_i^m`` (thesis Sec. 6.5.3).
        """
        if not self.is_symmetric:
            raise ValueError(
                f"{method} needs equal antagonists (e_i^m = f_i^m, thesis Sec. 6.5.3); got "
                f"extensor_max={self.extensor_max}, flexor_max={self.flexor_max}. Use PDC, "
                "NLPDC (Tab. 5.3) or LP, which support unequal antagonists."
            )
        return self.torque_upper


def _tau_max(tau_max) -> np.ndarray:
    return positive(tau_max, "tau_max (tau1^m, tau2^m, tau3^m) [Nm]", 3)


def _joint_torque(T) -> np.ndarray:
    return as_array(T, "joint_torque (T1, T2) [Nm]", last_dim=2)


# --------------------------------------------------------------------------------------------
# 2-norm (pseudo-inverse), eqs. (5.21)-(5.24), appendix A
# --------------------------------------------------------------------------------------------
def two_norm_weights(tau_max) -> tuple:
    """``(m1, m2, m3, den)`` of eqs. (5.22)-(5.24) for checked limits ``tau_max`` (Nm, (3,)).

    Only the ratios of the weights matter: they are scaled to max 1 so that squaring neither
    overflows (limits above ~1e77 Nm) nor underflows (below ~1e-82 Nm).
    """
    m1, m2, m3 = (tau_max / np.max(tau_max)) ** 2
    return m1, m2, m3, m1 * m2 + m1 * m3 + m2 * m3


def two_norm_entries(T1, T2, m1, m2, m3, den):
    """Kernel of eqs. (5.22)-(5.24): ``(tau1, tau2, tau3)`` (Nm) from :func:`two_norm_weights`.

    Scalars or arrays elementwise, float or AutoDiffXd.
    """
    tau1 = ((T1 - T2) * m1 * m3 + T1 * m1 * m2) / den
    tau2 = (T2 * m1 * m2 + (T2 - T1) * m2 * m3) / den
    tau3 = (T1 * m2 * m3 + T2 * m1 * m3) / den
    return tau1, tau2, tau3


def two_norm_torques(joint_torque, tau_max=(1.0, 1.0, 1.0)) -> np.ndarray:
    """Weighted minimum-2-norm actuator torques, eqs. (5.22)-(5.24).

    Minimises ``sqrt(sum (tau_i / tau_i^m)^2)`` subject to ``T = A tau`` (eq. (5.21) as
    appendix (A.1), ERRATA 4).

    Parameters
    ----------
    joint_torque : array_like, shape (..., 2)
        Joint torques ``(T1, T2)`` in Nm.
    tau_max : array_like, shape (3,)
        Actuator torque limits ``tau_i^m`` in Nm (positive).

    Returns
    -------
    numpy.ndarray, shape (..., 3)
        Actuator torques ``(tau1, tau2, tau3)`` in Nm.
    """
    return two_norm_resolve(_joint_torque(joint_torque), two_norm_weights(_tau_max(tau_max)))


def two_norm_resolve(T, w) -> np.ndarray:
    """:func:`two_norm_torques` of checked ``T`` (..., 2) with ``w`` of :func:`two_norm_weights`."""
    return np.stack(two_norm_entries(T[..., 0], T[..., 1], *w), axis=-1)


# --------------------------------------------------------------------------------------------
# Infinity norm, eqs. (5.40)-(5.49), appendix B
# --------------------------------------------------------------------------------------------
def infinity_norm_weights(tau_max) -> tuple:
    """``((m1, m2, m3), (c1, c2, c3))`` for checked limits ``tau_max`` (Nm, (3,)).

    The limits scaled to max 1 (only the ratios matter; sums of huge limits cannot overflow)
    and the constants of eqs. (5.41)-(5.43).
    """
    m1, m2, m3 = tau_max / np.max(tau_max)
    c = (m3 - m1) / (m3 + m2), (m3 + m2) / (m3 + m1), (m3 - m2) / (m3 + m1)
    return (m1, m2, m3), tuple(float(v) for v in values_of(c))  # the cases use values


def infinity_norm_coefficients(tau_max=(1.0, 1.0, 1.0)) -> tuple[float, float, float]:
    """The constants ``c1, c2, c3`` of eqs. (5.41)-(5.43)."""
    return infinity_norm_weights(_tau_max(tau_max))[1]


def infinity_norm_case_flags(T1, T2, c1, c2, c3):
    """Kernel of eqs. (5.47)-(5.48): ``(case1, case2)`` for the values of ``T`` (Nm).

    Non-strict comparisons (ERRATA 5): the strict ones of the thesis leave rays uncovered; the
    three pieces are continuous, so either choice on a boundary gives the same torques. Case 3
    is where neither holds. Scalars or arrays elementwise.
    """
    case1 = ((T1 <= c1 * T2) & (T2 >= c3 * T1)) | ((T1 >= c1 * T2) & (T2 <= c3 * T1))
    case2 = ((T1 >= c1 * T2) & (T2 >= c2 * T1)) | ((T1 <= c1 * T2) & (T2 <= c2 * T1))
    return case1, case2


def infinity_norm_candidates(T1, T2, m1, m2, m3):
    """Kernel of (5.44)-(5.46): the three cases' ``(tau1, tau2, tau3)`` (Nm).

    Case 1 of ``tau2`` uses the denominator ``tau1^m + tau2^m`` (ERRATA 3, appendix (B.2)).
    Scalars or arrays elementwise, float or AutoDiffXd.
    """
    # (B.2): tau1/m1 = -tau2/m2;  (B.3): tau2/m2 = tau3/m3;  (B.4): tau1/m1 = tau3/m3
    return (
        ((T1 - T2) * m1 / (m1 + m2), (T2 - T1) * m2 / (m1 + m2), (T1 * m2 + T2 * m1) / (m1 + m2)),
        (T1 - T2 * m3 / (m2 + m3), T2 * m2 / (m2 + m3), T2 * m3 / (m2 + m3)),
        (T1 * m1 / (m1 + m3), T2 - T1 * m3 / (m1 + m3), T1 * m3 / (m1 + m3)),
    )


def infinity_norm_entry(T1, T2, m, c):
    """:func:`infinity_norm_torques` of one float ``(T1, T2)`` (Nm): ``(tau1, tau2, tau3)``.

    ``(m, c)`` from :func:`infinity_norm_weights`; the same expressions, branching instead of
    selecting.
    """
    case1, case2 = infinity_norm_case_flags(T1, T2, *c)
    return infinity_norm_candidates(T1, T2, *m)[0 if case1 else 1 if case2 else 2]


def infinity_norm_cases(joint_torque, tau_max=(1.0, 1.0, 1.0)) -> np.ndarray:
    """Which case of eqs. (5.47)-(5.49) applies: 1, 2 or 3 (int array, shape ``(...)``).

    Non-strict comparisons (ERRATA 5): the strict ones of the thesis leave rays uncovered; the
    three pieces are continuous, so either choice on a boundary gives the same torques.
    """
    T = values_of(_joint_torque(joint_torque))
    case1, case2 = infinity_norm_case_flags(
        T[..., 0], T[..., 1], *infinity_norm_coefficients(tau_max)
    )
    return np.where(case1, 1, np.where(case2, 2, 3))


def infinity_norm_resolve(T, m, c) -> np.ndarray:
    """:func:`infinity_norm_torques` of checked ``T`` (..., 2) with ``(m, c)`` of
    :func:`infinity_norm_weights` (float or AutoDiffXd; the case from the values)."""
    Tv = T if T.dtype != object else values_of(T)
    case1, case2 = infinity_norm_case_flags(Tv[..., 0], Tv[..., 1], *c)
    cand = infinity_norm_candidates(T[..., 0], T[..., 1], *m)
    out = [np.where(case1, cand[0][i], np.where(case2, cand[1][i], cand[2][i])) for i in range(3)]
    return np.stack(out, axis=-1)


def infinity_norm_torques(joint_torque, tau_max=(1.0, 1.0, 1.0)) -> np.ndarray:
    """Weighted minimum-infinity-norm actuator torques, closed form (5.44)-(5.46).

    Minimises ``max_i |tau_i| / tau_i^m`` subject to ``T = A tau`` (eq. (5.40)). Case 1 of
    ``tau2`` uses the denominator ``tau1^m + tau2^m`` (ERRATA 3, appendix (B.2)); the case is
    :func:`infinity_norm_cases`.

    Parameters
    ----------
    joint_torque : array_like, shape (..., 2)
        Joint torques ``(T1, T2)`` in Nm.
    tau_max : array_like, shape (3,)
        Actuator torque limits ``tau_i^m`` in Nm.

    Returns
    -------
    numpy.ndarray, shape (..., 3)
        Actuator torques in Nm.
    """
    return infinity_norm_resolve(
        _joint_torque(joint_torque), *infinity_norm_weights(_tau_max(tau_max))
    )


def _two_norm_prepared(tau_max):
    w = two_norm_weights(_tau_max(tau_max))
    return lambda T: two_norm_resolve(T, w), lambda T1, T2: two_norm_entries(T1, T2, *w)


def _infinity_norm_prepared(tau_max):
    m, c = infinity_norm_weights(_tau_max(tau_max))
    return (
        lambda T: infinity_norm_resolve(T, m, c),
        lambda T1, T2: infinity_norm_entry(T1, T2, m, c),
    )


# --------------------------------------------------------------------------------------------
# Maximum force for the F -> tau methods (2-norm, infinity norm), appendix C
# --------------------------------------------------------------------------------------------
Resolver = Callable[[np.ndarray, np.ndarray], np.ndarray]


def max_force_closed_form(method: str, theta_f, q, lengths=(1.0, 1.0), tau_max=(1.0, 1.0, 1.0)):
    """Maximum end-effector force in direction ``theta_f`` for the 2-norm or infinity norm.

    Both resolvers are positively homogeneous (``tau(k T) = k tau(T)`` for ``k > 0``), so the
    largest force along the ray ``T = F b(theta_f)`` is ``F^m = 1 / max_i |tau_i(b)| / tau_i^m``.
    This is the exact limit of the appendix-C search.

    Returns
    -------
    magnitude : numpy.ndarray, shape (...)
        ``|F^m|`` in N.
    actuator_torque : numpy.ndarray, shape (..., 3)
        The actuator torques that produce it, Nm.
    """
    resolver = _resolver(method)
    m = _tau_max(tau_max)
    q = check_nonsingular(q, lengths, where=f"{method} maximum force")
    b = joint_torque_direction(theta_f, q, lengths)
    tau_unit = resolver(b, m)
    util = np.max(np.abs(values_of(tau_unit)) / m, axis=-1)
    F = 1.0 / util
    return F, tau_unit * F[..., None]


def max_force_search(
    method: str, theta_f, q, lengths=(1.0, 1.0), tau_max=(1.0, 1.0, 1.0), rtol=1e-14
):
    """Maximum force by the appendix-C search, done exactly by bisection on ``|F|``.

    Appendix C grows ``|F|`` in 0.001 N steps until an actuator limit is exceeded; this bisects
    the same feasibility test (``|tau_i(F b)| <= tau_i^m`` for all i, with ``tau`` from the
    method's resolver) to relative precision ``rtol``. It does not use homogeneity, so it is an
    independent reference for :func:`max_force_closed_form`.
    """
    resolver = _resolver(method)
    m = _tau_max(tau_max)
    q = check_nonsingular(q, lengths, where=f"{method} maximum-force search")
    b = values_of(joint_torque_direction(theta_f, q, lengths))

    def feasible(F):
        tau = resolver(b * F[..., None], m)
        return np.all(np.abs(tau) <= m, axis=-1)

    lo = np.zeros(b.shape[:-1])
    hi = np.full(b.shape[:-1], float(np.sum(m)))
    while True:  # grow the bracket until every direction is infeasible at hi
        bad = feasible(hi)
        if not bad.any():
            break
        hi = np.where(bad, 2 * hi, hi)
    while np.any(hi - lo > rtol * hi):
        mid = 0.5 * (lo + hi)
        ok = feasible(mid)
        lo = np.where(ok, mid, lo)
        hi = np.where(ok, hi, mid)
    return lo, resolver(b * lo[..., None], m)


def _resolver(method: str) -> Resolver:
    return resolver_method(method, "F -> tau resolver", kind="joint_torque").joint_torques


# --------------------------------------------------------------------------------------------
# Muscle activations <-> actuator torques, eqs. (5.1)-(5.3)
# --------------------------------------------------------------------------------------------
def activations_to_torques(muscle_activation, moment_arm: float = 1.0) -> np.ndarray:
    """Actuator torques ``tau_i = (f_i - e_i) r`` (eqs. (5.1)-(5.3)) from ``(e1, f1, ..., f3)``."""
    a = as_array(muscle_activation, "muscle_activation (e1, f1, e2, f2, e3, f3) [N]", last_dim=6)
    r = positive([moment_arm], "moment_arm r [m]", 1)[0]
    return np.stack(actuator_torque_entries(*(a[..., i] for i in range(6)), r), axis=-1)


def torques_to_activations(actuator_torque, moment_arm: float = 1.0) -> np.ndarray:
    """Muscle activations with zero sum mode: ``f_i = (tau_i)^+ / r``, ``e_i = (tau_i)^- / r``.

    This is how the thesis turns LP's torques into muscle inputs (Fig. 6.12, eqs. (6.1)-(6.6)).
    """
    tau = as_array(actuator_torque, "actuator_torque (tau1, tau2, tau3) [Nm]", last_dim=3)
    r = positive([moment_arm], "moment_arm r [m]", 1)[0]
    cols = []
    for i in range(3):
        cols += [np.maximum(-tau[..., i], 0.0) / r, np.maximum(tau[..., i], 0.0) / r]
    return np.stack(cols, axis=-1)


# --------------------------------------------------------------------------------------------
# The maximum-force hexagon and its sectors (Fig. 5.4(b), Tab. 5.2)
# --------------------------------------------------------------------------------------------
def vertex_activations(limits: MuscleLimits) -> np.ndarray:
    """Muscle activations (6 x 6, N) at the hexagon vertices A, B, Γ, Δ, E, Z."""
    act = np.zeros((6, 6))
    for k in range(6):
        for i in range(3):
            if _VERTEX_SIGNS[k, i] > 0:
                act[k, 2 * i + 1] = limits.f[i]
            else:
                act[k, 2 * i] = limits.e[i]
    return act


def hexagon_vertices(q, limits: MuscleLimits, lengths=(1.0, 1.0)) -> np.ndarray:
    """End-effector forces (N) at the six hexagon vertices, shape ``(..., 6, 2)``."""
    q = check_nonsingular(q, lengths, where="hexagon_vertices")
    tau = activations_to_torques(vertex_activations(limits), limits.moment_arm)  # (6, 3)
    T = tau @ TRANSMISSION.T  # (6, 2)
    return end_effector_force(T, np.asarray(q)[..., None, :], lengths)


def vertex_angles(q, limits: MuscleLimits, lengths=(1.0, 1.0)) -> np.ndarray:
    """The angles alpha..zeta of Table 5.2 (rad, in [0, 2 pi)), shape ``(..., 6)``.

    They are the directions, from the x axis, of the hexagon vertices A, B, Γ, Δ, E, Z, computed
    from the Jacobian and the maximum muscle forces (thesis Sec. 5.4.1, step 1).
    """
    V = hexagon_vertices(q, limits, lengths)
    return vertex_angle(V[..., 0], V[..., 1])


def hexagon_sector(theta_f, q, limits: MuscleLimits, lengths=(1.0, 1.0)):
    """The hexagon sector containing direction ``theta_f`` and the angular fraction across it.

    Sectors are looked up cyclically (the zeta-alpha sector wraps through 0 deg), and with the
    orientation of the hexagon (counter-clockwise for ``sin theta2 > 0``), so that elbow-down
    configurations work too.

    Returns
    -------
    sector : numpy.ndarray of int, shape (...)
        0..5 for alpha-beta .. zeta-alpha (:data:`SECTOR_NAMES`).
    fraction : numpy.ndarray, shape (...)
        ``(theta_f - angle_k) / (angle_{k+1} - angle_k)`` in [0, 1), measured along the
        orientation of the hexagon.
    """
    theta_f = as_array(theta_f, "force_direction theta_f [rad]")
    q = check_nonsingular(q, lengths, where="hexagon_sector")
    ang = vertex_angles(q, limits, lengths)
    s = np.sign(np.sin(values_of(q)[..., 1]))[..., None]
    th = np.asarray(theta_f)[..., None]
    dist, span = sector_dist_span(th, ang, np.roll(ang, -1, axis=-1), s)  # (..., 6)
    dv, sv = np.broadcast_arrays(values_of(dist), values_of(span))
    inside = dv < sv
    # Round-off at a boundary can leave a direction in no sector: take the closest one.
    sector = np.where(inside.any(axis=-1), np.argmax(inside, axis=-1), np.argmin(dv - sv, axis=-1))
    dist, span = np.broadcast_arrays(dist, span)
    pick = sector[..., None]
    frac = (
        np.take_along_axis(dist, pick, axis=-1)[..., 0]
        / np.take_along_axis(span, pick, axis=-1)[..., 0]
    )
    return sector, frac


# --------------------------------------------------------------------------------------------
# PDC, Table 5.2
# --------------------------------------------------------------------------------------------
_PDC_NEAR_SINGULAR = (
    "PDC's force leaves the desired direction by a factor growing like 0.7 / |sin theta2| "
    "near theta2 = 0 or 180 deg (the near-singularity threshold NEAR_SINGULAR_SIN_TOL); use "
    "NLPDC, LP or the infinity norm, which stay exact there"
)


def pdc_activations(theta_f, q, limits: MuscleLimits, lengths=(1.0, 1.0)) -> np.ndarray:
    """Phase Different Control muscle activations (N), Table 5.2.

    Within each sector the activations vary linearly with the force angle between their values
    at the two bounding hexagon vertices. Configurations with ``|sin theta2|`` below the
    near-singularity threshold
    :data:`~powerassist.systems.arm.arm_kinematics.NEAR_SINGULAR_SIN_TOL` (1e-3) raise
    ``ValueError``: there PDC's force error grows without bound.

    Parameters
    ----------
    theta_f : array_like, shape (...)
        Desired force direction ``theta_f^*`` in rad.
    q : array_like, shape (2,) or (..., 2)
        Joint angles in rad.
    limits : MuscleLimits
        Maximum muscle forces (unequal antagonists allowed).
    lengths : array_like, shape (2,)
        Link lengths in m.

    Returns
    -------
    numpy.ndarray, shape (..., 6)
        ``(e1, f1, e2, f2, e3, f3)`` in N.
    """
    check_nonsingular(q, lengths, where="PDC", tol=NEAR_SINGULAR_SIN_TOL, why=_PDC_NEAR_SINGULAR)
    sector, frac = hexagon_sector(theta_f, q, limits, lengths)
    V = vertex_activations(limits)
    start = V[sector]
    end = V[(sector + 1) % 6]
    return start + (end - start) * np.asarray(frac)[..., None]


# --------------------------------------------------------------------------------------------
# NLPDC, Table 5.3, eqs. (5.57)-(5.63)
# --------------------------------------------------------------------------------------------
def nlpdc_pair_value(theta_f, q, limits: MuscleLimits, lengths=(1.0, 1.0)):
    """The NLPDC difference mode ``m_i^{kl}`` (N) of the pair that varies in each sector.

    Eqs. (5.57)-(5.62), multiplied through by ``cos theta_f^*`` so that 90 and 270 deg are not
    singular (ERRATA). ``b1 = a cos + c sin`` and ``b2 = b cos + d sin`` are the components of
    ``J^T (cos, sin)``.

    Returns
    -------
    sector : numpy.ndarray of int, shape (...)
        As :func:`hexagon_sector`.
    pair : numpy.ndarray of int, shape (...)
        The varying pair (0, 1, 2 for pairs 1, 2, 3).
    value : numpy.ndarray, shape (...)
        ``m_i^{kl} = f_i - e_i`` (N) for that pair, in ``[-e_i^m, f_i^m]``.
    """
    theta_f = as_array(theta_f, "force_direction theta_f [rad]")
    sector, _ = hexagon_sector(theta_f, q, limits, lengths)
    b = joint_torque_direction(theta_f, q, lengths)
    b1, b2 = b[..., 0], b[..., 1]
    e1, e2, e3 = limits.e
    f1, f2, f3 = limits.f
    sector, b1, b2 = np.broadcast_arrays(sector, b1, b2)
    value = np.zeros(sector.shape, dtype=b1.dtype)
    for k in range(6):
        mask = sector == k
        if mask.any():
            value[mask] = nlpdc_difference_mode(k, b1[mask], b2[mask], e1, e2, e3, f1, f2, f3)
    return sector, sector_pair(sector), value


def nlpdc_sigma_range(theta_f, q, limits: MuscleLimits, lengths=(1.0, 1.0)) -> np.ndarray:
    """Upper bounds (N) of the sum modes ``sigma_1..sigma_3``, eq. (5.63), shape ``(..., 3)``.

    ``sigma_i in [0, min(e_i^m - (m_i)^-, f_i^m - (m_i)^+)]``; a pair held at a limit
    (not the varying one in this sector) has range ``[0, 0]``.
    """
    act = nlpdc_activations(theta_f, q, limits, lengths)
    e = values_of(act[..., 0::2])
    f = values_of(act[..., 1::2])
    return np.maximum(np.minimum(limits.e - e, limits.f - f), 0.0)  # clip round-off below 0


def nlpdc_activations(
    theta_f, q, limits: MuscleLimits, lengths=(1.0, 1.0), sigma=None
) -> np.ndarray:
    """Non-Linear PDC muscle activations (N) for the maximum force in ``theta_f``, Table 5.3.

    Parameters
    ----------
    theta_f, q, limits, lengths
        As :func:`pdc_activations`.
    sigma : array_like, shape (3,) or (..., 3), optional
        Sum modes ``sigma_1..sigma_3`` in N (default 0), added to both muscles of each pair.
        Each must lie in the range of eq. (5.63) (see :func:`nlpdc_sigma_range`).

    Returns
    -------
    numpy.ndarray, shape (..., 6)
        ``(e1, f1, e2, f2, e3, f3)`` in N; the force they produce points exactly along
        ``theta_f`` with the largest magnitude the limits allow.

    Raises
    ------
    ValueError
        If a sigma is negative or outside the range of eq. (5.63).
    """
    sector, pair, value = nlpdc_pair_value(theta_f, q, limits, lengths)
    act = vertex_activations(limits)[sector].astype(value.dtype)
    for i in range(3):
        mask = pair == i
        if mask.any():
            v = value[mask]
            act[mask, 2 * i] = np.maximum(-v, 0.0)
            act[mask, 2 * i + 1] = np.maximum(v, 0.0)
    if sigma is None:
        return act
    sig = as_array(sigma, "sigma (sigma1, sigma2, sigma3) [N]", last_dim=3)
    sv = values_of(sig)
    if (sv < 0).any():
        bad = np.argwhere(sv < 0)[0]
        raise ValueError(
            f"sigma{int(bad[-1]) + 1} must be >= 0 (eq. (5.63)); got {sv[tuple(bad)]} at index "
            f"{tuple(int(i) for i in bad)}"
        )
    e, f = values_of(act[..., 0::2]), values_of(act[..., 1::2])
    upper = np.minimum(limits.e - e, limits.f - f)
    over = sv > upper + 1e-12 * np.maximum(limits.e, limits.f)
    if over.any():
        idx = np.argwhere(over)[0]
        i = int(idx[-1])
        raise ValueError(
            f"sigma{i + 1} = {np.broadcast_to(sv, over.shape)[tuple(idx)]:.6g} N is outside the "
            f"range [0, {np.broadcast_to(upper, over.shape)[tuple(idx)]:.6g}] N of eq. (5.63) in "
            f"sector {SECTOR_NAMES[int(np.broadcast_to(sector, over.shape[:-1])[tuple(idx[:-1])])]}"
        )
    return act + np.repeat(sig, 2, axis=-1)


def nlpdc_simplified_torques(theta_f, q, tau_max=(1.0, 1.0, 1.0), lengths=(1.0, 1.0)) -> np.ndarray:
    """Simplified NLPDC actuator torques (Nm), Table 5.4 with eqs. (5.71)-(5.73).

    For equal antagonists (``e_i^m r = f_i^m r = tau_i^m``) and zero sum modes. Eqs.
    (5.71)-(5.73) are multiplied through by ``cos theta_f^*`` as in :func:`nlpdc_pair_value`.
    """
    m1, m2, m3 = _tau_max(tau_max)
    limits = MuscleLimits.symmetric((m1, m2, m3))
    theta_f = as_array(theta_f, "force_direction theta_f [rad]")
    sector, _ = hexagon_sector(theta_f, q, limits, lengths)
    b = joint_torque_direction(theta_f, q, lengths)
    b1, b2 = b[..., 0], b[..., 1]
    sector, b1, b2 = np.broadcast_arrays(sector, b1, b2)
    tau = np.zeros((*sector.shape, 3), dtype=b1.dtype)
    for k in range(6):
        mask = sector == k
        if not mask.any():
            continue
        c1, c2 = b1[mask], b2[mask]
        if k in (2, 5):
            inp = (-m2 - m3) * c1 / c2 + m3  # (5.71) tau1^inp
        elif k in (1, 4):
            inp = (m1 + m3) * c2 / c1 - m3  # (5.72) tau2^inp
        else:
            inp = (-m1 - m2) * c1 / (c2 - c1) - m1  # (5.73) tau3^inp
        row = {  # Table 5.4, one column per sector
            0: (m1, -m2, inp),
            1: (m1, inp, m3),
            2: (-inp, m2, m3),
            3: (-m1, m2, -inp),
            4: (-m1, -inp, -m3),
            5: (inp, -m2, -m3),
        }[k]
        for i in range(3):
            tau[mask, i] = row[i]
    return tau


# --------------------------------------------------------------------------------------------
# Linear programming, eq. (5.39)
# --------------------------------------------------------------------------------------------
#: HiGHS tolerances: tighter than the defaults (1e-7) so that ``T = A tau`` holds to ~1e-10.
_HIGHS_OPTIONS = {"primal_feasibility_tolerance": 1e-10, "dual_feasibility_tolerance": 1e-10}


def lp_max_force(theta_f, q, limits: MuscleLimits, lengths=(1.0, 1.0)):
    """Maximum force in direction ``theta_f`` by linear programming, eq. (5.39) (HiGHS).

    ``max F`` subject to ``A tau = F b(theta_f, q)`` and ``-e^m r <= tau <= f^m r``; the equality
    is eq. (5.38) written without the pseudo-inverse.

    Returns
    -------
    magnitude : numpy.ndarray, shape (...)
        ``|F^m|`` in N.
    actuator_torque : numpy.ndarray, shape (..., 3)
        Nm.
    """
    theta_f = as_array(theta_f, "force_direction theta_f [rad]")
    q = check_nonsingular(q, lengths, where="LP maximum force")
    b = values_of(joint_torque_direction(theta_f, q, lengths))
    shape = b.shape[:-1]
    bf = b.reshape(-1, 2)
    F = np.empty(len(bf))
    tau = np.empty((len(bf), 3))
    bounds = [*zip(limits.torque_lower, limits.torque_upper, strict=True), (0.0, None)]
    c = np.array([0.0, 0.0, 0.0, -1.0])
    lp = HighsLp(c, bounds, _HIGHS_OPTIONS)  # linprog(method="highs"), set up once
    for n, bn in enumerate(bf):
        A_eq = np.hstack([TRANSMISSION, -bn[:, None]])
        status, x, message = lp.solve(A_eq, np.zeros(2))
        if status != 0:
            raise RuntimeError(f"LP (5.39) failed for direction b = {bn}: {message}")
        tau[n] = x[:3]
        F[n] = x[3]
    return F.reshape(shape), tau.reshape((*shape, 3))


def lp_min_infinity_norm(joint_torque, tau_max=(1.0, 1.0, 1.0)) -> np.ndarray:
    """Infinity-norm resolution (5.40) solved as an LP; the reference for the closed form.

    ``min s`` subject to ``A tau = T`` and ``|tau_i| <= s tau_i^m``.
    """
    T = values_of(_joint_torque(joint_torque))
    m = values_of(_tau_max(tau_max))
    shape = T.shape[:-1]
    Tf = T.reshape(-1, 2)
    out = np.empty((len(Tf), 3))
    eye = np.eye(3)
    A_ub = np.vstack([np.hstack([eye, -m[:, None]]), np.hstack([-eye, -m[:, None]])])
    A_eq = np.hstack([TRANSMISSION, np.zeros((2, 1))])
    c = np.array([0.0, 0.0, 0.0, 1.0])
    bounds = [(None, None)] * 3 + [(0.0, None)]
    lp = HighsLp(c, bounds, _HIGHS_OPTIONS, A_ub=A_ub, b_ub=np.zeros(6))  # linprog, set up once
    for n, Tn in enumerate(Tf):
        scale = float(np.max(np.abs(Tn)))  # the problem is homogeneous: solve it for T / |T|
        if scale == 0.0:
            out[n] = 0.0
            continue
        status, x, message = lp.solve(A_eq, Tn / scale)
        if status != 0:
            raise RuntimeError(f"infinity-norm LP failed for T = {Tn}: {message}")
        out[n] = x[:3] * scale
    return out.reshape((*shape, 3))


# --------------------------------------------------------------------------------------------
# One entry point for all five methods
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class MaxForce:
    """The maximum-force solution of one method for one or many directions.

    Attributes
    ----------
    force : numpy.ndarray, shape (..., 2)
        End-effector force ``(Fx, Fy)`` in N that the actuator torques produce. For PDC its
        direction differs from the desired one (that is PDC's error, Fig. 6.18).
    actuator_torque : numpy.ndarray, shape (..., 3)
        ``(tau1, tau2, tau3)`` in Nm.
    """

    force: np.ndarray
    actuator_torque: np.ndarray

    @property
    def magnitude(self) -> np.ndarray:
        """``|F|`` in N."""
        return np.hypot(self.force[..., 0], self.force[..., 1])


def max_force(method: str, theta_f, q, limits: MuscleLimits, lengths=(1.0, 1.0)) -> MaxForce:
    """Maximum end-effector force in direction ``theta_f`` (rad) with one of :data:`METHODS`.

    - ``"two_norm"``, ``"infinity_norm"``: closed form of :func:`max_force_closed_form`
      (symmetric limits only);
    - ``"lp"``: eq. (5.39);
    - ``"nlpdc"``: Table 5.3 with zero sum modes;
    - ``"pdc"``: Table 5.2; the force it produces, which is not exactly along ``theta_f``.
    """
    entry = resolver_method(method, "max_force")
    theta_f = as_array(theta_f, "force_direction theta_f [rad]")
    q = check_nonsingular(q, lengths, where=f"{method} maximum force")
    return entry.max_force(theta_f, q, limits, lengths)


def _closed_form_max_force(method):
    def fn(theta_f, q, limits, lengths):
        tau_max = limits.symmetric_torque_limits(method)
        F, tau = max_force_closed_form(method, theta_f, q, lengths, tau_max)
        return MaxForce(F[..., None] * direction_vector(theta_f), tau)

    return fn


def _lp_max_force(theta_f, q, limits, lengths):
    F, tau = lp_max_force(theta_f, q, limits, lengths)
    return MaxForce(F[..., None] * direction_vector(theta_f), tau)


def _activations_max_force(activations):
    def fn(theta_f, q, limits, lengths):
        tau = activations_to_torques(activations(theta_f, q, limits, lengths), limits.moment_arm)
        return MaxForce(end_effector_force(tau @ TRANSMISSION.T, q, lengths), tau)

    return fn


# --------------------------------------------------------------------------------------------
# The registry of redundancy-resolution methods: the one place that names a method
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ResolverMethod:
    """One redundancy-resolution method and every form of it the package offers.

    Attributes
    ----------
    name : str
        The method's name everywhere (``make_arm_diagram``, ``max_force``, the studies).
    kind : {"joint_torque", "max_force"}
        ``"joint_torque"``: resolves given joint torques (Fig. 6.13, ``joint_torque`` ->
        ``actuator_torque``); ``"max_force"``: the largest force in a direction (Fig. 6.12,
        ``force_direction``, ``joint_position`` -> ``muscle_activation``).
    source : str
        The document and equations.
    max_force : callable
        ``(theta_f, q, limits, lengths) -> MaxForce`` (inputs validated by :func:`max_force`).
    system : str
        The Drake system, ``"module:Class"`` (imported on use: :meth:`drake_system`).
    joint_torques : callable or None
        ``(T, tau_max) -> tau`` for the ``"joint_torque"`` kind.
    arm_controller : {"operational_space", "max_force", ""}
        The closed-loop arm controller that uses it (infinity-norm paper eq. (17); NLPDC paper
        eqs. (19)-(20)); ``""``: none.
    kernel : int or None
        Its code in :func:`max_force_direction_activations` (the compiled closed loop).
    activations : callable or None
        ``(theta_f, q, limits, lengths) -> activations`` (N) for the ``"max_force"`` kinds with a
        closed form (PDC, NLPDC; float or AutoDiffXd).
    prepared : callable or None
        ``tau_max -> (resolve, resolve_one)`` for the ``"joint_torque"`` kind: ``joint_torques``
        with its constants computed once, ``resolve(T)`` of checked float or AutoDiffXd ``T``
        (..., 2) and ``resolve_one(T1, T2)`` of one float pair (a tuple of three), the same
        operations (the closed-loop controllers call them at every evaluation).
    """

    name: str
    kind: str
    source: str
    max_force: Callable
    system: str
    joint_torques: Callable | None = None
    arm_controller: str = ""
    kernel: int | None = None
    activations: Callable | None = None
    prepared: Callable | None = None

    def drake_system(self):
        """The Drake system class (float instantiation) of the method."""
        import importlib

        module, cls = self.system.split(":")
        return getattr(importlib.import_module(module), cls)


_SYSTEMS = "powerassist.systems.redundancy."

#: Every method, in the column order of thesis Tab. 6.3. To add a method, add its entry here.
RESOLVERS: dict[str, ResolverMethod] = {
    m.name: m
    for m in (
        ResolverMethod(
            "pdc",
            "max_force",
            "thesis Tab. 5.2; NLPDC paper Tab. I",
            _activations_max_force(pdc_activations),
            _SYSTEMS + "pdc_resolver:PdcResolver",
            arm_controller="max_force",
            kernel=PDC,
            activations=pdc_activations,
        ),
        ResolverMethod(
            "two_norm",
            "joint_torque",
            "thesis eqs. (5.21)-(5.27), appendix A",
            _closed_form_max_force("two_norm"),
            _SYSTEMS + "two_norm_resolver:TwoNormResolver",
            joint_torques=two_norm_torques,
            arm_controller="operational_space",
            prepared=_two_norm_prepared,
        ),
        ResolverMethod(
            "lp",
            "max_force",
            "thesis eq. (5.39)",
            _lp_max_force,
            _SYSTEMS + "lp_resolver:LinearProgrammingResolver",
        ),
        ResolverMethod(
            "infinity_norm",
            "joint_torque",
            "thesis eqs. (5.40)-(5.52), appendix B; infinity-norm paper",
            _closed_form_max_force("infinity_norm"),
            _SYSTEMS + "infinity_norm_resolver:InfinityNormResolver",
            joint_torques=infinity_norm_torques,
            arm_controller="operational_space",
            prepared=_infinity_norm_prepared,
        ),
        ResolverMethod(
            "nlpdc",
            "max_force",
            "thesis Tab. 5.3, eqs. (5.57)-(5.63); NLPDC paper",
            _activations_max_force(nlpdc_activations),
            _SYSTEMS + "nlpdc_resolver:NlpdcResolver",
            arm_controller="max_force",
            kernel=NLPDC,
            activations=nlpdc_activations,
        ),
    )
}

#: The five methods' names, in the column order of thesis Tab. 6.3.
METHODS = tuple(RESOLVERS)


def resolver_methods(*, kind: str | None = None, arm_controller: str | None = None) -> tuple:
    """Names of the registered methods of a ``kind`` and/or ``arm_controller`` (Tab. 6.3 order)."""
    return tuple(
        m.name
        for m in RESOLVERS.values()
        if (kind is None or m.kind == kind)
        and (arm_controller is None or m.arm_controller == arm_controller)
    )


def resolver_method(
    name: str, where: str, *, kind: str | None = None, arm_controller: str | None = None
) -> ResolverMethod:
    """The registry entry of ``name``; ``ValueError`` naming ``where`` and the allowed names."""
    allowed = resolver_methods(kind=kind, arm_controller=arm_controller)
    if name not in allowed:
        raise ValueError(f"{where}: unknown method {name!r}: method must be one of {allowed}")
    return RESOLVERS[name]


__all__ = [
    "METHODS",
    "MUSCLES",
    "RESOLVERS",
    "SECTOR_NAMES",
    "VERTEX_NAMES",
    "MaxForce",
    "MuscleLimits",
    "ResolverMethod",
    "activations_to_torques",
    "hexagon_sector",
    "hexagon_vertices",
    "infinity_norm_cases",
    "infinity_norm_coefficients",
    "infinity_norm_torques",
    "jacobian",
    "lp_max_force",
    "lp_min_infinity_norm",
    "max_force",
    "max_force_closed_form",
    "max_force_search",
    "nlpdc_activations",
    "nlpdc_pair_value",
    "nlpdc_sigma_range",
    "nlpdc_simplified_torques",
    "pdc_activations",
    "resolver_method",
    "resolver_methods",
    "torques_to_activations",
    "two_norm_torques",
    "vertex_activations",
    "vertex_angles",
]
