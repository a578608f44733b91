"""Our strict FMI 3.0 test FMU (tests/fmus/strict_events) through both wrappers (issue #9).

It runs on the Reference FMUs' framework, whose ``fmi3Functions.c`` refuses calls out of
order, and its ``setFloat64`` refuses the discrete-time input ``d`` outside Instantiated,
Initialization and Event Mode and the fixed parameters outside the first two. It covers what
the Reference FMUs do not in one FMU: a state event (``x`` falling through ``threshold``
resets it) and a time event (every ``period`` s, counted by the Int32 output ``ticks``), a
discrete-time input (``d``, a step at 1.2 s) and an array input (``u``, Float64[3]).
Compared with fmpy.simulate_fmu given the same input signals.
"""

from pathlib import Path

import fmpy
import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from powerassist.fmus.build import cached_source_fmu
from powerassist.systems.fmi.fmu_co_simulation_system import FmuCoSimulationSystem
from powerassist.systems.fmi.fmu_common import FmuError
from powerassist.systems.fmi.fmu_model_exchange_system import FmuModelExchangeSystem

HERE = Path(__file__).resolve().parents[2] / "fmus" / "strict_events"
U = (0.1, 0.0, -0.3)  # the array input: x' = -x + sum(u) + d
T_STEP, D = 1.2, 0.1  # the discrete input d steps from 0 to D at T_STEP
STOP, H = 2.5, 0.05


@pytest.fixture(scope="module")
def strict():
    return cached_source_fmu(HERE, "StrictEvents.fmu")  # built once per content


def _ours(system_factory, accuracy=1e-9):
    b = DiagramBuilder()
    s = b.AddSystem(system_factory())
    u = b.AddSystem(ConstantVectorSource(np.array(U)))
    d = b.AddSystem(
        TrajectorySource(PiecewisePolynomial.ZeroOrderHold([0.0, T_STEP, 10.0], [[0.0, D, D]]))
    )
    b.Connect(u.get_output_port(0), s.GetInputPort("u"))
    b.Connect(d.get_output_port(0), s.GetInputPort("d"))
    logs = {n: LogVectorOutput(s.GetOutputPort(n), b, H) for n in ("x", "ticks", "resets")}
    sim = Simulator(b.Build())
    sim.get_mutable_integrator().set_target_accuracy(accuracy)
    sim.get_mutable_context().SetAccuracy(accuracy)
    sim.Initialize()
    sim.AdvanceTo(STOP)
    out = {n: lg.FindLog(sim.get_context()) for n, lg in logs.items()}
    res = {"time": out["x"].sample_times(), **{n: o.data()[0] for n, o in out.items()}}
    res["events"] = list(getattr(s, "event_times", []))
    s.free()
    return res


def _fmpy(path, fmi_type, **kw):
    sig = np.array(
        [(0.0, U, 0.0), (T_STEP, U, 0.0), (T_STEP, U, D), (STOP, U, D)],
        dtype=[("time", float), ("u", float, (3,)), ("d", float)],
    )
    return fmpy.simulate_fmu(
        str(path), fmi_type=fmi_type, stop_time=STOP, output_interval=H, input=sig, **kw
    )


def _analytic():
    """The exact solution: x' = -x + s(t), s = sum(u) + d(t); x resets to 1 at x = 0.5.

    Returns ``(x(t) on the output grid, state-event times, input-event time, ticks at STOP)``.
    (fmpy 0.3.32's CVode loop sets the discrete input ``d`` in Continuous-Time Mode, which
    this strict FMU refuses, so Model Exchange is checked against this instead.)
    """
    s0, s1 = sum(U), sum(U) + D
    t, x, resets = 0.0, 1.0, []
    while True:
        s = s0 if t < T_STEP else s1
        if x > 0.5 and s < 0.5:
            tc = t + np.log((x - s) / (0.5 - s))
        else:
            tc = np.inf
        if t < T_STEP <= tc:  # the input event comes first
            x = s + (x - s) * np.exp(-(T_STEP - t))
            t = T_STEP
            continue
        if tc > STOP:
            break
        resets.append(tc)
        t, x = tc, 1.0
    grid = np.arange(0, STOP + 1e-9, H)

    def at(tq):
        t, x = 0.0, 1.0
        for ev in sorted([*[r for r in resets if r <= tq], *([T_STEP] if T_STEP <= tq else [])]):
            s = s0 if t < T_STEP else s1
            x = s + (x - s) * np.exp(-(ev - t))
            t = ev
            if ev in resets:
                x = 1.0
        s = s0 if t < T_STEP else s1
        return s + (x - s) * np.exp(-(tq - t))

    return grid, np.array([at(tq) for tq in grid]), np.array(resets)


