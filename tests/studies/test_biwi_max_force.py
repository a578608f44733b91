"""The biwi_max_force study (thesis ch. 6, NLPDC paper Sec. IV) beyond its checks table.

Every document value is a check of ``biwi_max_force.CHECKS``, tested one by one by
test_document_checks.py on the session's quick run; here: the results' files and figures.
"""

import json

import numpy as np
import pytest

from powerassist.studies import biwi_max_force as study
from powerassist.systems.redundancy import resolution as rr


@pytest.fixture(scope="module")
def results(quick_runs):
    return quick_runs.results("biwi_max_force")


def test_every_check_of_the_table_is_computed(results):
    assert set(study.CHECKS) <= set(results.metrics)
    assert results.checks == study.CHECKS


def test_results_json_round_trip(quick_runs, results):
    data = json.loads((quick_runs.out / "biwi_max_force" / "results.json").read_text())
    for key in ("study", "metrics", "document", "parameters", "version", "commit"):
        assert key in data
    assert data["study"] == "biwi_max_force"
    assert data["document"]["example_nlpdc_tau3"] == study.CHECKS["example_nlpdc_tau3"].document
    # the series CSV holds what the study computed, to the last bit (repr floats): F_diff of
    # eq. (6.8) recomputed here in configuration IV on the quick run's 1 deg grid
    p = results.parameters
    theta = np.radians(np.arange(360) * 1.0)
    q = np.radians(p["configurations_deg"]["IV"])
    limits = rr.MuscleLimits.symmetric(p["tau_max"])
    F_inf = rr.max_force("infinity_norm", theta, q, limits, p["lengths"]).magnitude
    F_2 = rr.max_force("two_norm", theta, q, limits, p["lengths"]).magnitude
    np.testing.assert_array_equal(results.series["config_IV"]["F_diff"], (F_inf - F_2) / F_2)


def test_plot_writes_figures(quick_runs, results):
    # the figures `run biwi_max_force --quick` drew from the study's results
    assert len(results.figures) == 5
    for f in results.figures:
        assert (quick_runs.out / "biwi_max_force" / f).stat().st_size > 10_000
