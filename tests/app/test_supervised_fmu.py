"""FMU code cannot take powerassist down (issue #20 sec. 3): ``fmu simulate`` and ``ssp simulate``
run the FMUs in a supervised child. A segfault or abort is one line naming the FMU, the signal,
the FMI call and the time, exit 1, the rows up to then kept, its temp folder removed; a hang
inside an FMU call (every signal blocked) ends within 2 s of ``--timeout``. The FMU is our own
(tests/fmus/faulty: x' = -k x that segfaults, aborts or hangs at t >= fault_time).

Two kinds of child: a fork where the parent has one Python thread (the command line, run here
in a subprocess), and a forkserver child where it has others (pytest-xdist's workers, Jupyter):
those tests run in this process with a thread of their own started (``threaded``).
"""

import os
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from powerassist.core.supervise import (
    FmuCrashed,
    SupervisedError,
    SupervisedTimeout,
    emit,
    run_supervised,
)

HERE = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def faulty():
    from powerassist.fmus.build import cached_fmu

    return cached_fmu(HERE / "fmus" / "faulty")


def _simulate(fmu, *extra, tmpdir, command="fmu"):
    env = dict(os.environ, TMPDIR=str(tmpdir))
    t0 = time.monotonic()
    p = subprocess.run(
        [sys.executable, "-m", "powerassist", command, "simulate", str(fmu), *extra],
        capture_output=True,
        text=True,
        timeout=60,
        env=env,
    )
    return p, time.monotonic() - t0


@pytest.mark.parametrize(
    ("interface", "fault", "signal", "where"),
    [
        ("cs", 1, "SIGSEGV", r"in fmi2DoStep at t = 0\.49 s"),
        ("cs", 2, "SIGABRT", r"in fmi2DoStep at t = 0\.49 s"),
        ("me", 1, "SIGSEGV", r"at t = 0\.49\d* s"),
    ],
)
def test_a_crashing_fmu_is_one_line_exit_1_and_leaves_no_temp_folder(
    faulty, tmp_path, interface, fault, signal, where
):
    tmpdir = tmp_path / "tmp"
    tmpdir.mkdir()
    p, _ = _simulate(
        faulty,
        "--interface",
        interface,
        "--start",
        f"fault={fault}",
        "--out",
        str(tmp_path / "o.csv"),
        tmpdir=tmpdir,
    )
    assert p.returncode == 1, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1, p.stderr
    assert re.search(rf"FMU faulty\.fmu crashed \({signal}\) {where}", lines[0]), lines[0]
    assert "Traceback" not in p.stderr
    assert list(tmpdir.iterdir()) == []  # the FMU's unzip folder went with the child's


def test_a_hang_inside_an_fmu_call_ends_within_2_s_of_the_timeout(faulty, tmp_path):
    tmpdir = tmp_path / "tmp"
    tmpdir.mkdir()
    p, took = _simulate(
        faulty, "--interface", "cs", "--start", "fault=3", "--timeout", "2", tmpdir=tmpdir
    )
    assert p.returncode == 1
    assert re.search(r"wall-clock limit of 2 s reached in fmi2DoStep at t = 0\.49 s", p.stderr)
    assert took < 2 + 2 + 3.0, took  # + 2 s allowed, + the interpreter's start (3 s, loaded CI)
    assert list(tmpdir.iterdir()) == []


@pytest.fixture(scope="module")
def good_csv(faulty, tmp_path_factory):
    """The CSV of a run that does not fault (the reference of the rows a crash keeps)."""
    tmp = tmp_path_factory.mktemp("good")
    out = tmp / "good.csv"
    p, _ = _simulate(faulty, "--interface", "cs", "--out", str(out), tmpdir=tmp)
    assert p.returncode == 0, p.stderr
    assert "wrote" in p.stdout
    return out.read_text().splitlines()


def test_a_good_run_is_unchanged(good_csv):
    assert good_csv[0] == "time,x" and len(good_csv) == 1 + 101  # 0, 0.01, ..., 1 s


def _crash_time(line: str) -> float:
    return float(re.search(r"at t = ([0-9.e+-]+) s", line).group(1))


