"""Compiled ensemble of FSPAC door closed loops: N independent lanes, each its own plant.

Why this exists
---------------
One run of the Drake diagram (:func:`~powerassist.diagrams.fspac_door.make_fspac_door_diagram`
with :func:`~powerassist.diagrams.fspac_door.simulate_fspac`) costs 1-2 s for 3 s simulated;
issue #11's Monte Carlo needs 12,000 of them. Here every lane (plant, controller, gain law and
input) is simulated by numba-compiled code, lanes in parallel (``prange``, the GIL released),
and the features the study needs are accumulated on the fly, so no 12,000 x 3,000 signal array
is ever stored.

One model
---------
No equation is written here. The lane is the chain of the Drake diagram composed of the kernels
the Drake systems call (registered in :mod:`powerassist.systems.door.door_jit`): at each sample
``t_k = k Ts`` the encoder (slider position, quantisation, inverse kinematics), the velocity
estimator, the disturbance observer's output, the gain law (VD-TG or constant), the torque
reference ``Ref = K (v_m - v_a) - DistG d``, the drive ``F = sat(Ref / h)``; then the discrete
updates (estimator, observer with the delayed applied torque, model impedance, the delay line
of ``1 + extra_delay_samples`` samples, which is Drake's DiscreteTimeDelay: a buffer of
``2 + extra_delay_samples`` entries whose oldest is the output, the hand's latch), in Drake's
order; then the plant
(door, friction, and the weight or the hand) integrated to ``t_{k+1}`` with the held force.
With ``drive_time_constant > 0`` the rail force is the drive lag's ``tau_c F' = F_cmd - F``
(Drake's FirstOrderLowPassFilter ``drive_lag``) in its exact response to the held command
(:func:`~powerassist.systems.door.door_drive.drive_lag_force`), not integrated: a lag of
0.05 ms would otherwise hold the explicit steps below 0.1 ms (measured: 3x the evaluations
of a lane without lag at 0.05-0.5 ms); the test pins it to the Drake block. One compiled
form differs from the Python one on purpose: ``dh/dtheta`` inside the door's acceleration is
analytic (:func:`~powerassist.systems.door.door_plant.transmission_and_derivative`, 24 % less
CPU), the Drake plant's is the central difference; they agree within 1e-9 of max |dh| (tested).

Integration: Bogacki-Shampine 3(2) with its own error-controlled step per lane (FSAL inside a
sample interval; the held force restarts it at each sample). Friction's tanh with a small
smoothing velocity makes a stuck door stiff (~5,000 1/s on the high-friction door): the
controller then holds the step near the explicit method's stability limit (~0.5 ms), and
gives 1 ms steps while the door moves. The sampled signals (``traces``) are the values at the
sample times before the updates, as Drake's loggers record them.

Parallel: ``threads`` numba threads over the lanes, or the sweep engine's processes over
chunks of lanes (:func:`run_chunk`, one thread each); on this 2-core machine, shared with
other jobs, the two were within 20 % of each other (benchmarks/bench_door_ensemble.py).

The Drake diagram raises when the door leaves its workspace (``angle_range`` +- 0.2 rad); here
such a lane stops with a status code (:data:`STATUS`) and the others go on.

References
----------
Salvucci thesis (2011), Secs. 3.1-3.2 and 4.1-4.2; Bogacki and Shampine, "A 3(2) pair of
Runge-Kutta formulas", Appl. Math. Lett. 2 (1989) 321-325.
"""

from __future__ import annotations

import time as _time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numba import njit, prange

from powerassist.core import numba_cache
from powerassist.systems.door import door_jit
from powerassist.systems.door.door_apparatus import DoorApparatus
from powerassist.systems.door.door_drive import drive_force, drive_lag_force
from powerassist.systems.door.door_linkage import (
    door_angle_entry,
    quantize_entry,
    slider_position_entry,
    transmission_ratio_entry,
)
from powerassist.systems.door.door_plant import (
    door_acceleration_entry,
    friction_args,
    plant_args,
)
from powerassist.systems.door.hand_contact_input import (
    HandParameters,
    active_stroke,
    default_hand_schedule,
    hand_contact_entry,
    hand_latch,
    stroke_active,
)
from powerassist.systems.door.hanging_weight_input import weight_torque_entry
from powerassist.systems.fspac.discrete_filters import (
    impedance_constants,
    impedance_update,
    lowpass_pole,
    observer_constants,
    observer_output,
    observer_update,
    velocity_estimate,
)
from powerassist.systems.fspac.velocity_dependent_triangular_gain import (
    constant_gain_value,
    triangle_gain,
)

numba_cache.install()  # a corrupt or swapped cache file is recompiled, never loaded
door_jit.drop_stale_cache([__file__])

GAINS = ("constant", "vdtg")
USERS = ("weight", "hand")

# ---- the packed lane parameters (one float row per lane) --------------------------------------
PARAMETERS = (
    # plant
    "door_inertia", "moving_mass", "hinge_damping",
    "viscous", "coulomb", "static", "stribeck_velocity", "smoothing_velocity",
    "l1", "l2", "ax", "ay", "p0x", "p0y", "branch", "assembly_sign",
    "force_limit", "encoder_resolution", "angle_lo", "angle_hi", "drive_time_constant",
    # controller
    "sample_period", "velocity_pole", "observer_pole", "observer_direct", "observer_gain",
    "impedance_pole", "impedance_gain", "disturbance_gain",
    "gain_law", "constant_gain", "vg_max", "v1", "v2", "v3", "delay_samples",
    # user
    "user", "weight_mass", "door_length", "pulley_x", "pulley_y", "home_angle",
    "lever", "stiffness", "damping", "n_strokes",
    # run
    "initial_angle",
)  # fmt: skip
_P = {n: i for i, n in enumerate(PARAMETERS)}
(
    P_J, P_M, P_BH, P_FV, P_FC, P_FS, P_VS, P_VEPS, P_L1, P_L2, P_AX, P_AY, P_P0X, P_P0Y,
    P_BRANCH, P_SIGN, P_FLIM, P_Q, P_LO, P_HI, P_TAUC,
    P_TS, P_VPOLE, P_OPOLE, P_ODIRECT, P_OGAIN, P_IPOLE, P_IGAIN, P_DISTG,
    P_LAW, P_K, P_VG, P_V1, P_V2, P_V3, P_DELAY,
    P_USER, P_WMASS, P_DLEN, P_PX, P_PY, P_HOME, P_LEVER, P_KH, P_CH, P_NSTROKES,
    P_THETA0,
) = range(len(PARAMETERS))  # fmt: skip

