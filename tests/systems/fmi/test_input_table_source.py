"""InputTableSource and read_input_table: fmpy's Input rules at hand-computed points."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from powerassist.fmus import reference
from powerassist.systems.fmi.fmu_common import open_model_description
from powerassist.systems.fmi.input_table_source import (
    InputTableSource,
    interpolate,
    read_input_table,
)
from powerassist.systems.fmi.sample_logger import SampleLogger

TIME = np.array([0.0, 1.0, 1.0, 3.0])
VALUES = np.array([[0.0], [2.0], [5.0], [1.0]])


@pytest.mark.parametrize(
    ("t", "continuous", "after_event", "want"),
    [
        (-1.0, True, True, 0.0),  # before the first row: the first row
        (0.5, True, True, 1.0),  # linear
        (1.0, True, True, 5.0),  # at a step: the later row from that time on
        (1.0, True, False, 2.0),  # ... and just before it
        (2.0, True, True, 3.0),
        (9.0, True, True, 1.0),  # after the last row: the last
        (0.5, False, True, 0.0),  # discrete: held
        (1.0, False, True, 5.0),
        (1.0, False, False, 0.0),  # fmpy's Input without after_event: the row before
        (2.5, False, True, 5.0),
    ],
)
def test_interpolate_follows_fmpy(t, continuous, after_event, want):
    got = interpolate(TIME, VALUES, t, continuous, after_event=after_event)
    # exact: interpolation between small integers at integer and half times
    assert got[0] == pytest.approx(want, abs=1e-15)


def test_source_ports_breaks_and_an_error_controlled_run(tmp_path):
    path = reference.need("3.0", "Feedthrough.fmu")
    md = open_model_description(path)
    csv = tmp_path / "in.csv"
    csv.write_text(
        "time,Float64_continuous_input,Int32_input\n0,0,1\n0.25,1,1\n0.25,3,2\n0.5,3,2\n"
    )
    t, cols = read_input_table(csv, md, path.name)
    assert list(cols) == ["Float64_continuous_input", "Int32_input"]
    b = DiagramBuilder()
    src = b.AddSystem(InputTableSource(md, t, cols))
    assert src.num_output_ports() == 2 and src.continuous == {
        "Float64_continuous_input": True,
        "Int32_input": False,
    }
    np.testing.assert_array_equal(src.break_times, [0.25])  # the step and the change
    # a logger at 5 ms: its sample 50 x 0.005 is exactly the break time 0.25 s, where a
    # witness that reaches zero at a step's end made Drake abort before
    log = b.AddSystem(SampleLogger({"u": 1, "k": 1}, 0.005))
    b.Connect(src.get_output_port(0), log.GetInputPort("u"))
    b.Connect(src.get_output_port(1), log.GetInputPort("k"))
    sim = Simulator(b.Build())
    sim.get_mutable_context().SetAccuracy(1e-6)
    sim.Initialize()
    sim.AdvanceTo(0.5)
    times = log.sample_times()
    assert times[0] == 0.0 and len(times) == 101
    k = int(np.flatnonzero(times == 0.25)[0])
    assert log.data("u")[0][k] == 3.0 and log.data("k")[0][k] == 2.0  # after the step
    # the ramp at 49 x 0.005 = 0.245 s: a few ulp of t (and of 0.98)
    assert log.data("u")[0][k - 1] == pytest.approx(0.98, abs=1e-12)


def test_array_columns_and_refusals(tmp_path):
    path = reference.need("3.0", "StateSpace.fmu")
    md = open_model_description(path)
    u = next(v for v in md.modelVariables if v.causality == "input")
    size = int(np.prod(u.shape or (1,)))
    csv = tmp_path / "u.csv"
    header = ",".join(["time", *[f"{u.name}[{i}]" for i in range(size)]])
    csv.write_text(header + "\n0," + ",".join(["1"] * size) + "\n")
    _, cols = read_input_table(csv, md, path.name)
    assert size == 3 and cols[u.name].shape == (1, size)  # StateSpace's u: 3 elements
    csv.write_text(f"time,{u.name}[0]\n0,1\n")
    with pytest.raises(ValueError, match="needs one column per element"):
        read_input_table(csv, md, path.name)