def test_a_crash_keeps_the_rows_up_to_the_crash_time(faulty, good_csv, tmp_path):
    # CSV and MCAP: the rows of the same run's prefix, bit for bit (the fault only acts from
    # t = 0.5 s on), the last at the time of the doStep that crashed
    from powerassist.core.logs import read_mcap

    out, mc = tmp_path / "o.csv", tmp_path / "o.mcap"
    args = ["--interface", "cs", "--start", "fault=1", "--out", str(out), "--mcap", str(mc)]
    p, _ = _simulate(faulty, *args, tmpdir=tmp_path)
    assert p.returncode == 1, p.stderr
    (line,) = p.stderr.strip().splitlines()
    kept = out.read_text().splitlines()
    assert f"{len(kept) - 1} rows up to t = 0.49 s kept in {out} and {mc}" in line, line
    assert kept == good_csv[: len(kept)] and len(kept) == 1 + 50
    assert float(kept[-1].split(",")[0]) == _crash_time(line) == 0.49
    logged = read_mcap(mc)["/fmu/outputs"]
    data = np.array([[float(x) for x in r.split(",")] for r in kept[1:]])
    assert list(logged["x"]) == list(data[:, 1])
    # MCAP stores the time in integer nanoseconds: equal to the rounding of 1 ns
    np.testing.assert_allclose(logged["time"], data[:, 0], rtol=0, atol=1e-9)


def test_without_out_the_line_says_how_many_rows_were_computed(faulty, tmp_path):
    p, _ = _simulate(faulty, "--interface", "cs", "--start", "fault=2", tmpdir=tmp_path)
    assert p.returncode == 1
    assert p.stderr.strip().endswith(
        "50 rows up to t = 0.49 s were computed (--out FILE.csv keeps them)"
    ), p.stderr


# ---- ssp simulate: a crashing component -------------------------------------------------------

# the SSD shape of tests/ssp/test_ssp_features.py (HEAD, components, DefaultExperiment), around
# two copies of our faulty FMU: A healthy, F (k = 2) faulting as ``fault`` says
SSD = (
    '<?xml version="1.0" encoding="UTF-8"?>\n'
    '<ssd:SystemStructureDescription name="t" version="1.0" '
    'xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" '
    'xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon">\n'
    '<ssd:System name="root"><ssd:Elements>{a}{f}</ssd:Elements></ssd:System>'
    '<ssd:DefaultExperiment startTime="0" stopTime="1"/></ssd:SystemStructureDescription>\n'
)
COMPONENT = (
    '<ssd:Component name="{name}" source="resources/{fmu}" implementation="CoSimulation">'
    '<ssd:Connectors><ssd:Connector name="x" kind="output"><ssc:Real/></ssd:Connector>'
    "</ssd:Connectors>{bind}</ssd:Component>"
)
BIND = (
    "<ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues><ssv:ParameterSet "
    'xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" version="1.0" '
    'name="p"><ssv:Parameters><ssv:Parameter name="fault"><ssv:Real value="{fault}"/>'
    '</ssv:Parameter><ssv:Parameter name="k"><ssv:Real value="2"/></ssv:Parameter>'
    "</ssv:Parameters></ssv:ParameterSet></ssd:ParameterValues></ssd:ParameterBinding>"
    "</ssd:ParameterBindings>"
)


def _faulty_ssp(folder: Path, faulty: Path, fault: int) -> Path:
    import shutil

    (folder / "resources").mkdir(parents=True)
    shutil.copy(faulty, folder / "resources" / "healthy.fmu")
    shutil.copy(faulty, folder / "resources" / "faulty.fmu")
    a = COMPONENT.format(name="A", fmu="healthy.fmu", bind="")
    f = COMPONENT.format(name="F", fmu="faulty.fmu", bind=BIND.format(fault=fault))
    (folder / "SystemStructure.ssd").write_text(SSD.format(a=a, f=f))
    return folder


def test_ssp_simulate_a_crashing_component_is_one_line_and_keeps_the_rows(faulty, tmp_path):
    from powerassist.ssp import load_ssp, simulate_ssp

    ssp = _faulty_ssp(tmp_path / "s", faulty, 1)
    tmpdir = tmp_path / "tmp"
    tmpdir.mkdir()
    out = tmp_path / "o.csv"
    p, _ = _simulate(ssp, "--step", "0.01", "--out", str(out), tmpdir=tmpdir, command="ssp")
    assert p.returncode == 1, p.stderr
    (line,) = p.stderr.strip().splitlines()
    assert line.startswith(
        "powerassist: FMU faulty.fmu crashed (SIGSEGV) in fmi2DoStep at t = 0.49 s; "
        f"50 rows up to t = 0.49 s kept in {out}"
    ), line
    assert list(tmpdir.iterdir()) == []
    # the rows are the same system's without the fault, to the crash (same arithmetic)
    good = simulate_ssp(load_ssp(_faulty_ssp(tmp_path / "g", faulty, 0), step=0.01), 1.0)
    kept = np.loadtxt(out, delimiter=",", skiprows=1)
    assert out.read_text().splitlines()[0] == "time,A.x,F.x"
    want = np.column_stack([good.time, good.columns["A.x"], good.columns["F.x"]])[: len(kept)]
    assert len(kept) == 50 and kept[-1, 0] == _crash_time(line)
    np.testing.assert_array_equal(kept, want)


