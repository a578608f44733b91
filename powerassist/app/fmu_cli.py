"""``powerassist fmu info|simulate``: inspect an FMU and run it inside a Drake diagram."""

from __future__ import annotations

import csv
import sys
from pathlib import Path

import numpy as np


def fmu_info(path: Path) -> str:
    """Interfaces, variables (causality, units), default experiment and capabilities, as text."""
    from powerassist.systems.fmi.fmu_model_exchange_system import open_model_description

    md = open_model_description(path)
    lines = [f"{Path(path).name}: {md.modelName} (FMI {md.fmiVersion}), GUID {md.guid}"]
    if md.description:
        lines.append(f"  {md.description}")
    from powerassist.systems.fmi.fmu_model_exchange_system import interface_attributes

    for label, tag, itf in (
        ("Model Exchange", "ModelExchange", md.modelExchange),
        ("Co-Simulation", "CoSimulation", md.coSimulation),
    ):
        if itf is None:
            continue
        # the flags from the XML ourselves (fmpy misreads FMI 3.0's providesDirectionalDerivatives)
        flags = interface_attributes(Path(path), tag)
        caps = [k for k, v in flags.items() if k != "modelIdentifier" and v.lower() == "true"]
        lines.append(
            f"  {label}: modelIdentifier {itf.modelIdentifier}; {', '.join(caps) or 'no optional capabilities'}"
        )
    lines.append(
        f"  continuous states: {md.numberOfContinuousStates}, event indicators: {md.numberOfEventIndicators}"
    )
    de = md.defaultExperiment
    if de is not None:
        lines.append(
            f"  default experiment: start {de.startTime}, stop {de.stopTime}, tolerance {de.tolerance}, step {de.stepSize}"
        )
    lines.append(f"  {'variable':<24} {'causality':<12} {'variability':<12} {'unit':<8} start")
    for v in md.modelVariables:
        unit = v.unit or (v.declaredType.unit if v.declaredType is not None else "") or ""
        lines.append(
            f"  {v.name:<24} {v.causality:<12} {v.variability:<12} {unit:<8} {v.start if v.start is not None else ''}"
        )
    return "\n".join(lines)


