"""The vdtg_design study (issue #11): its quick run's results and figures.

The document checks (certificate never violated, a VGmax above the bound fails, the VD-TG
robust to a larger gain than the constant gain) are its checks table (test_document_checks.py);
the quick run is the session's (tests/conftest.py).
"""

import numpy as np
import pytest

from powerassist.studies import vdtg_design as vd


@pytest.fixture(scope="module")
def res(quick_runs):
    return quick_runs.results("vdtg_design")


@pytest.mark.parametrize("a", vd.APPARATUS)
def test_design_is_ordered_and_certified(res, a):
    m = res.metrics
    v1, v2, v3 = (m[f"designed_{k}_{a}"] for k in ("v1", "v2", "v3"))
    assert 0 < v1 < v2 < v3
    # the designed VD-TG: every plant of the grid certified, VGmax = the smallest sector / margin
    margin = res.parameters["config"]["margin"]
    assert m[f"grid_certified_fraction_designed_vdtg_{a}"] == 1.0
    assert m[f"designed_vg_max_{a}"] == pytest.approx(
        m[f"grid_limit_min_designed_vdtg_{a}"] / margin, rel=1e-6
    )
    # the law above the bound: the smallest probed multiple that failed, above the bound
    assert m[f"above_certified_vg_max_{a}"] > m[f"designed_vg_max_{a}"] * margin


@pytest.mark.parametrize("a", vd.APPARATUS)
def test_monte_carlo_counts_every_plant_once_per_law(res, a):
    cfg = res.parameters["config"]
    for law in vd.LAWS:
        n = cfg["over_plants"] if law == "above_certified" else cfg["mc_plants"]
        counts = res.metrics[f"mc_outcomes_{law}_{a}"]
        assert sum(counts.values()) == n
        inside = res.metrics[f"mc_in_certified_region_{law}_{a}"]
        fails = counts["diverging"] + counts["oscillating"]
        assert (
            res.metrics[f"certificate_violations_{law}_{a}"]
            + res.metrics[f"mc_failures_outside_certified_region_{law}_{a}"]
            == fails
        )
        assert 0 <= inside <= n
        lo, hi = res.metrics[f"mc_failure_free_fraction_ci95_{law}_{a}"]
        assert lo <= res.metrics[f"mc_failure_free_fraction_{law}_{a}"] <= hi
    mc = res.series[f"mc_{a}"]
    assert len(mc["inertia_ratio"]) == cfg["mc_plants"]


def test_clopper_pearson_matches_the_beta_quantiles():
    from scipy.stats import beta

    lo, hi = vd.clopper_pearson(7, 20)
    # scipy's exact interval is these beta quantiles (boost's inverse incomplete beta, a few
    # ulp either way); rel 1e-9 far above that
    assert lo == pytest.approx(beta.ppf(0.025, 7, 14), rel=1e-9)
    assert hi == pytest.approx(beta.ppf(0.975, 8, 13), rel=1e-9)
    assert vd.clopper_pearson(20, 20)[1] == 1.0


def test_in_certified_region_needs_every_corner(res):
    """A point counts as certified only inside a cell whose grid corners are all certified."""
    from powerassist.analysis.design import UncertaintyPoint, certify
    from powerassist.systems.door.door_apparatus import door_apparatus

    app = door_apparatus("high")
    from powerassist.analysis.design import UncertaintySet

    unc = UncertaintySet(inertia_ratio=None, drive_time_constant=None, extra_delay_samples=None)
    vg = res.metrics["designed_vg_max_high"]
    margin = res.parameters["config"]["margin"]
    v = res.parameters["laws_high"]["designed_vdtg"]["vdtg"]
    from powerassist.systems.fspac.velocity_dependent_triangular_gain import VdtgParameters

    # a VD-TG certified on part of the friction axis only (its gain between the two ends' bounds)
    cert = certify(app, VdtgParameters(vg * 1.5, *v[1:]), unc, margin, grid={"friction_scale": 3},
                   velocities=2)  # fmt: skip
    ok = {p.point.friction_scale: p.certified for p in cert.plants}
    assert not all(ok.values()) and any(ok.values())
    s = sorted(ok)
    pts = [UncertaintyPoint(friction_scale=x) for x in np.linspace(s[0], s[-1], 9)]
    inside = vd.in_certified_region(pts, cert)
    for p, got in zip(pts, inside, strict=True):
        j = min(int(np.searchsorted(s, p.friction_scale, side="right")) - 1, len(s) - 2)
        assert got == (ok[s[j]] and ok[s[j + 1]])


def test_figures_drawn(quick_runs, res):
    folder = quick_runs.out / "vdtg_design"
    for name in res.figures:
        assert (folder / name).stat().st_size > 20_000
    assert {f"certified_region_mc_{a}.png" for a in vd.APPARATUS} <= set(res.figures)
    assert "robustness_vdtg_vs_constant.png" in res.figures


@pytest.mark.parametrize(
    "fixed, match",
    [({"inertia": 1.0}, "unknown axis 'inertia'"), ({"friction_scale": -1.0}, "friction_scale")],
)
def test_config_refuses_bad_fixed_axes(fixed, match):
    with pytest.raises(ValueError, match=match):
        vd.VdtgDesignConfig(fixed_axes=fixed)
