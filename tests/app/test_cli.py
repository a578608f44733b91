"""The powerassist command line and the report."""

import json
import subprocess
import sys

import pytest

from powerassist.app.cli import main
from powerassist.core.results import Check, verdict
from powerassist.studies import STUDY_MODULES


def test_studies_lists_artefacts(capsys):
    assert main(["studies"]) == 0
    out = capsys.readouterr().out
    assert "biwi_max_force" in out and "Figs. 6.15-6.16" in out


def test_help_describes_commands():
    out = subprocess.run(
        [sys.executable, "-m", "powerassist", "--help"], capture_output=True, text=True, check=True
    ).stdout
    for word in ("studies", "run", "report"):
        assert word in out
    run_help = subprocess.run(
        [sys.executable, "-m", "powerassist", "run", "--help"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert "--quick" in run_help and "--out" in run_help


def test_unknown_study(capsys):
    assert main(["run", "nope", "--out", "unused"]) == 2
    assert "unknown study 'nope'" in capsys.readouterr().err


def test_report_without_results(tmp_path, capsys):
    assert main(["report", "--out", str(tmp_path)]) == 2
    assert "no study results" in capsys.readouterr().err


@pytest.mark.slow  # every study's quick run, then the report: ~60-95 s
def test_run_all_quick_writes_results_and_report(quick_run_all):
    # `powerassist run all --quick --strict`, once per session (tests/conftest.py); the study
    # tests read their results from the same folder
    tmp_path, code, stdout = quick_run_all
    assert code == 0, stdout
    for name in STUDY_MODULES:
        assert f"{name}: " in stdout and (tmp_path / name / "results.json").exists()
    assert f"report: {tmp_path / 'REPORT.md'}" in stdout
    data = json.loads((tmp_path / "biwi_max_force" / "results.json").read_text())
    assert data["figures"] and all(
        (tmp_path / "biwi_max_force" / f).exists() for f in data["figures"]
    )
    md = (tmp_path / "REPORT.md").read_text()
    # what the thesis says, the re-derived target, the reproduced value
    assert "| `fdiff_max_I` | “about 0.35” | 0.333333 ± 1e-12 | 0.333333 |" in md
    assert "❌" not in md
    html = (tmp_path / "report.html").read_text()
    assert "<img src='biwi_max_force/fig6_20_fcal_err.png'" in html
    # `report` alone rebuilds the same report from results.json
    (tmp_path / "REPORT.md").unlink()
    assert main(["report", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "REPORT.md").read_text() == md


@pytest.mark.parametrize(
    ("value", "check", "expected"),
    [
        (0.1004, Check(0.1, "abs", "s", 5e-4), "pass"),
        (0.1006, Check(0.1, "abs", "s", 5e-4), "fail"),
        (1.05, Check(1.0, "rel", "s", 0.1), "pass"),
        (1e-10, Check(1e-9, "lt", "s"), "pass"),
        (2e-9, Check(1e-9, "lt", "s"), "fail"),
        ([1, 2, 3], Check(None, "increasing", "s"), "pass"),
        ([1, 3, 2], Check(None, "increasing", "s"), "fail"),
        ([0.1, 0.2], Check([0.1, 0.2], "abs", "s", 0.0), "pass"),
        ([0.1, 0.2], Check([0.1, 0.2, 0.3], "abs", "s", 1.0), "fail"),
        (5.0, Check(None, "report", "s"), "n/a"),
    ],
)
def test_verdict(value, check, expected):
    assert verdict(value, check) == expected


def test_check_needs_tolerance():
    with pytest.raises(ValueError, match="needs a tolerance"):
        Check(1.0, "abs", "s")