#: Stroke table columns (per lane, per stroke): start (s), end (s), direction, stroke (rad).
STROKE_FIELDS = ("start", "end", "direction", "stroke")

#: Status codes of a lane.
OK, LEFT_WORKSPACE, NONFINITE, STEP_TOO_SMALL, MAX_STEPS = range(5)
STATUS = {
    OK: "ok",
    LEFT_WORKSPACE: "left the workspace (angle_range +- 0.2 rad)",
    NONFINITE: "non-finite state or signal",
    STEP_TOO_SMALL: "integrator step below 1e-12 s",
    MAX_STEPS: "more than the maximum number of integrator steps in one sample interval",
}

#: Margin beyond ``angle_range`` where the Drake plant raises (rad); the lane stops there.
WORKSPACE_MARGIN = 0.2

#: Early and late windows (s; late ones from the end of the run) of the rail-force oscillation.
#: The early one follows the release (0.02-0.22 s); the late one is the last half second but
#: 20 ms, where a weight lane rests at home and a hand lane is between strokes or starting one
#: (both smooth in time, so a 21-sample moving average removes them and leaves the loop's own
#: oscillation). ``validate_by_simulation`` uses 0.1 s windows on 0.6 s runs.
EARLY_WINDOW = (0.02, 0.22)
LATE_WINDOW = (0.52, 0.02)
#: Samples of the moving average of the oscillation measure (21 ms at 1 kHz, as
#: :func:`powerassist.analysis.fspac_analysis.validate_by_simulation`).
MOVING_AVERAGE = 21
#: Hysteresis of the stuck band, on the slider speed ``|h omega|``: stuck below
#: ``stribeck_velocity`` (where static friction holds the drive; the regularised friction
#: creeps there at ~``smoothing_velocity``), moving again above ``STICK_HYSTERESIS`` times it.
STICK_HYSTERESIS = 2.0

#: Input-free intervals (external torque exactly 0): the speed is compared with the speed at the
#: interval's start from this time on (s). The model impedance's state, which keeps assisting
#: for a while after the user lets go, decays with J_M / B_M = 0.20 s (low) and 0.22 s (high),
#: thesis Tabs. 4.3, 4.5: after 0.5 s (2.3-2.5 time constants) a stable door slows down.
FREE_DECAY_TIME = 0.5
#: rad/s: speeds at the start of a free interval are taken at least this (a door released at
#: rest that starts to move by itself is compared with it).
FREE_SPEED_FLOOR = 0.02
#: ``free_speed_ratio`` above which a lane runs away (the door does not slow down by itself).
RUNAWAY_RATIO = 0.95
#: s: the windows of ``oscillating_windows``.
OSCILLATION_WINDOW = 0.1
#: Consecutive oscillating windows that make a sustained oscillation (0.3 s; a contact or
#: reversal transient fills one or two).
OSCILLATING_WINDOWS = 3

#: Per-lane features (:class:`EnsembleResult` fields), units in :data:`FEATURE_UNITS`.
FEATURES = (
    "status", "t_stop", "final_angle", "final_velocity", "max_abs_velocity",
    "min_angle", "max_angle", "saturated_fraction", "saturated_fraction_last_second",
    "force_oscillation_early", "force_oscillation_late", "stick_transitions",
    "hand_force_squared_integral", "user_work_abs", "peak_hand_force",
    "time_to_home", "steps", "rejected_steps", "evaluations",
    "free_speed_ratio", "oscillating_windows",
)  # fmt: skip
FEATURE_UNITS = {
    "status": "code, STATUS",
    "t_stop": "s",
    "final_angle": "rad",
    "final_velocity": "rad/s",
    "max_abs_velocity": "rad/s",
    "min_angle": "rad",
    "max_angle": "rad",
    "saturated_fraction": "1",
    "saturated_fraction_last_second": "1",
    "force_oscillation_early": "N peak-to-peak",
    "force_oscillation_late": "N peak-to-peak",
    "stick_transitions": "count",
    "hand_force_squared_integral": "N^2 s",
    "user_work_abs": "J",
    "peak_hand_force": "N",
    "time_to_home": "s",
    "steps": "count",
    "rejected_steps": "count",
    "evaluations": "count",
    "free_speed_ratio": "1",
    "oscillating_windows": "count of OSCILLATION_WINDOW s",
}
#: What each feature is. Sums over the samples ``t_k < duration`` (rectangle rule, 1 ms).
FEATURE_DOC = {
    "status": "OK (0) or why the lane stopped (STATUS)",
    "t_stop": "last sample time reached (the duration for a lane that finished)",
    "final_angle": "door angle at t_stop",
    "final_velocity": "door velocity at t_stop",
    "max_abs_velocity": "largest |door velocity| at the samples",
    "min_angle": "smallest door angle at the samples",
    "max_angle": "largest door angle at the samples",
    "saturated_fraction": "fraction of samples with the commanded force at the force limit",
    "saturated_fraction_last_second": "the same over the last second",
    "force_oscillation_early": "ptp of F - moving_average_21(F) in EARLY_WINDOW (F held force)",
    "force_oscillation_late": "the same in LATE_WINDOW (from the end of the run)",
    "stick_transitions": "slider speed |h omega| in and out of the stuck band (STICK_HYSTERESIS)",
    "hand_force_squared_integral": "sum of hand force^2 Ts (NaN for a weight lane)",
    "user_work_abs": "sum of |external torque x door velocity| Ts: the hand's or the weight's work",
    "peak_hand_force": "largest hand force (NaN for a weight lane)",
    "time_to_home": "first sample with the door at or below the home angle (NaN if never)",
    "steps": "accepted integrator steps",
    "rejected_steps": "rejected integrator steps",
    "evaluations": "plant right-hand-side evaluations",
    "free_speed_ratio": "largest |v(t)| / max(|v(t0)|, FREE_SPEED_FLOOR) over the input-free "
    "intervals (external torque exactly 0: the weight resting at home, the hand out of contact) "
    "starting at t0, at t >= t0 + FREE_DECAY_TIME and at the sample where the lane stopped: "
    "a door that does not slow down by itself",
    "oscillating_windows": "longest run of consecutive OSCILLATION_WINDOW-s windows (from 20 ms) "
    "whose ptp of F - moving_average_21(F) exceeds OSCILLATION_N",
}
(
    F_STATUS, F_T_STOP, F_FINAL_ANGLE, F_FINAL_VELOCITY, F_MAX_ABS_VELOCITY,
    F_MIN_ANGLE, F_MAX_ANGLE, F_SATURATED_FRACTION, F_SATURATED_FRACTION_LAST_SECOND,
    F_FORCE_OSCILLATION_EARLY, F_FORCE_OSCILLATION_LATE, F_STICK_TRANSITIONS,
    F_HAND_FORCE_SQUARED_INTEGRAL, F_USER_WORK_ABS, F_PEAK_HAND_FORCE,
    F_TIME_TO_HOME, F_STEPS, F_REJECTED_STEPS, F_EVALUATIONS,
    F_FREE_SPEED_RATIO, F_OSCILLATING_WINDOWS,
) = range(len(FEATURES))  # fmt: skip

