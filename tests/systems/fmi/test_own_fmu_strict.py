"""Our own FMU framework (fmus/framework) is strict: calls out of order are refused (issue #9).

As the Reference FMUs' ``fmi2Functions.c`` / ``fmi3Functions.c`` and ``model.c``: each instance
is in one state of the FMI state machine, a call outside the states that allow it returns an
error and logs "Illegal call sequence" naming the call, the state and the allowed states, and
``setReal`` / ``setFloat64`` refuses a variable outside the modes its causality and variability
allow. The door, arm and test FMUs are built on it, so the rest of tests/systems/fmi passing
shows our wrappers follow the state machine. Driven here with fmpy's FMU classes directly.
Also: the build cache (``build/fmus``) is keyed on the sources' content.
"""

from __future__ import annotations

import os
import re
import shutil
import zipfile
from pathlib import Path

import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Model, FMU2Slave
from fmpy.fmi3 import FMU3Model, FMU3Slave

from powerassist.fmus.build import (
    DIGEST_MEMBER,
    cached_fmu,
    needs_build,
    settable_states,
    source_digest,
)
from powerassist.systems.fmi.fmu_common import FmuLog, instantiate

HERE = Path(__file__).resolve().parents[2]  # tests/
BALL = (
    HERE / "fmus" / "bouncing_ball"
)  # h (state), der(h), v (state), der(v), g (fixed), e (tunable)
VR = {"h": 0, "der(h)": 1, "v": 2, "g": 4, "e": 5}


@pytest.fixture(scope="module", params=["2.0", "3.0"], ids=["fmi2", "fmi3"])
def ball(request):
    return cached_fmu(BALL, request.param), request.param  # built once per content


class Instance:
    """One instance of the FMU through fmpy's classes (ME or CS), with its log captured."""

    def __init__(self, path: Path, version: str, interface: str):
        md = read_model_description(path)
        self.fmi3 = version == "3.0"
        self.dir = extract(path)
        cls = {
            ("2.0", "ME"): FMU2Model,
            ("2.0", "CS"): FMU2Slave,
            ("3.0", "ME"): FMU3Model,
            ("3.0", "CS"): FMU3Slave,
        }[(version, interface)]
        ident = (md.modelExchange if interface == "ME" else md.coSimulation).modelIdentifier
        self.fmu = cls(guid=md.guid, unzipDirectory=self.dir, modelIdentifier=ident)
        self.log = FmuLog()
        instantiate(self.fmu, self.fmi3, self.log)

    def init(self):
        if self.fmi3:
            self.fmu.enterInitializationMode(startTime=0.0)
        else:
            self.fmu.setupExperiment(startTime=0.0)
            self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()

    def set_real(self, name, value):
        setter = self.fmu.setFloat64 if self.fmi3 else self.fmu.setReal
        setter([VR[name]], [value])

    def refused(self, call, *args, match: str):
        """``call(*args)`` fails with fmpy's error and the FMU logs a message matching ``match``."""
        self.log.mark = self.log.count
        with pytest.raises(Exception, match="status 3"):  # fmi2Error / fmi3Error
            call(*args)
        said = " | ".join(self.log.since_mark())
        assert said, f"the FMU logged nothing for {call.__name__}"
        assert re.search(match, said), said

    def free(self):
        self.fmu.freeInstance()
        shutil.rmtree(self.dir, ignore_errors=True)


@pytest.fixture
def me(ball):
    inst = Instance(*ball, "ME")
    yield inst
    inst.free()


@pytest.fixture
def cs(ball):
    inst = Instance(*ball, "CS")
    yield inst
    inst.free()


def _continuous(inst: Instance):
    inst.init()  # Event Mode (FMI 2.0 and 3.0 ME)
    if inst.fmi3:
        inst.fmu.updateDiscreteStates()
    else:
        inst.fmu.newDiscreteStates()
    inst.fmu.enterContinuousTimeMode()


