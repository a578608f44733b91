"""The arm's kernels compiled by numba: the closed loop of the NLPDC paper, per arm.

Nothing here re-derives an equation. The kernels are the plain functions of
:mod:`~powerassist.systems.arm.arm_kinematics`, :mod:`~powerassist.systems.arm.arm_dynamics`,
:mod:`~powerassist.systems.arm.arm_control`, :mod:`~powerassist.systems.redundancy.resolution`
and :func:`~powerassist.diagrams.arm_closed_loop.settling_of_samples`; numba's
``register_jitable`` makes each callable from compiled code while it stays an ordinary Python
function for the numpy and AutoDiffXd paths. This module composes them:

- :func:`max_force_activations`: eqs. (19)-(20) for N arms (the float path of
  :class:`~powerassist.systems.arm.arm_controllers.MaxForceArmController`);
- :func:`closed_loop_rhs`: controller, muscles (activations clipped at their maxima, as
  :class:`~powerassist.systems.arm.muscle_model.MuscleModel`), transmission and plant, the
  right-hand side that :mod:`powerassist.diagrams.arm_batch` integrates.

numba's cache does not see edits of the functions a cached function calls; the cache of this
module and of ``arm_batch`` is therefore dropped whenever a kernel's source changes (a hash of
the kernel modules kept beside the cache files).
"""

from __future__ import annotations

import hashlib
import inspect
from pathlib import Path

import numpy as np
from numba import njit
from numba.extending import register_jitable

from powerassist.core import numba_cache
from powerassist.systems.arm import arm_control, arm_dynamics, arm_kinematics
from powerassist.systems.arm.arm_dynamics import TwoLinkArmParameters
from powerassist.systems.redundancy import resolution as rr

#: The kernels compiled here (each also an ordinary Python function).
KERNELS = (
    arm_kinematics.kinematics_entries,
    arm_kinematics.jacobian_entries,
    arm_kinematics.position_entries,
    arm_kinematics.jacobian_dot_qdot_entries,
    arm_kinematics.solve_2x2,
    arm_kinematics.solve_2x2_transpose,
    arm_kinematics.actuator_to_joint_torque_entries,
    arm_dynamics.mass_matrix_entries,
    arm_dynamics.bias_torque_entries,
    arm_dynamics.joint_accelerations,
    rr.actuator_torque_entries,
    rr.saturate_activation,
    rr.sector_pair,
    rr.wrap_angle,
    rr.vertex_angle,
    rr.sector_dist_span,
    rr.nlpdc_difference_mode,
    rr.hexagon_sector_of,
    rr.max_force_direction_activations,
    arm_control.operational_space_torque,
    arm_control.max_force_controller,
)
for _k in KERNELS:
    register_jitable(_k)


def drop_stale_cache(modules, extra_sources=()) -> None:
    """Delete numba's cache files of ``modules`` (paths) if a kernel's source has changed.

    The kernels' modules, this module and ``extra_sources`` (paths) are hashed; the hash is kept
    beside the cache files. Call it before compiling anything that calls these kernels with
    ``cache=True`` (numba's cache sees only the caller's own file).
    """
    sources = [Path(inspect.getfile(m)) for m in (arm_kinematics, arm_dynamics, arm_control, rr)]
    sources += [Path(__file__)] + [Path(p) for p in extra_sources]  # this module's compositions
    digest = hashlib.sha256(b"".join(p.read_bytes() for p in sources)).hexdigest()
    for mod in modules:
        cache = Path(mod).parent / "__pycache__"
        stamp = cache / f"{Path(mod).stem}.kernels.sha256"
        try:
            if stamp.exists() and stamp.read_text() == digest:
                continue
            for f in list(cache.glob(f"{Path(mod).stem}.*.nbi")) + list(
                cache.glob(f"{Path(mod).stem}.*.nbc")
            ):
                f.unlink(missing_ok=True)
            cache.mkdir(exist_ok=True)
            stamp.write_text(digest)
        except OSError:  # a read-only install: numba then falls back to compiling in memory
            pass


numba_cache.install()  # a corrupt or swapped cache file is recompiled, never loaded
drop_stale_cache([__file__])

#: Plant state fields per arm (rad, rad, rad/s, rad/s).
THETA1, THETA2, THETA1_DOT, THETA2_DOT = 0, 1, 2, 3

#: Layout of the packed constants ``par`` (see :func:`pack`): l2, the dynamics constants
#: (l1, m1, m2, c1, c2, I1, I2, b1, b2), the gains P, D, the moment arm r, the muscle maxima
#: (e1, f1, e2, f2, e3, f3) and the singular margin on |sin theta2|.
PAR_L2 = 0
PAR_DYN, PAR_DYN_END = 1, 10
PAR_P, PAR_D, PAR_R = 10, 11, 12
PAR_LIMITS, PAR_LIMITS_END = 13, 19
PAR_MARGIN = 19

#: Status codes of :func:`closed_loop_rhs` and the batch integrator.
OK, SINGULAR, NONFINITE, MAX_STEPS, STEP_TOO_SMALL = 0, 1, 2, 3, 4

#: Kernel codes of the methods the compiled closed loop runs (from the resolver registry).
METHODS = {m.name: m.kernel for m in rr.RESOLVERS.values() if m.kernel is not None}


def method_code(method: str, where: str) -> int:
    """The kernel code of a compiled method; ``ValueError`` naming ``where`` otherwise."""
    if method not in METHODS:
        raise ValueError(f"{where}: method must be one of {tuple(METHODS)}; got {method!r}")
    return METHODS[method]


