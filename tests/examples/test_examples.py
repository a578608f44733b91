"""Every script in examples/ runs as a user would run it and checks its own result.

Each example asserts what it shows and exits with status 0; status 77 means it cannot run on
this machine (e.g. the Reference FMUs are absent) and skips with the example's message, unless
``POWERASSIST_REQUIRE_REFERENCE_FMUS=1`` (as for the FMU tests), which makes it a failure. New
examples are picked up without changes here.

The examples start together (two at a time: the machine's cores) when the first test needs
them, so the module takes about half the sum of their run times.
"""

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
SCRIPTS = sorted(EXAMPLES.glob("*.py"))
SKIP = 77
# s, for each example from its start: each takes < 15 s alone (measured 2-16 s), so this only
# catches a hang, also at a load of 8 on two cores (a fixed budget for all of them ran out
# there, with every example still progressing)
TIMEOUT = 300
AT_ONCE = max(1, min(2, os.cpu_count() or 1))


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    """``{script: CompletedProcess}``: every example run, at most AT_ONCE at a time."""
    env = {**os.environ, "MPLBACKEND": "Agg", "PYTHONWARNINGS": "error::DeprecationWarning"}
    waiting, running, done, files, started = list(SCRIPTS), {}, {}, {}, {}
    try:
        while waiting or running:
            while waiting and len(running) < AT_ONCE:
                script = waiting.pop(0)
                cwd = tmp_path_factory.mktemp(script.stem)  # what an example writes lands here
                # output to files, not pipes: a chatty example cannot block on a full pipe
                files[script] = (cwd / "stdout.txt", cwd / "stderr.txt")
                with open(files[script][0], "w") as out, open(files[script][1], "w") as err:
                    running[script] = subprocess.Popen(
                        [sys.executable, str(script)], cwd=cwd, env=env, stdout=out, stderr=err
                    )
                started[script] = time.monotonic()
            for script, proc in list(running.items()):
                if proc.poll() is not None:
                    out, err = (f.read_text() for f in files[script])
                    done[script] = subprocess.CompletedProcess(proc.args, proc.returncode, out, err)
                    del running[script]
            late = [s.name for s in running if time.monotonic() - started[s] > TIMEOUT]
            if late:
                raise TimeoutError(f"examples still running {TIMEOUT} s after their start: {late}")
            time.sleep(0.05)
    finally:
        for proc in running.values():
            proc.kill()
            proc.wait()
    return done


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda p: p.stem)
def test_example_runs_and_checks_itself(script, finished):
    proc = finished[script]
    if proc.returncode == SKIP:
        why = f"{script.name}: {proc.stdout.strip() or proc.stderr.strip()}"
        if os.environ.get("POWERASSIST_REQUIRE_REFERENCE_FMUS") == "1":  # CI: must run
            pytest.fail(why)
        pytest.skip(why)
    assert proc.returncode == 0, (
        f"{script.name} exited with {proc.returncode}\n--- stdout\n{proc.stdout}\n"
        f"--- stderr\n{proc.stderr}"
    )


def test_there_are_examples():
    names = {p.stem for p in SCRIPTS}
    assert {"arm_step_mcap", "reference_fmu_plant", "dask_sweep", "diagram_by_hand"} <= names
