"""Test configuration: Agg backend for matplotlib, hypothesis profiles, the shared study runs."""

import contextlib
import fcntl
import io
import json
import os
import traceback
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import pytest
from hypothesis import HealthCheck, settings

# No deadline: the shared 2-core machine is noisy, and speed is measured by benchmarks/, not tests.
settings.register_profile("default", deadline=None, max_examples=100)
settings.register_profile(
    "ci", deadline=None, max_examples=200, suppress_health_check=[HealthCheck.too_slow]
)
settings.load_profile("ci" if os.environ.get("CI") else "default")


#: Test modules that are long by nature (measured 2026-12-15, whole suite at load ~1), marked
#: `slow` here for the whole module; a long test elsewhere carries @pytest.mark.slow itself.
SLOW_MODULES = {
    "examples/test_examples.py": "runs every example script as a subprocess (~10 s)",
    "app/test_kill_resume.py": "a CLI run in a subprocess, killed and resumed (~9 s)",
}


def _drake_frees_leaf_systems() -> bool:
    """drake 1.58 frees Python leaf systems with vector outputs (PR #24852); drake 1.51.1, the
    Python 3.11 fallback, frees none (drake#22515): every fresh diagram stays, ~1 MB each."""
    from importlib.metadata import version

    return tuple(map(int, version("drake").split(".")[:2])) >= (1, 58)


LEAF_SYSTEMS_FREED = _drake_frees_leaf_systems()


@pytest.hookimpl(tryfirst=True)  # before -m deselects by marker
def pytest_collection_modifyitems(config, items):
    root = Path(__file__).parent
    for item in items:
        if item.path.relative_to(root).as_posix() in SLOW_MODULES:
            item.add_marker(pytest.mark.slow)
        if not LEAF_SYSTEMS_FREED and item.get_closest_marker("frees_leaf_systems"):
            item.add_marker(
                pytest.mark.xfail(
                    strict=True, reason="drake < 1.58 never frees Python leaf systems (drake#22515)"
                )
            )
    if getattr(config.option, "loadgroup", False):  # a worker of make test's -n 2 --dist loadgroup
        _group_for_workers(items)


def _group_for_workers(items) -> None:
    """Mark each test with the pytest-xdist group that sends it to one worker, slow groups first.

    A test module is one group (its module-scoped fixtures are built once, as in a serial run),
    and every module with a test that uses ``quick_runs`` joins the group ``quick_runs``: the
    session's quick runs then happen on one worker, whose other tests need them too, while the
    other worker runs the rest of the suite. A new study's tests join by using the fixture.
    The groups go out in collection order (``--no-loadscope-reorder``) and the items are sorted
    here: the quick runs first, then the modules holding a ``slow`` test, then the rest, so no
    long module starts last while the other worker has nothing left to do.
    """
    by_module = {}
    for item in items:
        by_module.setdefault(item.path, []).append(item)
    rank = {}
    for path, module_items in by_module.items():
        shared = any("quick_runs" in item.fixturenames for item in module_items)
        slow = any(item.get_closest_marker("slow") for item in module_items)
        rank[path] = 0 if shared else 1 if slow else 2
        name = "quick_runs" if shared else path.as_posix()
        for item in module_items:
            item.add_marker(pytest.mark.xdist_group(name))
    items.sort(key=lambda item: rank[item.path])  # stable: modules stay in their order


@pytest.fixture(scope="session")
def leaf_systems_freed() -> bool:
    """Whether this drake frees Python leaf systems (:func:`_drake_frees_leaf_systems`)."""
    return LEAF_SYSTEMS_FREED


@pytest.fixture(scope="session")
def rss_mb():
    """``rss_mb() -> float``: this process's resident set size now (MB, VmRSS)."""

    def read() -> float:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024
        raise RuntimeError("no VmRSS in /proc/self/status")

    return read


