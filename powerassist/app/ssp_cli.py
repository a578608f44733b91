"""``powerassist ssp info|simulate|diagram|analyze FILE.ssp|FOLDER``: systems of FMUs from SSP files.

``simulate`` runs the system as a fixed-step Jacobi co-simulation master (libcosim's
``fixed_step_algorithm``): every Co-Simulation FMU steps from t to t + h with the inputs of t,
then the outputs are read and passed on (a direct-feedthrough receiver shows its source one
step late); Model Exchange FMUs are integrated together in continuous time. The CSV has a
``time`` column and one column per output connector the SSD declares for a component,
``Component.connector`` (``System.Component.connector`` in nested systems, the top-level
system left out), one row per communication step from the start time (DefaultExperiment
``startTime``, default 0) to the stop time, both included. Default step: the
DefaultExperiment's ``osp:FixedStepAlgorithm baseStepSize``, else stop/500. ``--input CSV``:
a ``time`` column and one column per top-level input connector or unconnected FMU input
(``Component.connector``); Real inputs are interpolated linearly, Integer and Boolean ones held.
The FMUs run in a supervised child process: a segfault or abort in any of them is one line
("FMU X crashed (SIGSEGV) in fmi2DoStep at t = 1.23 s"), ``--timeout`` kills a hang; either
way the rows up to then are kept, the exit status is 1 and the temporary folder is removed.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np


def _load(args, named_ports=False):  # simulate: the Jacobi master (fast)
    from powerassist.ssp import InputTable, load_ssp

    table = InputTable.read_csv(args.input) if getattr(args, "input", None) else None
    for name in ("stop_time", "step"):
        v = getattr(args, name, None)
        if v is not None and not (np.isfinite(v) and v > 0):
            raise ValueError(f"--{name.replace('_', '-')} must be > 0 and finite; got {v}")
    return load_ssp(
        args.file,
        step=getattr(args, "step", None),
        stop_time=getattr(args, "stop_time", None),
        inputs=table,
        named_ports=named_ports,
    )


def _info(args) -> int:
    from powerassist.ssp.build import default_step
    from powerassist.ssp.flatten import flatten
    from powerassist.ssp.ssd import read_ssd

    ssd = read_ssd(args.file)
    flat = flatten(ssd)
    print(f"{Path(args.file).name}: SSP {ssd.version}, system {ssd.system.name!r}")
    stop = f"{ssd.stop_time:g} s" if ssd.stop_time is not None else "not given"
    try:
        step = f"{default_step(ssd, ssd.stop_time):g} s" + (
            " (osp:FixedStepAlgorithm)" if ssd.step is not None else " (stop/500)"
        )
    except ValueError:
        step = "not given (needs --step)"
    print(f"  default experiment: start {ssd.start_time:g} s, stop {stop}, step {step}")
    print(f"  components ({len(flat.components)}):")
    for name, c in flat.components.items():
        iface = "Co-Simulation" if c.interface == "cs" else "Model Exchange"
        tool = c.md.generationTool or "unknown tool"
        print(f"    {name}: {c.fmu.name}, FMI {c.md.fmiVersion} {iface}, {tool}")
        for var, value in c.start.items():
            print(f"      start {var} = {value}")
    print(f"  connections ({len(flat.links)} FMU-to-FMU or input links):")
    for lk in flat.links:
        src = f"{lk.src}.{lk.src_var}" if lk.src else f"(input) {lk.src_var}"
        tr = f"  [x {lk.factor:g} + {lk.offset:g}]" if lk.affine else ""
        print(f"    {src} -> {lk.dst}.{lk.dst_var} ({lk.type}){tr}")
    if flat.inputs:
        print(f"  top-level inputs: {', '.join(flat.inputs)}")
    print(f"  columns ({len(flat.columns)}): {', '.join(c for c, _, _ in flat.columns)}")
    return 0


def _simulate(args) -> int:
    import time

    from powerassist.core.supervise import row_sink
    from powerassist.ssp import simulate_ssp
    from powerassist.ssp.run import integer_columns

    t = time.perf_counter()
    _timeout(args)
    d = _load(args)
    # supervised: every row into a page the parent keeps if an FMU crashes or hangs
    sink = row_sink(
        ["time", *(name for name, _, _ in d.columns)],
        {"integer": sorted(integer_columns(d))},
    )
    res = simulate_ssp(d, args.stop_time, rows=sink)
    wall = time.perf_counter() - t
    if args.out is None or str(args.out) == "-":
        import io

        buf = io.StringIO()
        _write(res, buf)
        sys.stdout.write(buf.getvalue())
    else:
        res.write_csv(args.out)
    print(
        f"{d.get_name()}: {len(res.time)} rows, t = {res.time[0]:g} .. {res.time[-1]:g} s, step "
        f"{d.step:g} s, {len(res.columns)} columns, {wall:.2f} s wall"
        + (f"; wrote {args.out}" if args.out and str(args.out) != "-" else ""),
        file=sys.stderr,
    )
    return 0


def keep_rows(args, kept) -> str:
    """A supervised ``ssp simulate`` crashed or was killed: the rows computed up to then
    (:class:`~powerassist.core.supervise.KeptRows`) go to ``--out``, or to standard output,
    as a finished run's would; returns what the one-line message adds."""
    from powerassist.ssp.run import SspResult

    names = kept.header[1:]
    res = SspResult(
        kept.data[:, 0],
        {n: kept.data[:, i] for i, n in enumerate(names, start=1)},
        set(kept.meta.get("integer", ())),
    )
    rows = f"{len(kept)} rows up to t = {kept.end_time:.6g} s"
    if args.out is None or str(args.out) == "-":
        import io

        buf = io.StringIO()
        _write(res, buf)
        sys.stdout.write(buf.getvalue())
        sys.stdout.flush()
        return f"; {rows} kept (on standard output)"
    res.write_csv(args.out)
    return f"; {rows} kept in {args.out}"


