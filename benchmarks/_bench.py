"""Shared helpers of the benchmarks: CPU time of commands, the baseline tree, result rows.

The machine these run on is shared, so wall times are noisy: every figure is a median over
repeats of the **CPU time** (user + system, of the process and its children, from
``resource.getrusage``) with the wall time beside it, and each comparison is a **ratio to a
baseline measured in the same run**, interleaved with it (A, B, A, B, ...), so that both see
the same load.

The baseline is today's code at a git revision (default :data:`BASELINE_REV`, the commit issue
#22 was measured at): a ``git worktree`` of it in the user's cache folder, run with this
checkout's virtual environment. The editable install's finder maps ``powerassist`` and its
sub-packages (``systems``, ``diagrams``, ``studies``, ``fmus``) to this checkout; a
``sitecustomize`` on ``PYTHONPATH`` remaps them to the worktree (:func:`baseline_env`).

Rows (:func:`row`) are what ``benchmarks/run_all.py`` prints in one table and writes to
``docs/benchmarks.md``: ``figure``, ``value``, ``baseline``, ``ratio`` (value / baseline: below
1 is faster), ``unit``, ``goal`` and a ``note``.
"""

from __future__ import annotations

import json
import os
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
#: The revision issue #22's figures were measured against (its "today's code").
BASELINE_REV = "e7da65a"

#: The relative change of a float result that the comparison with the baseline accepts. Since
#: the baseline, commit 7b58470 (issue #19) replaced the fixed-mode test by the PBH rank test,
#: whose more accurate reduced loop moved analysis results by up to 3.9e-7 relative (measured:
#: vdtg_design; analyze fspac: 8.1e-9). A speed change must still change nothing: every
#: difference is counted and shown, and one beyond this bound, or of any other kind (a verdict,
#: a count, a missing key), fails the benchmark.
BASELINE_REL = 1e-6
#: The commit of that change: results since then must be identical (no tolerance). Where the
#: baseline's differ beyond BASELINE_REL (the full vdtg_design: moved limits change which grid
#: plant binds and one probe's failure count), a benchmark compares with this revision too.
NUMBERS_REV = "7b58470"


def compare_with_baseline(x, y, skip=(), path=""):
    """``(close, different)``: the paths where two JSON results differ, those within
    :data:`BASELINE_REL` (floats) and the others; keys containing a ``skip`` string are left
    out (timing fields)."""
    close, different = [], []

    def walk(u, v, at):
        if isinstance(u, dict) and isinstance(v, dict):
            for k in sorted(set(u) | set(v), key=str):
                if not any(s in str(k) for s in skip):
                    walk(u.get(k), v.get(k), f"{at}/{k}")
        elif isinstance(u, list) and isinstance(v, list) and len(u) == len(v):
            for i, (a, b) in enumerate(zip(u, v, strict=True)):
                walk(a, b, f"{at}[{i}]")
        elif u == v or (isinstance(u, float) and isinstance(v, float) and u != u and v != v):
            return  # equal, or both NaN
        elif (
            isinstance(u, float)
            and isinstance(v, float)
            and abs(u - v) <= BASELINE_REL * max(abs(u), abs(v))
        ):
            close.append(f"{at}: {u!r} vs {v!r}")
        else:
            different.append(f"{at}: {u!r} != {v!r}")

    walk(x, y, path)
    return close, different


def baseline_note(what: str, close: list, different: list) -> str:
    """One phrase for a benchmark's row about its results against the baseline's."""
    if different:
        return f"{what} differs from the baseline's at {len(different)} values: {different[:3]}"
    if close:
        return (
            f"{what} equal to the baseline's within {BASELINE_REL:g} relative "
            f"({len(close)} values moved, largest by the fixed-mode change 7b58470)"
        )
    return f"{what} identical to the baseline's"


_SHIM = '''\
"""Benchmark shim: import powerassist from {base} instead of {root} (benchmarks/_bench.py)."""
import sys

for _f in sys.meta_path:  # the editable install's finder keeps MAPPING in its module
    _m = getattr(sys.modules.get(getattr(_f, "__module__", ""), None), "MAPPING", None)
    if isinstance(_m, dict) and "powerassist" in _m:
        for _k, _v in list(_m.items()):
            if _v.startswith({root!r}):
                _m[_k] = {base!r} + _v[len({root!r}):]
'''


def cpu_now() -> float:
    """CPU seconds (user + system) of this process and its waited-for children so far."""
    s, c = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return s.ru_utime + s.ru_stime + c.ru_utime + c.ru_stime


def run_command(cmd: list[str], env: dict | None = None, cwd: Path | None = None, output=None):
    """Run ``cmd`` to completion; ``(CPU s of the child and its children, wall s)``.

    ``output``: a list that receives the command's stdout. Raises ``RuntimeError`` with the
    command's last output lines when it fails.
    """
    c0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    p = subprocess.run(cmd, env=env, cwd=cwd, capture_output=True, text=True)
    wall = time.perf_counter() - t
    c1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    if p.returncode != 0:
        tail = "\n".join((p.stdout + p.stderr).strip().splitlines()[-8:])
        raise RuntimeError(f"{' '.join(cmd)} exited with {p.returncode}:\n{tail}")
    cpu = (c1.ru_utime - c0.ru_utime) + (c1.ru_stime - c0.ru_stime)
    if output is not None:
        output.append(p.stdout)
    return cpu, wall


