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

The equations are the chain of the Drake diagram, per arm: eq. (19) ``F^v``, the equivalent
force ``F_eq = J^-T I J^-1 (F^v - Jdot qdot)`` (ERRATA), the PDC / NLPDC maximum-force
activations for its direction (Tab. I, Tab. 5.2/5.3 with (5.57)-(5.62)), eq. (20) scaling,
``tau_i = (f_i - e_i) r``, ``T = B tau`` and the arm ``M(q) qdd + C(q, qd) qd + b qd = T``.
Tests check the right-hand side against the Drake systems' numpy functions and the settling
times against Drake's ensemble and a fine fixed-step reference.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from powerassist.systems.arm.arm_dynamics import TwoLinkArmParameters
from powerassist.systems.arm.arm_kinematics import check_in_workspace
from powerassist.systems.redundancy.resolution import TRANSMISSION, MuscleLimits, vertex_activations

METHODS = {"pdc": 0, "nlpdc": 1}

# status codes of the kernel
_OK, _SINGULAR, _NONFINITE, _MAX_STEPS, _STEP_TOO_SMALL = 0, 1, 2, 3, 4
_STATUS = {
    _SINGULAR: "reached a singular configuration (|sin theta2| < {margin:g})",
    _NONFINITE: "produced a non-finite state or derivative",
    _MAX_STEPS: "needed more than {max_steps} steps",
    _STEP_TOO_SMALL: "needed a step below 1e-12 s",
}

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


