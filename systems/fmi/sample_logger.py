"""Record vector signals at ``start + k*h``, the first row at the start time (as fmpy's recorder).

Drake's ``LogVectorOutput(port, builder, h)`` samples at multiples of ``h`` from t = 0: a
simulation that starts at 1.3 s with ``h = 0.1`` gets its first row at 1.4 s, and a row whose
time ``k*h`` rounds below ``start + j*h`` (the FMU's communication point) holds the outputs of
the step before. :class:`SampleLogger` declares its periodic publish with offset ``start``, so
its sample times are the same floating-point numbers as the communication points of an
:class:`~powerassist.systems.fmi.fmu_co_simulation_system.FmuCoSimulationSystem` started at
``start`` with step ``h`` (Drake computes both as ``offset + k*period``). Drake publishes the
event at the start time during ``Simulator.Initialize()``, after the initialization events, and
a publish at ``t`` before the discrete and unrestricted updates at ``t``, so each row holds the
outputs at its time.

:func:`log_outputs` connects every output port of a system (``fmu_state`` left out) to one
logger.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import LeafSystem


class SampleLogger(LeafSystem):
    """Record named vector inputs every ``period`` seconds from ``start_time`` (s).

    Parameters
    ----------
    sizes : dict of str to int
        Input port names and sizes, in order.
    period : float
        Sample period h, s (> 0).
    start_time : float
        First sample time, s; samples at ``start_time + k*period``.
    stacked : bool
        One input port ``values`` of the summed size (the signals stacked in order) instead
        of one port per name.

    Notes
    -----
    The rows live in the logger (one simulation at a time, like fmpy's recorder): a sample
    at a time before the last one starts a new record (a new simulation), and a sample at
    the time last recorded replaces that row (Drake publishes the start time again when a
    simulation is re-initialised). ``ForcedPublish`` records a row now (replacing a row at the
    same time: the outputs after an event handled at a sample time).
    """

    def __init__(self, sizes: dict, period: float, start_time: float = 0.0, stacked=False):
        super().__init__()
        if not (math.isfinite(period) and period > 0):
            raise ValueError(f"SampleLogger: period must be finite and > 0 s; got {period}")
        if not math.isfinite(start_time):
            raise ValueError(f"SampleLogger: start_time must be finite; got {start_time}")
        self._names = list(sizes)
        self._sizes = [int(sizes[n]) for n in self._names]
        self._offsets = np.concatenate([[0], np.cumsum(self._sizes)]).astype(int)
        if stacked:
            self._ports = [self.DeclareVectorInputPort("values", int(self._offsets[-1]))]
        else:
            self._ports = [
                self.DeclareVectorInputPort(n, s)
                for n, s in zip(self._names, self._sizes, strict=True)
            ]
        self._times: list[float] = []
        self._rows: list[np.ndarray] = []
        self.DeclarePeriodicPublishEvent(float(period), float(start_time), self._record)
        self.DeclareForcedPublishEvent(self._record)  # ForcedPublish: record (replace) now

    def _record(self, context):
        t = float(context.get_time())
        row = np.concatenate([np.array(p.Eval(context), dtype=float) for p in self._ports])
        if self._times and t < self._times[-1]:  # a new simulation
            self._times.clear()
            self._rows.clear()
        if self._times and self._times[-1] == t:
            self._rows[-1] = row
        else:
            self._times.append(t)
            self._rows.append(row)

    def recorded(self) -> tuple[list[float], list[np.ndarray]]:
        """The live lists of times and stacked rows (not copies: a row replaced at its time is
        a new array), for reading rows while the simulation runs."""
        return self._times, self._rows

    def sample_times(self) -> np.ndarray:
        """The recorded times, s."""
        return np.array(self._times, dtype=float)

    def data(self, name: str) -> np.ndarray:
        """The recorded values of input ``name``: shape (size, number of samples)."""
        k = self._names.index(name)
        a, b = int(self._offsets[k]), int(self._offsets[k + 1])
        if not self._rows:
            return np.zeros((b - a, 0))
        return np.array(self._rows)[:, a:b].T.copy()


def log_outputs(builder, system, period: float, start_time: float = 0.0) -> SampleLogger:
    """A :class:`SampleLogger` in ``builder`` fed by every output port of ``system`` but ``fmu_state``.

    The ports are stacked by a ``Multiplexer`` into one input (one evaluation per sample);
    ``logger.data(port name)`` gives each port's rows. Sample times: ``start_time + k*period``.
    """
    from pydrake.systems.primitives import Multiplexer

    ports = [
        system.get_output_port(i)
        for i in range(system.num_output_ports())
        if system.get_output_port(i).get_name() != "fmu_state"
    ]
    logger = builder.AddSystem(
        SampleLogger({p.get_name(): p.size() for p in ports}, period, start_time, stacked=True)
    )
    logger.set_name(f"{system.get_name()} logger")
    if ports:
        mux = builder.AddSystem(Multiplexer([p.size() for p in ports]))
        for k, p in enumerate(ports):
            builder.Connect(p, mux.get_input_port(k))
        builder.Connect(mux.get_output_port(0), logger.get_input_port(0))
    return logger