def test_model_exchange_every_event_kind_matches_the_exact_solution(strict):
    ours = _ours(lambda: FmuModelExchangeSystem(strict))
    grid, x_exact, resets = _analytic()
    ticks = np.arange(0.5, STOP - 1e-9, 0.5)  # time events (not the one at STOP itself)
    want = np.sort(np.concatenate([resets, ticks, [T_STEP]]))
    ev = np.array([e for e in ours["events"] if e > 0])
    np.testing.assert_allclose(ev, want, atol=1e-6)  # state, time and input events
    assert len(resets) >= 3
    # sample times k H (Drake's publish times, numpy's arange): a few ulp of t <= 2.5, ~1e-15
    # (measured equal); 1e-12 is far below H
    np.testing.assert_allclose(ours["time"], grid, atol=1e-12)
    near = np.array([np.min(np.abs(t - resets)) for t in grid]) < 1e-6
    np.testing.assert_allclose(ours["x"][~near], x_exact[~near], atol=1e-6)
    # counts: ticks fall on grid points up to ~1e-15 of rounding; resets near a grid point
    # are masked (near); 1e-12 classifies, it compares no two computations
    n_ticks = np.array([np.sum(ticks <= t + 1e-12) for t in grid])
    n_resets = np.array([np.sum(resets <= t + 1e-12) for t in grid])
    # Int32 outputs; a sample at an event time shows the value before it (Drake publishes first)
    at_event = np.isin(np.round(grid, 9), np.round(ticks, 9))
    np.testing.assert_array_equal(ours["ticks"][~at_event], n_ticks[~at_event])
    np.testing.assert_array_equal(ours["resets"][~near], n_resets[~near])


def test_the_discrete_input_takes_effect_through_an_event_at_its_step(strict):
    ours = _ours(lambda: FmuModelExchangeSystem(strict))
    assert T_STEP in [round(e, 9) for e in ours["events"]]
    grid, x_exact, _ = _analytic()
    k = int(np.argmin(np.abs(grid - (T_STEP + H))))  # one sample after the step: d = D applied
    assert ours["x"][k] == pytest.approx(x_exact[k], abs=1e-6)


def test_co_simulation_matches_fmpy(strict):
    ours = _ours(lambda: FmuCoSimulationSystem(strict, H))
    ref = _fmpy(strict, "CoSimulation")
    n = len(ours["time"])
    # same code path: the FMU's own fixed-step doStep called with the same steps and inputs
    # (d steps at the 1.2 s communication point in both): bit-identical on any IEEE machine
    # (measured 0 in x, ticks, resets and the times)
    np.testing.assert_allclose(ours["time"], ref["time"][:n], atol=1e-12)
    for name in ("x", "ticks", "resets"):
        np.testing.assert_allclose(ours[name], ref[name][:n], rtol=0, atol=1e-9, err_msg=name)


def test_the_fmus_refusal_names_the_parameter(strict):
    # the FMU logs why it refuses; the error line quotes it with the variable's name
    with pytest.raises(FmuError, match=r"StrictEvents\.fmu: .*'period'.*period must be > 0"):
        FmuModelExchangeSystem(strict, parameters={"period": -1.0})


def test_a_calculated_variable_is_refused_as_a_start_value(strict):
    with pytest.raises(FmuError, match=r"cannot set 'der\(x\)'"):
        FmuModelExchangeSystem(strict, parameters={"der(x)": 1.0})


def test_the_strict_fmu_refuses_a_discrete_input_in_continuous_time_mode(strict):
    # what the wrapper must never do, shown on fmpy directly: the FMU answers with an error
    from fmpy import extract
    from fmpy.fmi3 import FMU3Model

    md = fmpy.read_model_description(str(strict))
    folder = extract(str(strict))
    fmu = FMU3Model(
        guid=md.guid, unzipDirectory=folder, modelIdentifier=md.modelExchange.modelIdentifier
    )
    messages = []
    fmu.instantiate(logMessage=lambda env, status, cat, msg: messages.append(msg.decode()))
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    fmu.updateDiscreteStates()
    fmu.enterContinuousTimeMode()
    with pytest.raises(Exception, match="fmi3SetFloat64"):
        fmu.setFloat64([4], [1.0])
    assert any("discrete-time input" in m for m in messages)
    fmu.freeInstance()  # after an error the FMU accepts no terminate