def pack(params: TwoLinkArmParameters, gains, limits: rr.MuscleLimits, margin: float):
    """``(par, Tv, V)``: the constants, the vertices' joint torques (6, 2) and activations (6, 6)."""
    e, f = limits.e, limits.f
    par = np.array(
        [
            float(params.lengths[1]),
            *params.dynamics_constants(),
            *(float(g) for g in gains),
            limits.moment_arm,
            e[0],
            f[0],
            e[1],
            f[1],
            e[2],
            f[2],
            margin,
        ],
        dtype=float,
    )
    V = rr.vertex_activations(limits)
    Tv = rr.activations_to_torques(V, limits.moment_arm) @ rr.TRANSMISSION.T
    return par, np.ascontiguousarray(Tv), np.ascontiguousarray(V)


# inline="always" on the per-evaluation helpers below: called as functions, each call counted
# references on the arrays it was given (atomic operations); numba inlines them into the
# integrator, which takes 38 % less CPU with every result bit for bit the same (issue #22).
# The registered kernels stay calls (inlining them all saved 20 % more but tripled the cold
# compile time, 5 s -> 16 s, and max_force_controller trips a numba IR check when inlined)
@njit(cache=True, inline="always")
def _dyn(par):
    """The dynamics constants as a tuple (no array view: no reference counting in the loop)."""
    i = PAR_DYN
    return (
        par[i], par[i + 1], par[i + 2], par[i + 3], par[i + 4],
        par[i + 5], par[i + 6], par[i + 7], par[i + 8],
    )  # fmt: skip


@njit(cache=True, inline="always")
def _limits6(par):
    i = PAR_LIMITS
    return (par[i], par[i + 1], par[i + 2], par[i + 3], par[i + 4], par[i + 5])


@njit(cache=True, inline="always")
def _controller(y, xd0, xd1, par, Tv, V, method, act, work):
    dyn = _dyn(par)
    return arm_control.max_force_controller(
        y[THETA1],
        y[THETA2],
        y[THETA1_DOT],
        y[THETA2_DOT],
        xd0,
        xd1,
        par[PAR_L2],
        dyn,
        par[PAR_P],
        par[PAR_D],
        Tv,
        V,
        _limits6(par),
        par[PAR_R],
        method,
        act,
        work,
    )


@njit(cache=True)
def _controller_batch(x, Xd, par, Tv, V, method, act, F):
    work = np.empty((3, 6))
    for k in range(x.shape[0]):
        F[k, 0], F[k, 1] = _controller(x[k], Xd[k, 0], Xd[k, 1], par, Tv, V, method, act[k], work)


@njit(cache=True)
def closed_loop_rhs(y, xd0, xd1, par, Tv, V, method, out):
    """Closed-loop derivative of one arm into ``out`` (4,); returns a status code (:data:`OK`).

    Controller (eqs. (19)-(20)), muscles clipped at their maxima, ``tau_i = (f_i - e_i) r``,
    ``T = A tau`` and the arm's ``M qdd + C qd + b qd = T``: the chain of the Drake diagram.
    """
    return closed_loop_rhs_into(y, xd0, xd1, par, Tv, V, method, out, np.empty((3, 6)), np.empty(6))


@njit(cache=True, inline="always")
def closed_loop_rhs_into(y, xd0, xd1, par, Tv, V, method, out, work, act):
    """:func:`closed_loop_rhs` with its scratch space given: ``work`` (3, 6), ``act`` (6,)."""
    if abs(np.sin(y[THETA2])) < par[PAR_MARGIN]:
        return SINGULAR
    _controller(y, xd0, xd1, par, Tv, V, method, act, work)
    for i in range(6):
        act[i] = rr.saturate_activation(act[i], par[PAR_LIMITS + i])
    t1, t2, t3 = rr.actuator_torque_entries(
        act[0], act[1], act[2], act[3], act[4], act[5], par[PAR_R]
    )
    T1, T2 = arm_kinematics.actuator_to_joint_torque_entries(t1, t2, t3)
    a1, a2 = arm_dynamics.joint_accelerations(
        y[THETA2], y[THETA1_DOT], y[THETA2_DOT], T1, T2, _dyn(par)
    )
    out[THETA1] = y[THETA1_DOT]
    out[THETA2] = y[THETA2_DOT]
    out[THETA1_DOT] = a1
    out[THETA2_DOT] = a2
    for i in range(4):
        if not np.isfinite(out[i]):
            return NONFINITE
    return OK


@njit(cache=True)
def closed_loop_rhs_batch(x, Xd, par, Tv, V, method, out):
    """:func:`closed_loop_rhs` for N arms; returns ``(arm, status)`` of the first failure or (-1, 0)."""
    for k in range(x.shape[0]):
        code = closed_loop_rhs(x[k], Xd[k, 0], Xd[k, 1], par, Tv, V, method, out[k])
        if code != OK:
            return k, code
    return -1, OK


def max_force_activations(method: str, x, X_des, params, gains, limits):
    """Activations (N, 6) in N and equivalent forces (N, 2) in N for arms ``x`` (N, 4).

    No validation here (the callers check configurations and shapes).
    """
    m = method_code(method, "max_force_activations")
    return max_force_activations_packed(m, x, X_des, *pack(params, gains, limits, 0.0))


def max_force_activations_packed(m: int, x, X_des, par, Tv, V):
    """:func:`max_force_activations` with the method's code ``m`` and ``pack(...)`` given.

    For a caller that evaluates many times with the same constants (the controller packs once).
    """
    x = np.ascontiguousarray(x, dtype=float)
    X_des = np.ascontiguousarray(X_des, dtype=float)
    act = np.empty((len(x), 6))
    F = np.empty((len(x), 2))
    _controller_batch(x, X_des, par, Tv, V, m, act, F)
    return act, F