def _timeout(args) -> float | None:
    """``--timeout`` (s), checked: > 0 and finite, or None."""
    t = getattr(args, "timeout", None)
    if t is not None and not (np.isfinite(t) and t > 0):
        raise ValueError(f"--timeout must be > 0 s and finite; got {t}")
    return t


#: how ``powerassist ssp simulate`` runs supervised (powerassist.app.cli): the supervisor
#: kills the child at --timeout (the master has no limit of its own)
SUPERVISION = {"timeout_of": _timeout, "grace": 0.0, "keep": keep_rows}


def _write(res, fh) -> None:
    names = list(res.columns)
    fh.write(",".join(["time", *names]) + "\n")
    for k, t in enumerate(res.time):
        vals = [
            str(round(float(res.columns[n][k])))
            if n in res.integer
            else repr(float(res.columns[n][k]))
            for n in names
        ]
        fh.write(",".join([repr(float(t)), *vals]) + "\n")


def _diagram(args) -> int:
    from powerassist.app.diagram_cli import diagram_dot, render

    d = _load(args, named_ports=True)  # one block per FMU, one edge per connection
    if args.out is None:
        sys.stdout.write(diagram_dot(d))
        return 0
    render(d, args.out)
    print(f"wrote {args.out}", file=sys.stderr)
    return 0


def break_point(diagram, at: str):
    """``(leaf name, port name)`` of ``Component.connector`` in an SSP diagram."""
    from powerassist.systems.fmi.fmu_common import port_name

    best = None
    for name in diagram.components:
        if at.startswith(name + ".") and (best is None or len(name) > len(best)):
            best = name
    if best is None:
        raise ValueError(
            f"--break-at {at!r}: expected Component.connector; components: {', '.join(diagram.components)}"
        )
    conn = at[len(best) + 1 :]
    comp = diagram.flat.components[best]
    if conn not in comp.element.connectors:
        raise ValueError(f"--break-at {at!r}: {best} has no connector {conn!r}")
    system = diagram.components[best]
    pname = port_name(conn)
    if not (system.HasInputPort(pname) or system.HasOutputPort(pname)):
        raise ValueError(f"--break-at {at!r}: {best}.{conn} is not connected to anything")
    return best, pname