def interleaved(runs: dict, repeat: int) -> dict:
    """``{name: [(cpu, wall), ...]}``: each callable of ``runs`` (returning ``(cpu, wall)``)
    called ``repeat`` times, in turns, so all see the same load."""
    out = {k: [] for k in runs}
    for _ in range(repeat):
        for k, fn in runs.items():
            out[k].append(fn())
    return out


def medians(samples) -> tuple[float, float]:
    """Median CPU and median wall of ``[(cpu, wall), ...]``."""
    return statistics.median(c for c, _ in samples), statistics.median(w for _, w in samples)


def cache_dir() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "powerassist-bench"


def baseline_tree(rev: str = BASELINE_REV) -> Path:
    """A git worktree of ``rev`` (made once, kept in the cache folder), for the baseline runs."""
    full = subprocess.run(
        ["git", "-C", str(ROOT), "rev-parse", "--verify", f"{rev}^{{commit}}"],
        capture_output=True, text=True,
    )  # fmt: skip
    if full.returncode != 0:
        raise RuntimeError(f"baseline revision {rev!r} is not in this clone ({ROOT})")
    sha = full.stdout.strip()
    tree = cache_dir() / f"baseline-{sha[:12]}"
    if not (tree / "powerassist" / "__init__.py").is_file():
        tree.parent.mkdir(parents=True, exist_ok=True)
        subprocess.run(["git", "-C", str(ROOT), "worktree", "prune"], capture_output=True)
        p = subprocess.run(
            ["git", "-C", str(ROOT), "worktree", "add", "--detach", str(tree), sha],
            capture_output=True, text=True,
        )  # fmt: skip
        if p.returncode != 0:
            raise RuntimeError(f"git worktree add {tree} {rev} failed: {p.stderr.strip()}")
    return tree


def baseline_env(tree: Path) -> dict:
    """The environment that runs this venv's Python on the sources of ``tree``."""
    shim = tree.parent / f"{tree.name}-shim"
    shim.mkdir(parents=True, exist_ok=True)
    (shim / "sitecustomize.py").write_text(_SHIM.format(root=str(ROOT), base=str(tree)))
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(shim), env.get("PYTHONPATH")) if p)
    probe = subprocess.run(
        [sys.executable, "-c", "import powerassist, sys; sys.stdout.write(powerassist.__file__)"],
        env=env,
        capture_output=True,
        text=True,
        cwd=tree.parent,
    )  # fmt: skip (not from this checkout's folder: '' on sys.path would find it first)
    if not probe.stdout.startswith(str(tree)):
        raise RuntimeError(
            f"the baseline shim did not take effect (powerassist from {probe.stdout!r}, "
            f"{probe.stderr.strip()[-200:]}); the benchmarks need the editable install "
            "(make venv)"
        )
    return env


def warm_numba(tree: Path, env: dict) -> None:
    """Fill numba's cache of ``tree``'s compiled kernels once (a stamp file marks it done)."""
    stamp = tree.parent / f"{tree.name}-numba-warm"
    if stamp.exists():
        return
    for mod in ("powerassist.diagrams.door_ensemble", "powerassist.diagrams.arm_batch"):
        run_command([sys.executable, "-m", mod], env=env, cwd=tree.parent)
    stamp.write_text("numba cache filled\n")


def arguments(doc: str, repeat: int, what: str = "runs of each, medians"):
    """The argument parser every baseline benchmark starts from: ``--repeat``,
    ``--baseline-rev``, ``--no-baseline``, ``--rows``."""
    import argparse

    ap = argparse.ArgumentParser(description=doc.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=repeat, help=f"{what} (default {repeat})")
    ap.add_argument("--baseline-rev", default=BASELINE_REV, help="git revision to compare with")
    ap.add_argument("--no-baseline", action="store_true", help="only today's tree")
    ap.add_argument("--rows", help="also write the result rows as JSON to this file")
    return ap


def cores() -> int:
    return os.cpu_count() or 1


def current_env() -> dict:
    return dict(os.environ)


def row(figure, value, unit, baseline=None, goal=None, note="") -> dict:
    """One line of the benchmark table (``ratio`` = value / baseline when both are given)."""
    ratio = value / baseline if baseline not in (None, 0) and value is not None else None
    return {"figure": figure, "value": value, "unit": unit, "baseline": baseline,
            "ratio": ratio, "goal": goal, "note": note}  # fmt: skip


def emit(rows: list[dict], path: str | None) -> None:
    """Print the rows; with ``path``, also write them as JSON (for run_all.py)."""
    for r in rows:
        b = "" if r["baseline"] is None else f"  baseline {r['baseline']:.3g}"
        q = "" if r["ratio"] is None else f"  ratio {r['ratio']:.3f}"
        g = "" if not r["goal"] else f"  goal {r['goal']}"
        print(f"{r['figure']}: {r['value']:.3g} {r['unit']}{b}{q}{g}  {r['note']}".rstrip())
    if path:
        Path(path).write_text(json.dumps(rows, indent=1) + "\n")


def python() -> str:
    return sys.executable
