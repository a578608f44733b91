"""The closed-loop arm studies against the papers (infinity-norm and NLPDC papers, thesis App. E).

Every document value is a check of the studies' tables, tested one by one on the session's quick
runs by test_document_checks.py; here: what the tables cannot say.
"""

import numpy as np
import pytest

from powerassist.core.results import verdict
from powerassist.core.study import checked, describe_check
from powerassist.studies import nlpdc_dynamic
from powerassist.systems.arm.nonredundant_arm import cubic_path, inverse_kinematics, saturate

#: NLPDC paper Fig. 8 at 1 deg steps (PDC st_max 1.800 within 2e-3, ERRATA): the full theta2 = 15
#: sweep, whose checks are nlpdc_dynamic.checks(FULL_15) (~3 s with the compiled batch)
FULL_15 = nlpdc_dynamic.NlpdcConfig(theta2_deg=(15,))


@pytest.fixture(scope="module")
def full_15():
    return nlpdc_dynamic.run(FULL_15)


@pytest.mark.parametrize("name", checked(nlpdc_dynamic.checks(FULL_15)))
def test_nlpdc_full_theta2_15_sweep(full_15, name):
    check = nlpdc_dynamic.checks(FULL_15)[name]
    value = full_15.metrics[name]
    assert verdict(value, check) == "pass", describe_check(name, value, check)


@pytest.mark.slow  # one Drake ensemble diagram per theta2: ~6-9 s
def test_nlpdc_grid_engines_agree():
    # the compiled per-arm batch (default) and one Drake ensemble diagram per theta2: the
    # study's grid and its metrics (the Fig. 7 step runs, the same for both engines and not
    # compared here, are run by full_15 and the FMU tests)
    from powerassist.core.study import RunOptions

    cfg = dict(theta2_deg=(30,), theta_des_step_deg=45.0)
    a, b = (
        nlpdc_dynamic.grid_metrics(c, nlpdc_dynamic.grid(c, RunOptions()))[0]
        for c in (
            nlpdc_dynamic.NlpdcConfig(**cfg),
            nlpdc_dynamic.NlpdcConfig(**cfg, engine="drake", accuracy=1e-8),
        )
    )
    for m in ("pdc", "nlpdc"):
        assert a[f"st_max_{m}"] == pytest.approx(b[f"st_max_{m}"], abs=1e-3)
        assert a[f"errconf_{m}"] == pytest.approx(b[f"errconf_{m}"], rel=1e-3)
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
    np.testing.assert_allclose(xd[[0, 2]], [0.0, 0.0], atol=1e-15)  # exact: s - s^2 at 0, 1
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
    # issue #20 audit: two RK3 runs at accuracy 1e-8 whose right-hand sides differ in rounding
    # only; a rounding can flip a step acceptance, after which the runs differ by up to the sum
    # of their global errors, each within ~10x the accuracy (this project's measured rule for
    # the higher-order integrators; here 2.6e-8 m against an accuracy-1e-11 run): 2e-7. The old
    # 1e-9 held only while every step decision coincided (measured 2.9e-11)
    np.testing.assert_allclose(a, b, atol=2e-7)