#: Traced signals (every sample), as the Drake diagram's outputs of the same names.
TRACE_SIGNALS = (
    "time", "door_angle", "door_velocity", "actuator_force", "torque_reference",
    "estimated_disturbance", "model_velocity", "feedback_gain", "measured_velocity",
    "external_torque",
)  # fmt: skip

# Bogacki-Shampine 3(2)
_B21 = 0.5
_B32 = 0.75
_B41, _B42, _B43 = 2.0 / 9.0, 1.0 / 3.0, 4.0 / 9.0
_E1, _E2, _E3, _E4 = -5.0 / 72.0, 1.0 / 12.0, 1.0 / 9.0, -1.0 / 8.0


@njit(cache=True)
def _tuples(p):
    plant = (p[P_J], p[P_M], p[P_BH])
    fr = (p[P_FV], p[P_FC], p[P_FS], p[P_VS], p[P_VEPS])
    g = (p[P_L1], p[P_L2], p[P_AX], p[P_AY], p[P_P0X], p[P_P0Y], p[P_BRANCH])
    return plant, fr, g


# inline="always" (numba inlines these two into _lane), and neither takes an array: an array
# handed to a function, inlined or not, is a reference numba counts (an atomic increment and
# decrement per array and call). With the lane's parameter row and stroke table passed in, 28 %
# of a lane's CPU went to those counts (perf, issue #22); the rows' values now come as tuples of
# floats, which are not counted.
@njit(cache=True, inline="always")
def _external_torque(t, th, om, user, hand):
    """The weight's or the hand's torque (N m) and the hand force (N) at time ``t``.

    ``user = (is_hand, weight_mass, door_length, pulley_x, pulley_y, home_angle, lever,
    stiffness, damping)`` (:func:`_user_args`); ``hand = (latched, start, end, direction,
    stroke, start_angle)``: the latched stroke (``latched < 0``: none). The strokes of a
    schedule do not overlap (HandParameters checks it), so the latched stroke is active at
    ``t`` exactly when :func:`active_stroke` finds it there.
    """
    if user[0] == 0.0:
        tau = weight_torque_entry(th, user[1], user[2], user[3], user[4], user[5])
        return tau, 0.0
    latched, start, end, direction, stroke, th0 = hand
    if latched < 0 or not stroke_active(t, start, end):
        return 0.0, 0.0
    return hand_contact_entry(
        t, th0, start, end, direction, stroke, th, om, user[6], user[7], user[8]
    )


@njit(cache=True, inline="always")
def _rhs(t, th, om, t0, f0, f_held, box, plant, fr, g, user, hand):
    """``(status, dtheta, domega)`` of the plant; the force is held (``f_held``) or, with the
    drive lag, its exact response from ``f0`` at the interval's start ``t0``.

    ``box = (angle_lo, angle_hi, drive_time_constant)``."""
    if not (box[0] - WORKSPACE_MARGIN <= th <= box[1] + WORKSPACE_MARGIN):
        return LEFT_WORKSPACE, 0.0, 0.0
    tau_c = box[2]
    force = drive_lag_force(f0, f_held, t - t0, tau_c) if tau_c > 0.0 else f_held
    tau, _ = _external_torque(t, th, om, user, hand)
    acc = door_acceleration_entry(th, om, force, tau, plant, fr, g)
    if not np.isfinite(acc):
        return NONFINITE, 0.0, 0.0
    return OK, om, acc


@njit(cache=True)
def _user_args(p):
    """The ``user`` tuple of :func:`_external_torque` from a lane's parameter row."""
    return (p[P_USER], p[P_WMASS], p[P_DLEN], p[P_PX], p[P_PY], p[P_HOME], p[P_LEVER],
            p[P_KH], p[P_CH])  # fmt: skip


@njit(cache=True)
def _latched_stroke(latched, table, start_angle):
    """The ``hand`` tuple of :func:`_external_torque`: stroke ``latched`` of ``table``."""
    if latched < 0:
        return (-1, 0.0, 0.0, 0.0, 0.0, start_angle)
    return (latched, table[latched, 0], table[latched, 1], table[latched, 2],
            table[latched, 3], start_angle)  # fmt: skip