class QuickRuns:
    """Every study's ``powerassist run STUDY --quick`` at most once per test session.

    When the session holds a test that asks for ``quick_run_all`` (tests/app/test_cli.py), the
    first request runs ``powerassist run all --quick --strict`` (every study through the CLI,
    then the report) into one folder and every study test reads its results from there;
    otherwise each study a test asks for is run alone through the CLI's ``run_study`` (results
    and figures). Either way the study tests see what the command line wrote.

    Under pytest-xdist (``make test``: ``-n 2``) the folder is shared by the session's workers
    and each run happens under a file lock (in ``state``, beside the folder): the first worker
    to need a run does it and records it done (or failed), the others wait and read what it
    wrote. ``--dist loadgroup`` sends the tests that use the runs to one worker anyway.
    """

    def __init__(self, out: Path, run_all: bool, state: Path):
        self.out = out
        self.want_all = run_all
        self._state = state
        out.mkdir(parents=True, exist_ok=True)
        state.mkdir(parents=True, exist_ok=True)

    def _once(self, key: str, compute) -> None:
        """``compute()`` unless this session did it already (in any worker), under the lock.

        A run that raised is not repeated: later requests fail at once with its error (the
        first one shows the traceback).
        """
        done, failed = self._state / f"{key}.done", self._state / f"{key}.failed"
        with open(self._state / "lock", "w") as fh:
            fcntl.flock(fh, fcntl.LOCK_EX)  # one run at a time; released when the file closes
            if not (done.exists() or failed.exists()):
                try:
                    compute()
                except Exception as err:
                    failed.write_text("".join(traceback.format_exception_only(err)))
                    raise
                done.touch()
        if failed.exists():
            pytest.fail(f"the session's {key} failed earlier: {failed.read_text()}")

    def run_all(self) -> tuple[int, str]:
        """``powerassist run all --quick --strict --out OUT``: its exit status and stdout."""
        record = self._state / "run_all.json"

        def compute():
            from powerassist.app.cli import main
            from powerassist.studies import STUDY_MODULES

            buf = io.StringIO()
            with contextlib.redirect_stdout(buf):
                code = main(["run", "all", "--quick", "--out", str(self.out), "--strict"])
            for name in STUDY_MODULES:
                if (self.out / name / "results.json").exists():
                    (self._state / f"run {name} --quick.done").touch()
            record.write_text(json.dumps([code, buf.getvalue()]))

        self._once("run all --quick", compute)
        code, stdout = json.loads(record.read_text())
        return code, stdout

    def results(self, name: str):
        """The :class:`~powerassist.core.results.Results` of ``run NAME --quick`` (run once)."""
        from powerassist.app.cli import run_study
        from powerassist.core.results import Results

        if self.want_all:
            self.run_all()

        def compute():
            with contextlib.redirect_stdout(io.StringIO()):
                run_study(name, self.out, quick=True)

        self._once(f"run {name} --quick", compute)
        return Results.load(self.out / name)


@pytest.fixture(scope="session")
def quick_runs(request, tmp_path_factory) -> QuickRuns:
    """The session's :class:`QuickRuns` (one quick run per study, shared by every test)."""
    run_all = any("quick_run_all" in item.fixturenames for item in request.session.items)
    if os.environ.get("PYTEST_XDIST_WORKER"):  # the session's folder holds each worker's own
        base = tmp_path_factory.getbasetemp().parent
        return QuickRuns(base / "quick_runs", run_all, base / "quick_runs.state")
    out = tmp_path_factory.mktemp("quick_runs")
    return QuickRuns(out, run_all, out.with_name(out.name + ".state"))


@pytest.fixture(scope="session")
def quick_run_all(quick_runs) -> tuple[Path, int, str]:
    """``powerassist run all --quick --strict``, once: (its --out folder, exit status, stdout)."""
    code, stdout = quick_runs.run_all()
    return quick_runs.out, code, stdout