# ---- the API itself (reused by other commands) -------------------------------------------------


def _rows_then_crash():
    for k in range(5):
        emit(("row", ["time", "x"], [k * 0.1, 1.0 - k]))
    os.abort()


def test_run_supervised_streams_messages_and_reports_a_crash():
    got = []
    with pytest.raises(FmuCrashed, match=r"the supervised run crashed \(SIGABRT\)"):
        run_supervised(_rows_then_crash, on_message=got.append)
    assert [m[2][0] for m in got] == [0.0, 0.1, 0.2, 0.30000000000000004, 0.4]


def test_run_supervised_returns_the_result_and_passes_errors_as_one_line(capsys):
    def work():
        print("from the child")
        return {"answer": 42}

    assert run_supervised(work) == {"answer": 42}
    assert capsys.readouterr().out == "from the child\n"

    def bad():
        raise ValueError("the step must be > 0")

    with pytest.raises(SupervisedError, match="the step must be > 0") as e:
        run_supervised(bad)
    assert e.value.status == 2  # bad input, as in the parent


# ---- a sweep names the case and the FMU that crashed, and keeps the others ----------------------


def _faulty_case(fault):
    import contextlib
    import faulthandler
    import io

    # this worker is a fork of pytest's process, which enables faulthandler: its dump of the
    # deliberate segfault would land in make test's output (the sweep's one line is the test)
    faulthandler.disable()

    from powerassist.app.fmu_cli import fmu_simulate
    from powerassist.fmus.build import cached_fmu

    fmu = cached_fmu(HERE / "fmus" / "faulty")
    with contextlib.redirect_stdout(io.StringIO()):
        res = fmu_simulate(fmu, "cs", 1.0, None, {"fault": float(fault)}, None, None)
    return float(res["x"][-1])


def test_a_sweep_names_the_crashed_case_and_fmu_and_keeps_the_others(faulty, tmp_path):
    from powerassist.core.sweep import SweepCaseCrashed, load_store, read_store, run_sweep

    store = tmp_path / "sweep.jsonl"
    cases = {f"c{i}": (1 if i == 3 else 0) for i in range(6)}  # c3 segfaults at t = 0.5 s
    with pytest.raises(SweepCaseCrashed) as e:
        run_sweep(_faulty_case, cases, store=store)
    msg = str(e.value)
    assert "\n" not in msg
    assert "case c3: FMU faulty.fmu crashed (SIGSEGV) in fmi2DoStep at t = 0.49 s" in msg
    assert "recorded as failed, 5 other cases finished and kept" in msg
    kept = load_store(store)
    assert sorted(kept) == ["c0", "c1", "c2", "c4", "c5"]
    assert all(v == pytest.approx(0.36788, abs=1e-4) for v in kept.values())  # e^-1, RK4
    assert read_store(store).failed == 1  # c3 recorded as failed (redone on --resume)


def _dies_once_outside_a_case(args):
    # the first run of case c1 clears its worker's breadcrumb (as between cases) and kills the
    # worker: a pool break that names no case
    marker, x = args
    if x == 1 and not os.path.exists(marker):
        from powerassist.core import supervise, sweep

        open(marker, "w").close()
        supervise._crumb[sweep._CASE_AT : sweep._CASE_AT + 2] = b"\0\0"
        os.kill(os.getpid(), signal.SIGKILL)
    return 2 * x


def test_a_worker_dying_outside_a_case_restarts_the_pool_once(tmp_path, capsys):
    from powerassist.core.sweep import run_sweep

    marker = str(tmp_path / "died")
    cases = {f"c{i}": (marker, i) for i in range(4)}
    out = run_sweep(_dies_once_outside_a_case, cases, store=tmp_path / "sweep.jsonl")
    assert out == {f"c{i}": 2 * i for i in range(4)} and os.path.exists(marker)
    assert "a worker process died outside any case; its cases run again" in capsys.readouterr().err


# ---- a parent with other threads: the child is a clean (forkserver) process ---------------------


@pytest.fixture
def threaded():
    """This process with a second Python thread (waiting), as a pytest-xdist worker, Jupyter
    or dask has: a fork of it would copy that thread's locks mid-work."""
    stop = threading.Event()
    th = threading.Thread(target=stop.wait, name="a waiting thread", daemon=True)
    th.start()
    assert threading.active_count() > 1
    yield
    stop.set()
    th.join()