@njit(cache=True)
def _lane(p, table, n_samples, rtol, atol, max_steps, quantize, trace, feat, F_log):
    """Simulate one lane for ``n_samples`` sample intervals; fill ``feat`` (and ``trace``)."""
    plant, fr, g = _tuples(p)
    user = _user_args(p)
    box = (p[P_LO], p[P_HI], p[P_TAUC])
    ns = int(p[P_NSTROKES])
    starts, ends = table[:ns, 0].copy(), table[:ns, 1].copy()
    Ts = p[P_TS]
    tau_c = p[P_TAUC]
    lag = tau_c > 0.0
    # DiscreteTimeDelay(Ts, 1 + extra): a buffer of 1 + extra + 1 entries, its output the oldest
    nd = int(p[P_DELAY]) + 2
    buf_ref = np.zeros(nd)
    buf_F = np.zeros(nd)
    head = 0  # the oldest entry of the delay line
    # states
    th = p[P_THETA0]
    om = 0.0
    f_lag = 0.0
    th_prev = th  # VelocityEstimator.set_initial_angle(theta0, 0)
    v_prev = 0.0
    z = 0.0
    vm = 0.0
    latched = -1
    th0_hand = 0.0
    hand = _latched_stroke(latched, table, th0_hand)
    # features
    status = OK
    t_stop = 0.0
    max_abs_v = 0.0
    min_th = th
    max_th = th
    n_sat = 0
    n_sat_last = 0
    n_last = 0
    stuck = True
    transitions = 0
    f2 = 0.0
    pw = 0.0
    peak_f = 0.0
    t_home = np.nan
    free = False  # in an input-free interval (external torque exactly 0)
    t_free0 = 0.0
    v_free0 = 0.0
    free_ratio = 0.0
    steps = 0
    rejected = 0
    evals = 0
    h = Ts
    t_last = n_samples * Ts - 1.0
    k_done = 0
    for k in range(n_samples + 1):
        t = k * Ts
        # ---- outputs at the sample (before the updates), as Drake's loggers see them ----
        s = slider_position_entry(th, g)
        if quantize:
            s = quantize_entry(s, p[P_Q])
        thm = door_angle_entry(s, g, p[P_SIGN])
        va = velocity_estimate(thm, th_prev, v_prev, p[P_VPOLE], Ts)
        dhat = observer_output(z, va, p[P_ODIRECT])
        if p[P_LAW] == 1.0:
            gain = triangle_gain(abs(va), p[P_VG], p[P_V1], p[P_V2], p[P_V3])
        else:
            gain = constant_gain_value(va, p[P_K])
        ref = gain * (vm - va) - p[P_DISTG] * dhat
        F_cmd = drive_force(ref, transmission_ratio_entry(thm, g), p[P_FLIM])
        applied_ref = buf_ref[head]
        applied_F = buf_F[head]
        tau_ext, f_hand = _external_torque(t, th, om, user, hand)
        if not (np.isfinite(thm) and np.isfinite(F_cmd) and np.isfinite(tau_ext)):
            status = NONFINITE
            t_stop = t
            break
        # ---- features of the sample ----
        F_log[k] = applied_F
        if trace.shape[0] > 0:
            trace[k, 0] = t
            trace[k, 1] = th
            trace[k, 2] = om
            trace[k, 3] = applied_F
            trace[k, 4] = applied_ref
            trace[k, 5] = dhat
            trace[k, 6] = vm
            trace[k, 7] = gain
            trace[k, 8] = va
            trace[k, 9] = tau_ext
        max_abs_v = max(max_abs_v, abs(om))
        min_th = min(min_th, th)
        max_th = max(max_th, th)
        if np.isnan(t_home) and th <= p[P_HOME]:
            t_home = t
        if tau_ext == 0.0:
            if not free:
                free = True
                t_free0 = t
                v_free0 = max(abs(om), FREE_SPEED_FLOOR)
            elif t >= t_free0 + FREE_DECAY_TIME - 1e-12:
                free_ratio = max(free_ratio, abs(om) / v_free0)
        else:
            free = False
        slider_speed = abs(transmission_ratio_entry(th, g) * om)
        if stuck and slider_speed > STICK_HYSTERESIS * p[P_VS]:
            stuck = False
            transitions += 1
        elif not stuck and slider_speed < p[P_VS]:
            stuck = True
            transitions += 1
        k_done = k
        t_stop = t
        if k == n_samples:
            break
        sat = abs(F_cmd) >= p[P_FLIM]
        n_sat += sat
        if t >= t_last:
            n_last += 1
            n_sat_last += sat
        f2 += f_hand * f_hand * Ts
        pw += abs(tau_ext * om) * Ts
        peak_f = max(peak_f, f_hand)
        # ---- discrete updates (all from the values above) ----
        th_prev = thm
        v_prev = va
        z = observer_update(z, va, applied_ref, p[P_OPOLE], p[P_OGAIN])
        vm = impedance_update(vm, dhat, p[P_IPOLE], p[P_IGAIN])
        buf_ref[head] = ref
        buf_F[head] = F_cmd
        head = (head + 1) % nd
        f_held = buf_F[head]  # the oldest entry after the update: what the plant gets
        if p[P_USER] == 1.0:
            i = active_stroke(t, starts, ends)
            latched, th0_hand = hand_latch(i, latched, th0_hand, th)
            hand = _latched_stroke(latched, table, th0_hand)
        # ---- the plant over [t_k, t_k+1] with the held force ----
        t_end = (k + 1) * Ts
        tt = t
        code, k1a, k1b = _rhs(tt, th, om, t, f_lag, f_held, box, plant, fr, g, user, hand)
        evals += 1
        n_int = 0
        while code == OK and tt < t_end:
            if n_int >= max_steps:
                code = MAX_STEPS
                break
            if h < 1e-12:
                code = STEP_TOO_SMALL
                break
            last = tt + h >= t_end - 1e-15
            hh = t_end - tt if last else h
            code, k2a, k2b = _rhs(
                tt + _B21 * hh, th + _B21 * hh * k1a, om + _B21 * hh * k1b,
                t, f_lag, f_held, box, plant, fr, g, user, hand,
            )  # fmt: skip
            if code != OK:
                break
            code, k3a, k3b = _rhs(
                tt + _B32 * hh, th + _B32 * hh * k2a, om + _B32 * hh * k2b,
                t, f_lag, f_held, box, plant, fr, g, user, hand,
            )  # fmt: skip
            if code != OK:
                break
            y1 = th + hh * (_B41 * k1a + _B42 * k2a + _B43 * k3a)
            y2 = om + hh * (_B41 * k1b + _B42 * k2b + _B43 * k3b)
            code, k4a, k4b = _rhs(tt + hh, y1, y2, t, f_lag, f_held, box, plant, fr, g, user,
                                  hand)  # fmt: skip
            evals += 3
            n_int += 1
            if code != OK:
                # the end point may lie outside: retry shorter before giving up
                if hh > 1e-9:
                    code = OK
                    h = 0.25 * hh
                    rejected += 1
                    continue
                break
            e1 = hh * (_E1 * k1a + _E2 * k2a + _E3 * k3a + _E4 * k4a)
            e2 = hh * (_E1 * k1b + _E2 * k2b + _E3 * k3b + _E4 * k4b)
            sc1 = atol + rtol * max(abs(th), abs(y1))
            sc2 = atol + rtol * max(abs(om), abs(y2))
            err = max(abs(e1) / sc1, abs(e2) / sc2)
            if err <= 1.0:
                steps += 1
                tt = t_end if last else tt + hh
                th, om = y1, y2
                k1a, k1b = k4a, k4b
                fac = 0.9 * err ** (-1.0 / 3.0) if err > 0.0 else 5.0
                hn = hh * min(5.0, max(0.2, fac))
                h = min(hn, Ts) if not last else min(max(hn, h), Ts)
            else:
                rejected += 1
                h = hh * max(0.2, 0.9 * err ** (-1.0 / 3.0))
        if lag:
            f_lag = drive_lag_force(f_lag, f_held, tt - t, tau_c)
        if code != OK:
            status = code
            t_stop = tt
            if free:  # stopped (e.g. left the workspace) inside a free interval
                free_ratio = max(free_ratio, abs(om) / v_free0)
            break
    feat[F_STATUS] = status
    feat[F_T_STOP] = t_stop
    feat[F_FINAL_ANGLE] = th
    feat[F_FINAL_VELOCITY] = om
    feat[F_MAX_ABS_VELOCITY] = max_abs_v
    feat[F_MIN_ANGLE] = min_th
    feat[F_MAX_ANGLE] = max_th
    feat[F_SATURATED_FRACTION] = n_sat / max(k_done, 1)
    feat[F_SATURATED_FRACTION_LAST_SECOND] = n_sat_last / n_last if n_last > 0 else np.nan
    early, late = _oscillation(F_log, k_done + 1, Ts, n_samples)
    feat[F_FORCE_OSCILLATION_EARLY] = early
    feat[F_FORCE_OSCILLATION_LATE] = late
    feat[F_STICK_TRANSITIONS] = transitions
    hand = p[P_USER] == 1.0
    feat[F_HAND_FORCE_SQUARED_INTEGRAL] = f2 if hand else np.nan
    feat[F_USER_WORK_ABS] = pw
    feat[F_PEAK_HAND_FORCE] = peak_f if hand else np.nan
    feat[F_TIME_TO_HOME] = t_home
    feat[F_STEPS] = steps
    feat[F_REJECTED_STEPS] = rejected
    feat[F_EVALUATIONS] = evals
    feat[F_FREE_SPEED_RATIO] = free_ratio
    feat[F_OSCILLATING_WINDOWS] = _oscillating_windows(F_log, k_done + 1, Ts, n_samples)


