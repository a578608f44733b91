"""Benchmark the closed-loop arm sweep (nlpdc_dynamic) against a plain per-case solve_ivp loop.

Both compute the settling time of the same cases with the same physics (the papers' arm, the
NLPDC paper's PDC/NLPDC controller), the same method (Dormand-Prince 5(4), scipy's RK45) and the
same tolerances (the study's per-method rtol, atol = rtol / 100). Prints runs/s of each and
their ratio on a sample of cases, then times the project's sweep on the full 22,320-run grid
(``--no-full`` skips it). Medians over ``--repeat`` runs (the machine is shared and noisy).

    python benchmarks/bench_sweep.py [--theta2 15 90 165] [--step 10] [--repeat 3] [--no-full]

Target (issue #3): ratio >= 10 and the full grid in <= 10 s on 2 cores.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
from scipy.integrate import solve_ivp

from powerassist.core.sweep import run_sweep
from powerassist.diagrams.arm_batch import warm_up
from powerassist.diagrams.arm_closed_loop import settling_of_samples
from powerassist.studies.nlpdc_dynamic import NlpdcConfig, sweep_case
from powerassist.systems.arm.arm_control import max_force_activations
from powerassist.systems.arm.arm_controllers import PAPER_GAINS, desired_positions
from powerassist.systems.arm.arm_dynamics import (
    TwoLinkArmParameters,
    forward_dynamics,
    forward_kinematics,
)
from powerassist.systems.redundancy.resolution import (
    TRANSMISSION,
    MuscleLimits,
    activations_to_torques,
)

DIST, DURATION = 0.01, 3.0
FULL_GRID = 2 * 31 * 360


def baseline_case(method, theta2_deg, theta_des_deg, p, lim, rtol):
    """One case with scipy: RK45 with dense output, settling from its 1 ms samples (the study's
    settling_of_samples, so both sides compute the metric alike)."""
    q0 = np.radians([0.0, theta2_deg])
    Xd = desired_positions(q0, np.radians(theta_des_deg), DIST)

    def f(t, y):
        act, _ = max_force_activations(y[None], Xd, p, *PAPER_GAINS, method, lim)
        T = activations_to_torques(act) @ TRANSMISSION.T
        return np.r_[y[2:], forward_dynamics(y[None, :2], y[None, 2:], T, p)[0]]

    sol = solve_ivp(
        f, (0.0, DURATION), np.r_[q0, 0.0, 0.0], rtol=rtol, atol=rtol * 1e-2, dense_output=True
    )
    ts = np.arange(0.0, DURATION + 5e-4, 1e-3)
    y = sol.sol(ts)
    err = np.hypot(*(Xd[0] - forward_kinematics(y[:2].T, p.lengths)).T)
    return settling_of_samples(err, 1e-3, 0.02 * DIST)[0]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--theta2", type=float, nargs="+", default=[15.0, 90.0, 165.0], help="theta2 values, deg"
    )
    ap.add_argument("--step", type=float, default=20.0, help="theta_des step of the sample, deg")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--no-full", action="store_true", help="skip timing the full grid")
    ap.add_argument(
        "--baseline-rtol",
        type=float,
        default=None,
        help="the baseline's rtol (default: the study's per-method rtol, as the sweep)",
    )
    args = ap.parse_args()
    p = TwoLinkArmParameters()
    lim = MuscleLimits.symmetric((1000.0, 1000.0, 1000.0))
    cfg = NlpdcConfig()
    rtol = {m: getattr(cfg, f"rtol_{m}") for m in ("pdc", "nlpdc")}
    dirs = np.arange(0.0, 360.0, args.step)
    n_runs = 2 * len(args.theta2) * len(dirs)

    def cases(theta2, step):
        return {
            f"{m}/{t2}": (m, t2, step, DIST, DURATION, rtol[m], "compiled")
            for t2 in theta2
            for m in ("pdc", "nlpdc")
        }

    warm_up()  # numba's compile (cached after the first run) is not part of the sweep
    ours, base, full = [], [], []
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        run_sweep(sweep_case, cases(args.theta2, args.step), desc="powerassist sweep (sample)")
        ours.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        for m in ("pdc", "nlpdc"):
            for t2 in args.theta2:
                for d in dirs:
                    baseline_case(m, t2, d, p, lim, args.baseline_rtol or rtol[m])
        base.append(time.perf_counter() - t0)
        if not args.no_full:
            t0 = time.perf_counter()
            run_sweep(sweep_case, cases(cfg.theta2_deg, 1.0), desc="powerassist sweep (full grid)")
            full.append(time.perf_counter() - t0)
    t_ours, t_base = statistics.median(ours), statistics.median(base)
    r_ours, r_base = n_runs / t_ours, n_runs / t_base
    print(
        f"sample: {n_runs} runs ({len(args.theta2)} theta2 x {len(dirs)} directions x 2 methods), "
        f"{DURATION} s each, rtol {rtol}"
    )
    print(
        f"powerassist sweep (compiled per-arm DOPRI5, process pool): {r_ours:8.1f} runs/s  (median {t_ours:.2f} s of {args.repeat})"
    )
    print(
        f"baseline solve_ivp RK45 loop, one process:                 {r_base:8.1f} runs/s  (median {t_base:.2f} s"
        + (f", rtol {args.baseline_rtol:g})" if args.baseline_rtol else ")")
    )
    print(f"ratio: {r_ours / r_base:.1f}x   (target >= 10x)")
    if full:
        t_full = statistics.median(full)
        print(
            f"full grid ({FULL_GRID} runs), measured: {t_full:.2f} s wall (median of {len(full)}; "
            f"{FULL_GRID / t_full:.0f} runs/s, {FULL_GRID / t_full / r_base:.0f}x the baseline's rate; target <= 10 s)"
        )


if __name__ == "__main__":
    main()
