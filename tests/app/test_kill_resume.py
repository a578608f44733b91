"""A terminated run keeps its sweep store and finishes its log; --resume gives the same metrics.

End to end through the command line (issue #12): ``powerassist run nlpdc_dynamic --quick --log``
is sent SIGTERM once its sweep has stored a case. It must exit 143 with one line on stderr, no
traceback, a finished MCAP (valid summary) and the stored cases; ``--resume`` must keep them and
reproduce a fresh run's metrics exactly. (SIGKILL of the MCAP writer and of a pool's parent are
tested in tests/core.) About 12 s: the only test of the whole kill-and-resume path.
"""

import json
import signal
import subprocess
import sys
import time

import pytest
from mcap.reader import make_reader

from powerassist.app.cli import main
from powerassist.core import sweep

STUDY = "nlpdc_dynamic"


@pytest.fixture(scope="module")
def fresh(quick_runs):
    """A fresh run's results.json: the session's ``run STUDY --quick`` (tests/conftest.py)."""
    quick_runs.results(STUDY)
    return json.loads((quick_runs.out / STUDY / "results.json").read_text())


def test_sigterm_keeps_the_store_finishes_the_log_and_resume_matches(tmp_path, fresh, capsys):
    store = tmp_path / STUDY / "sweep.jsonl"
    sweep.code_identity.cache_clear()
    code_before = sweep.code_identity()
    with subprocess.Popen(
        [
            sys.executable,
            "-m",
            "powerassist",
            "run",
            STUDY,
            "--quick",
            "--log",
            "--out",
            str(tmp_path),
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    ) as proc:
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline and proc.poll() is None:
            if store.exists() and store.read_text().count("\n") >= 1:
                break
            time.sleep(0.02)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
    if proc.returncode == 0:
        pytest.skip("the run finished before SIGTERM arrived (a very fast machine)")
    assert proc.returncode == 143
    assert "Traceback" not in err
    assert err.strip().splitlines()[-1].startswith("powerassist run: terminated (SIGTERM)")
    kept = store.read_text().count("\n")
    assert kept >= 1
    with open(tmp_path / STUDY / "runs.mcap", "rb") as fh:  # finished: summary and footer
        summary = make_reader(fh).get_summary()
    assert summary is not None and summary.statistics.message_count > 0
    assert {c.metadata.get("run") for c in summary.channels.values()} == {"fig7_pdc", "fig7_nlpdc"}

    capsys.readouterr()
    assert main(["run", STUDY, "--quick", "--resume", "--out", str(tmp_path)]) == 0
    said = capsys.readouterr().err
    resumed = json.loads((tmp_path / STUDY / "results.json").read_text())
    assert resumed["metrics"] == fresh["metrics"]
    sweep.code_identity.cache_clear()
    if sweep.code_identity() == code_before:
        assert f"{kept} of 6 cases kept, 0 redone" in said
    else:  # a shared working tree where someone edited a source meanwhile: all redone, rightly
        assert "of 6 cases kept" in said
