"""The compiled door ensemble pinned to the Drake diagram it composes (issue #11, Speed).

The references are ``simulate_fspac(make_fspac_door_diagram(...), T)`` with the encoder
quantised, as in the studies; they are computed once for the module. Measured on 2026-12-15
(the ensemble's default tolerances, Drake's RK3 at accuracy 1e-6), the largest differences over
the lanes below: door angle 8.0e-8 rad, door velocity 7.1e-7 rad/s, model velocity 8.5e-6
rad/s, external torque 3.7e-6 N m; the signals behind the encoder differ where a count flips
(measured velocity 3.9e-5 rad/s, rail force 3.1e-4 N, torque reference 1.2e-4 N m, estimated
disturbance 1.5e-3 N m, VD-TG value 6.2e-4 N m s/rad). With Drake at accuracy 1e-9 the angle
difference drops to 3e-10 rad (high friction, constant gain, weight): the rest is Drake's error.
The tolerances (:data:`TOLERANCE`) are 10 to 100 times these and are not to be loosened.

Runtime: ~6 s, nearly all of it the Drake references (1.6 s runs for the two lanes whose
features are checked, 0.5-0.8 s for the others: the ensemble's 1.6 s traces are compared over
each reference's length).
"""

from __future__ import annotations

import dataclasses as dc
import json

import numpy as np
import pytest

from powerassist.diagrams import door_ensemble as de
from powerassist.diagrams.fspac_door import make_fspac_door_diagram, simulate_fspac
from powerassist.systems.door.door_apparatus import HIGH_FRICTION as HIGH
from powerassist.systems.door.door_apparatus import LOW_FRICTION as LOW
from powerassist.systems.door.door_linkage import (
    transmission_ratio_and_derivative_entry,
    transmission_ratio_derivative_entry,
    transmission_ratio_entry,
)
from powerassist.systems.door.door_plant import door_acceleration

LAGGED = dc.replace(
    HIGH,
    plant=dc.replace(HIGH.plant, drive_time_constant=2e-3),
    controller=dc.replace(HIGH.controller, extra_delay_samples=1),
)
LIGHT = dc.replace(LOW, plant=dc.replace(LOW.plant, door_inertia=0.5 * LOW.plant.door_inertia))
HALF_FRICTION = dc.replace(
    HIGH,
    plant=dc.replace(
        HIGH.plant,
        friction=dc.replace(HIGH.plant.friction, viscous=140.0, coulomb=7.5, static=11.0),
    ),
)

#: (id, apparatus, gain, user, reference duration s)
LANES = (
    ("high_constant_weight", HIGH, "constant", "weight", 1.6),
    ("low_vdtg_hand", LOW, "vdtg", "hand", 1.6),
    ("high_vdtg_hand", HIGH, "vdtg", "hand", 0.8),
    ("low_constant_weight", LOW, "constant", "weight", 0.8),
    ("high_lag2ms_delay1_vdtg_weight", LAGGED, "vdtg", "weight", 0.5),
    ("low_inertia_half_constant_hand", LIGHT, "constant", "hand", 0.8),
    ("high_friction_half_vdtg_weight", HALF_FRICTION, "vdtg", "weight", 0.8),
)
IDS = [lane[0] for lane in LANES]
DURATION = 1.6

#: Largest difference to the Drake reference, per traced signal (units of the signal).
TOLERANCE = {
    "door_angle": 1e-5,  # rad
    "door_velocity": 2e-5,  # rad/s
    "actuator_force": 2e-2,  # N
    "torque_reference": 5e-3,  # N m
    "estimated_disturbance": 2e-2,  # N m
    "model_velocity": 1e-4,  # rad/s
    "feedback_gain": 1e-2,  # N m s/rad
    "measured_velocity": 5e-4,  # rad/s
    "external_torque": 1e-4,  # N m
}


@pytest.fixture(scope="module")
def ensemble():
    return de.simulate_door_ensemble(
        [lane[1] for lane in LANES],
        [lane[2] for lane in LANES],
        [lane[3] for lane in LANES],
        DURATION,
        traces=range(len(LANES)),
    )