@njit(cache=True, fastmath=False)
def _rhs(y, xd0, xd1, par, Tv, V, method, out):
    """Closed-loop derivative of one arm; returns a status code (0 = ok)."""
    l1, l2, m1, m2, c1l, c2l, I1, I2, b1d, b2d, P, D, r, e1, e2, e3, f1, f2, f3, margin = par
    q1, q2, w1, w2 = y[0], y[1], y[2], y[3]
    s1, c1 = np.sin(q1), np.cos(q1)
    s12, c12 = np.sin(q1 + q2), np.cos(q1 + q2)
    s2, c2 = np.sin(q2), np.cos(q2)
    if abs(s2) < margin:
        return 1
    a = -l1 * s1 - l2 * s12
    b = -l2 * s12
    c = l1 * c1 + l2 * c12
    d = l2 * c12
    det = a * d - b * c
    X0 = l1 * c1 + l2 * c12
    X1 = l1 * s1 + l2 * s12
    Xd0 = a * w1 + b * w2
    Xd1 = c * w1 + d * w2
    w12 = w1 + w2
    jd0 = -l1 * c1 * w1 * w1 - l2 * c12 * w12 * w12
    jd1 = -l1 * s1 * w1 * w1 - l2 * s12 * w12 * w12
    # eq. (19) and the equivalent force (ERRATA)
    v0 = P * (xd0 - X0) - D * Xd0 - jd0
    v1 = P * (xd1 - X1) - D * Xd1 - jd1
    u0 = (d * v0 - b * v1) / det
    u1 = (-c * v0 + a * v1) / det
    M11 = I1 + I2 + m1 * c1l * c1l + m2 * (l1 * l1 + c2l * c2l + 2 * l1 * c2l * c2)
    M12 = I2 + m2 * (c2l * c2l + l1 * c2l * c2)
    M22 = I2 + m2 * c2l * c2l
    T0 = M11 * u0 + M12 * u1
    T1 = M12 * u0 + M22 * u1
    # J^-T T
    Fe0 = (d * T0 - c * T1) / det
    Fe1 = (-b * T0 + a * T1) / det
    mag = np.hypot(Fe0, Fe1)
    theta = np.arctan2(Fe1, Fe0)
    # hexagon vertex directions (Tab. 5.2 step 1)
    two_pi = 2.0 * np.pi
    ang = np.empty(6)
    Fx = np.empty(6)
    Fy = np.empty(6)
    for k in range(6):
        Fx[k] = (d * Tv[k, 0] - c * Tv[k, 1]) / det
        Fy[k] = (-b * Tv[k, 0] + a * Tv[k, 1]) / det
        ang[k] = np.arctan2(Fy[k], Fx[k]) % two_pi
    sg = 1.0 if s2 > 0 else -1.0
    # the sector holding theta (Tab. 5.2), else the nearest one; its dist and span are kept
    k = -1
    best = np.inf
    dist_k = span_k = 0.0
    for j in range(6):
        dist = (sg * (theta - ang[j])) % two_pi
        span = (sg * (ang[(j + 1) % 6] - ang[j])) % two_pi
        if dist < span:
            k, dist_k, span_k = j, dist, span
            break
        if dist - span < best:
            best = dist - span
            k, dist_k, span_k = j, dist, span
    kn = (k + 1) % 6
    act = np.empty(6)
    if method == 0:  # PDC: linear interpolation between the vertices (Tab. I)
        frac = dist_k / span_k
        for i in range(6):
            act[i] = V[k, i] + (V[kn, i] - V[k, i]) * frac
        Fm0 = Fx[k] + frac * (Fx[kn] - Fx[k])
        Fm1 = Fy[k] + frac * (Fy[kn] - Fy[k])
    else:  # NLPDC: (5.57)-(5.62)
        ct, st = np.cos(theta), np.sin(theta)
        bb1 = a * ct + c * st
        bb2 = b * ct + d * st
        if k == 0:
            value = (-f1 - e2) * bb1 / (bb2 - bb1) - f1
            pair = 2
        elif k == 1:
            value = (f1 + f3) * bb2 / bb1 - f3
            pair = 1
        elif k == 2:
            value = (f2 + f3) * bb1 / bb2 - f3
            pair = 0
        elif k == 3:
            value = (e1 + f2) * bb1 / (bb2 - bb1) + e1
            pair = 2
        elif k == 4:
            value = (-e1 - e3) * bb2 / bb1 + e3
            pair = 1
        else:
            value = (-e2 - e3) * bb1 / bb2 + e3
            pair = 0
        for i in range(6):
            act[i] = V[k, i]
        act[2 * pair] = max(-value, 0.0)
        act[2 * pair + 1] = max(value, 0.0)
        ta0 = (act[1] - act[0]) * r
        ta1 = (act[3] - act[2]) * r
        ta2 = (act[5] - act[4]) * r
        Tm0 = ta0 + ta2
        Tm1 = ta1 + ta2
        Fm0 = (d * Tm0 - c * Tm1) / det
        Fm1 = (-b * Tm0 + a * Tm1) / det
    # eq. (20)
    scale = mag / max(np.hypot(Fm0, Fm1), 1e-300)
    tau0 = (act[1] - act[0]) * r * scale
    tau1 = (act[3] - act[2]) * r * scale
    tau2 = (act[5] - act[4]) * r * scale
    Tj0 = tau0 + tau2  # T = B tau, B = [[1, 0, 1], [0, 1, 1]]
    Tj1 = tau1 + tau2
    h = -m2 * l1 * c2l * s2
    rhs0 = Tj0 - h * (2 * w1 * w2 + w2 * w2) - b1d * w1
    rhs1 = Tj1 + h * w1 * w1 - b2d * w2
    detM = M11 * M22 - M12 * M12
    out[0] = w1
    out[1] = w2
    out[2] = (M22 * rhs0 - M12 * rhs1) / detM
    out[3] = (-M12 * rhs0 + M11 * rhs1) / detM
    for i in range(4):
        if not np.isfinite(out[i]):
            return 2
    return 0


@njit(cache=True)
def _err(y, l1, l2, xd0, xd1):
    q1, q2 = y[0], y[1]
    x = l1 * np.cos(q1) + l2 * np.cos(q1 + q2)
    z = l1 * np.sin(q1) + l2 * np.sin(q1 + q2)
    return np.hypot(xd0 - x, xd1 - z)


