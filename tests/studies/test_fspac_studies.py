"""The fspac_door and fspac_stability studies and `powerassist analyze fspac`.

fspac_stability's document checks are its CHECKS table (test_document_checks.py); the quick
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


@pytest.mark.parametrize(
    ("metric", "expected", "tol"),
    [  # thesis Sec. 4.3.1 with ERRATA 8
        ("crossing_low_rise", 0.0368, 5e-5),
        ("crossing_low_fall", 0.388, 5e-4),
        ("crossing_high_rise", 0.0390, 5e-5),
        ("crossing_high_fall", 0.443, 5e-4),
        ("weight_home_time_vdtg_high", 1.3, 0.1),  # thesis Sec. 4.2.2, Fig. 4.12(b): "around 1.3 s"
    ],
)
@pytest.mark.slow  # the fspac_door quick run: ~15-35 s
def test_fspac_door_document_values(door, metric, expected, tol):
    assert door.metrics[metric] == pytest.approx(expected, abs=tol)


@pytest.mark.slow
def test_vdtg_torque_rises_faster(door):
    # thesis Sec. 4.2.2, Fig. 4.12: at 0.5 s about 0 N m (constant) vs about 0.7 N m (VD-TG)
    assert (
        door.metrics["torque_at_0_5s_vdtg_high"] > 1.5 * door.metrics["torque_at_0_5s_const_high"]
    )
    assert (
        door.metrics["weight_home_time_vdtg_high"] < door.metrics["weight_home_time_constant_high"]
    )


@pytest.mark.slow
def test_fspac_door_all_checks_pass(door):
    assert {k: v for k, v in door.verdicts().items() if v == "fail"} == {}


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