@pytest.fixture(scope="module")
def references():
    out = {}
    for name, app, gain, user, T in LANES:
        out[name] = simulate_fspac(make_fspac_door_diagram(app, gain, user), T)
    return out


@pytest.mark.parametrize("lane", range(len(LANES)), ids=IDS)
def test_traces_match_the_drake_diagram(lane, ensemble, references):
    ref = references[LANES[lane][0]]
    tr = ensemble.traces[lane]
    n = len(ref["time"])
    assert ensemble["status"][lane] == de.OK
    # sample times k dt on both sides: a few ulp of t <= DURATION (~1e-15); 1e-12 << dt
    np.testing.assert_allclose(tr["time"][:n], ref["time"], rtol=0, atol=1e-12)
    worst = {s: float(np.max(np.abs(tr[s][:n] - ref[s]))) for s in TOLERANCE}
    bad = {s: w for s, w in worst.items() if not w <= TOLERANCE[s]}
    assert not bad, f"beyond tolerance {TOLERANCE}: {bad}"


@pytest.mark.parametrize("lane", [0, 1], ids=IDS[:2])
def test_features_match_the_reference_signals(lane, ensemble, references):
    """The on-the-fly features equal the same measures taken of the Drake run's signals."""
    ref = references[LANES[lane][0]]
    f = {k: v[lane] for k, v in ensemble.features.items()}
    t, th, om, F = ref["time"], ref["door_angle"], ref["door_velocity"], ref["actuator_force"]
    assert f["max_abs_velocity"] == pytest.approx(np.max(np.abs(om)), abs=2e-5)
    assert f["min_angle"] == pytest.approx(th.min(), abs=1e-5)
    assert f["max_angle"] == pytest.approx(th.max(), abs=1e-5)
    assert f["final_angle"] == pytest.approx(th[-1], abs=1e-5)
    osc = F - np.convolve(F, np.ones(21) / 21, mode="same")  # as validate_by_simulation
    early = np.ptp(osc[(t >= 0.02) & (t < 0.22)])
    late = np.ptp(osc[(t >= DURATION - 0.52) & (t < DURATION - 0.02)])
    assert f["force_oscillation_early"] == pytest.approx(early, abs=2e-2)
    assert f["force_oscillation_late"] == pytest.approx(late, abs=2e-2)
    home = np.radians(LANES[lane][1].home_angle_deg)
    if LANES[lane][3] == "weight":
        assert f["time_to_home"] == pytest.approx(t[np.argmax(th <= home)], abs=1.5e-3)
        assert f["time_to_home"] == pytest.approx(1.47, abs=0.02)  # calibrated ~1.5 s (Fig. 4.12)
        assert np.isnan(f["peak_hand_force"])
    else:
        force = np.abs(ref["external_torque"]) / 0.6  # the hand's lever, m
        assert f["peak_hand_force"] == pytest.approx(force.max(), rel=1e-3)
        assert f["hand_force_squared_integral"] == pytest.approx(
            np.sum(force[:-1] ** 2) * 1e-3, rel=1e-3
        )
    assert f["saturated_fraction"] == 0.0


def test_compiled_kernels_equal_the_python_functions():
    """The numba door dynamics equal the Python function at random points.

    Compiled, ``dh/dtheta`` is analytic (door_plant.transmission_and_derivative); measured
    differences: 4.9e-10 relative, 3.9e-10 rad/s^2 (2,000 points per apparatus).
    """
    rng = np.random.default_rng(11)
    for app in (LOW, HIGH):
        p = app.plant
        lo, hi = np.radians(p.angle_range_deg)
        th = rng.uniform(lo, hi, 200)
        om = rng.uniform(-1.5, 1.5, 200) * rng.choice([1e-4, 1e-2, 1.0], 200)
        F, tau = rng.uniform(-200, 200, 200), rng.uniform(-10, 10, 200)
        want = [door_acceleration(*x, p) for x in zip(th, om, F, tau, strict=True)]
        got = de.compiled_door_acceleration(th, om, F, tau, p)
        # issue #20 audit: analytic dh (compiled) vs the central difference (Python, step 1e-6):
        # its rounding eps_h / 1e-6 with eps_h ~ 4 u |h| (|h| <= 0.8): <= 3.5e-10 in dh, times
        # m |h| omega^2 / M <= 2.3 (high friction, |omega| <= 1.5): <= 8e-10 rad/s^2; numba vs
        # numpy's own roundings a few u of |acc| <= 40 (~1e-14). 5e-9 leaves 6x
        np.testing.assert_allclose(got, want, rtol=5e-9, atol=5e-9)


