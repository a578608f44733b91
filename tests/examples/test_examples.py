"""Every script in examples/ runs as a user would run it and checks its own result.

Each example asserts what it shows and exits with status 0; status 77 means it cannot run on
this machine (e.g. the Reference FMUs are absent) and skips with the example's message, unless
``POWERASSIST_REQUIRE_REFERENCE_FMUS=1`` (as for the FMU tests), which makes it a failure. New
examples are picked up without changes here.
"""

import os
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
SKIP = 77
TIMEOUT = 120  # s; each example is meant to take < 15 s


@pytest.mark.parametrize("script", sorted(EXAMPLES.glob("*.py")), ids=lambda p: p.stem)
def test_example_runs_and_checks_itself(script, tmp_path):
    env = {**os.environ, "MPLBACKEND": "Agg", "PYTHONWARNINGS": "error::DeprecationWarning"}
    proc = subprocess.run(
        [sys.executable, str(script)],
        cwd=tmp_path,  # whatever an example writes next to it lands here
        env=env,
        capture_output=True,
        text=True,
        timeout=TIMEOUT,
    )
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
    names = {p.stem for p in EXAMPLES.glob("*.py")}
    assert {"arm_step_mcap", "reference_fmu_plant", "dask_sweep", "diagram_by_hand"} <= names