@njit(cache=True)
def _highpassed(F, k, n, n_samples):
    """``F[k]`` minus the centred 21-sample moving average of ``F`` (zeros beyond the run, as
    ``np.convolve(..., "same")``; only the first ``n`` samples were reached)."""
    half = MOVING_AVERAGE // 2
    acc = 0.0
    for j in range(k - half, k + half + 1):
        if 0 <= j < n_samples + 1 and j < n:
            acc += F[j]
    return F[k] - acc / MOVING_AVERAGE


@njit(cache=True)
def _oscillation(F, n, Ts, n_samples):
    """Peak-to-peak of ``F - moving_average_21(F)`` in the early and late windows (N).

    The moving average is centred with zeros beyond the run (``np.convolve(..., "same")``), as
    ``validate_by_simulation``. NaN for a window the lane did not reach.
    """
    T = n_samples * Ts
    out = np.empty(2)
    for w in range(2):
        if w == 0:
            a, b = EARLY_WINDOW[0], EARLY_WINDOW[1]
        else:
            a, b = T - LATE_WINDOW[0], T - LATE_WINDOW[1]
        lo = np.inf
        hi = -np.inf
        for k in range(n):
            t = k * Ts
            if not (t >= a and t < b):
                continue
            osc = _highpassed(F, k, n, n_samples)
            lo = min(lo, osc)
            hi = max(hi, osc)
        out[w] = hi - lo if hi >= lo else np.nan
    return out[0], out[1]


@njit(cache=True)
def _oscillating_windows(F, n, Ts, n_samples):
    """Longest run of consecutive ``OSCILLATION_WINDOW`` windows (from 20 ms) whose ptp of
    ``F - moving_average_21(F)`` (as :func:`_oscillation`) exceeds ``OSCILLATION_N``."""
    w = max(1, int(OSCILLATION_WINDOW / Ts + 0.5))
    k0 = int(0.02 / Ts + 0.5)
    best = 0
    run = 0
    k = k0
    while k + w <= n:
        lo = np.inf
        hi = -np.inf
        for i in range(k, k + w):
            osc = _highpassed(F, i, n, n_samples)
            lo = min(lo, osc)
            hi = max(hi, osc)
        run = run + 1 if hi - lo > OSCILLATION_N else 0
        best = max(best, run)
        k += w
    return best


@njit(cache=True)
def _one_lane(lane, P, S, n_samples, rtol, atol, max_steps, quantize, trace_row, traces, feats):
    # the lane's own copies: views of the shared arrays would cost atomic reference counts
    F_log = np.zeros(n_samples + 1)  # the lane's rail force, for the oscillation windows
    feat = np.empty(feats.shape[1])
    r = trace_row[lane]
    tr = traces[r] if r >= 0 else traces[0, :0]
    _lane(P[lane].copy(), S[lane].copy(), n_samples, rtol, atol, max_steps, quantize, tr, feat,
          F_log)  # fmt: skip
    feats[lane, :] = feat


@njit(cache=True, parallel=True)
def _ensemble(*args):
    """All lanes, in parallel (numba threads)."""
    for lane in prange(args[0].shape[0]):
        _one_lane(lane, *args)


@njit(cache=True, nogil=True)
def _ensemble_serial(*args):
    """All lanes in this thread, the GIL released (sweep chunks run on threads side by side)."""
    for lane in range(args[0].shape[0]):
        _one_lane(lane, *args)


@njit(cache=True)
def _accelerations(theta, omega, force, tau, plant, fr, g, out):
    for i in range(theta.shape[0]):
        out[i] = door_acceleration_entry(theta[i], omega[i], force[i], tau[i], plant, fr, g)


