"""The ``powerassist`` command line.

::

    powerassist studies                       list the studies and what they reproduce
    powerassist run STUDY|all [--quick] [--out DIR]
    powerassist report [--out DIR]            REPORT.md and report.html from DIR/*/results.json
    powerassist analyze fspac --apparatus low|high [--gain K] [--vdtg v1,v2,v3,VGmax] [--out DIR]
    powerassist analyze MODULE:FACTORY --break-at SYSTEM.PORT [--operating-point MODULE:FUNC]
    powerassist diagram NAME [--svg|--png|--dot] [--depth N] [--out FILE]   a diagram's picture
    powerassist replay out/STUDY/runs.mcap [--out DIR]   Meshcat replays of logged arm runs
    powerassist fmu info FMU | fmu simulate FMU [--interface me|cs] [--stop-time T] [--step H]
                                                [--start NAME=VALUE ...] [--out FILE.csv]
"""

from __future__ import annotations

import argparse
import contextlib
import os
import re
import sys
import time
from pathlib import Path


class _VersionAction(argparse.Action):
    """``--version``, reading the version only when asked (importlib.metadata is slow)."""

    def __init__(
        self, option_strings, dest=argparse.SUPPRESS, default=argparse.SUPPRESS, help=None
    ):
        super().__init__(option_strings, dest, nargs=0, default=default,
                         help=help or "show program's version number and exit")  # fmt: skip

    def __call__(self, parser, namespace, values, option_string=None):
        from powerassist import __version__

        parser.exit(message=f"powerassist {__version__}\n")


def logging_studies() -> list[str]:
    """The studies that log (``--log``): those with single runs, as their declaration says."""
    from powerassist.core.study import study_options
    from powerassist.studies import all_studies

    return [n for n, m in all_studies().items() if "log" in study_options(m)]


def _cmd_studies(args) -> int:
    from powerassist.studies import all_studies

    logs = set(logging_studies())
    for name, mod in all_studies().items():
        print(
            f"{name}: {mod.TITLE}" + (" [--log: single runs to runs.mcap]" if name in logs else "")
        )
        for art in mod.ARTEFACTS:
            print(f"    - {art}")
    return 0


def run_study(
    name: str,
    out: Path,
    quick: bool = False,
    executor: str | None = None,
    resume: bool = False,
    log: bool = False,
    plant: str = "native",
) -> dict[str, str]:
    """Run one study, write its results and figures under ``out/NAME``; return the verdicts.

    Studies that sweep take ``executor``, ``resume`` and a ``work_dir`` for their sweep store;
    studies that log take ``log`` (an open McapLog on ``out/NAME/runs.mcap``).
    """
    from powerassist.core.logs import McapLog
    from powerassist.core.study import study_options
    from powerassist.studies import get_study

    mod = get_study(name)
    t0 = time.perf_counter()
    study_dir = Path(out) / name
    params = study_options(mod)  # from the study's declaration and its config dataclass
    kwargs = {}
    if "executor" in params:
        kwargs.update(executor=executor, resume=resume, work_dir=study_dir)
    elif resume:
        print(
            f"{name}: --resume has no effect: this study keeps no sweep store (it runs in full)",
            file=sys.stderr,
        )
    if plant != "native":
        if "plant" not in params:
            raise SystemExit(f"powerassist run: study {name!r} has no --plant option (only native)")
        kwargs["plant"] = plant
    if log and "log" in params:
        with McapLog(study_dir / "runs.mcap") as mlog:
            results = mod.run(quick=quick, log=mlog, **kwargs)
        print(f"{name}: {mlog.count} log messages -> {study_dir}/runs.mcap")
        replays = True
    else:
        if log:
            print(
                f"{name}: this study has no single runs to log (--log applies to "
                f"{', '.join(logging_studies())})",
                file=sys.stderr,
            )
        if plant != "native":
            # an FMU's code runs supervised: a segfault, abort or hang in it is one line
            # naming the FMU, the call and the time, and cannot take this process down
            from powerassist.core.supervise import run_supervised

            results = run_supervised(lambda: mod.run(quick=quick, **kwargs), label=name)
        else:
            results = mod.run(quick=quick, **kwargs)
        replays = False
    results.save(study_dir)  # results first: a failing plot, replay or full disk loses no numbers
    if replays:
        from powerassist.app.meshcat_replay import write_replays

        for page in write_replays(study_dir / "runs.mcap", study_dir):
            print(f"{name}: Meshcat replay -> {page}")
    results.figures = mod.plot(results, study_dir)
    results.save(study_dir, series=False)  # the figures' names; the series are written
    verdicts = results.verdicts()
    n_fail = sum(v == "fail" for v in verdicts.values())
    n_pass = sum(v == "pass" for v in verdicts.values())
    print(
        f"{name}: {n_pass} pass, {n_fail} fail, {len(verdicts) - n_pass - n_fail} reported "
        f"({time.perf_counter() - t0:.1f} s) -> {study_dir}/results.json"
    )
    for k, v in verdicts.items():
        if v == "fail":
            print(
                f"    FAIL {k}: reproduced {results.metrics[k]!r}, document {results.checks[k].document!r}"
            )
    return verdicts