@njit(cache=True)
def _one_arm(y0, xd0, xd1, par, Tv, V, method, t_final, lim, dt, rtol, atol, max_steps, result):
    """Integrate one arm; result = (st, errtot, steps, evals, status, t_stop)."""
    l1, l2 = par[0], par[1]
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
    t = 0.0
    status = _rhs(y, xd0, xd1, par, Tv, V, method, k1)
    evals = 1
    steps = 0
    h = 1e-3
    # settling bookkeeping on the grid t_j = j dt (as arm_closed_loop.settling)
    n_grid = int(np.floor((t_final + 0.5 * dt) / dt)) + 1
    j = 1
    e_prev = _err(y, l1, l2, xd0, xd1)
    t_prev = 0.0
    inside = False
    st = np.nan
    errtot = np.nan
    integral = 0.0
    while status == 0 and t < t_final:
        if steps >= max_steps:
            status = 3
            break
        if h < 1e-12:
            status = 4
            break
        if t + h > t_final:
            h = t_final - t
        for i in range(4):
            yt[i] = y[i] + h * _A21 * k1[i]
        status = _rhs(yt, xd0, xd1, par, Tv, V, method, k2)
        if status != 0:
            break
        for i in range(4):
            yt[i] = y[i] + h * (_A31 * k1[i] + _A32 * k2[i])
        status = _rhs(yt, xd0, xd1, par, Tv, V, method, k3)
        if status != 0:
            break
        for i in range(4):
            yt[i] = y[i] + h * (_A41 * k1[i] + _A42 * k2[i] + _A43 * k3[i])
        status = _rhs(yt, xd0, xd1, par, Tv, V, method, k4)
        if status != 0:
            break
        for i in range(4):
            yt[i] = y[i] + h * (_A51 * k1[i] + _A52 * k2[i] + _A53 * k3[i] + _A54 * k4[i])
        status = _rhs(yt, xd0, xd1, par, Tv, V, method, k5)
        if status != 0:
            break
        for i in range(4):
            yt[i] = y[i] + h * (
                _A61 * k1[i] + _A62 * k2[i] + _A63 * k3[i] + _A64 * k4[i] + _A65 * k5[i]
            )
        status = _rhs(yt, xd0, xd1, par, Tv, V, method, k6)
        if status != 0:
            break
        for i in range(4):
            y5[i] = y[i] + h * (
                _A71 * k1[i] + _A73 * k3[i] + _A74 * k4[i] + _A75 * k5[i] + _A76 * k6[i]
            )
        status = _rhs(y5, xd0, xd1, par, Tv, V, method, k7)
        evals += 6
        if status != 0:
            break
        err = 0.0
        for i in range(4):
            e = h * (
                _E1 * k1[i] + _E3 * k3[i] + _E4 * k4[i] + _E5 * k5[i] + _E6 * k6[i] + _E7 * k7[i]
            )
            sc = atol + rtol * max(abs(y[i]), abs(y5[i]))
            err += (e / sc) ** 2
        err = np.sqrt(err / 4.0)
        if err <= 1.0:
            steps += 1
            t_new = t + h
            # the grid points in (t, t_new], from the continuous extension
            while j < n_grid and j * dt <= t_new + 1e-12:
                tg = j * dt
                s = (tg - t) / h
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
                e_g = _err(yg, l1, l2, xd0, xd1)
                now_in = e_g <= lim
                frac = (e_prev - lim) / max(e_prev - e_g, 1e-300)
                frac = min(max(frac, 0.0), 1.0)
                tc = t_prev + frac * (tg - t_prev)
                if now_in and not inside:
                    st = tc
                    errtot = integral + 0.5 * (e_prev + (e_prev + frac * (e_g - e_prev))) * (
                        tc - t_prev
                    )
                if inside and not now_in:
                    st = np.nan
                    errtot = np.nan
                integral += 0.5 * (e_prev + e_g) * (tg - t_prev)
                inside = now_in
                e_prev = e_g
                t_prev = tg
                j += 1
            t = t_new
            for i in range(4):
                y[i] = y5[i]
                k1[i] = k7[i]
            fac = 0.9 * err ** (-0.2) if err > 0 else 5.0
            h = h * min(5.0, max(0.2, fac))
        else:
            h = h * max(0.2, 0.9 * err ** (-0.2))
    result[0] = st
    result[1] = errtot
    result[2] = steps
    result[3] = evals
    result[4] = status
    result[5] = t


@njit(cache=True)
def _batch(y0, Xd, par, Tv, V, method, t_final, lim, dt, rtol, atol, max_steps):
    n = y0.shape[0]
    res = np.empty((n, 6))
    r = np.empty(6)
    for k in range(n):
        _one_arm(
            y0[k],
            Xd[k, 0],
            Xd[k, 1],
            par,
            Tv,
            V,
            method,
            t_final,
            lim,
            dt,
            rtol,
            atol,
            max_steps,
            r,
        )
        res[k] = r
    return res


