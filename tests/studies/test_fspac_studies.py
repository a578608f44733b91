"""The fspac_door and fspac_stability studies and `powerassist analyze fspac`.

The studies' document checks are their CHECKS tables (test_document_checks.py); the quick
runs are the session's (tests/conftest.py).
"""

import json

import numpy as np
import pytest

from powerassist.app.cli import main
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


def test_analyze_fspac_cli(tmp_path, capsys):
    assert (
        main(
            [
                "analyze",
                "fspac",
                "--apparatus",
                "high",
                "--velocities",
                "6",
                "--no-validate",
                "--out",
                str(tmp_path),
            ]
        )
        == 0
    )
    out = capsys.readouterr().out
    assert "circle criterion, sector [0, 4.1]: holds" in out
    for f in ("bode.png", "nyquist.png", "gain_vs_margin.png", "margins.json"):
        assert (tmp_path / f).exists()
    m = json.loads((tmp_path / "margins.json").read_text())
    assert m["circle_criterion"]["holds"] is True and m["circle_criterion"]["sector"] == [0.0, 4.1]
    assert m["gain_margin"] > 1 and len(m["k_max"]) >= 6
    assert m["units"]["gain"] == "N m s/rad"


def test_analysis_takes_seconds():
    import time

    t0 = time.perf_counter()
    r = fspac_stability.analyze("low", n_velocities=10, validate=False)
    # not a timing test (benchmarks measure speed): a sanity bound that catches a minutes-long run
    assert time.perf_counter() - t0 < 120
    assert r.circle_holds
