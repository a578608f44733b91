"""A door diagram is built once and reused across runs (issue #12: memory, Drake's SystemExit).

pydrake never frees Python leaf systems (RobotLocomotion/drake#22515): a diagram built per case
kept ~3.6 MB per case here (measured: 358 MB for 100 fresh diagrams), so ``simulate_fspac``
reuses a diagram's root and Simulator and the fspac_door study keeps one diagram per case kind.
"""

import numpy as np
import pytest

from powerassist.diagrams.fspac_door import make_fspac_door_diagram, simulate_fspac
from powerassist.studies import fspac_door
from powerassist.systems.door.door_apparatus import HIGH_FRICTION, LOW_FRICTION

KINDS = [
    (a, g, u) for a in ("low", "high") for g in ("constant", "vdtg") for u in ("weight", "hand")
]


@pytest.mark.parametrize(("app", "user"), [(LOW_FRICTION, "weight"), (HIGH_FRICTION, "hand")])
def test_a_reused_diagram_reproduces_a_fresh_one_exactly(app, user):
    d = make_fspac_door_diagram(app, "vdtg", user)
    first = simulate_fspac(d, 0.3, np.radians(60.0))
    simulate_fspac(d, 0.2, np.radians(55.0), initial_velocity=0.1)  # another run in between
    again = simulate_fspac(d, 0.3, np.radians(60.0))
    fresh = simulate_fspac(make_fspac_door_diagram(app, "vdtg", user), 0.3, np.radians(60.0))
    for k in first:
        np.testing.assert_array_equal(again[k], first[k])
        np.testing.assert_array_equal(fresh[k], first[k])


def test_500_door_cases_in_one_process_grow_rss_by_less_than_50_mb(rss_mb):
    # short runs (2 ms): the test is about what each case leaves behind, not about the physics
    for k in KINDS:
        fspac_door._simulate(*k, 0.002, 50.0)
    before = rss_mb()
    for i in range(500):
        fspac_door._simulate(*KINDS[i % len(KINDS)], 0.002, 50.0)
    grown = rss_mb() - before
    assert grown < 50.0, f"RSS grew by {grown:.1f} MB over 500 door cases"


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"duration": -1.0}, "duration must be > 0"),
        ({"duration": float("nan")}, "duration must be finite"),
        ({"duration": 0.01, "log_period": -1e-3}, "log_period must be > 0"),
        ({"duration": 0.01, "accuracy": 0.0}, "accuracy must be > 0"),
        ({"duration": 0.01, "initial_angle": float("inf")}, "initial_angle must be finite"),
        ({"duration": "1 s"}, "duration must be a number"),
    ],
)
def test_bad_run_arguments_raise_before_drake(kwargs, match):
    # Drake aborts with SystemExit on a negative duration or log period; we refuse them first
    d = make_fspac_door_diagram(LOW_FRICTION, "vdtg", "weight")
    with pytest.raises(ValueError, match=match):
        simulate_fspac(d, **kwargs)


def test_a_diagram_keeps_its_log_period():
    d = make_fspac_door_diagram(LOW_FRICTION, "constant", "weight")
    simulate_fspac(d, 0.01, log_period=1e-3)
    with pytest.raises(ValueError, match="keeps its log period"):
        simulate_fspac(d, 0.01, log_period=2e-3)


def test_an_fmu_case_leaves_no_unzipped_folder(tmp_path, monkeypatch):
    import tempfile

    from powerassist.fmus.build import ensure_fmu

    ensure_fmu("door")
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))  # where the FMU is unzipped
    log = fspac_door._simulate("low", "vdtg", "weight", 0.01, 50.0, "fmu")
    assert len(log["time"]) == 11
    assert list(tmp_path.glob("powerassist_fmu_*")) == []
