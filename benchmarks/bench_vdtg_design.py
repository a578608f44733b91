"""Benchmark the vdtg_design study against the baseline revision and today's per-run loop.

1. The study as a user runs it, ``powerassist run vdtg_design [--quick]`` in a fresh process,
   ``--repeat`` times interleaved with the same command on the baseline revision's sources
   (``--baseline-rev``, default the commit issue #22 was measured at; ``--no-baseline`` skips
   it): medians of CPU time (user + system of the process and its worker processes) and of wall
   time, and every metric of the two results.json compared value by value (timing fields
   aside: a difference is reported and fails the benchmark). Where they differ beyond the
   tolerance (the full study: the fixed-mode change 7b58470 moved the limits, which changes
   the binding grid plant), the study runs once more at ``--numbers-rev`` (default 7b58470),
   whose metrics today's must equal exactly, and the differences must all be its. The time of
   each step, as the study records it, is printed from today's run.
2. The Monte Carlo's executor: the same sweep cases (``--mc-plants`` plants of the thesis' VD-TG,
   weight and hand, chunks of 60) through ``run_sweep`` on threads (what the study uses now:
   the compiled lanes release the GIL) and on the local process pool (before), interleaved.
3. Today's per-run loop: ``simulate_fspac`` on a reused ``make_fspac_door_diagram`` diagram,
   ``--loop-runs`` runs timed (median per simulated second), **extrapolated** to the study's
   simulated seconds, and its ratio to the study's wall time (a lower bound of the gain: the
   study also linearises the loops).

    python benchmarks/bench_vdtg_design.py [--quick] [--repeat 1] [--no-baseline] [--rows FILE]

Goals: issue #11, the full study in <= 3 minutes on this 2-core machine; issue #22, <= 60 s on
a quiet one.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _bench as b  # the benchmarks' shared helpers, beside this file

SKIP = ("seconds", "timings", "mc_runs_per_second", "commit", "version")


def executors(n_plants: int, repeat: int) -> dict:
    """CPU and wall medians of the same Monte Carlo cases on threads and on processes."""
    from concurrent.futures import ThreadPoolExecutor

    from powerassist.analysis.design import UncertaintySet
    from powerassist.core.sweep import run_sweep
    from powerassist.diagrams.door_ensemble import warm_up
    from powerassist.studies.vdtg_design import _law_spec, _mc_chunk
    from powerassist.systems.door.door_apparatus import door_apparatus

    warm_up()
    pts = [p.as_dict() for p in UncertaintySet().sample(n_plants, seed=11)]
    cases = {}
    for a in ("low", "high"):
        law = _law_spec(door_apparatus(a).controller.vdtg)
        for u, ang in (("weight", door_apparatus(a).release_angle_deg), ("hand", 50.0)):
            for s in range(0, n_plants, 60):
                cases[f"{a}/{u}/{s}"] = {
                    "apparatus": a, "law": law, "user": u, "points": pts[s : s + 60],
                    "duration": 3.0, "fixed_axes": None, "initial_angle_deg": ang,
                }  # fmt: skip

    def on(kind):
        def go():
            c, t = b.cpu_now(), time.perf_counter()
            if kind == "threads":
                with ThreadPoolExecutor(max_workers=b.cores()) as ex:
                    got = run_sweep(_mc_chunk, cases, executor=ex, report=lambda _: None)
            else:
                got = run_sweep(_mc_chunk, cases, executor="local", report=lambda _: None)
            out[kind] = got
            return b.cpu_now() - c, time.perf_counter() - t

        return go

    out = {}
    got = b.interleaved({"threads": on("threads"), "processes": on("processes")}, repeat)
    if out["threads"] != out["processes"]:
        raise RuntimeError("the Monte Carlo cases gave different results on threads and processes")
    lanes = sum(len(c["points"]) for c in cases.values())
    return {"lanes": lanes, **{k: b.medians(v) for k, v in got.items()}}


def loop_per_simulated_second(runs: int) -> float:
    """Median s per simulated second of ``simulate_fspac`` on a reused diagram."""
    from powerassist.diagrams.fspac_door import make_fspac_door_diagram, simulate_fspac
    from powerassist.systems.door.door_apparatus import HIGH_FRICTION, LOW_FRICTION

    cases = [(LOW_FRICTION, "vdtg", "weight"), (HIGH_FRICTION, "constant", "hand"),
             (HIGH_FRICTION, "vdtg", "weight")]  # fmt: skip
    per_s = []
    for app, g, u in cases[:runs]:
        d = make_fspac_door_diagram(app, g, u)
        simulate_fspac(d, 0.01)  # build the simulator once: the loop reuses the diagram
        t = time.perf_counter()
        simulate_fspac(d, 3.0)
        per_s.append((time.perf_counter() - t) / 3.0)
    return statistics.median(per_s)


def numbers_note(a, diff: list, base: dict, now: dict) -> tuple[bool, str]:
    """Run the study once at ``a.numbers_rev`` (not timed): whether today's metrics equal its
    exactly and differ from the baseline's only where its do, and the row's phrase."""
    tree = b.baseline_tree(a.numbers_rev)
    env = b.baseline_env(tree)
    b.warm_numba(tree, env)
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [b.python(), "-m", "powerassist", "run", "vdtg_design", "--out", tmp,
               *(["--quick"] if a.quick else [])]  # fmt: skip
        b.run_command(cmd, env=env, cwd=tmp)
        there = json.loads((Path(tmp) / "vdtg_design" / "results.json").read_text())["metrics"]
    close, same = b.compare_with_baseline(there, now, skip=SKIP)
    if close or same:
        return False, (
            f"metrics differ from the baseline's at {len(diff)} values and from "
            f"{a.numbers_rev}'s at {len(close) + len(same)}: {(same + close)[:3]}"
        )
    moved = b.compare_with_baseline(base, there, skip=SKIP)[1]
    if sorted(moved) != sorted(diff):
        return False, f"metrics identical to {a.numbers_rev}'s but not the baseline's: {diff[:3]}"
    return True, (
        f"metrics identical to {a.numbers_rev}'s (the fixed-mode change, issue #19); the "
        f"{len(diff)} values that differ from the baseline's are those it changed"
    )


def main(argv=None) -> list[dict]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="the study's --quick config")
    ap.add_argument("--repeat", type=int, default=1, help="runs of the study (default 1)")
    ap.add_argument("--baseline-rev", default=b.BASELINE_REV, help="git revision to compare with")
    ap.add_argument("--no-baseline", action="store_true", help="only today's tree")
    ap.add_argument(
        "--numbers-rev",
        default=b.NUMBERS_REV,
        help="where the metrics differ from the baseline's beyond its tolerance, the revision "
        "whose metrics they must equal exactly (default: the last change of the numbers)",
    )
    ap.add_argument("--mc-plants", type=int, default=120, help="plants of the executor test")
    ap.add_argument("--loop-runs", type=int, default=3, help="simulate_fspac runs timed")
    ap.add_argument("--rows", help="also write the result rows as JSON to this file")
    a = ap.parse_args(argv)
    kind = "quick" if a.quick else "full"
    envs = {"now": b.current_env()}
    if not a.no_baseline:
        tree = b.baseline_tree(a.baseline_rev)
        envs["base"] = b.baseline_env(tree)
        b.warm_numba(
            tree, envs["base"]
        )  # numba's cache of the baseline's kernels, outside the timing
    rows, diff = [], []
    with tempfile.TemporaryDirectory() as tmp:
        outs = {k: Path(tmp) / k for k in envs}

        def command(k):
            cmd = [b.python(), "-m", "powerassist", "run", "vdtg_design", "--out", str(outs[k]),
                   *(["--quick"] if a.quick else [])]  # fmt: skip
            return lambda: b.run_command(cmd, env=envs[k], cwd=tmp)

        got = b.interleaved({k: command(k) for k in envs}, a.repeat)
        res = {k: json.loads((outs[k] / "vdtg_design" / "results.json").read_text()) for k in envs}
    cpu, wall = b.medians(got["now"])
    bcpu, bwall = b.medians(got["base"]) if "base" in got else (None, None)
    note = f"median of {a.repeat}"
    if "base" in res:
        close, diff = b.compare_with_baseline(
            res["base"]["metrics"], res["now"]["metrics"], skip=SKIP
        )
        if diff and a.numbers_rev:
            # the baseline predates a change of the numbers: today's must equal exactly those
            # of the commit that made it, and differ from the baseline's where it did
            ok, said = numbers_note(a, diff, res["base"]["metrics"], res["now"]["metrics"])
            note += "; " + said
            diff = [] if ok else diff
        else:
            note += "; " + b.baseline_note("metrics", close, diff)
    goal = "<= 60 s wall, quiet (issue #22)" if not a.quick else None
    rows.append(b.row(f"run vdtg_design ({kind}): CPU", cpu, "s", bcpu, None, note))
    rows.append(b.row(f"run vdtg_design ({kind}): wall", wall, "s", bwall, goal, "shared machine"))
    p = res["now"]["parameters"]
    print("steps of today's run (wall s, as the study records them):")
    for k, v in p["timings_s"].items():
        print(f"  {k:32s} {v:7.1f} s")
    ex = executors(a.mc_plants, max(a.repeat, 1))
    rows.append(b.row(f"Monte Carlo, {ex['lanes']} lanes on threads: CPU", ex["threads"][0], "s",
                      ex["processes"][0], None, "baseline: the local process pool; same results"))  # fmt: skip
    rows.append(b.row(f"Monte Carlo, {ex['lanes']} lanes on threads: wall", ex["threads"][1], "s",
                      ex["processes"][1], None, "shared machine"))  # fmt: skip
    per_s = loop_per_simulated_second(a.loop_runs)
    sim_s = p["simulated_seconds"]
    rows.append(b.row(f"run vdtg_design ({kind}), extrapolated simulate_fspac loop / study wall",
                      per_s * sim_s / wall, "x", None, None,
                      f"{sum(p['simulated_runs'].values())} runs, {sim_s:.0f} s simulated; "
                      f"{per_s:.3f} s per simulated second, median of {a.loop_runs}"))  # fmt: skip
    b.emit(rows, a.rows)
    if diff:
        print("\n".join(diff[:20]), file=sys.stderr)
        sys.exit(1)
    return rows


if __name__ == "__main__":
    main()
