"""Door and FSPAC parameters are checked where they enter (issue #12 item 3).

Each error names the parameter, the allowed range and the value; before these checks
``home_angle_deg=NaN`` gave a zero weight torque and a 3-long ``pulley_position`` was accepted.
"""

import dataclasses

import numpy as np
import pytest

from powerassist.systems.door.door_apparatus import HIGH_FRICTION, LOW_FRICTION
from powerassist.systems.door.hand_contact_input import HandStroke
from powerassist.systems.door.hanging_weight_input import HangingWeightInput

NAN, INF = float("nan"), float("inf")
L = LOW_FRICTION


def _app(**kw):
    return dataclasses.replace(L, **kw)


def _plant(**kw):
    return dataclasses.replace(L.plant, **kw)


def _friction(**kw):
    return dataclasses.replace(L.plant.friction, **kw)


def _controller(**kw):
    return dataclasses.replace(L.controller, **kw)


def _vdtg(**kw):
    return dataclasses.replace(L.controller.vdtg, **kw)


def _linkage(**kw):
    return dataclasses.replace(L.plant.linkage, **kw)


CASES = [
    # the apparatus: weight, pulley, angles
    (
        _app,
        {"home_angle_deg": NAN},
        r"home_angle_deg must be a finite number in \[15, 110\] deg; got nan",
    ),
    (
        _app,
        {"home_angle_deg": 5.0},
        r"home_angle_deg must be a finite number in \[15, 110\] deg; got 5",
    ),
    (
        _app,
        {"home_angle_deg": 70.0},
        "home_angle_deg must be < release_angle_deg .67 deg.*got 70 deg",
    ),
    (
        _app,
        {"release_angle_deg": INF},
        r"release_angle_deg must be a finite number in \[15, 110\] deg; got inf",
    ),
    (_app, {"weight_mass": -1.5}, "weight_mass must be a finite number > 0 kg; got -1.5"),
    (_app, {"weight_mass": NAN}, "weight_mass must be a finite number > 0 kg; got nan"),
    (
        _app,
        {"pulley_position": (3.2, 1.7, 0.0)},
        r"pulley_position must be 2 finite numbers \(m\); got \(3.2, 1.7, 0.0\) of length 3",
    ),
    (_app, {"pulley_position": (3.2,)}, "pulley_position must be 2 finite numbers"),
    (_app, {"pulley_position": "ab"}, "pulley_position must be 2 finite numbers"),
    (
        _app,
        {"pulley_position": (NAN, 1.7)},
        r"pulley_position\[0\] must be a finite number .* m; got nan",
    ),
    (
        _app,
        {"pulley_position": (0.3, 0.2)},
        "farther from the hinge than the door's tip .0.75 m.; got .0.3, 0.2. m",
    ),
    (_app, {"name": ""}, "DoorApparatus.name must be a non-empty string"),
    # the plant
    (_plant, {"door_inertia": INF}, r"door_inertia must be a finite number > 0 kg m\^2; got inf"),
    (_plant, {"door_inertia": 0.0}, r"door_inertia must be a finite number > 0 kg m\^2; got 0"),
    (
        _plant,
        {"hinge_damping": NAN},
        "hinge_damping must be a finite number > 0 N m s/rad; got nan",
    ),
    (
        _plant,
        {"encoder_resolution": -1e-6},
        "encoder_resolution must be a finite number > 0 m; got -1e-06",
    ),
    (_plant, {"door_length": "0.75"}, "door_length must be a finite number > 0 m; got '0.75'"),
    (
        _plant,
        {"continuous_force": 500.0},
        "continuous_force must be <= force_limit .220 N.; got 500 N",
    ),
    (_plant, {"angle_range_deg": (10.0, 20.0, 30.0)}, "angle_range_deg must be 2 finite numbers"),
    (_plant, {"angle_range_deg": (NAN, 90.0)}, r"angle_range_deg\[0\] must be a finite number"),
    (
        _plant,
        {"angle_range_deg": (10.0, 400.0)},
        r"angle_range_deg\[1\] must be a finite number in \[0, 180\] deg; got 400",
    ),
    (_plant, {"angle_range_deg": (90.0, 30.0)}, "angle_range_deg must be increasing"),
    # friction
    (
        _friction,
        {"viscous": NAN},
        "FrictionParameters.viscous must be a finite number > 0 N s/m; got nan",
    ),
    (_friction, {"static": 1.0}, "static friction 1.0 N must be >= Coulomb friction 4.0 N"),
    (
        _friction,
        {"smoothing_velocity": INF},
        "smoothing_velocity must be a finite number > 0 m/s; got inf",
    ),
    # the linkage
    (_linkage, {"l1": NAN}, "LinkageGeometry.l1 must be a finite number > 0 m; got nan"),
    (
        _linkage,
        {"rail_offset": INF},
        "LinkageGeometry.rail_offset must be a finite number .* m; got inf",
    ),
    (
        _linkage,
        {"branch": True},
        r"LinkageGeometry.branch must be a whole number \(int\); got True",
    ),
    (_linkage, {"branch": 2}, r"LinkageGeometry.branch must be one of \(1, -1\); got 2"),
    (_linkage, {"rail_axis": "z"}, "rail_axis must be 'x' or 'y'; got 'z'"),
    # the controller and the VD-TG
    (
        _controller,
        {"observer_time_constant": NAN},
        "observer_time_constant must be a finite number > 0 s; got nan",
    ),
    (
        _controller,
        {"constant_gain": -0.6},
        "constant_gain must be a finite number >= 0 N m s/rad; got -0.6",
    ),
    (
        _controller,
        {"disturbance_gain": INF},
        "disturbance_gain must be a finite number >= 0; got inf",
    ),
    (
        _controller,
        {"sample_period": 0.1},
        "observer_time_constant 0.15 s must exceed two sample periods",
    ),
    (_vdtg, {"v1": 0.06, "v2": 0.05}, "need v1 < v2; got v1 = 0.06 >= v2 = 0.05 rad/s"),
    (_vdtg, {"v1": 0.05, "v2": 0.05}, "need v1 < v2; got v1 = 0.05 >= v2 = 0.05 rad/s"),
    (_vdtg, {"v3": INF}, "must be finite; got inf"),
]


