"""``powerassist analyze``: frequency-domain stability of the FSPAC loop or of your own diagram.

::

    powerassist analyze fspac --apparatus low|high [--gain K] [--vdtg v1,v2,v3,VGmax]
                              [--velocities N] [--no-validate] [--plant native|fmu|fmu3|cs] [--out DIR]
    powerassist analyze MODULE:FACTORY --break-at SYSTEM.PORT [--break-at ...]
                              [--operating-point steady|steady:solve|MODULE:FUNC] [--gain K]
                              [--hold SYSTEM.PORT ...]
                              [--out DIR]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import warnings
from pathlib import Path

from powerassist.app.cli_guard import bounded_int

DESCRIPTION = """\
Linearise a closed loop from its Drake diagram, cut it at a connection and write Bode and
Nyquist plots and margins.json.

analyze fspac: the built-in FSPAC door loop, cut at the feedback gain, at operating velocities
across [0, v3]: gain and phase margins, K_max(v), the circle criterion for the VD-TG's sector,
describing-function limit cycles, and validating non-linear simulations. Gains in N m s/rad,
velocities in rad/s. Writes bode.png, nyquist.png, gain_vs_margin.png and margins.json to
out/analyze_fspac_APPARATUS/. Wall time on a quiet 2-core machine, imports included: 5-6 s with
the simulations and 40 velocities, about 4 s with --no-validate --velocities 10 (2-4 times that
while other jobs load the cores).

analyze MODULE:FACTORY: your own diagram. FACTORY() returns a Diagram (or a DiagramBuilder);
MODULE must be importable (installed, or PYTHONPATH=. for a file in the current folder);
--break-at names the connection to cut as SYSTEM.PORT (nested systems joined with /, an input
port cuts its connection, an output port all of its connections). L is the loop transfer in
negative-feedback convention (L = -returned/injected; the diagram's own loop is gain 1), so the
gain margin is the factor by which the loop may be scaled. --operating-point steady finds the
diagram's rest by simulation with its inputs held (steady:solve: by solving for the
equilibrium; powerassist.steady_state); MODULE:FUNC names a function called as
FUNC(diagram, context) (or FUNC(diagram)) that sets the Context in place, returns it, or returns
a dict {label: Context} for several operating points; the same as open_loop(operating_point=)
takes. Default: the default Context, with unconnected inputs at zero. Continuous, discrete and
sampled-data diagrams (the exact zero-order-hold model at the sample period) and FMU systems
all work.