def compiled_door_acceleration(theta, omega, force, external_torque, params) -> np.ndarray:
    """The compiled :func:`~powerassist.systems.door.door_plant.door_acceleration` (rad/s^2).

    Float arrays of one shape (rad, rad/s, N, N m) and DoorPlantParameters; the kernel the
    lanes integrate, exposed so that tests pin it to the Python function.
    """
    th, om, F, tau = (np.ascontiguousarray(x, dtype=float).ravel() for x in np.broadcast_arrays(
        theta, omega, force, external_torque))  # fmt: skip
    out = np.empty_like(th)
    args = (plant_args(params), friction_args(params.friction), params.linkage.kernel_args())
    _accelerations(th, om, F, tau, *args, out)
    return out.reshape(np.shape(np.broadcast_arrays(theta, omega)[0]))


# ---- Python side: packing, validation, results ------------------------------------------------
def _pack_lane(app: DoorApparatus, gain: str, user: str, hand: HandParameters | None, theta0):
    pl, c = app.plant, app.controller
    lk = pl.linkage
    row = np.full(len(PARAMETERS), np.nan)

    def put(names, values):
        for n, v in zip(names, values, strict=True):
            row[_P[n]] = v

    put(("door_inertia", "moving_mass", "hinge_damping"), plant_args(pl))
    put(
        ("viscous", "coulomb", "static", "stribeck_velocity", "smoothing_velocity"),
        friction_args(pl.friction),
    )
    put(("l1", "l2", "ax", "ay", "p0x", "p0y", "branch"), lk.kernel_args())
    row[_P["assembly_sign"]] = lk.assembly_sign(float(np.radians(np.mean(pl.angle_range_deg))))
    lo, hi = np.radians(pl.angle_range_deg)
    put(
        ("force_limit", "encoder_resolution", "angle_lo", "angle_hi", "drive_time_constant"),
        (pl.force_limit, pl.encoder_resolution, lo, hi, pl.drive_time_constant),
    )
    Ts = c.sample_period
    row[_P["sample_period"]] = Ts
    row[_P["velocity_pole"]] = lowpass_pole(c.velocity_filter_time_constant, Ts)
    put(
        ("observer_pole", "observer_direct", "observer_gain"),
        observer_constants(c.nominal_inertia, c.nominal_damping, c.observer_time_constant, Ts),
    )
    put(
        ("impedance_pole", "impedance_gain"),
        impedance_constants(c.model_inertia, c.model_damping, Ts),
    )
    v = c.vdtg
    put(
        ("disturbance_gain", "gain_law", "constant_gain", "vg_max", "v1", "v2", "v3"),
        (c.disturbance_gain, GAINS.index(gain), c.constant_gain, v.vg_max, v.v1, v.v2, v.v3),
    )
    row[_P["delay_samples"]] = c.extra_delay_samples
    put(
        ("user", "weight_mass", "door_length", "pulley_x", "pulley_y", "home_angle"),
        (USERS.index(user), app.weight_mass, pl.door_length, *app.pulley_position,
         np.radians(app.home_angle_deg)),
    )  # fmt: skip
    strokes = np.zeros((0, 4))
    if user == "hand":
        hp = hand or default_hand_schedule(app.name)
        put(("lever", "stiffness", "damping", "n_strokes"),
            (hp.lever, hp.stiffness, hp.damping, len(hp.strokes)))  # fmt: skip
        strokes = np.array(
            [[s.start, s.end, s.direction, np.radians(s.stroke_deg)] for s in hp.strokes]
        ).reshape(-1, 4)
    else:
        put(("lever", "stiffness", "damping", "n_strokes"), (0.0, 0.0, 0.0, 0.0))
    row[_P["initial_angle"]] = np.radians(app.release_angle_deg) if theta0 is None else theta0
    return row, strokes


def _per_lane(value, n: int, name: str):
    """``value`` repeated for ``n`` lanes, or a sequence of length ``n``."""
    if isinstance(value, (str, HandParameters, DoorApparatus)) or value is None:
        return [value] * n
    if np.isscalar(value):
        return [value] * n
    seq = list(value)
    if len(seq) != n:
        raise ValueError(
            f"simulate_door_ensemble: {name} has {len(seq)} entries for {n} lanes (apparatus); "
            "give one per lane or a single value"
        )
    return seq


@dataclass
class EnsembleResult:
    """Per-lane features (:data:`FEATURES`, units :data:`FEATURE_UNITS`) and sampled traces.

    ``features[name]`` is an array with one value per lane; ``traces[lane]`` (for the lanes
    asked for) maps :data:`TRACE_SIGNALS` to arrays sampled every ``sample_period`` from 0 to the
    lane's stop time. ``gains`` and ``users`` are the lanes' gain laws and inputs. ``wall`` is
    the compiled loop's wall time (s).
    """

    features: dict[str, np.ndarray]
    traces: dict[int, dict[str, np.ndarray]]
    gains: tuple[str, ...]
    users: tuple[str, ...]
    duration: float
    sample_period: float
    wall: float

    def __len__(self) -> int:
        return len(self.gains)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.features[name]

    def status_text(self, lane: int) -> str:
        """The lane's status in words."""
        return STATUS[int(self.features["status"][lane])]


