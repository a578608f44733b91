"""Run every benchmark and print ONE table; write it to docs/benchmarks.md (``make bench``).

Each benchmark runs in its own process (this venv's Python) and writes its result rows
(``--rows``, see ``benchmarks/_bench.py``): figure, value, unit, baseline, ratio (value over
baseline, measured in the same run: below 1 is faster), goal, note. The table also states the
machine, the date, the git commit and the load average around each benchmark: on a shared
machine the CPU times and the ratios are the figures to trust, not the wall times.

Benchmarks that print their own report (``bench_fmu.py``, ``bench_sweep.py``,
``bench_door_ensemble.py``; ``--all`` runs them) get a row with their CPU and wall time and
their printed report in the page.

    python benchmarks/run_all.py [--all] [--full] [--no-baseline] [--out docs/benchmarks.md]

``--full`` runs the full vdtg_design study (minutes) instead of its ``--quick`` config.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import re
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _bench as b  # the benchmarks' shared helpers, beside this file

HERE = Path(__file__).resolve().parent
#: (script, arguments) of the benchmarks that write rows; the vdtg_design one gets --quick
#: unless --full.
ROWS = [
    ("bench_startup.py", ["--repeat", "5"]),
    ("bench_analyze.py", ["--repeat", "3"]),
    ("bench_vdtg_design.py", []),
    ("bench_supervise.py", ["--repeat", "5"]),
    ("bench_test_suite.py", ["--repeat", "1"]),
]
#: The ROWS benchmarks whose baseline is another git revision (--baseline-rev); the others
#: measure their baseline in the same run (bench_supervise: the same command unsupervised).
BASELINE_REVS = {"bench_startup.py", "bench_analyze.py", "bench_vdtg_design.py",
                 "bench_test_suite.py"}  # fmt: skip
#: Benchmarks with their own printed report (short settings), run with --all.
REPORTS = [
    ("bench_fmu.py", ["--stop-time", "1.0", "--repeat", "3"]),
    ("bench_sweep.py", ["--repeat", "1", "--no-full"]),
    ("bench_door_ensemble.py", ["--plants", "400", "--subset", "240", "--repeat", "1",
                                "--baseline", "2", "--no-full"]),
]  # fmt: skip


def machine() -> str:
    model = ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{model or platform.processor() or platform.machine()}, {b.cores()} cores, " + (
        f"{platform.system()} {platform.release()}, Python {platform.python_version()}"
    )


def commit() -> str:
    p = subprocess.run(["git", "-C", str(b.ROOT), "rev-parse", "--short", "HEAD"],
                       capture_output=True, text=True)  # fmt: skip
    dirty = subprocess.run(["git", "-C", str(b.ROOT), "status", "--porcelain", "-uno"],
                           capture_output=True, text=True).stdout.strip()  # fmt: skip
    return (p.stdout.strip() or "unknown") + (" (with uncommitted changes)" if dirty else "")


def load() -> str:
    return "/".join(f"{x:.1f}" for x in os.getloadavg())


def fmt(x, unit="") -> str:
    if x is None:
        return ""
    return f"{x:.3g}{(' ' + unit) if unit else ''}"


def about(script: str) -> str:
    """A benchmark's module docstring (what it measures and how), from its source."""
    import ast

    doc = ast.get_docstring(ast.parse((HERE / script).read_text())) or ""
    doc = re.sub(r":(?:data|func|class|mod|meth|attr):`~?", "`", doc)  # reST roles: code
    return doc.replace("\n    python benchmarks/", "\n\n    python benchmarks/")


