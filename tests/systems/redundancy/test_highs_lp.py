"""HighsLp, the LP resolvers' set-up-once HiGHS call, returns linprog's solution bit for bit."""

import numpy as np
from scipy.optimize import linprog

from powerassist.systems.redundancy import resolution as rr
from powerassist.systems.redundancy.highs_lp import HighsLp


def test_max_force_lps_equal_linprog():
    # eq. (5.39) as lp_max_force states it, unequal limits, directions with a zero component
    rng = np.random.default_rng(3)
    c = np.array([0.0, 0.0, 0.0, -1.0])
    for k in range(100):
        lim = rr.MuscleLimits(tuple(rng.uniform(0.1, 3, 3)), tuple(rng.uniform(0.1, 3, 3)), 0.7)
        bounds = [*zip(lim.torque_lower, lim.torque_upper, strict=True), (0.0, None)]
        b = rng.normal(size=2) if k % 10 else np.array([0.0, rng.normal()])
        A_eq = np.hstack([rr.TRANSMISSION, -b[:, None]])
        status, x, _ = HighsLp(c, bounds, rr._HIGHS_OPTIONS).solve(A_eq, np.zeros(2))
        res = linprog(
            c, A_eq=A_eq, b_eq=np.zeros(2), bounds=bounds, method="highs", options=rr._HIGHS_OPTIONS
        )
        assert status == res.status == 0
        assert np.array_equal(x, res.x)


def test_min_infinity_norm_lps_equal_linprog():
    # eq. (5.40) as lp_min_infinity_norm states it (inequality rows too); one set-up, many T
    rng = np.random.default_rng(4)
    m = np.array([0.5, 2.0, 1.3])
    eye = np.eye(3)
    A_ub = np.vstack([np.hstack([eye, -m[:, None]]), np.hstack([-eye, -m[:, None]])])
    A_eq = np.hstack([rr.TRANSMISSION, np.zeros((2, 1))])
    c = np.array([0.0, 0.0, 0.0, 1.0])
    bounds = [(None, None)] * 3 + [(0.0, None)]
    lp = HighsLp(c, bounds, rr._HIGHS_OPTIONS, A_ub=A_ub, b_ub=np.zeros(6))
    for _ in range(100):
        T = rng.normal(size=2)
        T = T / np.max(np.abs(T))
        status, x, _ = lp.solve(A_eq, T)
        res = linprog(
            c,
            A_ub=A_ub,
            b_ub=np.zeros(6),
            A_eq=A_eq,
            b_eq=T,
            bounds=bounds,
            method="highs",
            options=rr._HIGHS_OPTIONS,
        )
        assert status == res.status == 0
        assert np.array_equal(x, res.x)


def test_an_infeasible_lp_reports_linprog_status_and_message():
    # the fast path hands anything but an optimal solve to linprog itself
    c = np.array([1.0, 1.0])
    bounds = [(0.0, 1.0), (0.0, 1.0)]
    status, x, message = HighsLp(c, bounds, {}).solve(np.array([[1.0, 1.0]]), [5.0])
    res = linprog(c, A_eq=[[1.0, 1.0]], b_eq=[5.0], bounds=bounds, method="highs")
    assert (status, message) == (res.status, res.message)
    assert status == 2
    assert x is None and res.x is None