def pack_ensemble(apparatus, gains, users, *, hand=None, initial_angle=None):
    """``(P, S)``: the lanes' packed parameters (N, :data:`PARAMETERS`) and stroke tables.

    Validates every input and names the lane, the parameter and its value when one is wrong.
    """
    apps = list(apparatus) if not isinstance(apparatus, DoorApparatus) else [apparatus]
    n = len(apps)
    if n == 0:
        raise ValueError("simulate_door_ensemble: no lanes (apparatus is empty)")
    gains = _per_lane(gains, n, "gains")
    users = _per_lane(users, n, "users")
    hands = _per_lane(hand, n, "hand")
    thetas = _per_lane(initial_angle, n, "initial_angle")
    rows, tables = [], []
    for i, (a, g, u, hp, th) in enumerate(zip(apps, gains, users, hands, thetas, strict=True)):
        where = f"simulate_door_ensemble: lane {i}"
        if not isinstance(a, DoorApparatus):
            raise TypeError(f"{where}: apparatus must be a DoorApparatus; got {type(a).__name__}")
        if g not in GAINS:
            raise ValueError(f"{where}: gain must be one of {GAINS}; got {g!r}")
        if u not in USERS:
            raise ValueError(f"{where}: user must be one of {USERS}; got {u!r}")
        if hp is not None and not isinstance(hp, HandParameters):
            raise TypeError(f"{where}: hand must be HandParameters; got {type(hp).__name__}")
        if th is not None:
            lo, hi = a.plant.angle_range_deg
            x = float(th)
            if not (np.isfinite(x) and np.radians(lo) <= x <= np.radians(hi)):
                raise ValueError(
                    f"{where}: initial_angle {x!r} rad must be finite and inside the usable "
                    f"range {a.plant.angle_range_deg} deg"
                )
        row, strokes = _pack_lane(a, g, u, hp, th)
        bad = [PARAMETERS[j] for j in np.flatnonzero(~np.isfinite(row))]
        if bad:
            raise ValueError(
                f"{where} ({a.name}): parameter(s) {', '.join(bad)} not finite: "
                + ", ".join(f"{b} = {row[_P[b]]}" for b in bad)
            )
        rows.append(row)
        tables.append(strokes)
    P = np.ascontiguousarray(np.array(rows))
    Ts = P[:, P_TS]
    if np.any(Ts != Ts[0]):
        k = int(np.argmax(Ts != Ts[0]))
        raise ValueError(
            f"simulate_door_ensemble: every lane needs the same sample_period; lane 0 has "
            f"{Ts[0]} s, lane {k} {Ts[k]} s"
        )
    m = max(1, max(len(t) for t in tables))
    S = np.zeros((n, m, 4))
    for i, t in enumerate(tables):
        S[i, : len(t)] = t
    return P, S


def simulate_door_ensemble(
    apparatus: Sequence[DoorApparatus] | DoorApparatus,
    gains: Sequence[str] | str,
    users: Sequence[str] | str,
    duration: float = 3.0,
    *,
    hand: HandParameters | Sequence[HandParameters | None] | None = None,
    initial_angle: float | Sequence[float | None] | None = None,
    quantize: bool = True,
    traces: Sequence[int] = (),
    threads: int | None = None,
    rtol: float = 1e-7,
    atol: float = 1e-10,
    max_steps: int = 100_000,
) -> EnsembleResult:
    """Simulate N FSPAC door closed loops ("lanes"), each with its own plant and controller.

    Parameters
    ----------
    apparatus : sequence of DoorApparatus
        One per lane: the real plant (``apparatus.plant``, mismatched as you like, with its
        ``drive_time_constant``) and the controller (``apparatus.controller``: nominal model,
        constant gain K, VD-TG parameters, ``extra_delay_samples``).
    gains : sequence of {"constant", "vdtg"}, or one for all
        The lane's gain law (``controller.constant_gain`` or ``controller.vdtg``).
    users : sequence of {"weight", "hand"}, or one for all
        The weight over the pulley (Fig. 4.5) or the hand (default
        :func:`default_hand_schedule` of ``apparatus.name``).
    duration : float
        s, a whole number of sample periods.
    hand : HandParameters or a sequence (per lane), optional
        The hand's schedule for the hand lanes.
    initial_angle : float or a sequence (per lane), optional
        rad; default the release angle (``apparatus.release_angle_deg``).
    quantize : bool
        Quantise the encoders (default True, as the studies).
    traces : sequence of int
        Lanes whose signals (:data:`TRACE_SIGNALS`) are returned, sampled every sample period.
    threads : int, optional
        numba threads for the lanes (default numba's, the cores); 1 runs serially (e.g. inside
        a sweep's worker process).
    rtol, atol : float
        Error tolerances of the per-lane integrator (relative; absolute in rad and rad/s).
    max_steps : int
        Integrator steps allowed in one sample interval.

    Returns
    -------
    EnsembleResult
        Features per lane (:data:`FEATURES`) and the traces asked for. A lane that fails (its
        ``status``, :data:`STATUS`) stops at ``t_stop``; the others go on.
    """
    P, S = pack_ensemble(apparatus, gains, users, hand=hand, initial_angle=initial_angle)
    n = P.shape[0]
    gains = tuple(_per_lane(gains, n, "gains"))
    users = tuple(_per_lane(users, n, "users"))
    Ts = float(P[0, P_TS])
    try:
        dur = float(duration)
    except (TypeError, ValueError):
        raise ValueError(
            f"simulate_door_ensemble: duration must be a number; got {duration!r}"
        ) from None
    n_samples = round(dur / Ts) if np.isfinite(dur) else 0
    if not (np.isfinite(dur) and dur > 0 and abs(n_samples * Ts - dur) <= 1e-9 * max(dur, 1.0)):
        raise ValueError(
            f"simulate_door_ensemble: duration must be > 0 and a whole number of sample periods "
            f"({Ts} s); got {duration!r}"
        )
    for name, v in (("rtol", rtol), ("atol", atol)):
        if not (np.isfinite(v) and v > 0):
            raise ValueError(f"simulate_door_ensemble: {name} must be finite and > 0; got {v!r}")
    if isinstance(max_steps, bool) or not isinstance(max_steps, (int, np.integer)) or max_steps < 1:
        raise ValueError(
            f"simulate_door_ensemble: max_steps must be an integer >= 1; got {max_steps!r}"
        )
    traced = [int(i) for i in traces]
    for i in traced:
        if not 0 <= i < n:
            raise ValueError(f"simulate_door_ensemble: traces names lane {i}; there are {n} lanes")
    trace_row = np.full(n, -1, dtype=np.int64)
    for r, i in enumerate(dict.fromkeys(traced)):
        trace_row[i] = r
    m = int(trace_row.max()) + 1
    tr = np.full((max(m, 1), n_samples + 1, len(TRACE_SIGNALS)), np.nan)
    feats = np.full((n, len(FEATURES)), np.nan)
    args = (P, S, n_samples, float(rtol), float(atol), int(max_steps), bool(quantize), trace_row,
            tr, feats)  # fmt: skip
    t0 = _time.perf_counter()
    if threads == 1:
        _ensemble_serial(*args)
    else:
        import numba

        old = numba.get_num_threads()
        if threads is not None:
            numba.set_num_threads(int(threads))
        try:
            _ensemble(*args)
        finally:
            numba.set_num_threads(old)
    wall = _time.perf_counter() - t0
    features = {f: feats[:, j].copy() for j, f in enumerate(FEATURES)}
    for f in ("status", "stick_transitions", "steps", "rejected_steps", "evaluations",
              "oscillating_windows"):  # fmt: skip
        features[f] = features[f].astype(np.int64)
    out_traces = {}
    for i in dict.fromkeys(traced):
        rows = tr[trace_row[i]]
        k = int(np.sum(np.isfinite(rows[:, 0])))
        out_traces[i] = {s: rows[:k, j].copy() for j, s in enumerate(TRACE_SIGNALS)}
    return EnsembleResult(features, out_traces, gains, users, dur, Ts, wall)


