"""The tutorial notebooks of docs/tutorials run and give the results they claim.

``make docs`` executes them too (myst-nb); here each runs in a fresh kernel of this Python
(nbclient) and the summary it prints last (one JSON line) is checked.
"""

import json
from pathlib import Path

import pytest

TUTORIALS = Path(__file__).resolve().parents[2] / "docs" / "tutorials"

pytestmark = pytest.mark.slow  # each starts a kernel and simulates for a few seconds


def _run(name: str, tmp_path) -> dict:
    nbformat = pytest.importorskip("nbformat", reason="the docs extra is not installed")
    nbclient = pytest.importorskip("nbclient", reason="the docs extra is not installed")
    book = nbformat.read(TUTORIALS / name, as_version=4)
    nbclient.NotebookClient(
        book, timeout=300, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}
    ).execute()  # an assert failing in a cell raises CellExecutionError
    lines = [
        line
        for cell in book.cells
        if cell.cell_type == "code"
        for out in cell.get("outputs", [])
        if out.get("name") == "stdout"
        for line in out["text"].splitlines()
        if line.startswith("{")
    ]
    return json.loads(lines[-1])


def test_own_loop_tutorial(tmp_path):
    s = _run("own_loop.ipynb", tmp_path)
    # the loop is linear in the gain: K_max is finite and well above an operating gain of 20
    assert 100 < s["k_max_N_s_per_m"] < 1e5
    # 0.9 K_max settles at the analytic steady state; the slowest mode (T_0 = 0.15 s) has
    # decayed to exp(-10) by 1.5 s, so 1e-3 relative holds with a wide margin
    assert s["v_below_final_m_s"] == pytest.approx(s["v_below_expected_m_s"], rel=1e-3)
    assert s["v_below_expected_m_s"] == pytest.approx(2.0, rel=1e-3)  # F / B_M = 10 / 5 m/s
    # 1.1 K_max diverges: the late oscillation is far above the steady velocity
    assert s["v_above_late_max_m_s"] > 10 * s["v_below_expected_m_s"]


def test_fmu_plant_tutorial(tmp_path):
    pytest.importorskip("pythonfmu3", reason="the export extra is not installed")
    s = _run("fmu_plant.ipynb", tmp_path)
    # central differences on a linear model: round-off only
    assert s["k_fmu"] == pytest.approx(s["k_native"], rel=1e-6)
    # the same ODE under the same integrator: steps end at the 1 ms samples (RK3's local
    # error there, ~(h lambda)^4 / 24 ~ 2e-14, is far below its accuracy, so no step decision
    # can differ); the right-hand sides differ in rounding only: ~1500 x a few u x |v| ~ 1e-12
    assert s["max_difference_m_s"] < 1e-9