@pytest.mark.parametrize("ball", ["3.0"], indirect=True)
def test_fmi3_enter_event_mode_right_after_initialization_is_refused(ball):
    inst = Instance(*ball, "ME")
    try:
        inst.init()  # FMI 3.0 ME: already in Event Mode
        inst.refused(
            inst.fmu.enterEventMode,
            match=r"fmi3EnterEventMode: Illegal call sequence: the instance is in Event Mode; "
            r"allowed in Continuous-Time Mode, Step Mode",
        )
    finally:
        inst.free()


def test_parameter_set_in_continuous_time_mode_is_refused(me):
    _continuous(me)
    fn = "fmi3SetFloat64" if me.fmi3 else "fmi2SetReal"
    me.refused(
        me.set_real,
        "g",
        3.0,
        match=rf'{fn}: variable "g" \(parameter, fixed, exact\) cannot be set in '
        r"Continuous-Time Mode; only in Instantiated, Initialization Mode",
    )
    # the tunable e neither (only in Event Mode), but a continuous-time call is fine
    me.refused(
        me.set_real, "e", 0.5, match=r'"e" .* only in Instantiated, Initialization Mode, Event Mode'
    )
    me.fmu.setTime(0.1)


def test_tunable_parameter_may_be_set_in_event_mode(me):
    _continuous(me)
    me.fmu.enterEventMode()
    me.set_real("e", 0.5)  # allowed: tunable, Event Mode
    me.refused(me.set_real, "g", 3.0, match=r'"g" .* cannot be set in Event Mode')


def test_calculated_variable_is_never_settable(me):
    me.refused(
        me.set_real,
        "der(h)",
        1.0,
        match=r'"der\(h\)" \(local, continuous, calculated\) cannot be set',
    )
    me.set_real("h", 2.0)  # a state's start value: allowed after instantiation


def test_continuous_time_calls_outside_continuous_time_mode_are_refused(me):
    import ctypes

    x = (ctypes.c_double * 2)(1.0, 0.0)
    pre = "fmi3" if me.fmi3 else "fmi2"
    me.refused(
        me.fmu.setContinuousStates,
        x,
        2,
        match=rf"{pre}SetContinuousStates: Illegal call sequence: the instance is in Instantiated",
    )
    me.refused(me.fmu.setTime, 0.0, match=rf"{pre}SetTime: Illegal call sequence")
    me.init()
    me.refused(
        me.fmu.enterInitializationMode,
        *((0.0,) if me.fmi3 else ()),
        match=rf"{pre}EnterInitializationMode: Illegal call sequence: the instance is in Event Mode; allowed in Instantiated",
    )
    me.refused(
        me.fmu.completedIntegratorStep,
        match=rf"{pre}CompletedIntegratorStep: Illegal call sequence",
    )


def test_co_simulation_steps_only_in_step_mode_and_reset_restarts(cs):
    pre = "fmi3" if cs.fmi3 else "fmi2"
    cs.refused(
        cs.fmu.doStep,
        0.0,
        0.01,
        match=rf"{pre}DoStep: Illegal call sequence: the instance is in Instantiated; allowed in Step Mode",
    )
    cs.init()
    cs.fmu.doStep(0.0, 0.01)
    cs.refused(cs.set_real, "g", 3.0, match=r'"g" .* cannot be set in Step Mode')
    cs.set_real("e", 0.5)  # tunable: allowed in Step Mode
    cs.fmu.terminate()
    cs.refused(
        cs.fmu.doStep,
        0.01,
        0.01,
        match=rf"{pre}DoStep: Illegal call sequence: the instance is in Terminated",
    )
    cs.fmu.reset()  # back to Instantiated
    cs.set_real("g", 3.0)
    cs.init()
    cs.fmu.doStep(0.0, 0.01)


