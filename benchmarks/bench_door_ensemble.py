"""Benchmark the compiled door ensemble against today's per-run loop (issue #11, Speed).

The Monte Carlo of issue #11: ``--plants`` door plants (default 2,000, half per apparatus)
drawn from the study's uncertainty set (``powerassist.analysis.design.UncertaintySet()``:
inertia ratio 0.8-1.2, friction x 0.5-1.5, drive lag 0-1 ms, 0-1 extra delay samples) x 3 gain
laws (the thesis' constant gain, its VD-TG, and a designed VD-TG: ``design_vdtg`` on the quick
grid with the simulation-free objective, as fast to simulate as the study's) x 2 inputs
(weight, hand), 3 s each, encoders quantised.

It prints, as medians of ``--repeat`` runs:

- the wall time of the whole ensemble with numba threads (``prange`` over the lanes, the
  default engine) and runs/s, and its CPU time (the machine is shared: CPU / 2 is the wall
  time on two free cores);
- on a subset (``--subset`` lanes), the engines side by side: numba threads, one thread, and
  the sweep engine's process pool (``powerassist.core.sweep.run_sweep`` over chunks of lanes,
  one thread each);
- today's per-run loop: ``simulate_fspac`` on a reused ``make_fspac_door_diagram`` diagram for
  ``--baseline`` runs of the same kinds, its median time per run **extrapolated** to all runs,
  and the ratio.

    python benchmarks/bench_door_ensemble.py [--plants 2000] [--repeat 3] [--subset 1200]
                                             [--baseline 4] [--chunk 500] [--no-full]

Target: the 12,000 runs in <= 60 s wall on this 2-core machine.
"""

from __future__ import annotations

import argparse
import dataclasses as dc
import os
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from powerassist.core.sweep import run_sweep
from powerassist.diagrams.door_ensemble import (
    OUTCOMES,
    classify,
    run_chunk,
    simulate_door_ensemble,
    warm_up,
)
from powerassist.diagrams.fspac_door import make_fspac_door_diagram, simulate_fspac
from powerassist.systems.door.door_apparatus import HIGH_FRICTION, LOW_FRICTION

DURATION = 3.0
LAWS = ("constant", "vdtg", "designed_vdtg")
_DESIGNED: dict = {}


def designed_vdtg(app):
    """A designed VD-TG for ``app`` (quick grid, simulation-free objective), made once."""
    from powerassist.analysis.design import (
        QUICK_GRID,
        QUICK_VELOCITIES,
        ReferenceAssist,
        UncertaintySet,
        design_vdtg,
    )

    if app.name not in _DESIGNED:
        _DESIGNED[app.name] = design_vdtg(
            app, UncertaintySet(), 2.0, ReferenceAssist(), grid=QUICK_GRID,
            n_velocities=QUICK_VELOCITIES,
        ).params  # fmt: skip
    return _DESIGNED[app.name]


def sample_plants(n: int, seed: int = 11) -> list:
    """``n`` mismatched apparatus drawn from ``UncertaintySet()`` (half per apparatus; the
    controllers' nominal models stay), each tagged with its apparatus' designed VD-TG."""
    from powerassist.analysis.design import UncertaintySet

    unc = UncertaintySet()
    out = []
    for k, a in enumerate((LOW_FRICTION, HIGH_FRICTION)):
        m = n // 2 + (n % 2 if k == 0 else 0)
        out += [(unc.apply(a, p), designed_vdtg(a)) for p in unc.sample(m, seed + k)]
    return out


def lanes(plants):
    """Every plant x gain law x input: (apparatus, gain, user) lists."""
    apps, gains, users = [], [], []
    for a, designed in plants:
        for law in LAWS:
            if law == "designed_vdtg":
                a_law = dc.replace(a, controller=dc.replace(a.controller, vdtg=designed))
            else:
                a_law = a
            for user in ("weight", "hand"):
                apps.append(a_law)
                gains.append("constant" if law == "constant" else "vdtg")
                users.append(user)
    return apps, gains, users


