"""Compiled batch simulation of the NLPDC paper's closed loop, one adaptive step size per arm.

Why this exists
---------------
The Drake ensemble (:func:`~powerassist.diagrams.arm_closed_loop.make_arm_diagram` with
``num_arms = N``) integrates all N arms with one step size. PDC's activations are piecewise
linear in the force direction (Tab. I sectors), so every arm's right-hand side has kinks, at
different times for different arms: in an ensemble of 360 arms some arm is always at a kink,
and the shared error-controlled step stays small (measured: ~3,300 derivative evaluations per
3 s with RK3 at accuracy 1e-6, against ~220 for NLPDC). Drake's dense output is also cubic
Hermite between those shared steps, which limits how large they may be for 1 ms settling times.

Here every arm has its own Dormand-Prince 5(4) step size with Hairer's 4th-order continuous
extension (Hairer, Norsett, Wanner, *Solving ODEs I*, Sec. II.6), compiled with numba. An arm's
kinks only shrink its own steps. Settling time and total error (NLPDC paper eqs. (21)-(22))
are taken from the continuous extension on the same 1 ms grid and with the same interpolation
as :func:`~powerassist.diagrams.arm_closed_loop.settling`.

The right-hand side is :func:`powerassist.systems.arm.arm_jit.closed_loop_rhs`, the chain of the
Drake diagram composed of the same kernels the Drake systems call: eq. (19) ``F^v``, the
equivalent force ``F_eq = J^-T I J^-1 (F^v - Jdot qdot)`` (ERRATA), the PDC / NLPDC
maximum-force activations for its direction (Tab. I, Tab. 5.2/5.3 with (5.57)-(5.62)), eq. (20)
scaling, the muscles clipped at their maxima, ``tau_i = (f_i - e_i) r``, ``T = B tau`` and the
arm ``M(q) qdd + C(q, qd) qd + b qd = T``. Settling times are
:func:`~powerassist.diagrams.arm_closed_loop.settling_of_samples` of the error on the grid, the
function :func:`~powerassist.diagrams.arm_closed_loop.settling` uses. Tests check the
right-hand side against the general (vectorised) resolution functions, and the settling times
against Drake's ensemble and a fine fixed-step reference, with binding muscle limits too.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit
from numba.extending import register_jitable

from powerassist.core import numba_cache
from powerassist.core.validation import as_array, positive
from powerassist.diagrams import arm_closed_loop
from powerassist.systems.arm import arm_jit
from powerassist.systems.arm.arm_dynamics import Q, TwoLinkArmParameters
from powerassist.systems.arm.arm_jit import (
    MAX_STEPS,
    NONFINITE,
    OK,
    PAR_DYN,
    PAR_L2,
    PAR_MARGIN,
    SINGULAR,
    STEP_TOO_SMALL,
    THETA1,
    THETA2,
    closed_loop_rhs_batch,
    closed_loop_rhs_into,
)
from powerassist.systems.arm.arm_kinematics import check_in_workspace, position_entries
from powerassist.systems.redundancy.resolution import MuscleLimits

register_jitable(arm_closed_loop.settling_of_samples)
numba_cache.install()  # a corrupt or swapped cache file is recompiled, never loaded
arm_jit.drop_stale_cache([__file__], [arm_closed_loop.__file__])

METHODS = arm_jit.METHODS

_STATUS = {
    SINGULAR: "reached a singular configuration (|sin theta2| < {margin:g})",
    NONFINITE: "produced a non-finite state or derivative",
    MAX_STEPS: "needed more than {max_steps} steps",
    STEP_TOO_SMALL: "needed a step below 1e-12 s",
}

#: Fields of one arm's result row.
RESULT_FIELDS = ("st", "errtot", "steps", "evaluations", "status", "t_stop")
R_ST, R_ERRTOT, R_STEPS, R_EVALS, R_STATUS, R_T_STOP = range(len(RESULT_FIELDS))

# Dormand-Prince 5(4) tableau and Hairer's dense-output coefficients (dopri5.f, CONTD5)
_C2, _C3, _C4, _C5 = 1 / 5, 3 / 10, 4 / 5, 8 / 9
_A21 = 1 / 5
_A31, _A32 = 3 / 40, 9 / 40
_A41, _A42, _A43 = 44 / 45, -56 / 15, 32 / 9
_A51, _A52, _A53, _A54 = 19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729
_A61, _A62, _A63, _A64, _A65 = 9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656
_A71, _A73, _A74, _A75, _A76 = 35 / 384, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84
_E1, _E3, _E4, _E5, _E6, _E7 = (
    71 / 57600,
    -71 / 16695,
    71 / 1920,
    -17253 / 339200,
    22 / 525,
    -1 / 40,
)
_D1, _D3, _D4, _D5, _D6, _D7 = (
    -12715105075 / 11282082432,
    87487479700 / 32700410799,
    -10690763975 / 1880347072,
    701980252875 / 199316789632,
    -1453857185 / 822651844,
    69997945 / 29380423,
)


@njit(cache=True, inline="always")  # as arm_jit's helpers: no reference counting per call
def _err(y, par, xd0, xd1):
    x, z = position_entries(y[THETA1], y[THETA2], par[PAR_DYN], par[PAR_L2])
    return np.hypot(xd0 - x, xd1 - z)


@njit(cache=True)
def _one_arm(y0, xd0, xd1, par, Tv, V, method, t_final, dt, rtol, atol, max_steps, err):
    """Integrate one arm; fills ``err`` (the position error on the grid ``j dt``, m).

    Returns ``(steps, evaluations, status, t_stop)``.
    """
    y = y0.copy()
    k1 = np.empty(4)
    k2 = np.empty(4)
    k3 = np.empty(4)
    k4 = np.empty(4)
    k5 = np.empty(4)
    k6 = np.empty(4)
    k7 = np.empty(4)
    yt = np.empty(4)
    y5 = np.empty(4)
    yg = np.empty(4)
    work = np.empty((3, 6))  # the kernels' scratch space, allocated once per arm
    act = np.empty(6)
    t = 0.0
    status = closed_loop_rhs_into(y, xd0, xd1, par, Tv, V, method, k1, work, act)
    evals = 1
    steps = 0
    h = 1e-3
    n_grid = err.shape[0]
    err[0] = _err(y, par, xd0, xd1)
    for i in range(1, n_grid):
        err[i] = np.nan
    j = 1
    while status == OK and t < t_final:
        if steps >= max_steps:
            status = MAX_STEPS
            break
        if h < 1e-12:
            status = STEP_TOO_SMALL
            break
        if t + h > t_final:
            h = t_final - t
        for i in range(4):
            yt[i] = y[i] + h * _A21 * k1[i]
        status = closed_loop_rhs_into(yt, xd0, xd1, par, Tv, V, method, k2, work, act)
        if status != OK:
            break
        for i in range(4):
            yt[i] = y[i] + h * (_A31 * k1[i] + _A32 * k2[i])
        status = closed_loop_rhs_into(yt, xd0, xd1, par, Tv, V, method, k3, work, act)
        if status != OK:
            break
        for i in range(4):
            yt[i] = y[i] + h * (_A41 * k1[i] + _A42 * k2[i] + _A43 * k3[i])
        status = closed_loop_rhs_into(yt, xd0, xd1, par, Tv, V, method, k4, work, act)
        if status != OK:
            break
        for i in range(4):
            yt[i] = y[i] + h * (_A51 * k1[i] + _A52 * k2[i] + _A53 * k3[i] + _A54 * k4[i])
        status = closed_loop_rhs_into(yt, xd0, xd1, par, Tv, V, method, k5, work, act)
        if status != OK:
            break
        for i in range(4):
            yt[i] = y[i] + h * (
                _A61 * k1[i] + _A62 * k2[i] + _A63 * k3[i] + _A64 * k4[i] + _A65 * k5[i]
            )
        status = closed_loop_rhs_into(yt, xd0, xd1, par, Tv, V, method, k6, work, act)
        if status != OK:
            break
        for i in range(4):
            y5[i] = y[i] + h * (
                _A71 * k1[i] + _A73 * k3[i] + _A74 * k4[i] + _A75 * k5[i] + _A76 * k6[i]
            )
        status = closed_loop_rhs_into(y5, xd0, xd1, par, Tv, V, method, k7, work, act)
        evals += 6
        if status != OK:
            break
        e_norm = 0.0
        for i in range(4):
            e = h * (
                _E1 * k1[i] + _E3 * k3[i] + _E4 * k4[i] + _E5 * k5[i] + _E6 * k6[i] + _E7 * k7[i]
            )
            sc = atol + rtol * max(abs(y[i]), abs(y5[i]))
            e_norm += (e / sc) ** 2
        e_norm = np.sqrt(e_norm / 4.0)
        if e_norm <= 1.0:
            steps += 1
            t_new = t + h
            # the grid points in (t, t_new], from the continuous extension
            while j < n_grid and j * dt <= t_new + 1e-12:
                s = (j * dt - t) / h
                s1 = 1.0 - s
                for i in range(4):
                    ydiff = y5[i] - y[i]
                    bspl = h * k1[i] - ydiff
                    r3 = ydiff - h * k7[i] - bspl
                    r4 = h * (
                        _D1 * k1[i]
                        + _D3 * k3[i]
                        + _D4 * k4[i]
                        + _D5 * k5[i]
                        + _D6 * k6[i]
                        + _D7 * k7[i]
                    )
                    yg[i] = y[i] + s * (ydiff + s1 * (bspl + s * (r3 + s1 * r4)))
                err[j] = _err(yg, par, xd0, xd1)
                j += 1
            t = t_new
            for i in range(4):
                y[i] = y5[i]
                k1[i] = k7[i]
            fac = 0.9 * e_norm ** (-0.2) if e_norm > 0 else 5.0
            h = h * min(5.0, max(0.2, fac))
        else:
            h = h * max(0.2, 0.9 * e_norm ** (-0.2))
    return steps, evals, status, t


@njit(cache=True)
def _batch(y0, Xd, par, Tv, V, method, t_final, lim, dt, rtol, atol, max_steps):
    n = y0.shape[0]
    res = np.empty((n, len(RESULT_FIELDS)))
    err = np.empty(int(np.floor((t_final + 0.5 * dt) / dt)) + 1)
    for k in range(n):
        steps, evals, status, t_stop = _one_arm(
            y0[k], Xd[k, 0], Xd[k, 1], par, Tv, V, method, t_final, dt, rtol, atol, max_steps, err
        )
        st, errtot = arm_closed_loop.settling_of_samples(err, dt, lim)
        res[k, R_ST] = st
        res[k, R_ERRTOT] = errtot
        res[k, R_STEPS] = steps
        res[k, R_EVALS] = evals
        res[k, R_STATUS] = status
        res[k, R_T_STOP] = t_stop
    return res


@njit(cache=True)
def settling_rows(err, dt, lim):
    """:func:`~powerassist.diagrams.arm_closed_loop.settling_of_samples` of each row of ``err``."""
    out = np.empty((err.shape[0], 2))
    for k in range(err.shape[0]):
        out[k, 0], out[k, 1] = arm_closed_loop.settling_of_samples(err[k], dt, lim)
    return out


@dataclass
class BatchResult:
    """Settling times ``st`` (s), total errors ``errtot`` (m s) and integrator work per arm."""

    st: np.ndarray
    errtot: np.ndarray
    steps: np.ndarray
    evaluations: np.ndarray


def pack_constants(params=None, gains=None, limits=None):
    """``(par, Tv, V)`` of :func:`~powerassist.systems.arm.arm_jit.pack` with the study's defaults.

    Paper parameters and gains, :data:`~powerassist.diagrams.arm_closed_loop.NONSATURATING_LIMITS`
    and the controllers' singular margin, for users' own integrators over
    :func:`~powerassist.systems.arm.arm_jit.closed_loop_rhs`.
    """
    from powerassist.systems.arm.arm_control import SINGULAR_MARGIN
    from powerassist.systems.arm.arm_controllers import PAPER_GAINS

    return arm_jit.pack(
        params or TwoLinkArmParameters(),
        PAPER_GAINS if gains is None else gains,
        limits or MuscleLimits.symmetric(arm_closed_loop.NONSATURATING_LIMITS),
        SINGULAR_MARGIN,
    )


def closed_loop_derivatives(
    method: str,
    x,
    X_des,
    params: TwoLinkArmParameters | None = None,
    gains=None,
    limits: MuscleLimits | None = None,
) -> np.ndarray:
    """The compiled closed-loop derivative ``dx/dt`` for arm states ``x`` (N, 4), targets (N, 2) m.

    The same function the batch integrator steps; exposed for tests and for users' own
    integrators (e.g. a fixed-step reference).
    """
    m = arm_jit.method_code(method, "closed_loop_derivatives")
    par, Tv, V = pack_constants(params, gains, limits)
    x = np.ascontiguousarray(np.atleast_2d(as_array(x, "closed_loop_derivatives: x", last_dim=4)))
    X_des = as_array(X_des, "closed_loop_derivatives: X_des [m]", last_dim=2)
    X_des = np.ascontiguousarray(np.broadcast_to(X_des, (x.shape[0], 2)))
    out = np.empty_like(x)
    k, code = closed_loop_rhs_batch(x, X_des, par, Tv, V, m, out)
    if code != OK:
        raise ValueError(
            f"closed_loop_derivatives ({method}): arm {k} at state {x[k]} "
            + _STATUS[code].format(margin=par[PAR_MARGIN], max_steps=0)
        )
    return out


def warm_up() -> None:
    """Compile (or load from numba's cache) the kernels, e.g. before forking sweep workers."""
    x = np.array([[0.0, 0.5, 0.0, 0.0]])
    for m in METHODS:
        closed_loop_derivatives(m, x, [[1.5, 0.5]])
        simulate_settling(m, x[:, Q], [[1.5, 0.5]], 0.002, 0.01)


def simulate_settling(
    method: str,
    q0,
    X_des,
    t_final: float,
    dist: float,
    *,
    rtol: float = 1e-9,
    atol: float = 1e-11,
    params: TwoLinkArmParameters | None = None,
    gains=None,
    limits: MuscleLimits | None = None,
    band: float = 0.02,
    dt: float = 1e-3,
    max_steps: int = 200_000,
) -> BatchResult:
    """Settling time and total error of N arms from rest, each with its own adaptive steps.

    Parameters
    ----------
    method : {"pdc", "nlpdc"}
        The NLPDC paper's controller with PDC or NLPDC activations.
    q0 : array_like, shape (N, 2) or (2,)
        Initial joint angles, rad (the arms start at rest).
    X_des : array_like, shape (N, 2) or (2,)
        Targets, m.
    t_final, dist : float
        Simulated time (s) and the step distance (m) that sets the band ``band * dist``.
    rtol, atol : float
        Dormand-Prince error tolerances per arm (relative, and absolute in rad and rad/s).

    Raises
    ------
    ValueError
        For an unknown method, non-finite or wrongly shaped inputs, a target outside the
        workspace, or an arm that reaches a singular configuration or diverges (naming the arm,
        its target and the time).
    """
    m = arm_jit.method_code(method, "simulate_settling")
    p = params or TwoLinkArmParameters()
    t_final, dist, rtol, atol, band, dt = (
        float(v)
        for v in positive(
            [t_final, dist, rtol, atol, band, dt],
            "simulate_settling: (t_final [s], dist [m], rtol, atol, band, dt [s])",
            6,
        )
    )
    if isinstance(max_steps, bool) or not isinstance(max_steps, (int, np.integer)) or max_steps < 1:
        raise ValueError(f"simulate_settling: max_steps must be an integer >= 1; got {max_steps!r}")
    q0 = np.atleast_2d(np.asarray(q0, dtype=float))
    X_des = np.atleast_2d(np.asarray(X_des, dtype=float))
    n = max(q0.shape[0], X_des.shape[0])
    if q0.shape[-1] != 2 or X_des.shape[-1] != 2:
        raise ValueError("simulate_settling: q0 and X_des need 2 columns (rad; m)")
    q0 = np.ascontiguousarray(np.broadcast_to(q0, (n, 2)))
    X_des = np.ascontiguousarray(np.broadcast_to(X_des, (n, 2)))
    for name, v in (("q0", q0), ("X_des", X_des)):
        if not np.all(np.isfinite(v)):
            raise ValueError(
                f"simulate_settling: {name} must be finite; row {int(np.argmax(~np.isfinite(v).all(1)))} is not"
            )
    check_in_workspace(X_des, p.lengths, "simulate_settling")
    par, Tv, V = pack_constants(p, gains, limits)
    y0 = np.column_stack([q0, np.zeros((n, 2))])
    res = _batch(y0, X_des, par, Tv, V, m, float(t_final), band * dist, dt, rtol, atol, max_steps)
    status = res[:, R_STATUS].astype(int)
    if status.any():
        k = int(np.argmax(status != OK))
        raise ValueError(
            f"simulate_settling ({method}): arm {k} (q0 = {np.degrees(q0[k]).round(3)} deg, target "
            f"({X_des[k, 0]:.4g}, {X_des[k, 1]:.4g}) m) "
            + _STATUS[status[k]].format(margin=par[PAR_MARGIN], max_steps=max_steps)
            + f" at t = {res[k, R_T_STOP]:.4f} s"
        )
    return BatchResult(
        res[:, R_ST], res[:, R_ERRTOT], res[:, R_STEPS].astype(int), res[:, R_EVALS].astype(int)
    )


if __name__ == "__main__":  # python -m powerassist.diagrams.arm_batch: fill numba's cache
    warm_up()