@pytest.mark.parametrize("app", [LOW, HIGH], ids=["low", "high"])
def test_analytic_dh_equals_the_central_difference(app):
    """Over the workspace the two differ by the central difference's rounding error only.

    Measured: 2.2e-10 (low) and 1.0e-10 (high) of max |dh|; ``h`` itself is bit-identical.
    """
    g = app.plant.linkage.kernel_args()
    th = np.linspace(*np.radians(app.plant.angle_range_deg), 2001)
    h, dh = transmission_ratio_and_derivative_entry(th, g)
    np.testing.assert_array_equal(h, transmission_ratio_entry(th, g))
    cd = transmission_ratio_derivative_entry(th, g)
    # issue #20 audit: the central difference's rounding eps_h / step, eps_h ~ 4 u |h|: 1.9e-10
    # (low: |h| <= 0.44, max |dh| 0.47: 4e-10 of it) and 3.5e-10 (high: |h| <= 0.8, max |dh|
    # 5.3: 7e-11); truncation step^2 |h'''| / 6 ~ 1e-11 or less. 1e-9 holds with >= 2.5x
    assert np.max(np.abs(dh - cd)) < 1e-9 * np.max(np.abs(dh))


def test_a_diverging_lane_does_not_stop_the_others():
    wild = dc.replace(LOW, controller=dc.replace(LOW.controller, constant_gain=3000.0))
    both = de.simulate_door_ensemble([wild, HIGH], "constant", "weight", 3.0)
    alone = de.simulate_door_ensemble([HIGH], "constant", "weight", 3.0)
    assert both["status"][0] == de.LEFT_WORKSPACE
    assert both["t_stop"][0] < 3.0
    assert both.status_text(0).startswith("left the workspace")
    for k, v in alone.features.items():
        np.testing.assert_array_equal(both[k][1], v[0], err_msg=k)
    # K = 3000 (5000 x the thesis' P) shakes the door out of its range: a sustained oscillation
    assert list(de.classify(both)) == ["oscillating", "stable"]
    assert both["oscillating_windows"][0] >= de.OSCILLATING_WINDOWS


def test_detector_tells_runaway_from_coasting_into_the_end_stop():
    """Mismatched plants of the default uncertainty set (issue #11), values measured once:

    - high friction x0.5 (a DC crossing of the loop) under a VD-TG of 32 x its margin-free
      certified sector (10.37 N m s/rad): the door keeps its speed with no input (ratio 0.98);
    - low friction x0.5 under the thesis' VD-TG: the very free door coasts into its end stop,
      slowing down (ratio 0.5);
    - low friction, inertia ratio 0.8 (the binding plant) under 16 x its sector (23.2): a
      sustained oscillation of the rail force.
    """
    from powerassist.analysis.design import UncertaintyPoint, UncertaintySet, with_vdtg
    from powerassist.systems.fspac.velocity_dependent_triangular_gain import VdtgParameters

    unc = UncertaintySet()
    runaway = with_vdtg(
        unc.apply(HIGH, UncertaintyPoint(0.8, 0.5, 1e-3, 1)),
        VdtgParameters(32 * 10.37, 0.00972, 0.254, 0.5756),
    )
    coasting = unc.apply(LOW, UncertaintyPoint(1.0, 0.5, 0.0, 0))
    shaking = with_vdtg(
        unc.apply(LOW, UncertaintyPoint(0.8, 1.5, 0.0, 1)),
        VdtgParameters(16 * 23.2, 0.0111, 0.1345, 0.71),
    )
    r = de.simulate_door_ensemble([runaway, coasting, shaking], "vdtg", "weight", 3.0)
    assert list(de.classify(r)) == ["diverging", "end-stop", "oscillating"]
    assert r["free_speed_ratio"][0] > de.RUNAWAY_RATIO
    assert r["status"][1] == de.LEFT_WORKSPACE and r["free_speed_ratio"][1] < 0.8
    assert r["oscillating_windows"][2] >= de.OSCILLATING_WINDOWS


