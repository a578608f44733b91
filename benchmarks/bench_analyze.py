"""Benchmark ``powerassist analyze fspac --apparatus low`` against the baseline revision (issue #22).

1. The whole command (imports, 40 linearised loops, K_max scans, circle criterion, describing
   function, three validating simulations, the figures and margins.json), in a fresh process,
   ``--repeat`` times interleaved with the same command on the baseline revision's sources
   (``--baseline-rev``; ``--no-baseline`` skips it): medians of CPU time (the child's user +
   system) and of wall time. The two margins.json are compared value by value (``seconds``
   aside): a difference is reported; beyond _bench.BASELINE_REL, or not a float, it fails the benchmark.
2. BLAS threads, in this process: ``analyze("low", validate=False)`` with
   :data:`powerassist.analysis.stability.SMALL_LINALG_THREADS` = 1 (the default) and ``None``
   (OpenBLAS' own thread count), interleaved, CPU medians; the faster is the one to keep.

    python benchmarks/bench_analyze.py [--repeat 3] [--no-baseline] [--rows FILE]

Goal (issue #22): the command in <= 3 s wall on a quiet 2-core machine.
"""

from __future__ import annotations

import json
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _bench as b  # the benchmarks' shared helpers, beside this file


def blas_threads(repeat: int) -> dict:
    """CPU medians of analyze('low', validate=False) with 1 BLAS thread and with OpenBLAS' own."""
    from powerassist.analysis import stability as st
    from powerassist.analysis.fspac_analysis import analyze

    analyze("low", n_velocities=4, validate=False)  # imports and instantiations outside

    def timed(n):
        def go():
            st.SMALL_LINALG_THREADS = n
            c, t = b.cpu_now(), time.perf_counter()
            try:
                analyze("low", validate=False)
            finally:
                st.SMALL_LINALG_THREADS = 1
            return b.cpu_now() - c, time.perf_counter() - t

        return go

    got = b.interleaved({"one": timed(1), "own": timed(None)}, repeat)
    return {k: b.medians(v) for k, v in got.items()}


def main(argv=None) -> list[dict]:
    ap = b.arguments(__doc__, 3)
    a = ap.parse_args(argv)
    envs = {"now": b.current_env()}
    if not a.no_baseline:
        envs["base"] = b.baseline_env(b.baseline_tree(a.baseline_rev))
    rows, diff = [], []
    with tempfile.TemporaryDirectory() as tmp:
        outs = {k: Path(tmp) / k for k in envs}

        def command(k):
            cmd = [b.python(), "-m", "powerassist", "analyze", "fspac", "--apparatus", "low",
                   "--out", str(outs[k])]  # fmt: skip
            return lambda: b.run_command(cmd, env=envs[k], cwd=tmp)

        runs = {k: command(k) for k in envs}
        for k in runs:  # once untimed: .pyc files, matplotlib's font cache
            runs[k]()
        got = b.interleaved(runs, a.repeat)
        cpu, wall = b.medians(got["now"])
        bcpu, bwall = b.medians(got["base"]) if "base" in got else (None, None)
        note = ""
        if "base" in outs:
            close, diff = b.compare_with_baseline(
                *(json.loads((outs[k] / "margins.json").read_text()) for k in ("base", "now")),
                skip=("seconds",),
            )
            note = b.baseline_note("margins.json", close, diff)
            if diff or close:
                print(note, file=sys.stderr)
        rows.append(b.row("analyze fspac --apparatus low: CPU", cpu, "s", bcpu, None,
                          f"median of {a.repeat}; {note}"))  # fmt: skip
        rows.append(b.row("analyze fspac --apparatus low: wall", wall, "s", bwall,
                          "<= 3 s wall, quiet", "shared machine"))  # fmt: skip
    bl = blas_threads(a.repeat)
    rows.append(b.row("analyze('low', validate=False), BLAS 1 thread: CPU", bl["one"][0], "s",
                      bl["own"][0], None,
                      "baseline: OpenBLAS' own threads (SMALL_LINALG_THREADS=None); kept: "
                      + ("1 thread" if bl["one"][0] <= bl["own"][0] else "measure again: "
                         "its own threads were faster here")))  # fmt: skip
    b.emit(rows, a.rows)
    if diff:
        sys.exit(1)
    return rows


if __name__ == "__main__":
    main()
