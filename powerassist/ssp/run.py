"""Simulating an SSP diagram at its communication points and writing the CSV.

One row per communication step from the start time to the stop time, both included: row
``k`` at ``t0 + k h`` holds every column's value after the Simulator has advanced to that
time, i.e. the outputs read right after the ``doStep`` that ended there (Model Exchange
outputs at that time). Columns: ``time``, then ``Component.connector`` for every output
connector the SSD declares for a component (:mod:`powerassist.ssp.flatten`).
"""

from __future__ import annotations

import math
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from powerassist.ssp.ssd import SspError


@dataclass
class SspResult:
    time: np.ndarray  # s
    columns: dict  # name -> values
    integer: set  # names of the Integer/Boolean columns

    def write_csv(self, path) -> Path:
        """Write ``time`` and the columns to ``path`` atomically (a temporary file, then rename)."""
        path = Path(path)
        names = list(self.columns)
        lines = [",".join(["time", *names])]
        data = [self.columns[n] for n in names]
        fmt = [(lambda v: str(round(v))) if n in self.integer else repr for n in names]
        for k, t in enumerate(self.time):
            lines.append(
                ",".join(
                    [repr(float(t)), *(f(float(col[k])) for f, col in zip(fmt, data, strict=True))]
                )
            )
        text = "\n".join(lines) + "\n"
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
        try:
            with os.fdopen(fd, "w") as fh:
                fh.write(text)
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        return path


def communication_times(t0: float, stop: float, h: float) -> np.ndarray:
    """``t0 + k h`` for k = 0..n, the last within 1e-6 h of ``stop`` or before it."""
    n = math.floor((stop - t0) / h + 1e-6)
    if n < 0:
        raise SspError(f"the stop time {stop:g} s is before the start time {t0:g} s")
    t = t0 + np.arange(n + 1) * h
    # rounded to 1e-12 s where that is within round-off of t0 + k h (libcosim counts integer
    # nanoseconds): 0.03 is printed, not 0.030000000000000002
    r = np.round(t, 12)
    return np.where(np.abs(r - t) < 1e-9 * h, r, t)


def _row_reader(diagram, ctx):
    """``read(row)`` filling one row of columns from the root Context ``ctx``.

    Co-Simulation columns come straight from the FMU system's discrete state (the outputs
    read after the last ``doStep``), others from their output ports.
    """
    from powerassist.ssp.jacobi_master import JacobiMasterSystem
    from powerassist.systems.fmi.fmu_co_simulation_system import FmuCoSimulationSystem

    direct, ports = {}, []
    for i, (_, system, port) in enumerate(diagram.columns):
        if isinstance(system, JacobiMasterSystem):
            _, comp, var = diagram.flat.columns[i]
            sub = system.GetMyContextFromRoot(ctx)
            entry = direct.setdefault(id(system), (sub, system._Y, [], []))
            entry[2].append(i)
            entry[3].append(system.output_offset(comp, var))
        elif isinstance(system, FmuCoSimulationSystem) and system._y is not None:
            var = diagram.flat.columns[i][2]
            k = dict(system._output_offsets())[var]
            sub = system.GetMyContextFromRoot(ctx)
            entry = direct.setdefault(id(system), (sub, system._y, [], []))
            entry[2].append(i)
            entry[3].append(k)
        else:
            ports.append((i, system.GetOutputPort(port), system.GetMyContextFromRoot(ctx)))
    groups = [(sub, y, np.array(cols), np.array(idx)) for sub, y, cols, idx in direct.values()]

    def read(row):
        for sub, y, cols, idx in groups:
            row[cols] = sub.get_discrete_state(y).get_value()[idx]
        for i, port, sub in ports:
            row[i] = port.Eval(sub)[0]

    return read


def integer_columns(diagram) -> set:
    """The names of the diagram's Integer and Boolean columns (written as integers)."""
    integer = set()
    for name, comp, var in diagram.flat.columns:
        md = diagram.flat.components[comp].md
        v = {x.name: x for x in md.modelVariables}[var]
        if v.type not in ("Real", "Float64", "Float32"):
            integer.add(name)
    return integer


def simulate_ssp(
    diagram, stop_time: float | None = None, *, accuracy: float | None = None, rows=None
) -> SspResult:
    """Run an :class:`~powerassist.ssp.build.SspDiagram` from its start to ``stop_time`` (s).

    ``accuracy``: the integrator's target accuracy where Model Exchange FMUs are integrated.
    ``rows``: an object whose ``put(k, t, values)`` gets each row as soon as it is computed
    (a supervised child's :func:`powerassist.core.supervise.row_sink`: kept if an FMU crashes).
    """
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import EventStatus

    stop = stop_time if stop_time is not None else diagram.stop_time
    if stop is None:
        raise SspError("no stop time: the SSD's DefaultExperiment has none; give a stop time")
    if not np.isfinite(stop):
        raise SspError(f"the stop time must be finite; got {stop}")
    t0, h = diagram.start_time, diagram.step
    for i in range(diagram.num_input_ports()):
        name = diagram.get_input_port(i).get_name()
        raise SspError(
            f"the top-level input connector {name!r} has no value: give it in an input table"
        )
    times = communication_times(t0, float(stop), h)
    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    ctx.SetTime(t0)
    if accuracy is not None:
        sim.get_mutable_integrator().set_target_accuracy(accuracy)
        ctx.SetAccuracy(accuracy)
    sim.Initialize()
    master = getattr(diagram, "master", None)
    cols = diagram.flat.columns
    if master is not None and all(c in master._members for _, c, _ in cols):
        # every column is a Co-Simulation output: the master records Y after each step, and
        # one AdvanceTo runs the whole experiment (Drake's per-call setup paid once)
        idx = np.array([master.output_offset(c, v) for _, c, v in cols], dtype=int)
        sub = master.GetMyContextFromRoot(ctx)
        rows0 = [sub.get_discrete_state(master._Y).get_value()[idx].copy()]
        master.record = []
        if rows is not None:
            rows.put(0, times[0], rows0[0])
            sent = [0]
            rec_now = master.record

            def monitor(_ctx):  # each step's outputs into ``rows`` before the next doStep
                n = min(len(rec_now), len(times) - 1)
                for j in range(sent[0], n):
                    rows.put(j + 1, times[j + 1], rec_now[j][idx])
                sent[0] = n
                return EventStatus.Succeeded()

            sim.set_monitor(monitor)
        try:
            sim.AdvanceTo(float(t0 + (len(times) - 1) * h))
            rec = master.record
        finally:
            master.record = None
        if len(rec) != len(times) - 1:
            raise SspError(
                f"the co-simulation stopped at t = {float(sub.get_time()):g} s, before {stop:g} s"
                + (
                    f" (FMU termination at {master.terminated_at:g} s)"
                    if master.terminated_at
                    else ""
                )
            )
        out = np.vstack([rows0[0], np.asarray(rec)[:, idx]]) if rec else np.array(rows0)
    else:
        read = _row_reader(diagram, ctx)
        out = np.empty((len(times), len(diagram.columns)))
        read(out[0])
        if rows is not None:
            rows.put(0, times[0], out[0])
        for k in range(1, len(times)):
            sim.AdvanceTo(t0 + k * h)
            read(out[k])
            if rows is not None:
                rows.put(k, times[k], out[k])
    names = [name for name, _, _ in diagram.columns]
    return SspResult(times, {n: out[:, i] for i, n in enumerate(names)}, integer_columns(diagram))
