"""The closed-loop arm studies against the papers (infinity-norm and NLPDC papers, thesis App. E).

The quick runs are the session's (tests/conftest.py: each study runs once per session).
"""

import numpy as np
import pytest

from powerassist.studies import nlpdc_dynamic
from powerassist.systems.arm.nonredundant_arm import cubic_path, inverse_kinematics, saturate


@pytest.fixture(scope="module")
def inf(quick_runs):
    return quick_runs.results("infnorm_dynamic")


@pytest.fixture(scope="module")
def nl(quick_runs):
    return quick_runs.results("nlpdc_dynamic")


@pytest.mark.parametrize(
    ("metric", "expected", "tol"),
    [  # infinity-norm paper Sec. VI.A, Figs. 5-6
        ("tau_max_2norm", 0.7681, 5e-5),
        ("tau_max_infnorm", 0.5760, 5e-5),
        ("tau_ratio", 0.75, 5e-3),
        ("acc_max_2norm_limited", 0.2964, 2e-4),  # the paper's 0.1 % scaling loop, see the study
        ("acc_max_2norm_limited_exact", 0.2964, 5e-5),
        ("acc_max_infnorm_limited", 0.3946, 5e-5),  # paper 0.3941: 0.13 % gap (ERRATA), not hidden
        ("acc_ratio", 1.33, 5e-3),
        ("tau_ratio_min_30", 0.75, 1e-9),  # Fig. 7 and Tab. II (A..F)
        ("tau_ratio_min_90", 0.75, 1e-9),
        ("tau_ratio_min_150", 0.75, 1e-9),
        ("tau_ratio_max_30", 1.0, 1e-9),  # Tab. II (a..f)
        ("tau_ratio_max_90", 1.0, 1e-9),
        ("tau_ratio_max_150", 1.0, 1e-9),
    ],
)
@pytest.mark.slow  # the infnorm_dynamic quick run: ~13 s
def test_infnorm_paper_values(inf, metric, expected, tol):
    assert inf.metrics[metric] == pytest.approx(expected, abs=tol)


@pytest.mark.parametrize("key", [30, 90, 150])
@pytest.mark.slow
def test_tau_ratio_is_reciprocal_of_acc_ratio(inf, key):
    # infinity-norm paper Sec. VII
    assert inf.metrics[f"tau_ratio_times_acc_ratio_max_dev_{key}"] < 0.01


@pytest.mark.parametrize(
    ("metric", "expected", "tol"),
    [  # NLPDC paper Fig. 7 (ERRATA 9) and Fig. 8
        ("pdc_st_90", 1.22, 5e-3),
        ("pdc_errtot_90", 0.0045, 5e-5),
        ("nlpdc_st_90", 0.95, 5e-3),
        ("nlpdc_errtot_90", 0.0025, 5e-5),
        ("nlpdc_errconf_15", 0.0025, 5e-5),
        ("nlpdc_st_max_15_vs_pd", 0.9483, 2e-3),  # ERRATA: NLPDC is inertia-compensated PD
    ],
)
def test_nlpdc_paper_values(nl, metric, expected, tol):
    assert nl.metrics[metric] == pytest.approx(expected, abs=tol)


def test_nlpdc_grid_claims(nl):
    assert nl.metrics["pdc_slower_than_nlpdc_everywhere"]
    assert nl.metrics["nlpdc_st_max_all_configurations_spread"] < 0.01
    assert nl.metrics["unsettled_runs_pdc"] == 0 and nl.metrics["unsettled_runs_nlpdc"] == 0


def test_nlpdc_full_theta2_15_sweep():  # ~3 s with the compiled batch: not `slow`
    # NLPDC paper Fig. 8 at 1 deg steps: PDC st_max 1.81 (ERRATA: 1.800), errconf 0.0030
    r = nlpdc_dynamic.run(nlpdc_dynamic.NlpdcConfig(theta2_deg=(15,)))
    assert r.metrics["pdc_st_max_15"] == pytest.approx(1.800, abs=2e-3)
    assert r.metrics["pdc_errconf_15"] == pytest.approx(0.0030, abs=5e-5)


@pytest.mark.slow  # one Drake ensemble diagram per theta2: ~6-9 s
def test_nlpdc_grid_engines_agree():
    # the compiled per-arm batch (default) and one Drake ensemble diagram per theta2
    cfg = dict(theta2_deg=(30,), theta_des_step_deg=45.0)
    a = nlpdc_dynamic.run(nlpdc_dynamic.NlpdcConfig(**cfg))
    b = nlpdc_dynamic.run(nlpdc_dynamic.NlpdcConfig(**cfg, engine="drake", accuracy=1e-8))
    for m in ("pdc", "nlpdc"):
        assert a.metrics[f"st_max_{m}"] == pytest.approx(b.metrics[f"st_max_{m}"], abs=1e-3)
        assert a.metrics[f"errconf_{m}"] == pytest.approx(b.metrics[f"errconf_{m}"], rel=1e-3)
    with pytest.raises(ValueError, match="engine must be"):
        nlpdc_dynamic.sweep_case(("pdc", 30, 90.0, 0.01, 3.0, 1e-6, "gpu"))


@pytest.mark.parametrize(
    ("cfg", "T", "tau", "joint"),
    [
        ("mono-mono", (1.5, -0.3), (1.0, -0.3), (1.0, -0.3)),  # (E.11)
        (
            "mono-bi",
            (1.5, -0.3),
            (1.0, -0.3),
            (0.7, -0.3),
        ),  # (E.12): tau3 = T2, tau1 = sat(T1 - tau3)
        ("mono-bi", (1.5, 0.8), (0.7, 0.8), (1.5, 0.8)),  # same sign: T1 up to 2 Nm
    ],
)
def test_saturation_algorithms(cfg, T, tau, joint):
    a, b = saturate(np.array(T), cfg, (1.0, 1.0))
    np.testing.assert_allclose(a, tau)
    np.testing.assert_allclose(b, joint)


def test_cubic_path_and_inverse_kinematics():
    x, xd, _ = cubic_path(np.array([0.0, 2.5, 5.0]), 1.0, 1.8, 5.0)  # (E.13)
    np.testing.assert_allclose(x, [1.0, 1.4, 1.8])
    np.testing.assert_allclose(xd[[0, 2]], [0.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(
        np.degrees(inverse_kinematics(np.array([1.0, 0.0]), (1.0, 1.0))), [-60.0, 120.0]
    )
    with pytest.raises(ValueError, match="outside the workspace"):
        inverse_kinematics(np.array([2.5, 0.0]), (1.0, 1.0))


def test_nlpdc_single_runs_with_the_multibody_plant():
    # the MultibodyPlant stays selectable as the plant of a single run
    from powerassist.studies.nlpdc_dynamic import NlpdcConfig, _single

    cfg = NlpdcConfig(plant="multibody")
    a = _single("pdc", cfg.dist, 2.0, plant="native")[2]
    b = _single("pdc", cfg.dist, 2.0, plant=cfg.plant)[2]
    np.testing.assert_allclose(a, b, atol=1e-9)
