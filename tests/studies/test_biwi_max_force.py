"""The biwi_max_force study against the documents (thesis ch. 6, NLPDC paper Sec. IV)."""

import json

import numpy as np
import pytest

from powerassist.core.results import Results
from powerassist.studies import biwi_max_force as study


@pytest.fixture(scope="module")
def results():
    return study.run(quick=True)


@pytest.mark.parametrize(
    ("metric", "expected", "tol"),
    [
        ("example_pdc_activations", [0, 1, 1, 0, 0.25, 0.75], 1e-12),  # thesis eq. (5.14)
        ("example_pdc_tau", [1.0, -1.0, 0.5], 1e-12),  # thesis eqs. (5.15)-(5.17)
        ("example_nlpdc_tau3", 0.602, 5e-4),  # thesis eq. (5.67), paper eq. (16): "0.6"
        ("example_vertex_angles_deg", [0, 45, 135, 180, 225, 315], 1e-9),  # Fig. 5.4(b)
        ("fdiff_max_I", 1 / 3, 1e-12),  # thesis Figs. 6.15-6.16, eq. (6.8); ERRATA
        ("fdiff_max_II", 1 / 3, 1e-12),
        ("fdiff_max_III", 1 / 3, 1e-12),
        ("fdiff_max_IV", 1 / 3, 1e-12),
        ("pdc_fcal_err_max_I", 0.007, 5e-4),  # thesis Figs. 6.18, 6.20, eq. (6.9), 5 deg grid
        ("pdc_fcal_err_max_II", 0.041, 5e-4),
        ("pdc_fcal_err_max_III", 0.170, 5e-4),
        ("pdc_fcal_err_max_IV", 0.268, 5e-4),
    ],
)
def test_document_value(results, metric, expected, tol):
    np.testing.assert_allclose(results.metrics[metric], expected, atol=tol, rtol=0)


@pytest.mark.parametrize("metric", ["lp_vs_infnorm_max_rel_diff", "nlpdc_vs_infnorm_max_rel_diff"])
def test_same_max_force(results, metric):
    assert results.metrics[metric] < 1e-9  # thesis Secs. 6.3.1, 6.5.2, Tab. 6.3


def test_pdc_error_grows_towards_configuration_iv(results):
    # thesis Sec. 6.4.2: small in I, increasing significantly towards IV
    errs = [results.metrics[f"pdc_fcal_err_max_{n}"] for n in study.CONFIG_NAMES]
    assert np.all(np.diff(errs) > 0)


@pytest.mark.parametrize("name", study.CONFIG_NAMES)
def test_fdiff_never_negative(results, name):
    assert results.metrics[f"fdiff_min_{name}"] >= -1e-12  # thesis Sec. 6.4.1


@pytest.mark.parametrize("name", study.CONFIG_NAMES)
def test_pdc_supremum_is_at_least_grid_maximum(results, name):
    assert (
        results.metrics[f"pdc_fcal_err_sup_{name}"] >= results.metrics[f"pdc_fcal_err_max_{name}"]
    )


def test_nlpdc_has_no_force_error(results):
    assert results.metrics["nlpdc_fcal_err_max_abs"] < 1e-9  # thesis Sec. 6.4.2


@pytest.mark.parametrize("method", ["pdc", "two_norm", "lp", "infinity_norm", "nlpdc"])
def test_torque_patterns_continuous(results, method):
    # thesis Secs. 6.4.1-6.4.2 and Tab. 6.3: no discontinuity in theta_f (ratio ~10; ~1 at a jump)
    assert results.metrics[f"tab63_pattern_jump_ratio_min_{method}"] > 5.0


def test_pdc_linear_nlpdc_not(results):
    # thesis Tab. 6.3 row "Linear": PDC yes, NLPDC no
    assert results.metrics["tab63_pdc_piecewise_linear_max_curvature"] < 1e-6
    assert results.metrics["tab63_nlpdc_max_curvature"] > 1e-3


def test_nlpdc_designs_stiffness_independently(results):
    # thesis Tab. 6.3 row "Design stiffness & torque independently": NLPDC yes
    assert results.metrics["tab63_nlpdc_sigma_torque_change_max"] < 1e-12
    assert results.metrics["tab63_nlpdc_sigma_sum_mode_change_max"] > 0.1


def test_every_check_passes(results):
    assert {k: v for k, v in results.verdicts().items() if v == "fail"} == {}


def test_results_json_round_trip(results, tmp_path):
    path = results.save(tmp_path)
    data = json.loads(path.read_text())
    for key in ("study", "metrics", "document", "parameters", "version", "commit"):
        assert key in data
    assert data["study"] == "biwi_max_force"
    assert data["document"]["example_nlpdc_tau3"] == 0.602
    back = Results.load(tmp_path)
    np.testing.assert_allclose(
        back.series["config_IV"]["F_diff"], results.series["config_IV"]["F_diff"]
    )


def test_plot_writes_figures(results, tmp_path):
    files = study.plot(results, tmp_path)
    assert len(files) == 5
    for f in files:
        assert (tmp_path / f).stat().st_size > 10_000