def fmu_simulate(
    path: Path,
    interface: str = "me",
    stop_time: float | None = None,
    step: float | None = None,
    start: dict | None = None,
    out: Path | None = None,
    mcap: Path | None = None,
):
    """Simulate the FMU in a Drake diagram; return ``{"time": ..., output: ...}``.

    ``start`` sets parameters and start values by name; an input named there is held at that
    value (other inputs at their start value, or 0).

    Writes the time and outputs as CSV to ``out`` and as an MCAP log (one JSON-schema channel
    ``/fmu/outputs`` of named fields) to ``mcap`` when given.
    """
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

    from powerassist.systems.fmi.fmu_co_simulation_system import FmuCoSimulationSystem
    from powerassist.systems.fmi.fmu_model_exchange_system import (
        FmuModelExchangeSystem,
        open_model_description,
        port_name,
    )

    md = open_model_description(path)
    de = md.defaultExperiment
    stop = (
        stop_time
        if stop_time is not None
        else float(de.stopTime)
        if de is not None and de.stopTime
        else 1.0
    )
    h = (
        step
        if step is not None
        else (float(de.stepSize) if de is not None and de.stepSize else stop / 500)
    )
    start = dict(start or {})
    inputs = {v.name: v for v in md.modelVariables if v.causality == "input"}
    # inputs are held constant: at their --start value, else the FMU's start value, else 0
    held = {
        n: float(start.pop(n, v.start if v.start is not None else 0.0)) for n, v in inputs.items()
    }
    b = DiagramBuilder()
    if interface == "me":
        s = b.AddSystem(FmuModelExchangeSystem(path, parameters=start or None))
    elif interface == "cs":
        s = b.AddSystem(FmuCoSimulationSystem(path, h, parameters=start or None))
    else:
        raise ValueError(f"interface must be 'me' or 'cs'; got {interface!r}")
    for n, value in held.items():
        src = b.AddSystem(ConstantVectorSource([value]))
        b.Connect(src.get_output_port(0), s.GetInputPort(port_name(n)))
    names = [
        s.get_output_port(i).get_name()
        for i in range(s.num_output_ports())
        if s.get_output_port(i).size() == 1
    ]
    logs = {n: LogVectorOutput(s.GetOutputPort(n), b, h) for n in names}
    d = b.Build()
    sim = Simulator(d)
    tol = float(de.tolerance) if de is not None and de.tolerance else 1e-6
    sim.get_mutable_integrator().set_target_accuracy(tol)
    sim.get_mutable_context().SetAccuracy(tol)
    sim.Initialize()
    sim.AdvanceTo(stop)
    res = {"time": None}
    for n, lg in logs.items():
        log = lg.FindLog(sim.get_context())
        res["time"] = log.sample_times()
        res[n] = log.data()[0]
    s.free()
    if res["time"] is None:
        res["time"] = np.array([0.0, stop])
    if mcap is not None:
        from powerassist.core.logs import McapLog

        names_out = [k for k in res if k != "time"]
        with McapLog(mcap) as log:
            log.channel("/fmu/outputs", names_out)
            for k, t in enumerate(res["time"]):
                log.write("/fmu/outputs", float(t), [res[n][k] for n in names_out])
    if out is not None:
        Path(out).parent.mkdir(parents=True, exist_ok=True)
        with open(out, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(list(res))
            for row in zip(*res.values(), strict=True):
                w.writerow([repr(float(x)) for x in row])
    return res


def add_parser(sub) -> None:
    """Register ``fmu info`` and ``fmu simulate`` on the CLI's subparsers."""
    f = sub.add_parser(
        "fmu", help="inspect an FMU or run it inside a Drake diagram (FMI 2.0 and 3.0)"
    )
    fs = f.add_subparsers(dest="fmu_command", required=True, metavar="ACTION")
    i = fs.add_parser(
        "info", help="interfaces, variables (causality, units), default experiment, capabilities"
    )
    i.add_argument("fmu", type=Path)
    i.set_defaults(func=_info_cmd)
    s = fs.add_parser(
        "simulate", help="run the FMU in a Drake diagram and write time and outputs as CSV"
    )
    s.add_argument("fmu", type=Path)
    s.add_argument(
        "--interface",
        choices=["me", "cs"],
        default="me",
        help="Model Exchange (default) or Co-Simulation",
    )
    s.add_argument(
        "--stop-time", type=float, default=None, help="s (default: the FMU's default experiment)"
    )
    s.add_argument("--step", type=float, default=None, help="output and communication step, s")
    s.add_argument(
        "--start",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="a parameter, start value or (held constant) input value, repeatable",
    )
    s.add_argument("--out", type=Path, default=None, help="CSV file (default: print a summary)")
    s.add_argument(
        "--mcap", type=Path, default=None, help="also write the outputs as an MCAP log (Foxglove)"
    )
    s.set_defaults(func=_simulate_cmd)


def _simulate_cmd(args) -> int:
    start = {}
    for item in args.start:
        name, sep, value = item.partition("=")
        if not sep:
            print(
                f"powerassist fmu simulate: --start expects NAME=VALUE; got {item!r}",
                file=sys.stderr,
            )
            return 2
        start[name] = float(value)
    from powerassist.systems.fmi.fmu_model_exchange_system import FmuError

    try:
        res = fmu_simulate(
            args.fmu, args.interface, args.stop_time, args.step, start or None, args.out, args.mcap
        )
    except (FmuError, ValueError, FileNotFoundError, RuntimeError) as err:
        print(f"powerassist fmu simulate: {err}", file=sys.stderr)
        return 2
    outs = [k for k in res if k != "time"]
    print(
        f"{args.fmu.name}: simulated to {res['time'][-1]:g} s ({args.interface}), outputs: {', '.join(outs) or 'none'}"
    )
    for k in outs:
        print(f"  {k}: final {res[k][-1]:.6g}, min {np.min(res[k]):.6g}, max {np.max(res[k]):.6g}")
    for f in (args.out, args.mcap):
        if f:
            print(f"  wrote {f}")
    return 0


def _info_cmd(args) -> int:
    from powerassist.systems.fmi.fmu_model_exchange_system import FmuError

    try:
        print(fmu_info(args.fmu))
    except (FmuError, FileNotFoundError) as err:
        print(f"powerassist fmu info: {err}", file=sys.stderr)
        return 2
    return 0