@pytest.mark.parametrize(
    ("make", "kwargs", "match"),
    CASES,
    ids=[f"{m.__name__[1:]}-{'-'.join(f'{k}={v!r}' for k, v in kw.items())}" for m, kw, _ in CASES],
)
def test_bad_parameter_names_itself_its_range_and_value(make, kwargs, match):
    with pytest.raises(ValueError, match=match):
        make(**kwargs)


@pytest.mark.parametrize(
    ("args", "match"),
    [
        ((1.5, 0.75, (3.2, 1.7, 0.0), 0.9), "HangingWeightInput.pulley_position must be 2 finite"),
        (
            (1.5, 0.75, (3.2, 1.7), NAN),
            r"home_angle must be a finite number in \[-3.14159, 3.14159\] rad; got nan",
        ),
        (
            (0.0, 0.75, (3.2, 1.7), 0.9),
            "HangingWeightInput.mass must be a finite number > 0 kg; got 0",
        ),
    ],
)
def test_hanging_weight_input_checks_its_arguments(args, match):
    with pytest.raises(ValueError, match=match):
        HangingWeightInput(*args)


@pytest.mark.parametrize(
    ("args", "match"),
    [
        ((NAN, 1.0, 1, 10.0), "HandStroke.start must be a finite number >= 0 s; got nan"),
        ((0.0, INF, 1, 10.0), "HandStroke.end must be a finite number >= 0 s; got inf"),
        ((0.0, 1.0, True, 10.0), "HandStroke.direction must be"),
        (
            (0.0, 1.0, 1, 400.0),
            r"HandStroke.stroke_deg must be a finite number in \(0, 180\] deg; got 400",
        ),
    ],
)
def test_hand_stroke_checks_its_fields(args, match):
    with pytest.raises(ValueError, match=match):
        HandStroke(*args)


def test_the_thesis_apparatus_are_valid():
    for app in (LOW_FRICTION, HIGH_FRICTION):
        assert dataclasses.replace(app) == app
    assert np.isfinite(L.plant.inertia(np.radians(60.0)))


def test_the_diagram_factory_names_a_wrong_apparatus():
    from powerassist.diagrams.fspac_door import make_fspac_door_diagram

    with pytest.raises(TypeError, match=r"apparatus must be a DoorApparatus .*got 'low'"):
        make_fspac_door_diagram("low")