def timed(fn, repeat: int, cpu: list | None = None):
    """Median wall time of ``repeat`` calls and the last result; ``cpu`` gets the CPU times
    of this process (all its threads; not the workers of a process pool)."""
    ts, out = [], None
    for _ in range(repeat):
        t, c = time.perf_counter(), time.process_time()
        out = fn()
        ts.append(time.perf_counter() - t)
        if cpu is not None:
            cpu.append(time.process_time() - c)
    return statistics.median(ts), out


def sweep_engine(apps, gains, users, chunk: int):
    cases = {
        f"chunk{k:05d}": {
            "apparatus": apps[k : k + chunk],
            "gains": gains[k : k + chunk],
            "users": users[k : k + chunk],
            "duration": DURATION,
        }
        for k in range(0, len(apps), chunk)
    }
    with tempfile.TemporaryDirectory() as d:
        return run_sweep(run_chunk, cases, store=Path(d) / "s.jsonl", desc="door ensemble",
                         report=lambda m: None)  # fmt: skip


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--plants", type=int, default=2000, help="sampled plants (default 2000)")
    ap.add_argument("--repeat", type=int, default=3, help="repeats, median reported (default 3)")
    ap.add_argument("--subset", type=int, default=1200, help="lanes for the engine comparison")
    ap.add_argument("--baseline", type=int, default=4, help="simulate_fspac runs timed (default 4)")
    ap.add_argument("--chunk", type=int, default=500, help="lanes per sweep case (default 500)")
    ap.add_argument("--no-full", action="store_true", help="skip the full-size ensemble")
    a = ap.parse_args(argv)
    print(f"load average before: {os.getloadavg()}")
    warm_up()
    apps, gains, users = lanes(sample_plants(a.plants))
    n = len(apps)
    print(f"{a.plants} plants x {len(LAWS)} gain laws x 2 inputs = {n} runs of {DURATION} s")

    sub = slice(0, min(a.subset, n))
    sa, sg, su = apps[sub], gains[sub], users[sub]
    m = len(sa)
    print(f"engines on {m} lanes (medians of {a.repeat}):")
    for label, fn in (
        ("numba threads (prange)", lambda: simulate_door_ensemble(sa, sg, su, DURATION)),
        ("numba, 1 thread", lambda: simulate_door_ensemble(sa, sg, su, DURATION, threads=1)),
        (f"sweep processes, chunks of {min(a.chunk, m // 2 or 1)}",
         lambda: sweep_engine(sa, sg, su, min(a.chunk, m // 2 or 1))),
    ):  # fmt: skip
        w, _ = timed(fn, a.repeat)
        print(f"  {label:38s} {w:7.2f} s  {m / w:8.1f} runs/s  -> {n} runs: {n * w / m:6.1f} s")

    base_cases = [(LOW_FRICTION, "constant", "weight"), (HIGH_FRICTION, "vdtg", "hand"),
                  (HIGH_FRICTION, "constant", "weight"), (LOW_FRICTION, "vdtg", "hand")]  # fmt: skip
    per_run = []
    for app, g, u in base_cases[: a.baseline]:
        d = make_fspac_door_diagram(app, g, u)
        simulate_fspac(d, 0.01)  # build the simulator once: the loop reuses the diagram
        per_run.append(timed(lambda d=d: simulate_fspac(d, DURATION), 1)[0])
    base = statistics.median(per_run)
    print(
        f"today's loop: simulate_fspac on a reused diagram, median of {len(per_run)} runs "
        f"{base:.2f} s per run -> {n} runs extrapolated: {n * base:.0f} s"
    )

    if not a.no_full:
        cpu = []
        w, r = timed(lambda: simulate_door_ensemble(apps, gains, users, DURATION), a.repeat, cpu)
        out = classify(r)
        counts = {o: int(np.sum(out == o)) for o in OUTCOMES}
        print(
            f"FULL: {n} runs in {w:.1f} s wall (median of {a.repeat}), {n / w:.0f} runs/s; "
            f"ratio to today's loop (extrapolated) {n * base / w:.0f}x; outcomes {counts}; "
            f"CPU {statistics.median(cpu):.1f} s (median; both threads), i.e. "
            f"{statistics.median(cpu) / 2:.1f} s wall on 2 free cores"
        )
    print(f"load average after: {os.getloadavg()}")


if __name__ == "__main__":
    main()