def _analyze(args) -> int:
    import powerassist

    d = _load(args, named_ports=True)  # one Drake connection per SSP connection: cut-able
    leaf, port = break_point(d, args.break_at)
    ol = powerassist.open_loop(d, at=(leaf, port))
    print(
        f"{d.get_name()}: loop cut at {args.break_at} ({ol.L.nstates} states, "
        + (f"discrete at {ol.dt:g} s" if ol.dt else "continuous")
        + ")"
    )
    res = ol.stability(1.0)
    for line in res.lines():
        print(f"  {line}")
    return 0


def add_parser(sub) -> None:
    """Register ``ssp info|simulate|diagram|analyze`` on the CLI's subparsers."""
    s = sub.add_parser(
        "ssp", help="systems of FMUs from SSP 1.0/2.0 files: info, simulate, diagram, analyze"
    )
    ss = s.add_subparsers(dest="ssp_command", required=True, metavar="ACTION")

    def file_arg(p):
        p.add_argument(
            "file",
            type=Path,
            metavar="FILE.ssp|FOLDER",
            help="an .ssp, its unpacked folder (with SystemStructure.ssd) or an .ssd",
        )

    def run_args(p, stop=True):
        if stop:
            p.add_argument(
                "--stop-time",
                type=float,
                default=None,
                help="s (default: the DefaultExperiment's stopTime)",
            )
        p.add_argument(
            "--step",
            type=float,
            default=None,
            help="communication step, s (default: the DefaultExperiment's osp:FixedStepAlgorithm baseStepSize, else stop/500)",
        )
        p.add_argument(
            "--input",
            type=Path,
            default=None,
            help="CSV: time and one column per top-level input or Component.connector",
        )

    i = ss.add_parser("info", help="components, interfaces, start values, connections, columns")
    file_arg(i)
    i.set_defaults(func=_info)
    sim = ss.add_parser(
        "simulate",
        help="run the system (fixed-step Jacobi) and write the CSV",
        description=__doc__.split("\n\n", 1)[1],
    )
    file_arg(sim)
    run_args(sim)
    sim.add_argument(
        "--out",
        type=Path,
        default=None,
        help="CSV file (default: standard output). If an FMU crashes or hangs past --timeout, "
        "the rows up to then are written (here or to standard output) and the exit status is 1",
    )
    sim.add_argument(
        "--timeout",
        type=float,
        default=None,
        help="wall-clock limit, s (default: none): the run, a hang inside an FMU call "
        "included, is killed at the limit, with one line naming the FMU, the call and the time",
    )
    sim.set_defaults(func=_simulate)
    dg = ss.add_parser(
        "diagram", help="the Drake diagram of the system (Graphviz; svg/png need dot)"
    )
    file_arg(dg)
    run_args(dg, stop=False)
    dg.add_argument(
        "--out",
        type=Path,
        default=None,
        help=".svg, .png or .dot (default: Graphviz text on standard output)",
    )
    dg.set_defaults(func=_diagram)
    an = ss.add_parser(
        "analyze",
        help="loop transfer and margins of the system cut at a connector",
        description="Linearise the system of FMUs at its start (Co-Simulation FMUs: one communication step by "
        "central differences, as powerassist.linearize does) with the connection at --break-at cut, and print "
        "the loop's stability, gain range and margins (powerassist.open_loop).",
    )
    file_arg(an)
    run_args(an, stop=False)
    an.add_argument(
        "--break-at",
        required=True,
        metavar="Component.connector",
        help="the connector whose connection is cut",
    )
    an.set_defaults(func=_analyze)
