"""Benchmark the cost of supervision (issue #20 sec. 3: at most 10 % on the FMU benchmark).

The bench_fmu.py case, the project's door FMU (Model Exchange, constant inputs 20 N and 2 N m,
high-friction parameters), explicit Euler at 1 ms to 2 s, every output recorded every step, run
three ways in turns (A, B, A, B, ...; medians of ``--repeat``):

- the command ``powerassist fmu simulate ... --out CSV`` supervised (a forked child, the rows
  streamed to the crash-proof page, the FMI calls noted) against ``POWERASSIST_UNSUPERVISED=1``:
  CPU time (the command and its child) and wall time, start-up included;
- in this process (one thread, so the fork path): ``run_supervised(fmu_simulate)`` against
  ``fmu_simulate``, the work alone (CPU of this process and its waited-for children);
- (information) the same with a second thread alive, so the child comes from the forkserver
  (warm); its CPU time is the forkserver's child's, not counted here: wall time only.

    python benchmarks/bench_supervise.py [--repeat 7] [--stop-time 2] [--rows FILE]

Goal: ratio supervised / unsupervised <= 1.10 (CPU).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _bench as b  # the benchmarks' shared helpers, beside this file

FORCE, TORQUE = 20.0, 2.0


def _starts() -> dict:
    from powerassist.systems.door.door_apparatus import HIGH_FRICTION
    from powerassist.systems.door.fmu_door_plant import door_fmu_parameters

    return {
        **door_fmu_parameters(HIGH_FRICTION.plant),
        "actuator_force": FORCE,
        "external_torque": TORQUE,
    }


def main(argv=None) -> list[dict]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=7, help="runs of each, medians (default 7)")
    ap.add_argument("--stop-time", type=float, default=2.0, help="s (default 2)")
    ap.add_argument("--step", type=float, default=1e-3, help="s (default 1e-3)")
    ap.add_argument("--rows", help="also write the result rows as JSON to this file")
    a = ap.parse_args(argv)
    from powerassist.app.fmu_cli import fmu_simulate
    from powerassist.core.supervise import run_supervised
    from powerassist.fmus.build import ensure_fmu

    door = ensure_fmu("door")
    starts = _starts()
    n = round(a.stop_time / a.step)
    tmp = Path(tempfile.mkdtemp(prefix="bench_supervise_"))
    load0 = os.getloadavg()
    rows = []

    # 1. the command, start-up included
    cmd = [b.python(), "-m", "powerassist", "fmu", "simulate", str(door), "--interface", "me"]
    cmd += ["--integrator", "euler", "--step", repr(a.step), "--stop-time", repr(a.stop_time)]
    cmd += [x for k, v in starts.items() for x in ("--start", f"{k}={v!r}")]
    envs = {
        "supervised": b.current_env(),
        "unsupervised": {**b.current_env(), "POWERASSIST_UNSUPERVISED": "1"},
    }
    runs = {
        k: (lambda env=env, k=k: b.run_command([*cmd, "--out", str(tmp / f"{k}.csv")], env=env))
        for k, env in envs.items()
    }
    for k in runs:  # once untimed (.pyc files, the FMU's build cache)
        runs[k]()
    same = (tmp / "supervised.csv").read_text() == (tmp / "unsupervised.csv").read_text()
    got = b.interleaved(runs, a.repeat)
    cpu, wall = b.medians(got["supervised"])
    ucpu, uwall = b.medians(got["unsupervised"])
    note = f"door FMU, {n} Euler steps, median of {a.repeat}; CSVs identical: {same}"
    rows.append(b.row("fmu simulate supervised: CPU", cpu, "s", ucpu, "<= 1.10", note))
    rows.append(b.row("fmu simulate supervised: wall", wall, "s", uwall, None, "shared machine"))

    # 2. in this process: the work alone, fork path (this process has one thread)
    def simulate():
        return fmu_simulate(door, "me", a.stop_time, a.step, dict(starts), integrator="euler")[
            "door_angle"
        ][-1]

    def timed(fn):
        def run():
            c, t = b.cpu_now(), time.perf_counter()
            fn()
            return b.cpu_now() - c, time.perf_counter() - t

        return run

    assert threading.active_count() == 1
    inproc = {
        "supervised": timed(lambda: run_supervised(simulate)),
        "unsupervised": timed(simulate),
    }
    assert run_supervised(simulate) == simulate()  # the same number either way
    got = b.interleaved(inproc, a.repeat)
    cpu, wall = b.medians(got["supervised"])
    ucpu, uwall = b.medians(got["unsupervised"])
    note = f"run_supervised(fmu_simulate) vs fmu_simulate, fork path, median of {a.repeat}"
    rows.append(b.row("in-process, fork child: CPU", cpu, "s", ucpu, "<= 1.10", note))
    rows.append(b.row("in-process, fork child: wall", wall, "s", uwall, None, "shared machine"))

    # 3. (information) a second thread: the forkserver child, warm; wall only
    stop = threading.Event()
    th = threading.Thread(target=stop.wait, daemon=True)
    th.start()
    try:
        run_supervised(simulate)  # the forkserver starts (once per process)
        inproc["supervised"] = timed(lambda: run_supervised(simulate))
        got = b.interleaved(inproc, a.repeat)
    finally:
        stop.set()
        th.join()
    _, wall = b.medians(got["supervised"])
    _, uwall = b.medians(got["unsupervised"])
    note = "forkserver child (its CPU is not this process's child's): wall only"
    rows.append(b.row("in-process, forkserver child: wall", wall, "s", uwall, None, note))
    load1 = os.getloadavg()
    b.emit(rows, a.rows)
    print(f"load average (1 min) {load0[0]:.2f} before, {load1[0]:.2f} after, on {b.cores()} cores")
    for f in tmp.iterdir():
        f.unlink()
    tmp.rmdir()
    return rows


if __name__ == "__main__":
    main()