@dataclass
class BatchResult:
    """Settling times ``st`` (s), total errors ``errtot`` (m s) and integrator work per arm."""

    st: np.ndarray
    errtot: np.ndarray
    steps: np.ndarray
    evaluations: np.ndarray


def _pack(params: TwoLinkArmParameters, gains, limits: MuscleLimits, margin: float):
    p = params
    par = np.array(
        [
            *p.lengths,
            *p.masses,
            *p.com,
            *p.inertias,
            *p.joint_damping,
            *(float(g) for g in gains),
            limits.moment_arm,
            *limits.e,
            *limits.f,
            margin,
        ],
        dtype=float,
    )
    V = vertex_activations(limits)
    r = limits.moment_arm
    tau = np.stack([(V[:, 2 * i + 1] - V[:, 2 * i]) * r for i in range(3)], -1)
    return par, np.ascontiguousarray(tau @ TRANSMISSION.T), np.ascontiguousarray(V)


@njit(cache=True)
def _rhs_batch(x, Xd, par, Tv, V, method, out):
    for k in range(x.shape[0]):
        code = _rhs(x[k], Xd[k, 0], Xd[k, 1], par, Tv, V, method, out[k])
        if code:
            return k, code
    return -1, 0


def _defaults(params, gains, limits):
    from powerassist.diagrams.arm_closed_loop import NONSATURATING_LIMITS
    from powerassist.systems.arm.arm_control import SINGULAR_MARGIN
    from powerassist.systems.arm.arm_controllers import PAPER_GAINS

    return _pack(
        params or TwoLinkArmParameters(),
        PAPER_GAINS if gains is None else gains,
        limits or MuscleLimits.symmetric(NONSATURATING_LIMITS),
        SINGULAR_MARGIN,
    )


def _method(method: str, where: str) -> int:
    if method not in METHODS:
        raise ValueError(f"{where}: method must be one of {tuple(METHODS)}; got {method!r}")
    return METHODS[method]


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
    from powerassist.systems.arm.arm_control import SINGULAR_MARGIN

    m = _method(method, "closed_loop_derivatives")
    par, Tv, V = _defaults(params, gains, limits)
    x = np.ascontiguousarray(np.atleast_2d(np.asarray(x, dtype=float)))
    X_des = np.ascontiguousarray(np.broadcast_to(np.asarray(X_des, dtype=float), (x.shape[0], 2)))
    out = np.empty_like(x)
    k, code = _rhs_batch(x, X_des, par, Tv, V, m, out)
    if code:
        raise ValueError(
            f"closed_loop_derivatives ({method}): arm {k} at state {x[k]} "
            + _STATUS[code].format(margin=SINGULAR_MARGIN, max_steps=0)
        )
    return out


def warm_up() -> None:
    """Compile (or load from numba's cache) the kernels, e.g. before forking sweep workers."""
    x = np.array([[0.0, 0.5, 0.0, 0.0]])
    for m in METHODS:
        closed_loop_derivatives(m, x, [[1.5, 0.5]])
        simulate_settling(m, x[:, :2], [[1.5, 0.5]], 0.002, 0.01)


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
    from powerassist.systems.arm.arm_control import SINGULAR_MARGIN

    m = _method(method, "simulate_settling")
    p = params or TwoLinkArmParameters()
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
    par, Tv, V = _defaults(p, gains, limits)
    y0 = np.column_stack([q0, np.zeros((n, 2))])
    res = _batch(y0, X_des, par, Tv, V, m, float(t_final), band * dist, dt, rtol, atol, max_steps)
    status = res[:, 4].astype(int)
    if status.any():
        k = int(np.argmax(status != 0))
        raise ValueError(
            f"simulate_settling ({method}): arm {k} (q0 = {np.degrees(q0[k]).round(3)} deg, target "
            f"({X_des[k, 0]:.4g}, {X_des[k, 1]:.4g}) m) "
            + _STATUS[status[k]].format(margin=SINGULAR_MARGIN, max_steps=max_steps)
            + f" at t = {res[k, 5]:.4f} s"
        )
    return BatchResult(res[:, 0], res[:, 1], res[:, 2].astype(int), res[:, 3].astype(int))


if __name__ == "__main__":  # python -m powerassist.diagrams.arm_batch: fill numba's cache
    warm_up()
