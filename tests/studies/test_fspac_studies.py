"""The fspac_door and fspac_stability studies and `powerassist analyze fspac`.

The studies' document checks are their CHECKS tables (test_document_checks.py); the quick
runs are the session's (tests/conftest.py).
"""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from powerassist.core.results import finite_or_none
from powerassist.studies import fspac_stability


@pytest.fixture(scope="module")
def door(quick_runs):
    return quick_runs.results("fspac_door")


@pytest.mark.slow
def test_fspac_door_series_and_figures(quick_runs, door):
    # the figures `run fspac_door --quick` drew from the study's results
    files, folder = door.figures, quick_runs.out / "fspac_door"
    assert len(files) == 5 and all((folder / f).stat().st_size > 20_000 for f in files)
    s = door.series["hand_high_vdtg"]
    assert np.all(np.diff(s["time_s"]) > 0)


def test_analyze_fspac_cli_forked_equals_serial(tmp_path, monkeypatch):
    # the command as a user runs it (a fresh single-threaded process: analyze fspac forks its
    # helper there, core.parallel) against the serial analysis in this process: every value of
    # margins.json is the serial run's, exactly (the same deterministic computations, in another
    # order and process)
    env = dict(os.environ)
    env.pop("POWERASSIST_SERIAL", None)
    cmd = [sys.executable, "-m", "powerassist", "analyze", "fspac", "--apparatus", "high"]
    p = subprocess.run(
        [*cmd, "--velocities", "3", "--out", str(tmp_path)],
        capture_output=True, text=True, env=env, timeout=300,
    )  # fmt: skip
    assert p.returncode == 0, p.stderr[-2000:]
    assert "circle criterion, sector [0, 4.1]: holds" in p.stdout
    for f in ("bode.png", "nyquist.png", "gain_vs_margin.png", "margins.json"):
        assert (tmp_path / f).stat().st_size > 0
    m = json.loads((tmp_path / "margins.json").read_text())
    assert m["circle_criterion"]["holds"] is True and m["circle_criterion"]["sector"] == [0.0, 4.1]
    assert m["gain_margin"] > 1 and len(m["k_max"]) == 6
    assert m["units"]["gain"] == "N m s/rad"
    # the simulations take K_max at the scanned velocity nearest v2 from this process's share
    v2, val = m["nominal_velocity"], m.pop("validation")
    near = min(m["k_max"], key=lambda e: abs(e["velocity"] - v2))
    assert val["k_max_at_nominal_velocity"] == near["k_max"]
    assert {val[k]["verdict"] for k in ("below_k_max", "vdtg")} == {"settled"}
    # the serial analysis (without its simulations, which depend on the scan through that
    # K_max alone), through the same JSON
    monkeypatch.setenv("POWERASSIST_SERIAL", "1")
    serial = fspac_stability.analyze("high", n_velocities=3, validate=False).margins_json()
    serial = json.loads(json.dumps(finite_or_none(serial)))
    assert not serial.pop("validation")
    for d in (m, serial):
        d.pop("seconds")
    assert m == serial


def test_analysis_takes_seconds():
    import time

    t0 = time.perf_counter()
    r = fspac_stability.analyze("low", n_velocities=10, validate=False)
    # not a timing test (benchmarks measure speed): a sanity bound that catches a minutes-long run
    assert time.perf_counter() - t0 < 120
    assert r.circle_holds
