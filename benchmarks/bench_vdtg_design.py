"""Benchmark the whole vdtg_design study against today's per-run loop (issue #11, Speed).

Runs ``powerassist.studies.vdtg_design`` with its full config (``--quick`` for the CI one) in
this process, with a local sweep store in a temporary folder, and prints:

- the study's wall time and the time of each step (design and certificates per apparatus,
  the Monte Carlo, probes, robustness, traces), as the study records them;
- the number of non-linear 3 s door runs it simulated (Monte Carlo, probes, robustness, the
  worst plant's traces; the design's hand-effort runs are 4 s each and counted as such);
- today's per-run loop: ``simulate_fspac`` on a reused ``make_fspac_door_diagram`` diagram,
  ``--baseline`` runs timed here (median per simulated second), **extrapolated** to the study's
  simulated seconds, and the ratio of that to the study's whole wall time (the study also
  linearises the loops, which the baseline does not include: a lower bound of the gain).

    python benchmarks/bench_vdtg_design.py [--quick] [--baseline 3]

Target (issue #11): the full study in <= 3 minutes on this 2-core machine.
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="the study's --quick config")
    ap.add_argument("--baseline", type=int, default=3, help="simulate_fspac runs timed (default 3)")
    a = ap.parse_args(argv)
    from powerassist.diagrams.door_ensemble import warm_up
    from powerassist.diagrams.fspac_door import make_fspac_door_diagram, simulate_fspac
    from powerassist.studies import vdtg_design
    from powerassist.systems.door.door_apparatus import HIGH_FRICTION, LOW_FRICTION

    print(f"load average before: {os.getloadavg()}")
    warm_up()  # numba's cache, as after the set-up
    with tempfile.TemporaryDirectory() as work:
        t = time.perf_counter()
        res = vdtg_design.run(quick=a.quick, work_dir=Path(work))
        wall = time.perf_counter() - t
    runs = sum(res.parameters["simulated_runs"].values())
    sim_s = res.parameters["simulated_seconds"]
    print(f"vdtg_design ({'quick' if a.quick else 'full'}): {wall:.1f} s wall (target <= 180 s)")
    for k, v in res.parameters["timings_s"].items():
        print(f"  {k:32s} {v:7.1f} s")
    print(f"  non-linear door runs simulated: {runs} ({sim_s:.0f} s simulated)")
    cases = [(LOW_FRICTION, "vdtg", "weight"), (HIGH_FRICTION, "constant", "hand"),
             (HIGH_FRICTION, "vdtg", "weight")]  # fmt: skip
    per_s = []
    for app, g, u in cases[: a.baseline]:
        d = make_fspac_door_diagram(app, g, u)
        simulate_fspac(d, 0.01)  # build the simulator once: the loop reuses the diagram
        t = time.perf_counter()
        simulate_fspac(d, 3.0)
        per_s.append((time.perf_counter() - t) / 3.0)
    base = statistics.median(per_s)
    print(
        f"today's loop: simulate_fspac on a reused diagram, median of {len(per_s)} runs: "
        f"{base:.3f} s per simulated second -> the study's {sim_s:.0f} s simulated, "
        f"extrapolated: {base * sim_s:.0f} s; ratio {base * sim_s / wall:.0f}x (lower bound: "
        "the study's wall time also holds its linearisations)"
    )
    print(f"load average after: {os.getloadavg()}")


if __name__ == "__main__":
    main()