def _cmd_run(args) -> int:
    from powerassist.app.report import write_report
    from powerassist.studies import STUDY_MODULES

    names = list(STUDY_MODULES) if args.study == "all" else [args.study]
    unknown = [n for n in names if n not in STUDY_MODULES]
    if unknown:
        print(
            f"powerassist run: unknown study {unknown[0]!r}; known: all, {', '.join(STUDY_MODULES)}",
            file=sys.stderr,
        )
        return 2
    failed = False
    if args.plant != "native" and args.study == "all":
        print(
            "powerassist run: --plant applies to one study (fspac_door, infnorm_dynamic or nlpdc_dynamic), not to all",
            file=sys.stderr,
        )
        return 2
    from powerassist.app.cli_guard import check_out_dir, out_lock
    from powerassist.core.sweep import check_executor_spec

    check_executor_spec(args.executor, probe=True)  # before any work
    with out_lock(check_out_dir(args.out)):  # one run at a time per --out
        for name in names:
            verdicts = run_study(
                name,
                args.out,
                quick=args.quick,
                executor=args.executor,
                resume=args.resume,
                log=args.log,
                plant=args.plant,
            )
            failed |= any(v == "fail" for v in verdicts.values())
        if args.study == "all":
            md, html = write_report(args.out)
            print(f"report: {md} and {html}")
    return 1 if (failed and args.strict) else 0


def _cmd_report(args) -> int:
    from powerassist.app.cli_guard import check_results_files
    from powerassist.app.report import write_report

    check_results_files(args.out)  # a corrupt results.json: one line naming it
    try:
        md, html = write_report(args.out)
    except FileNotFoundError as err:
        print(f"powerassist report: {err}", file=sys.stderr)
        return 2
    print(f"report: {md} and {html}")
    return 0


#: Options whose value is a path: an empty one (``--out ''``) is refused, not taken as ``.``.
_PATH_OPTIONS = ("--out", "--mcap", "--input", "--work-dir", "--log-dir")


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (``PROG: error: MESSAGE (see PROG --help)``, exit 2) and
    empty path values refused; the subcommands' parsers are of this class too."""

    def error(self, message: str):
        msg = " ".join(str(message).split())
        self.exit(2, f"{self.prog}: error: {msg} (see {self.prog} --help)\n")

    def parse_known_args(self, args=None, namespace=None):
        argv = list(sys.argv[1:] if args is None else args)
        for i, a in enumerate(argv):
            name, eq, value = a.partition("=")
            empty = (eq and name in _PATH_OPTIONS and value.strip() == "") or (
                a in _PATH_OPTIONS and i + 1 < len(argv) and argv[i + 1].strip() == ""
            )
            if empty:
                self.error(f"argument {name}: an empty path (give a file or folder name)")
        return super().parse_known_args(argv, namespace)


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="powerassist",
        description="Reproduce and extend the power-assist and bi-articular arm studies "
        "(Drake diagrams, redundancy resolvers, FSPAC).",
    )
    p.add_argument("--version", action=_VersionAction)
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    s = sub.add_parser("studies", help="list every study and the document artefacts it reproduces")
    s.set_defaults(func=_cmd_studies)

    r = sub.add_parser("run", help="run one study, or all of them (then also write the report)")
    r.add_argument("study", help="a study name from `powerassist studies`, or `all`")
    r.add_argument("--quick", action="store_true", help="reduced sweep, for smoke tests")
    r.add_argument("--out", type=Path, default=Path("out"), help="output folder (default: out/)")
    r.add_argument(
        "--strict", action="store_true", help="exit with status 1 if any document check fails"
    )
    r.add_argument(
        "--executor",
        default="local",
        help="where sweep cases run: local (a process pool over all cores, default), dask-local "
        "(a dask LocalCluster), or dask://HOST:PORT (needs powerassist[cluster])",
    )
    r.add_argument(
        "--resume",
        action="store_true",
        help="continue an interrupted sweep from out/STUDY/sweep.jsonl",
    )
    r.add_argument(
        "--log",
        action="store_true",
        help="write the single runs' signals to out/STUDY/runs.mcap (Foxglove), for the studies "
        "`powerassist studies` marks [--log]; arm studies also get Meshcat replays "
        "(out/STUDY/replay_*.html)",
    )
    r.add_argument(
        "--plant",
        choices=PLANT_KINDS,
        default="native",
        help="the plant of fspac_door or of the single runs of infnorm_dynamic and nlpdc_dynamic: "
        "native, multibody (the arm's MultibodyPlant from URDF; arm studies only), fmu (the "
        "model's FMU, FMI 2.0 Model Exchange), fmu3 (its FMI 3.0 build) or cs (FMI 2.0 "
        "Co-Simulation); FMUs are built on first use",
    )
    r.set_defaults(func=_cmd_run)

    from powerassist.app.analyze_cli import add_parser as add_analyze_parser

    add_analyze_parser(sub)

    from powerassist.app.fmu_cli import add_parser as add_fmu_parser

    add_fmu_parser(sub)

    from powerassist.app.ssp_cli import add_parser as add_ssp_parser

    add_ssp_parser(sub)

    from powerassist.app.diagram_cli import add_parser as add_diagram_parser

    add_diagram_parser(sub)

    from powerassist.app.export_cli import add_parser as add_export_parser

    add_export_parser(sub)

    from powerassist.app.meshcat_replay import add_parser as add_replay_parser

    add_replay_parser(sub)

    from powerassist.app.examples_cli import add_parser as add_examples_parser

    add_examples_parser(sub)

    rep = sub.add_parser(
        "report",
        help="write DIR/REPORT.md and DIR/report.html from DIR/*/results.json",
        description="Rebuild the report from the studies' results.json files in DIR (written by "
        "`powerassist run`): one table per study (document value, target, reproduced value, "
        "verdict, source), the figures with captions and links to their data, and each study's "
        "block diagram.",
    )
    rep.add_argument("--out", type=Path, default=Path("out"), help="results folder (default: out/)")
    rep.set_defaults(func=_cmd_report)
    p.add_argument("--quiet", action="store_true", help=QUIET_HELP)
    for parser in _parsers(p):
        if parser is not p:  # also after the command: powerassist run STUDY --quiet
            parser.add_argument(
                "--quiet", action="store_true", default=argparse.SUPPRESS, help=QUIET_HELP
            )
        _plain_text(parser)
    return p