Stability comes first: for each operating point, whether the loop closed at the gain is stable
(its closed-loop poles), how many poles of L lie outside the stability region, and the gain
factors for which it is stable (an interval or several). Gain, phase and disk margins are
printed only where the closed loop is stable; otherwise the output says why. An L that is
identically zero (no gain acts at that operating point) is said so. Writes bode.png,
nyquist.png and margins.json (per operating point; frequencies in rad/s) to
out/analyze_FACTORY/.
"""


def add_parser(sub) -> None:
    """The ``analyze`` subcommand on the main parser's subparsers."""
    an = sub.add_parser(
        "analyze",
        help="stability of the FSPAC loop or of your own diagram cut at a connection",
        description=DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    an.add_argument(
        "target", metavar="fspac|MODULE:FACTORY", help="the built-in FSPAC loop, or your factory"
    )
    an.add_argument(
        "--out",
        type=Path,
        default=None,
        help="output folder (default: out/analyze_fspac_APPARATUS or out/analyze_FACTORY)",
    )
    an.add_argument(
        "--gain",
        type=float,
        default=None,
        help="fspac: the constant gain K (N m s/rad; default the apparatus'); "
        "your diagram: margins of K L (a factor; default 1)",
    )
    f = an.add_argument_group("fspac")
    f.add_argument(
        "--apparatus",
        choices=["low", "high"],
        help="low: linear motor (low friction); high: ballscrew (high friction)",
    )
    f.add_argument(
        "--vdtg",
        default=None,
        metavar="v1,v2,v3,VGmax",
        help="VD-TG parameters instead of the apparatus' (rad/s, rad/s, rad/s, N m s/rad)",
    )
    f.add_argument(
        "--velocities",
        type=bounded_int(1000, "each is a linearisation and, unless --no-validate, a simulation"),
        default=40,
        help="number of operating velocities, log-spaced from v1/20 to v3, plus 0, v1 and v3 (default 40)",
    )
    f.add_argument(
        "--no-validate", action="store_true", help="skip the validating non-linear simulations"
    )
    f.add_argument(
        "--plant",
        choices=["native", "fmu", "fmu3", "cs"],  # the door's kinds of `run --plant`
        default="native",
        help="door plant: native DoorPlant or the door FMU, Model Exchange FMI 2.0 (fmu) or 3.0 "
        "(fmu3), linearised through its FMI directional derivatives, or Co-Simulation at the "
        "sample period (cs), its communication step linearised by central differences",
    )
    g = an.add_argument_group("your diagram (MODULE:FACTORY)")
    g.add_argument(
        "--break-at",
        action="append",
        default=[],
        metavar="SYSTEM.PORT",
        help="the connection to cut (repeat for a MIMO loop: disk margins)",
    )
    g.add_argument(
        "--operating-point",
        default=None,
        metavar="steady|steady:solve|MODULE:FUNC",
        help="steady: the rest of the diagram by simulation, inputs held (steady:solve: by "
        "solving); MODULE:FUNC: FUNC(diagram, context) sets the Context, or returns it, or "
        "returns {label: Context} for several operating points (default: the default Context, "
        "unconnected inputs at zero)",
    )
    g.add_argument(
        "--hold",
        action="append",
        default=[],
        metavar="SYSTEM.PORT",
        help="an input held at its operating value (frozen-parameter analysis); repeatable",
    )
    an.set_defaults(func=_cmd_analyze)


def _fail(msg: str) -> int:
    print(f"powerassist analyze: {msg}", file=sys.stderr)
    return 2


def _cmd_analyze(args) -> int:
    if args.target == "fspac":
        if args.break_at or args.operating_point or args.hold:
            return _fail(
                "--break-at, --operating-point and --hold are for MODULE:FACTORY, not fspac"
            )
        if args.apparatus is None:
            return _fail("analyze fspac needs --apparatus low|high")
        return _analyze_fspac(args)
    if args.apparatus or args.vdtg:
        return _fail("--apparatus and --vdtg are for analyze fspac")
    if not args.break_at:
        return _fail(f"analyze {args.target} needs --break-at SYSTEM.PORT (the connection to cut)")
    try:
        return _analyze_factory(args)
    except (ValueError, TypeError) as err:
        return _fail(str(err))


def _analyze_fspac(args) -> int:
    import numpy as np  # lazy: `powerassist --help` does not import numpy

    from powerassist.analysis.fspac_analysis import analyze, write_analysis

    vdtg = None
    if args.vdtg is not None:
        try:
            vdtg = [float(x) for x in args.vdtg.split(",")]
        except ValueError:
            return _fail(f"--vdtg is v1,v2,v3,VGmax (four numbers); got {args.vdtg!r}")
    out = args.out or Path("out") / f"analyze_fspac_{args.apparatus}"
    t0 = time.perf_counter()
    try:
        res = analyze(
            args.apparatus,
            n_velocities=args.velocities,
            validate=not args.no_validate,
            plant="fmu_cs" if args.plant == "cs" else args.plant,  # fspac_analysis's name
            gain=args.gain,
            vdtg=vdtg,
        )
    except ValueError as err:
        return _fail(str(err))
    files = write_analysis(res, out)
    m = res.margins_json()
    print(
        f"FSPAC {args.apparatus} friction, loop broken at the feedback gain ({time.perf_counter() - t0:.1f} s):"
    )
    at = f"constant gain {res.constant_gain:g} N m s/rad at v = {res.nominal_velocity:g} rad/s"
    stable, outside = _fspac_stability(res)
    print(
        f"  {at}: closed loop {'stable' if stable else 'UNSTABLE'}; L has "
        f"{f'{outside} pole(s)' if outside else 'no pole'} outside the unit circle"
    )
    if stable:
        print(
            f"    gain margin {res.gain_margin:.4g} ({m['gain_margin_dB']:.1f} dB), phase margin "
            f"{'none (|K L| < 1)' if not np.isfinite(res.phase_margin_deg) else f'{res.phase_margin_deg:.1f} deg'}"
        )
    else:
        print(f"    closed loop unstable at {at}: margins not defined")
    active = res.velocities >= res.v1
    print(
        f"  K_max over [v1, v3] = [{res.v1:g}, {res.v3:g}] rad/s: min {np.min(res.k_max[active]):.4g} N m s/rad "
        f"(VGmax = {res.vg_max:g})"
    )
    print(
        f"  circle criterion, sector [0, {res.vg_max:g}]: {'holds' if res.circle_holds else 'does not hold'} "
        f"(certifies up to {res.circle_sector:.4g})"
    )
    print(f"  describing function: {len(res.df_intersections)} limit cycle(s) predicted")
    for k, v in res.validation.items():
        if isinstance(v, dict):
            print(f"  simulation, {k} (K = {v['gain']:.4g}): {v['verdict']}")
    print(f"  wrote {', '.join(files)} and margins.json to {out}/")
    return 0


def _fspac_stability(res) -> tuple[bool, int]:
    """``(closed loop stable at the constant gain, poles of L outside the unit circle)``."""
    import numpy as np  # lazy: `powerassist --help` does not import numpy

    from powerassist.analysis import stability as st

    L = res.loop
    stable = bool(st.loop_growth(L, res.constant_gain) < 0)
    lam = np.linalg.eigvals(np.asarray(L.A)) if L.nstates else np.zeros(0)
    return stable, int(np.sum(np.abs(lam) > 1 + 1e-9))


def _contexts(args, diagram) -> dict:
    from powerassist.analysis.loops import operating_contexts

    return operating_contexts(diagram, args.operating_point)


def _analyze_factory(args) -> int:
    import numpy as np  # lazy: `powerassist --help` does not import numpy

    from powerassist.analysis.loops import _build, load_factory, open_loop, parse_break
    from powerassist.core.plotting import pyplot, save

    t0 = time.perf_counter()
    diagram = _build(load_factory(args.target))
    gain = 1.0 if args.gain is None else float(args.gain)
    if not np.isfinite(gain) or gain <= 0:
        raise ValueError(f"--gain must be a positive factor; got {args.gain}")
    hold = [parse_break(h) for h in args.hold]
    contexts = _contexts(args, diagram)
    loops, points, verdicts = {}, [], {}
    for label, ctx in contexts.items():
        lp = open_loop(diagram, args.break_at, ctx, hold=hold)
        loops[label] = lp
        verdict = lp.stability(gain)
        verdicts[label] = verdict
        points.append(_entry(label, lp, verdict))
    name = args.target.split(":")[-1]
    out = args.out or Path("out") / f"analyze_{name}"
    out.mkdir(parents=True, exist_ok=True)
    plt = pyplot()
    import control

    first = next(iter(loops.values()))
    from powerassist.core.atomic import atomic_write_text
    from powerassist.core.results import finite_or_none

    report = {
        "diagram": diagram.get_name() or args.target,
        "factory": args.target,
        "break_at": first.at,
        "convention": "L = -(returned / injected): negative feedback, the diagram's own loop is K = 1",
        "gain": gain,
        "units": {"frequency": "rad/s", "phase": "deg", "gain": "factor on the loop"},
        "null": "no bound (inf) where a bound is meant, else not defined",
        "operating_points": points,
        "seconds": time.perf_counter() - t0,
    }
    # the numbers first: a full disk loses no margins.json to a figure
    atomic_write_text(out / "margins.json", json.dumps(finite_or_none(report), indent=2) + "\n")
    # no plot of an L that is identically zero (its Bode is empty, python-control warns)
    shown = {k: lp for k, lp in loops.items() if not verdicts[k].identically_zero}
    files = []
    if shown:
        one = next(iter(shown))
        with warnings.catch_warnings():
            # a channel of a MIMO L that is exactly zero has no log magnitude: drawn empty
            warnings.filterwarnings("ignore", "Data has no positive values", UserWarning)
            cp = control.bode_plot(
                [gain * lp.L for lp in shown.values()],
                shown[one].frequencies(),
                label=list(shown),
                display_margins=len(shown) == 1
                and verdicts[one].margins is not None
                and first.L.ninputs == 1,
                title=f"Bode of $K\\,L$ cut at {', '.join(first.at)} ($K = {gain:g}$)",
            )
        files.append(save(cp.figure, out, "bode.png"))
        if first.L.ninputs == 1:
            fig, ax = plt.subplots(figsize=(7, 6))
            for label, lp in shown.items():
                control.nyquist_response(gain * lp.L).plot(
                    ax=ax, label=label, title=f"Nyquist of $K\\,L$ ($K = {gain:g}$)"
                )
            files.append(save(fig, out, "nyquist.png"))
    print(f"{report['diagram']}: loop cut at {', '.join(first.at)} ({report['seconds']:.1f} s)")
    for label, verdict in verdicts.items():
        lines = verdict.lines()
        print(f"  {label}: {lines[0]}")
        for line in lines[1:]:
            print(f"    {line}")
    print(f"  wrote {', '.join([*files, 'margins.json'])} to {out}/")
    return 0


def _entry(label: str, lp, verdict) -> dict:
    """One operating point of margins.json: stability first, margins only where defined."""
    lam = verdict.closed_loop_poles
    entry = {
        "label": label,
        "dt_s": lp.dt,
        "states": lp.L.nstates,
        "state_names": list(lp.L.state_labels),
        "identically_zero": verdict.identically_zero,
        "closed_loop_stable": verdict.closed_loop_stable,
        "closed_loop_poles": [[float(z.real), float(z.imag)] for z in lam],
        "open_loop_poles_outside": verdict.open_loop_unstable_poles,
        "open_loop_poles_on_boundary": verdict.open_loop_boundary_poles,
        "fixed_modes": [[float(z.real), float(z.imag)] for z in verdict.fixed_modes],
        "stable_gain_ranges": [[lo, hi] for lo, hi in verdict.stable_ranges],
        "margins_not_defined": verdict.not_defined,
    }
    if lp.L.ninputs == 1 and not verdict.identically_zero:
        entry["k_max"] = verdict.k_max
        entry["open_loop_stable"] = verdict.open_loop_unstable_poles == 0 and (
            verdict.open_loop_boundary_poles == 0
        )
    m = verdict.margins
    if m is not None:
        entry.update({k: v for k, v in m.items() if k != "disk_margin"})
        dm = m["disk_margin"]
        entry["disk_margin"] = {
            "alpha": dm.disk_margin,
            "gain_factor": dm.gain_margin,
            "gain_dB": dm.gain_margin_dB,
            "phase_deg": dm.phase_margin_deg,
            "frequency_rad_s": dm.frequency,
        }
    return entry
