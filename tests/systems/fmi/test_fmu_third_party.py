"""FMUs that no one here wrote (issue #5 sec. 5): exported by pythonfmu (FMI 2.0) and pythonfmu3 (FMI 3.0).

The exporters are third-party tools from PyPI (test extra); their C++ FMI layers, not ours,
answer every FMI call. The models are the Modelica Association's Reference FMUs' equations
(VanDerPol, Dahlquist), built at test time from tests/fmus/third_party/. Each run is compared
with fmpy.simulate_fmu: Co-Simulation at the same communication step (identical), Model
Exchange with the same explicit-Euler step (identical to round-off) and with error-controlled
integrators on both sides (CVode vs Drake's RK3, both tight).
"""

from pathlib import Path

import fmpy
import numpy as np
import pytest
from pydrake.systems.analysis import ResetIntegratorFromFlags, Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

from powerassist.systems.fmi.fmu_co_simulation_system import FmuCoSimulationSystem
from powerassist.systems.fmi.fmu_model_exchange_system import FmuModelExchangeSystem

HERE = Path(__file__).resolve().parents[2] / "fmus" / "third_party"


@pytest.fixture(scope="module")
def vanderpol(tmp_path_factory):
    from pythonfmu3 import FmuBuilder

    return FmuBuilder.build_FMU(HERE / "VanDerPol.py", dest=tmp_path_factory.mktemp("fmi3"))


@pytest.fixture(scope="module")
def dahlquist(tmp_path_factory):
    from pythonfmu import FmuBuilder

    return FmuBuilder.build_FMU(HERE / "Dahlquist.py", dest=tmp_path_factory.mktemp("fmi2"))


def _run(system, port, t_end, period, accuracy=None, euler_step=None):
    b = DiagramBuilder()
    s = b.AddSystem(system)
    log = LogVectorOutput(s.GetOutputPort(port), b, period)
    d = b.Build()
    sim = Simulator(d)
    if euler_step is not None:
        integ = ResetIntegratorFromFlags(sim, "explicit_euler", euler_step)
        integ.set_fixed_step_mode(True)
    else:
        sim.get_mutable_integrator().set_target_accuracy(accuracy)
    sim.Initialize()
    sim.AdvanceTo(t_end)
    lg = log.FindLog(sim.get_context())
    return lg.sample_times(), lg.data()[0]


def test_the_fmus_are_third_party_exports(vanderpol, dahlquist):
    for path, version, tool in ((vanderpol, "3.0", "PythonFMU3"), (dahlquist, "2.0", "PythonFMU")):
        md = fmpy.read_model_description(str(path))
        assert md.fmiVersion == version and md.generationTool.startswith(tool)


def test_vanderpol_fmi3_model_exchange_matches_fmpy(vanderpol):
    # error-controlled on both sides
    t, x = _run(FmuModelExchangeSystem(vanderpol, outputs=["x0"]), "x0", 5.0, 0.01, accuracy=1e-9)
    ref = fmpy.simulate_fmu(
        str(vanderpol),
        fmi_type="ModelExchange",
        stop_time=5.0,
        output_interval=0.01,
        relative_tolerance=1e-10,
    )
    np.testing.assert_allclose(np.interp(ref["time"], t, x), ref["x0"], atol=1e-6)
    # the same solver settings: explicit Euler at 10 ms on both sides (fmpy's Euler steps at
    # the output interval)
    t, x = _run(FmuModelExchangeSystem(vanderpol, outputs=["x0"]), "x0", 2.0, 0.01, euler_step=0.01)
    ref = fmpy.simulate_fmu(
        str(vanderpol),
        fmi_type="ModelExchange",
        solver="Euler",
        step_size=0.01,
        stop_time=2.0,
        output_interval=0.01,
    )
    # same code path: x + h f(x) with the same f (the FMU's) and h on both sides: bit-identical
    # on any IEEE machine (measured 0); VanDerPol is autonomous, so time rounding cannot enter
    np.testing.assert_allclose(np.interp(ref["time"], t, x), ref["x0"], rtol=0, atol=1e-9)


def test_vanderpol_fmi3_parameter_by_name(vanderpol):
    a = _run(FmuModelExchangeSystem(vanderpol, outputs=["x0"]), "x0", 8.0, 0.01, accuracy=1e-8)
    b = _run(
        FmuModelExchangeSystem(vanderpol, outputs=["x0"], parameters={"mu": 3.0}),
        "x0",
        8.0,
        0.01,
        accuracy=1e-8,
    )
    ref = fmpy.simulate_fmu(
        str(vanderpol),
        fmi_type="ModelExchange",
        stop_time=8.0,
        output_interval=0.01,
        relative_tolerance=1e-10,
        start_values={"mu": 3.0},
    )
    np.testing.assert_allclose(np.interp(ref["time"], *b), ref["x0"], atol=1e-5)
    assert np.max(np.abs(a[1] - np.interp(a[0], *b))) > 0.5  # mu changes the limit cycle


def test_vanderpol_fmi3_co_simulation_matches_fmpy(vanderpol):
    t, x = _run(
        FmuCoSimulationSystem(vanderpol, 0.01, outputs=["x0"]), "x0", 3.0, 0.01, accuracy=1e-8
    )
    ref = fmpy.simulate_fmu(
        str(vanderpol), fmi_type="CoSimulation", stop_time=3.0, output_interval=0.01
    )
    n = min(len(t), len(ref["time"]))
    # issue #20 audit: the FMU's own Euler doStep on both sides, but fmpy passes the step as
    # (n + 1) h - t, off h by <= ulp(t) = 4.4e-16 (t < 4 s): over 300 steps a time shift
    # along the orbit <= 1.3e-13 s, times |x0'| <= 2.7: <= 3.6e-13 (measured 1.3e-15)
    np.testing.assert_allclose(t[:n], ref["time"][:n], atol=1e-12)
    np.testing.assert_allclose(x[:n], ref["x0"][:n], rtol=0, atol=1e-12)


def test_dahlquist_fmi2_co_simulation_matches_fmpy(dahlquist):
    t, x = _run(
        FmuCoSimulationSystem(dahlquist, 0.1, parameters={"k": 2.0}), "x", 1.0, 0.1, accuracy=1e-8
    )
    ref = fmpy.simulate_fmu(
        str(dahlquist),
        fmi_type="CoSimulation",
        stop_time=1.0,
        output_interval=0.1,
        start_values={"k": 2.0},
    )
    n = min(len(t), len(ref["time"]))
    # as above: 10 steps, step sizes within ulp(1) = 2.2e-16, |x'| <= 2: <= 4.4e-15
    np.testing.assert_allclose(x[:n], ref["x"][:n], rtol=0, atol=1e-12)
    assert x[5] == pytest.approx(0.8**5)  # explicit Euler: x_n = (1 - k h)^n
