"""Benchmark start-up: ``import powerassist.analysis`` and ``powerassist --help`` (issue #22).

Each in a fresh Python process (this venv), ``--repeat`` times interleaved with the same command
on the baseline revision's sources (``--baseline-rev``, default the commit issue #22 was
measured at; ``--no-baseline`` skips it); medians of CPU time (the child's user + system) and of
wall time. Also ``import powerassist.analysis.fspac_analysis`` (what ``analyze fspac`` imports
before it computes: python-control, pydrake, the FSPAC systems) and a bare ``python -c pass``
for scale.

    python benchmarks/bench_startup.py [--repeat 5] [--no-baseline] [--rows FILE]

Goals (issue #22, on a quiet machine): ``import powerassist.analysis`` < 1 s,
``powerassist --help`` < 0.3 s.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _bench as b  # the benchmarks' shared helpers, beside this file

COMMANDS = {
    "python -c pass": (["-c", "pass"], None),
    "import powerassist.analysis": (["-c", "import powerassist.analysis"], "< 1 s wall, quiet"),
    "powerassist --help": (["-m", "powerassist", "--help"], "< 0.3 s wall, quiet"),
    "import powerassist.analysis.fspac_analysis": (
        ["-c", "import powerassist.analysis.fspac_analysis"],
        None,
    ),
}


def main(argv=None) -> list[dict]:
    ap = b.arguments(__doc__, 5)
    a = ap.parse_args(argv)
    envs = {"now": b.current_env()}
    if not a.no_baseline:
        envs["base"] = b.baseline_env(b.baseline_tree(a.baseline_rev))
    rows = []
    for name, (args, goal) in COMMANDS.items():
        cmd = [b.python(), *args]
        runs = {
            k: (lambda env=env, cmd=cmd: b.run_command(cmd, env=env, cwd="/"))
            for k, env in envs.items()
        }
        for k in runs:  # once untimed: the .pyc files of both trees are written
            runs[k]()
        got = b.interleaved(runs, a.repeat)
        cpu, wall = b.medians(got["now"])
        bcpu, bwall = b.medians(got["base"]) if "base" in got else (None, None)
        rows.append(b.row(f"{name}: CPU", cpu, "s", bcpu, None, f"median of {a.repeat}"))
        rows.append(b.row(f"{name}: wall", wall, "s", bwall, goal, "shared machine"))
    b.emit(rows, a.rows)
    return rows


if __name__ == "__main__":
    main()
