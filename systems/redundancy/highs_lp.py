"""``scipy.optimize.linprog(method="highs")`` for many small LPs: the same HiGHS solve, set up once.

The LP resolvers (:func:`~powerassist.systems.redundancy.resolution.lp_max_force`, eq. (5.39), and
:func:`~powerassist.systems.redundancy.resolution.lp_min_infinity_norm`, (5.40)) solve one LP of
four variables per direction or torque. ``linprog`` spends most of such a call around the solver:
it re-validates and converts the arguments, builds a sparse matrix and sets every solver option
through a new HiGHS option manager per option (measured 2.3 ms a call, 1.5 ms of it in scipy's
``_highs_wrapper``, of which the solve ~0.3 ms).

:meth:`HighsLp.solve` hands HiGHS what ``linprog`` hands it (the converted bounds, the CSC matrix of the
stacked constraints, the same option values, a fresh solver per LP), so the solution is the one
``linprog`` returns, to the bit (``tests/systems/redundancy/test_highs_lp.py`` compares them).
It uses scipy's private HiGHS bindings; where they are missing or the solve is not optimal it
calls ``linprog`` itself, so every failure is reported exactly as before.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linprog


def _bindings():
    """scipy's HiGHS bindings and the options linprog sets (``None`` if not available)."""
    try:
        from scipy.optimize._highspy import _core as h
        from scipy.optimize._linprog_highs import _replace_inf
        from scipy.optimize._linprog_util import _check_result
    except ImportError:  # another scipy layout: linprog itself
        return None
    return h, _replace_inf, _check_result


_BINDINGS = _bindings()


def _options(h, tolerances: dict):
    """The HiGHS options of ``linprog(method="highs", options=tolerances)``.

    Those ``_linprog_highs`` passes that are not ``None`` (``_highs_wrapper`` skips ``None``
    values and ``sense``), with ``presolve`` as HiGHS's string; the feasibility tolerances only
    where given (HiGHS's defaults otherwise, as there).
    """
    o = h.HighsOptions()
    o.presolve = "on"
    o.highs_debug_level = h.HighsDebugLevel.kHighsDebugLevelNone
    o.log_to_console = False
    o.output_flag = False
    o.simplex_strategy = h.simplex_constants.SimplexStrategy.kSimplexStrategyDual
    for key, value in tolerances.items():
        setattr(o, key, float(value))
    return o


class HighsLp:
    """``min c x`` s.t. ``A_ub x <= b_ub``, ``A_eq x = b_eq``, ``bounds``: one shape, many solves.

    ``c``, ``A_ub``, ``b_ub``, ``bounds`` are fixed; :meth:`solve` takes ``A_eq`` and ``b_eq``.
    ``options`` as ``linprog``'s (only the two feasibility tolerances).
    """

    def __init__(self, c, bounds, options: dict, A_ub=None, b_ub=None):
        self._c = np.asarray(c, dtype=float)
        self._bounds = bounds
        self._A_ub, self._b_ub = A_ub, b_ub
        self._linprog_options = dict(options)
        n = self._c.size
        # linprog's _clean_inputs: bounds (N, 2) with None -> -inf (lower), inf (upper)
        b = np.array(bounds, dtype=float)
        b[np.isnan(b[:, 0]), 0] = -np.inf
        b[np.isnan(b[:, 1]), 1] = np.inf
        self._clean_bounds = b
        self._A_ub_clean = (
            np.empty((0, n)) if A_ub is None else np.asarray(A_ub, dtype=float).reshape(-1, n)
        )
        self._b_ub_clean = np.empty(0) if b_ub is None else np.asarray(b_ub, dtype=float).ravel()
        self._fast = _BINDINGS is not None and set(options) <= {
            "primal_feasibility_tolerance",
            "dual_feasibility_tolerance",
        }
        if self._fast:
            h, replace_inf, _ = _BINDINGS
            self._options = _options(h, options)
            # _linprog_highs: separate bounds; the rows lhs <= A x <= rhs, inf -> kHighsInf
            lb, ub = b.T.copy()
            self._lb, self._ub = replace_inf(lb), replace_inf(ub)
            self._lhs_ub = np.full_like(self._b_ub_clean, -np.inf)

    def _linprog(self, A_eq, b_eq):
        return linprog(
            self._c,
            A_ub=self._A_ub,
            b_ub=self._b_ub,
            A_eq=A_eq,
            b_eq=b_eq,
            bounds=self._bounds,
            method="highs",
            options=self._linprog_options,
        )

    def solve(self, A_eq, b_eq):
        """``(status, x, message)`` of ``linprog`` for this ``A_eq``, ``b_eq`` (status 0: optimal)."""
        if not self._fast:
            res = self._linprog(A_eq, b_eq)
            return res.status, res.x, res.message
        h, replace_inf, check_result = _BINDINGS
        A_eq = np.asarray(A_eq, dtype=float)
        b_eq = np.asarray(b_eq, dtype=float).ravel()
        lhs = replace_inf(np.concatenate((self._lhs_ub, b_eq)))
        rhs = replace_inf(np.concatenate((self._b_ub_clean, b_eq)))
        A = np.vstack((self._A_ub_clean, A_eq))
        # csc_array(A): the nonzeros column by column, rows ascending
        nz = A.T != 0
        start = np.concatenate(([0], np.cumsum(nz.sum(axis=1)))).astype(np.int32)
        index = np.nonzero(nz)[1].astype(np.int32)
        lp = h.HighsLp()
        n, m = self._c.size, rhs.size
        lp.num_col_ = n
        lp.num_row_ = m
        lp.a_matrix_.num_col_ = n
        lp.a_matrix_.num_row_ = m
        lp.a_matrix_.format_ = h.MatrixFormat.kColwise
        lp.col_cost_ = self._c
        lp.col_lower_ = self._lb
        lp.col_upper_ = self._ub
        lp.row_lower_ = lhs
        lp.row_upper_ = rhs
        lp.a_matrix_.start_ = start
        lp.a_matrix_.index_ = index
        lp.a_matrix_.value_ = A.T[nz]
        highs = h._Highs()
        if (
            highs.passOptions(self._options) == h.HighsStatus.kError
            or highs.passModel(lp) == h.HighsStatus.kError
            or highs.run() == h.HighsStatus.kError
            or highs.getModelStatus() != h.HighsModelStatus.kOptimal
        ):  # not optimal: linprog's own status and message
            res = self._linprog(A_eq, b_eq)
            return res.status, res.x, res.message
        solution = highs.getSolution()
        x = np.array(solution.col_value)
        residual = rhs - solution.row_value
        k = self._b_ub_clean.size
        fun = highs.getInfo().objective_function_value
        status, message = check_result(
            x, fun, 0, residual[:k], residual[k:], self._clean_bounds, 1e-9, "", None
        )
        if status != 0:  # linprog's check of the solution failed: its own result
            res = self._linprog(A_eq, b_eq)
            return res.status, res.x, res.message
        return 0, x, message