#: The plant kinds of ``--plant``, for ``run`` and ``analyze fspac`` alike: the kinds of
#: :data:`powerassist.diagrams.plants.PLANTS` (a test keeps them equal).
PLANT_KINDS = ("native", "multibody", "fmu", "fmu3", "cs")

QUIET_HELP = "print only errors: no progress bars, notes or status lines"

#: Commands whose results go to standard output when no --out is given: --quiet keeps it.
_STREAMS_RESULTS = {("ssp", "simulate")}

_REST = re.compile(r":[a-z]+:`~?([^`]+)`|``([^`]+)``")


def _parsers(parser):
    """``parser`` and every sub-parser below it."""
    yield parser
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for child in dict.fromkeys(action.choices.values()):
                yield from _parsers(child)


def _plain_text(parser) -> None:
    """Help texts as plain text: reST markup of docstrings (``x``, :func:`x`) becomes x."""

    def plain(text):
        return _REST.sub(lambda m: m.group(1) or m.group(2), text) if text else text

    parser.description = plain(parser.description)
    parser.epilog = plain(parser.epilog)
    for action in parser._actions:
        if isinstance(action.help, str):
            action.help = plain(action.help)
        if isinstance(action, argparse._SubParsersAction):
            for choice in action._choices_actions:
                choice.help = plain(choice.help)


@contextlib.contextmanager
def _quieten(args):
    """``--quiet``: errors only, in this process and in the workers it starts (for the
    command's duration: a caller in the same process gets its environment back)."""
    import logging

    logging.getLogger("drake").setLevel(logging.WARNING)  # e.g. "Meshcat listening at ..."
    if not getattr(args, "quiet", False):
        yield
        return
    from powerassist.core.progress import QUIET_ENV

    before = os.environ.get(QUIET_ENV)
    os.environ[QUIET_ENV] = "1"
    action = next(
        (getattr(args, k) for k in ("ssp_command", "fmu_command") if hasattr(args, k)), None
    )
    streams = (args.command, action) in _STREAMS_RESULTS and getattr(args, "out", None) in (
        None,
        "-",
    )
    try:
        with contextlib.ExitStack() as stack:
            if not streams:  # its results are on stdout: kept
                null = stack.enter_context(open(os.devnull, "w"))
                stack.enter_context(contextlib.redirect_stdout(null))
            yield
    finally:
        if before is None:
            os.environ.pop(QUIET_ENV, None)
        else:
            os.environ[QUIET_ENV] = before


def main(argv: list[str] | None = None) -> int:
    """The command line; every error is one line on stderr and a non-zero status."""
    from powerassist.app.cli_guard import guarded

    args = build_parser().parse_args(argv)
    func = _supervised(args)
    with _quieten(args):
        return guarded(args.command, func, args)


def _supervised(args):
    """``fmu simulate`` and ``ssp simulate`` run their FMUs in a child process
    (powerassist.core.supervise): a crash or a hang inside an FMU call is one line and exit 1,
    the rows up to then kept where --out says, the temp folder removed. Each command's
    ``SUPERVISION`` says how (its --timeout, the grace the child's own limit gets, where the
    rows go). ``POWERASSIST_UNSUPERVISED=1`` runs them in this process."""
    from powerassist.app import fmu_cli, ssp_cli

    spec = {fmu_cli._simulate_cmd: fmu_cli.SUPERVISION, ssp_cli._simulate: ssp_cli.SUPERVISION}
    how = spec.get(getattr(args, "func", None))
    if how is None or os.environ.get("POWERASSIST_UNSUPERVISED"):
        return args.func
    from powerassist.core.supervise import supervised_command

    return supervised_command(args.func, **how)


if __name__ == "__main__":
    sys.exit(main())