# ---- the detector -----------------------------------------------------------------------------
#: Outcomes of :func:`classify`, in the order of precedence. ``diverging`` and ``oscillating``
#: are failures of the loop; ``end-stop`` (the door coasted into the end of its range, slowing
#: down: stable but too little damping for the room it has) and ``stick-slip`` are reported
#: apart.
OUTCOMES = ("diverging", "oscillating", "end-stop", "stick-slip", "stable")
#: Rail-force oscillation (peak-to-peak of ``F - moving_average_21(F)``, N) above which a
#: window oscillates: the 1 N of ``validate_by_simulation``. Nominal lanes (both apparatus,
#: both gains, weight and hand) measure below 0.02 N; the quantisation alone gives ~1e-4 N.
OSCILLATION_N = 1.0
#: Fraction of the last second's samples with the force at its limit above which a lane
#: oscillates (a loop held in saturation is a limit cycle the moving average hides).
SATURATION_LAST_SECOND = 0.05
#: Stuck-band transitions above which a lane sticks and slips. In 3 s the inputs start and
#: stop the door at most three times (release and stop at home; push, coast to rest, pull):
#: 2-3 transitions measured on the nominal lanes, up to 6 by design; more means the door
#: sticks and slips by itself.
STICK_SLIP_TRANSITIONS = 8


def classify(result: EnsembleResult) -> np.ndarray:
    """Outcome per lane (:data:`OUTCOMES`), by this detector, first match wins:

    - ``diverging``: non-finite or an integrator failure, or the door runs away: in an
      input-free interval it does not slow down by itself (``free_speed_ratio`` above
      :data:`RUNAWAY_RATIO` from :data:`FREE_DECAY_TIME` after the interval's start, or where
      it left the workspace);
    - ``oscillating``: a sustained rail-force oscillation (at least
      :data:`OSCILLATING_WINDOWS` consecutive :data:`OSCILLATION_WINDOW`-s windows above
      :data:`OSCILLATION_N` peak-to-peak after a 21-sample moving average is taken off), or the
      force saturated in more than :data:`SATURATION_LAST_SECOND` of the last second;
    - ``end-stop``: the door left its workspace (``angle_range`` +- 0.2 rad) while slowing down
      (coasting into its end stop: not a failure of the loop);
    - ``stick-slip``: more than :data:`STICK_SLIP_TRANSITIONS` transitions of the slider speed
      in and out of the stuck band (below ``stribeck_velocity``, out above
      :data:`STICK_HYSTERESIS` times it);
    - ``stable`` otherwise.

    Calibration (measured with the ensemble, 3 s runs): the sampled plants of the default
    uncertainty set under the thesis' VD-TG have ``free_speed_ratio`` < 1e-8 and no oscillating
    window; the high-friction door with friction x0.5 under a VD-TG of 4x its certified sector
    runs at ~v3 with no input (ratio ~1.0); constant gains above K_max on the low-friction door
    (inertia x0.8) speed up by 1-3 rad/s with no input.
    """
    f = result.features
    sat = np.nan_to_num(f["saturated_fraction_last_second"], nan=1.0)
    ratio = np.nan_to_num(f["free_speed_ratio"], nan=np.inf)
    out = np.full(len(f["status"]), "stable", dtype=object)
    out[f["stick_transitions"] > STICK_SLIP_TRANSITIONS] = "stick-slip"
    out[f["status"] == LEFT_WORKSPACE] = "end-stop"
    out[(f["oscillating_windows"] >= OSCILLATING_WINDOWS) | (sat > SATURATION_LAST_SECOND)] = (
        "oscillating"
    )
    failed = (f["status"] != OK) & (f["status"] != LEFT_WORKSPACE)
    out[failed | (ratio > RUNAWAY_RATIO)] = "diverging"
    return out


# ---- sweep chunks and set-up ------------------------------------------------------------------
def run_chunk(args: dict) -> dict:
    """One sweep case: ``simulate_door_ensemble(**args, threads=1)`` for a chunk of lanes.

    ``args`` holds plain picklable values: ``apparatus`` (list of DoorApparatus), ``gains``,
    ``users`` and optionally ``duration``, ``hand``, ``initial_angle``, ``quantize``, ``rtol``,
    ``atol``. Returns JSON-able lists: every feature of :data:`FEATURES` and ``outcome``
    (:func:`classify`), one entry per lane (NaN as None).
    """
    kw = dict(args)
    kw.setdefault("threads", 1)
    r = simulate_door_ensemble(kw.pop("apparatus"), kw.pop("gains"), kw.pop("users"), **kw)
    out = {
        k: [None if isinstance(x, float) and not np.isfinite(x) else x for x in v.tolist()]
        for k, v in r.features.items()
    }
    out["outcome"] = [str(o) for o in classify(r)]
    return out


def warm_up() -> None:
    """Compile (or load from numba's cache) the ensemble's loops with a tiny run of each kind."""
    from powerassist.systems.door.door_apparatus import HIGH_FRICTION, LOW_FRICTION

    apps = [LOW_FRICTION, HIGH_FRICTION]
    compiled_door_acceleration([1.0], [0.0], [1.0], [0.0], HIGH_FRICTION.plant)
    simulate_door_ensemble(apps, ["constant", "vdtg"], ["weight", "hand"], 0.01, traces=[0])
    simulate_door_ensemble(apps, ["vdtg", "constant"], ["hand", "weight"], 0.01, threads=1)


if __name__ == "__main__":  # python -m powerassist.diagrams.door_ensemble: fill numba's cache
    warm_up()