def table(rows: list[dict]) -> list[str]:
    head = ["figure", "value", "baseline", "ratio", "goal", "load (1/5/15 min)", "note"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        cells = [r["figure"], fmt(r["value"], r["unit"]), fmt(r["baseline"], r["unit"]),
                 fmt(r["ratio"]), r.get("goal") or "", r.get("load", ""),
                 (r.get("note") or "").replace("|", "/")]  # fmt: skip
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--all", action="store_true", help="also the benchmarks with own reports")
    ap.add_argument("--full", action="store_true", help="the full vdtg_design study")
    ap.add_argument("--no-baseline", action="store_true", help="no baseline revision runs")
    ap.add_argument("--baseline-rev", default=b.BASELINE_REV, help="git revision to compare with")
    ap.add_argument("--out", type=Path, default=b.ROOT / "docs" / "benchmarks.md")
    a = ap.parse_args(argv)
    date = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC")
    rows, reports, failed = [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        for script, args in ROWS:
            extra = ["--quick"] if script == "bench_vdtg_design.py" and not a.full else []
            base = ["--no-baseline"] if a.no_baseline else ["--baseline-rev", a.baseline_rev]
            base = base if script in BASELINE_REVS else []
            out = Path(tmp) / f"{script}.json"
            before = load()
            print(f"== {script} {' '.join(args + extra)} (load {before})", flush=True)
            p = subprocess.run([sys.executable, str(HERE / script), *args, *extra, *base,
                                "--rows", str(out)])  # fmt: skip
            if p.returncode != 0 or not out.exists():
                failed.append(script)
                rows.append(b.row(f"{script} FAILED (exit {p.returncode})", None, "",
                                  note="see its output"))  # fmt: skip
                continue
            for r in json.loads(out.read_text()):
                r["load"] = f"{before} -> {load()}"
                rows.append(r)
        for script, args in REPORTS if a.all else []:
            before = load()
            print(f"== {script} {' '.join(args)} (load {before})", flush=True)
            printed = []
            try:
                cpu, wall = b.run_command([sys.executable, str(HERE / script), *args],
                                          output=printed)  # fmt: skip
            except RuntimeError as err:
                failed.append(script)
                reports.append((script, str(err)))
                continue
            print(printed[0], end="")
            rows.append(b.row(f"{script} {' '.join(args)}: CPU", cpu, "s",
                              note=f"wall {wall:.1f} s; its report below")
                        | {"load": f"{before} -> {load()}"})  # fmt: skip
            reports.append((script, printed[0].strip()))
    header = [
        "# Benchmarks",
        "",
        f"Generated by `make bench` (`benchmarks/run_all.py`) on {date}; commit {commit()}; "
        f"baseline {'none' if a.no_baseline else a.baseline_rev} (a git worktree of it, run with "
        "the same virtual environment, interleaved with today's code).",
        "",
        f"Machine: {machine()}. The load average (1, 5, 15 min) before and after each benchmark "
        "is in the table: on a shared machine the CPU times (user + system, children included, "
        "medians) and the ratios to the baseline measured in the same run are the figures to "
        "trust; wall times and goals stated for a quiet machine are not met or missed here "
        "unless the load was near 0. A virtual machine can also run slower without any load "
        "showing (measured here: the same baseline 1.6x slower from one hour to the next): the "
        "baseline's own figures say how fast the machine ran.",
        "",
        "Ratio: value / baseline (below 1: faster than the baseline).",
        "",
    ]
    lines = header + table(rows)
    lines += ["", "## The benchmarks", ""]
    for script, _ in ROWS + REPORTS:
        lines += [f"### `{script}`", "", about(script), ""]
    for script, text in reports:
        lines += ["", f"## {script}", "", "```", text, "```"]
    print()
    print("\n".join(table(rows)))
    print(f"\nmachine: {machine()}; date: {date}; commit {commit()}")
    a.out.parent.mkdir(parents=True, exist_ok=True)
    tmp_out = a.out.with_suffix(a.out.suffix + ".tmp")
    tmp_out.write_text("\n".join(lines) + "\n")
    tmp_out.replace(a.out)
    print(f"wrote {a.out}")
    if failed:
        print(f"failed: {', '.join(failed)}", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
