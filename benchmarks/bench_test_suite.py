"""Benchmark the test suite as ``make test`` runs it, against the baseline revision.

The Makefile's test target (``ruff check .``, then ``pytest -n 2 --dist loadgroup
--no-loadscope-reorder``) in this checkout and in a worktree of ``--baseline-rev`` (this venv's
Python on the baseline's sources and tests), interleaved ``--repeat`` times: medians of wall
time and of CPU time (user + system of the commands and every process they start), and the
tests each passed, skipped and expected to fail, so a gain that came from running fewer tests
shows. Both see the same shared test data (``../shared``, found as the tests find it, passed to
the baseline through the variables the tests read). The baseline's FMUs are built and its numba
kernels compiled once, before any timing, as ``make venv`` does for this checkout.

    python benchmarks/bench_test_suite.py [--repeat 1] [--baseline-rev REV] [--no-baseline]

Goal: issue #22, ``make test`` at most 120 s wall on a quiet machine, with the same tests.
"""

from __future__ import annotations

import re
import resource
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _bench as b  # the benchmarks' shared helpers, beside this file

GOAL = "<= 120 s wall, quiet, the same tests (issue #22)"
PYTEST = ["-m", "pytest", "-n", "2", "--dist", "loadgroup", "--no-loadscope-reorder"]
#: The shared test data, as the tests find it (fmus/reference.py), for the baseline's worktree.
SHARED = {
    "POWERASSIST_REFERENCE_FMUS": "reference-fmus",
    "POWERASSIST_THIRD_PARTY_FMUS": "third-party-fmus",
    "POWERASSIST_SSP_CASES": "ssp",
}


def shared_env() -> dict:
    from powerassist.fmus import reference

    return {v: str(reference.shared_folder(name, env=v)) for v, name in SHARED.items()}


def suite(root: Path, env: dict) -> tuple[float, float, str]:
    """``make test``'s two commands in ``root``: ``(CPU s, wall s, pytest's summary)``."""
    c0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    ruff = subprocess.run([str(Path(b.python()).with_name("ruff")), "check", "."], cwd=root,
                          env=env, capture_output=True, text=True)  # fmt: skip
    p = subprocess.run([b.python(), *PYTEST], cwd=root, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t
    c1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (c1.ru_utime - c0.ru_utime) + (c1.ru_stime - c0.ru_stime)
    lines = [ln.strip("= ") for ln in p.stdout.splitlines() if re.search(r"\d+ passed", ln)]
    summary = re.sub(r" in [\d.]+s.*$", "", lines[-1]) if lines else "no summary"
    if ruff.returncode != 0:
        summary += "; ruff check failed"
    if p.returncode != 0:
        failed = [ln.split(" - ")[0] for ln in p.stdout.splitlines() if ln.startswith("FAILED ")]
        summary += f"; pytest exited {p.returncode}" + (
            f" ({', '.join(failed[:3])})" if failed else ""
        )
    return cpu, wall, summary


def main(argv=None) -> list[dict]:
    ap = b.arguments(__doc__, 1, "runs of each suite")
    a = ap.parse_args(argv)
    roots = {"now": (b.ROOT, b.current_env())}
    if not a.no_baseline:
        tree = b.baseline_tree(a.baseline_rev)
        env = {**b.baseline_env(tree), **shared_env()}
        stamp = tree.parent / f"{tree.name}-fmus-built"
        if not stamp.exists():  # as make venv: the FMUs from their C sources, once
            b.run_command([b.python(), "-m", "powerassist.fmus.build"], env=env, cwd=tree.parent)
            stamp.write_text("FMUs built\n")
        b.warm_numba(tree, env)
        roots["base"] = (tree, env)
    said: dict = {k: [] for k in roots}

    def run(k):
        def go():
            cpu, wall, summary = suite(*roots[k])
            said[k].append(summary)
            return cpu, wall

        return go

    got = b.interleaved({k: run(k) for k in roots}, a.repeat)
    cpu, wall = b.medians(got["now"])
    bcpu, bwall = b.medians(got["base"]) if "base" in got else (None, None)
    note = f"median of {a.repeat}; today {said['now'][-1]}"
    if "base" in said:
        note += f"; baseline {said['base'][-1]}"
    rows = [
        b.row("make test: CPU", cpu, "s", bcpu, None, note),
        b.row("make test: wall", wall, "s", bwall, GOAL, "shared machine"),
    ]
    b.emit(rows, a.rows)
    if any(re.search(r"\d+ failed|ruff check failed|exited|no summary", s) for s in said["now"]):
        sys.exit(1)
    return rows


if __name__ == "__main__":
    main()