def test_the_child_is_a_fork_only_of_a_single_threaded_process(threaded):
    # with a thread here: not our fork (its parent is the forkserver)
    assert run_supervised(os.getppid) != os.getpid()
    # the command line has one thread: a fork of it
    code = (
        "import os; from powerassist.core.supervise import run_supervised; "
        "print(run_supervised(os.getppid) == os.getpid())"
    )
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert p.stdout.strip() == "True", p.stderr


def _fmu_run(fmu, fault):
    from powerassist.app.fmu_cli import fmu_simulate

    return fmu_simulate(fmu, "cs", 1.0, None, {"fault": float(fault)})


@pytest.fixture
def own_tmp(tmp_path, monkeypatch):
    """tempfile's folder for the test: the supervised child's folder is made there."""
    run_supervised(int)  # the forkserver (and multiprocessing's own pymp- folder) up first
    folder = tmp_path / "tmp"
    folder.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(folder))
    return folder


def test_clean_child_a_crash_names_the_call_and_keeps_the_rows(threaded, faulty, own_tmp):
    good = _fmu_run(faulty, 0)  # our FMU, no fault: safe in this process
    with pytest.raises(FmuCrashed) as e:
        run_supervised(lambda: _fmu_run(faulty, 1))
    assert str(e.value) == "FMU faulty.fmu crashed (SIGSEGV) in fmi2DoStep at t = 0.49 s"
    kept = e.value.rows
    assert kept.header == ["time", "x"] and len(kept) == 50 and kept.end_time == 0.49
    np.testing.assert_array_equal(kept.data, np.column_stack([good["time"], good["x"]])[:50])
    assert list(own_tmp.iterdir()) == []  # the child's folder and the FMU's unzip folder


def test_clean_child_a_hang_is_killed_at_the_timeout(threaded, faulty, own_tmp):
    t0 = time.monotonic()
    with pytest.raises(SupervisedTimeout) as e:
        run_supervised(lambda: _fmu_run(faulty, 3), timeout=1.0)
    took = time.monotonic() - t0
    assert "wall-clock limit of 1 s reached in fmi2DoStep at t = 0.49 s: killed" in str(e.value)
    assert took < 1 + 2, took  # the bound: within 2 s of the limit
    assert len(e.value.rows) == 50
    assert list(own_tmp.iterdir()) == []


def test_clean_child_output_messages_errors_and_exit(threaded, capsys):
    got = []

    def work():
        print("from the child")
        print("to stderr", file=sys.stderr)
        emit({"progress": 0.5})
        return {"answer": 42, "pid": os.getpid()}

    res = run_supervised(work, on_message=got.append)
    assert res["answer"] == 42 and res["pid"] != os.getpid()
    assert got == [{"progress": 0.5}]
    io = capsys.readouterr()
    assert io.out == "from the child\n" and io.err == "to stderr\n"

    def bad():
        raise ValueError("the step must be > 0")

    with pytest.raises(SupervisedError, match="the step must be > 0") as e:
        run_supervised(bad)
    assert e.value.status == 2
    with pytest.raises(SystemExit) as ex:
        run_supervised(lambda: sys.exit(3))
    assert ex.value.code == 3


def test_clean_child_cli_fmu_and_ssp_simulate(threaded, faulty, tmp_path, capsys):
    from powerassist.app.cli import main

    out = tmp_path / "o.csv"
    args = ["fmu", "simulate", str(faulty), "--interface", "cs", "--start", "fault=1"]
    assert main([*args, "--out", str(out)]) == 1
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert "FMU faulty.fmu crashed (SIGSEGV) in fmi2DoStep at t = 0.49 s; 50 rows" in line
    assert len(out.read_text().splitlines()) == 1 + 50
    # ssp simulate: a hang in a component's doStep, killed at --timeout (the rows on stdout)
    ssp = _faulty_ssp(tmp_path / "s", faulty, 3)
    t0 = time.monotonic()
    assert main(["ssp", "simulate", str(ssp), "--step", "0.01", "--timeout", "1"]) == 1
    assert time.monotonic() - t0 < 1 + 2
    io = capsys.readouterr()
    assert io.err.strip() == (
        "powerassist: FMU faulty.fmu: wall-clock limit of 1 s reached in fmi2DoStep at "
        "t = 0.49 s: killed; 50 rows up to t = 0.49 s kept (on standard output)"
    )
    lines = io.out.splitlines()
    assert lines[0] == "time,A.x,F.x" and len(lines) == 1 + 50
