"""FmuModelExchangeCvodeSystem: structure, dynamics at hand-computed points, inputs, rewinds."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from powerassist.fmus import reference
from powerassist.systems.fmi.fmu_common import open_model_description
from powerassist.systems.fmi.fmu_model_exchange_cvode_system import (
    FmuModelExchangeCvodeSystem,
)
from powerassist.systems.fmi.input_table_source import InputTableSource
from powerassist.systems.fmi.sample_logger import log_outputs


def _run(system, t_end, h, t0=0.0, sources=()):
    b = DiagramBuilder()
    s = b.AddSystem(system)
    for port, src in sources:
        b.AddSystem(src)
        b.Connect(src.get_output_port(0) if isinstance(port, str) else port, s.GetInputPort(port))
    log = log_outputs(b, s, h, t0)
    sim = Simulator(b.Build())
    sim.get_mutable_context().SetTime(t0)
    sim.Initialize()
    sim.AdvanceTo(t_end)
    return sim, log


def test_structure_and_dahlquist_against_exp():
    path = reference.need("3.0", "Dahlquist.fmu")
    s = FmuModelExchangeCvodeSystem(path, 0.1, relative_tolerance=1e-8)
    try:
        assert s.num_input_ports() == 0
        assert [s.get_output_port(i).get_name() for i in range(s.num_output_ports())] == ["x"]
        ctx = s.CreateDefaultContext()
        assert ctx.num_continuous_states() == 0 and ctx.num_discrete_state_groups() == 1
        _, log = _run(s, 2.0, 0.1)
        t = log.sample_times()
        # sample times k 0.1: a few ulp of t <= 2 (~1e-15)
        np.testing.assert_allclose(t, 0.1 * np.arange(21), rtol=0, atol=1e-12)
        # x' = -k x, k = 1, x(0) = 1 (the FMU's readme). CVODE bounds the local error per
        # step by rtol (1e-8); the global error sums them over the ~100 steps to 2 s: 1e-6
        # (measured 8e-7 of |x|)
        np.testing.assert_allclose(log.data("x")[0], np.exp(-t), rtol=1e-6, atol=0)
        assert s.event_times == []
    finally:
        s.free()


def test_inputs_from_ports_held_over_a_step_and_discrete_changes_are_events():
    path = reference.need("3.0", "Feedthrough.fmu")
    md = open_model_description(path)
    table = InputTableSource(
        md,
        np.array([0.0, 0.3, 0.3, 1.0]),
        {"Float64_discrete_input": np.array([1.0, 1.0, 2.0, 2.0])},
        witness=False,
    )
    cont = ConstantVectorSource([1.5])
    s = FmuModelExchangeCvodeSystem(path, 0.1)
    try:
        b = DiagramBuilder()
        b.AddSystem(s)
        b.AddSystem(table)
        b.AddSystem(cont)
        b.Connect(cont.get_output_port(0), s.GetInputPort("Float64_continuous_input"))
        b.Connect(table.get_output_port(0), s.GetInputPort("Float64_discrete_input"))
        log = log_outputs(b, s, 0.1)
        d = b.Build()
        sim = Simulator(d)
        for i in range(s.num_input_ports()):
            port = s.get_input_port(i)
            if port.get_name() not in ("Float64_continuous_input", "Float64_discrete_input"):
                sys_ctx = s.GetMyMutableContextFromRoot(sim.get_mutable_context())
                port.FixValue(sys_ctx, np.ones(port.size()))  # the others at 1 (legal for all)
        sim.Initialize()
        sim.AdvanceTo(0.6)
        t = log.sample_times()
        out = log.data("Float64_discrete_output")[0]
        # the initial outputs already see the inputs (Initialization Mode)
        assert log.data("Float64_continuous_output")[0][0] == 1.5 and out[0] == 1.0
        # the change at 0.3 s is applied (an event) at the start of the step 0.3 -> 0.4: the
        # row at 0.4 s is the first to show it (a row holds the end of the step before it)
        k = int(np.argmin(np.abs(t - 0.4)))
        assert out[k - 1] == 1.0 and out[k] == 2.0
        assert s.event_times == [pytest.approx(0.3)]
    finally:
        s.free()


def test_initialize_again_restarts_the_fmu_at_the_contexts_time():
    path = reference.need("2.0", "Dahlquist.fmu")
    s = FmuModelExchangeCvodeSystem(path, 0.1)
    try:
        sim, log = _run(s, 0.5, 0.1)
        first = log.data("x")[0].copy()
        ctx = sim.get_mutable_context()
        ctx.SetTime(0.0)
        sim.Initialize()
        sim.AdvanceTo(0.5)
        np.testing.assert_array_equal(log.data("x")[0], first)  # identical again
        ctx.SetTime(0.2)  # as FmuModelExchangeSystem: initialised at the Context's time
        sim.Initialize()
        sim.AdvanceTo(0.5)
        assert log.sample_times()[0] == pytest.approx(0.2) and log.data("x")[0][0] == 1.0
        # shifted: Dahlquist is autonomous, so the run from 0.2 s takes the same steps; only the
        # times' roundings differ (ulp(0.3) / h ~ 1e-14 relative in the steps and the output
        # interpolation): ~1e-15 of x; rtol 1e-12 leaves >= 100x
        np.testing.assert_allclose(log.data("x")[0][1], first[1], rtol=1e-12)
    finally:
        s.free()