def test_detector_on_known_lanes():
    """Nominal lanes are stable; gains far above the thesis' ones oscillate or stick-slip."""
    k = [1.0, 100.0, 3000.0]
    apps = [
        dc.replace(a, controller=dc.replace(a.controller, constant_gain=a.controller.constant_gain * m))
        for a, m in ((LOW, k[0]), (LOW, k[1]), (HIGH, k[2]))
    ]  # fmt: skip
    r = de.simulate_door_ensemble([*apps, HIGH, LOW], "constant", ["weight"] * 3 + ["hand"] * 2)
    assert list(de.classify(r)) == ["stable", "stick-slip", "oscillating", "stable", "stable"]


def test_threads_and_serial_agree_and_chunks_are_json():
    apps, gains, users = (
        [LOW, HIGH, LAGGED],
        ["vdtg", "constant", "vdtg"],
        ["hand", "weight", "hand"],
    )
    par = de.simulate_door_ensemble(apps, gains, users, 0.5, threads=2)
    ser = de.simulate_door_ensemble(apps, gains, users, 0.5, threads=1)
    for k in de.FEATURES:
        np.testing.assert_array_equal(par[k], ser[k], err_msg=k)
    chunk = de.run_chunk({"apparatus": apps, "gains": gains, "users": users, "duration": 0.5})
    back = json.loads(json.dumps(chunk))
    assert back["final_angle"] == pytest.approx(list(ser["final_angle"]), rel=0, abs=0)
    assert back["outcome"] == list(de.classify(ser))
    assert back["peak_hand_force"][1] is None  # a weight lane: NaN -> null


def _nan_plant():
    """HIGH with a NaN door inertia, set past the dataclasses' own checks."""
    p = dc.replace(HIGH.plant)
    object.__setattr__(p, "door_inertia", float("nan"))
    a = dc.replace(HIGH)
    object.__setattr__(a, "plant", p)
    return a


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda: de.simulate_door_ensemble([LOW, HIGH], ["vdtg", "pid"], "weight"), "lane 1: gain"),
        (lambda: de.simulate_door_ensemble([LOW], "vdtg", "door"), "lane 0: user"),
        (lambda: de.simulate_door_ensemble([LOW, HIGH], ["vdtg"] * 3, "weight"), "gains has 3"),
        (
            lambda: de.simulate_door_ensemble([LOW, _nan_plant()], "vdtg", "weight"),
            "lane 1.*door_inertia",
        ),
        (lambda: de.simulate_door_ensemble([LOW], "vdtg", "weight", 0.0105), "duration"),
        (lambda: de.simulate_door_ensemble([LOW], "vdtg", "weight", float("nan")), "duration"),
        (lambda: de.simulate_door_ensemble([LOW], "vdtg", "weight", traces=[3]), "lane 3"),
        (
            lambda: de.simulate_door_ensemble([LOW], "vdtg", "weight", initial_angle=4.0),
            "initial_angle",
        ),
        (lambda: de.simulate_door_ensemble([], "vdtg", "weight"), "no lanes"),
        (lambda: de.simulate_door_ensemble(["low"], "vdtg", "weight"), "DoorApparatus"),
    ],
    ids=[
        "gain",
        "user",
        "lengths",
        "nan",
        "duration",
        "nan_duration",
        "traces",
        "angle",
        "empty",
        "type",
    ],
)
def test_bad_input_is_named(call, match):
    with pytest.raises((ValueError, TypeError), match=match):
        call()
