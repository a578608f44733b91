"""The VD-TG and the constant gain (thesis Sec. 3.2, Fig. 3.3, Tabs. 4.4 and 4.6, Sec. 4.3.1)."""

import numpy as np
import pytest
from pydrake.autodiffutils import AutoDiffXd

from powerassist.systems.door.door_apparatus import HIGH_FRICTION, LOW_FRICTION
from powerassist.systems.fspac.velocity_dependent_triangular_gain import (
    ConstantFeedbackGain,
    VdtgParameters,
    VelocityDependentTriangularGain,
    vdtg_crossings,
    vdtg_gain,
)

LOW = LOW_FRICTION.controller.vdtg  # Tab. 4.4: 0.85, 0.005, 0.05, 1.2
HIGH = HIGH_FRICTION.controller.vdtg  # Tab. 4.6: 4.1, 0.01, 0.08, 0.7


@pytest.mark.parametrize(
    ("v", "expected"),
    [
        (0.0, 0.0),
        (0.004, 0.0),  # dead zone below v1
        (0.005, 0.0),
        (0.0275, 0.425),  # half way up: VGmax / 2
        (0.05, 0.85),  # peak at v2
        (-0.05, 0.85),  # |v_a|
        (0.625, 0.425),  # half way down
        (1.2, 0.0),
        (2.0, 0.0),  # beyond v3
    ],
)
def test_vdtg_shape_low_friction(v, expected):
    # the piecewise-linear law at these points: a few roundings of values <= 0.85 (~1e-16)
    assert vdtg_gain(v, LOW) == pytest.approx(expected, abs=1e-12)


@pytest.mark.parametrize(
    ("params", "gain", "rise", "fall"),
    [  # thesis Sec. 4.3.1 with ERRATA 8 (v_lb and v_hb swapped in the thesis)
        (LOW, 0.6, 0.0368, 0.388),
        (HIGH, 1.7, 0.0390, 0.443),
    ],
    ids=["low", "high"],
)
def test_crossings_with_constant_gain(params, gain, rise, fall):
    r, f = vdtg_crossings(params, gain)
    assert r == pytest.approx(rise, abs=5e-5)  # the documents give 3 significant digits
    assert f == pytest.approx(fall, abs=5e-4)
    assert vdtg_gain(r, params) == pytest.approx(gain)
    assert vdtg_gain(f, params) == pytest.approx(gain)


def test_vdtg_max_is_1_4_to_2_4_times_constant_gain():
    # thesis Sec. 3.2: "VD-TGmax is 1.4 to 2.4 times the value of the feedback P gain"
    assert 1.4 <= LOW.vg_max / 0.6 <= 2.42
    assert 1.4 <= HIGH.vg_max / 1.7 <= 2.42


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        (
            {"vg_max": 1.0, "v1": 0.05, "v2": 0.05, "v3": 1.0},
            "inconsistent VD-TG, need v1 < v2; got v1 = 0.05 >= v2 = 0.05",
        ),
        ({"vg_max": 1.0, "v1": 0.06, "v2": 0.05, "v3": 1.0}, "need v1 < v2"),
        ({"vg_max": 1.0, "v1": 0.005, "v2": 1.0, "v3": 1.0}, "need v2 < v3"),
        ({"vg_max": -1.0, "v1": 0.005, "v2": 0.05, "v3": 1.0}, "vg_max must be > 0"),
        ({"vg_max": 1.0, "v1": -0.005, "v2": 0.05, "v3": 1.0}, "v1 must be >= 0"),
        ({"vg_max": np.nan, "v1": 0.005, "v2": 0.05, "v3": 1.0}, "must be finite"),
    ],
)
def test_inconsistent_vdtg_raises(kwargs, match):
    with pytest.raises(ValueError, match=match):
        VdtgParameters(**kwargs)


def test_crossing_needs_gain_below_peak():
    with pytest.raises(ValueError, match="must lie in"):
        vdtg_crossings(LOW, 1.0)


def test_negative_constant_gain_raises():
    with pytest.raises(ValueError, match="gain must be >= 0"):
        ConstantFeedbackGain(-0.1)


@pytest.mark.parametrize(
    "make", [lambda: VelocityDependentTriangularGain(LOW), lambda: ConstantFeedbackGain(0.6)]
)
def test_gain_system_structure_and_autodiff(make):
    s = make()
    names = [s.get_input_port(i).get_name() for i in range(s.num_input_ports())]
    outs = [s.get_output_port(i).get_name() for i in range(s.num_output_ports())]
    assert names == ["door_velocity", "velocity_error"] and outs == [
        "feedback_torque",
        "feedback_gain",
    ]
    assert s.num_continuous_states() == 0
    ad = s.ToAutoDiffXd()
    ctx = ad.CreateDefaultContext()
    ad.GetInputPort("door_velocity").FixValue(ctx, [AutoDiffXd(0.03)])
    ad.GetInputPort("velocity_error").FixValue(ctx, [AutoDiffXd(0.2)])
    assert ad.GetOutputPort("feedback_torque").Eval(ctx)[0].value() == pytest.approx(
        0.2 * (0.6 if "Constant" in type(s).__name__ else float(vdtg_gain(0.03, LOW)))
    )


def test_vdtg_system_output_is_gain_times_error():
    s = VelocityDependentTriangularGain(HIGH)
    ctx = s.CreateDefaultContext()
    s.GetInputPort("door_velocity").FixValue(ctx, [-0.08])
    s.GetInputPort("velocity_error").FixValue(ctx, [0.5])
    assert s.GetOutputPort("feedback_gain").Eval(ctx)[0] == pytest.approx(4.1)  # eq. (3.2)
    assert s.GetOutputPort("feedback_torque").Eval(ctx)[0] == pytest.approx(2.05)