@pytest.mark.parametrize(
    ("causality", "variability", "initial", "me", "cs"),
    [
        (
            "parameter",
            "fixed",
            "exact",
            ["Instantiated", "Initialization Mode"],
            ["Instantiated", "Initialization Mode"],
        ),
        (
            "parameter",
            "tunable",
            "exact",
            ["Instantiated", "Initialization Mode", "Event Mode"],
            ["Instantiated", "Initialization Mode", "Step Mode"],
        ),
        (
            "input",
            "continuous",
            None,
            ["Instantiated", "Initialization Mode", "Event Mode", "Continuous-Time Mode"],
            ["Instantiated", "Initialization Mode", "Step Mode"],
        ),
        (
            "input",
            "discrete",
            None,
            ["Instantiated", "Initialization Mode", "Event Mode"],
            ["Instantiated", "Initialization Mode", "Step Mode"],
        ),
        (
            "output",
            "continuous",
            "exact",
            ["Instantiated", "Initialization Mode"],
            ["Instantiated", "Initialization Mode"],
        ),
        ("local", "continuous", "approx", ["Instantiated"], ["Instantiated"]),
        ("output", "continuous", "calculated", [], []),
        ("calculatedParameter", "fixed", "calculated", [], []),
        ("independent", "continuous", None, [], []),
    ],
)
def test_settable_states_follow_the_standard(causality, variability, initial, me, cs):
    assert settable_states(causality, variability, initial, "ME") == me
    assert settable_states(causality, variability, initial, "CS") == cs


def test_build_cache_is_keyed_on_content_not_times(ball, tmp_path):
    path, version = ball
    assert not needs_build(path, BALL, version)  # built from these very sources
    with zipfile.ZipFile(path) as zf:
        assert zf.read(DIGEST_MEMBER).decode().strip() == source_digest(BALL, version)
    # a changed model whose file is older than the FMU (a checkout, a copy keeping times) rebuilds
    src = tmp_path / "bouncing_ball"
    shutil.copytree(BALL, src)
    (src / "model.c").write_text((src / "model.c").read_text() + "\n/* changed */\n")
    old = path.stat().st_mtime - 3600
    os.utime(src / "model.c", (old, old))
    assert needs_build(path, src, version)
    assert source_digest(src, version) != source_digest(BALL, version)
    assert source_digest(BALL, "2.0") != source_digest(BALL, "3.0")
    # an FMU built before digests (no member) or not an FMU at all rebuilds too
    bare = tmp_path / "bare.fmu"
    with zipfile.ZipFile(path) as zin, zipfile.ZipFile(bare, "w") as zout:
        for item in zin.infolist():
            if item.filename != DIGEST_MEMBER:
                zout.writestr(item, zin.read(item))
    assert needs_build(bare, BALL, version)
    (tmp_path / "junk.fmu").write_bytes(b"not a zip")
    assert needs_build(tmp_path / "junk.fmu", BALL, version)
    assert needs_build(tmp_path / "missing.fmu", BALL, version)


def test_test_fmus_are_built_once_per_content(ball, tmp_path):
    """cached_fmu: the same sources give the same file, untouched; an edit builds anew."""
    path, version = ball
    assert cached_fmu(BALL, version) == path  # the fixture's build, reused
    stamp = path.stat().st_mtime_ns
    assert cached_fmu(BALL, version) == path and path.stat().st_mtime_ns == stamp
    # an edited copy of the model in its own cache: built, named like the original, and the
    # earlier build of the same model in that cache (a copy of the fixture's) removed
    cache = tmp_path / "cache"
    earlier = cache / path.parent.name
    shutil.copytree(path.parent, earlier)
    src = tmp_path / "bouncing_ball"
    shutil.copytree(BALL, src)
    (src / "model.c").write_text((src / "model.c").read_text() + "\n/* changed */\n")
    edited = cached_fmu(src, version, cache=cache)
    assert edited.name == "bouncing_ball.fmu" and edited.parent != earlier
    assert not needs_build(edited, src, version) and needs_build(edited, BALL, version)
    assert not earlier.exists()
