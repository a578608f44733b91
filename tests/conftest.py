"""Test configuration: Agg backend for matplotlib, hypothesis profiles, the shared study runs."""

import contextlib
import io
import os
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


@pytest.hookimpl(tryfirst=True)  # before -m deselects by marker
def pytest_collection_modifyitems(config, items):
    root = Path(__file__).parent
    for item in items:
        if item.path.relative_to(root).as_posix() in SLOW_MODULES:
            item.add_marker(pytest.mark.slow)


class QuickRuns:
    """Every study's ``powerassist run STUDY --quick`` at most once per test session.

    When the session holds a test that asks for ``quick_run_all`` (tests/app/test_cli.py), the
    first request runs ``powerassist run all --quick --strict`` (every study through the CLI,
    then the report) into one folder and every study test reads its results from there;
    otherwise each study a test asks for is run alone through the CLI's ``run_study`` (results
    and figures). Either way the study tests see what the command line wrote.
    """

    def __init__(self, out: Path, run_all: bool):
        self.out = out
        self.want_all = run_all
        self._all = None
        self._done = set()

    def run_all(self) -> tuple[int, str]:
        """``powerassist run all --quick --strict --out OUT``: its exit status and stdout."""
        if self._all is None:
            from powerassist.app.cli import main

            buf = io.StringIO()
            with contextlib.redirect_stdout(buf):
                code = main(["run", "all", "--quick", "--out", str(self.out), "--strict"])
            self._all = (code, buf.getvalue())
            from powerassist.studies import STUDY_MODULES

            self._done |= {n for n in STUDY_MODULES if (self.out / n / "results.json").exists()}
        return self._all

    def results(self, name: str):
        """The :class:`~powerassist.core.results.Results` of ``run NAME --quick`` (run once)."""
        from powerassist.core.results import Results

        if self.want_all:
            self.run_all()
        if name not in self._done:
            from powerassist.app.cli import run_study

            with contextlib.redirect_stdout(io.StringIO()):
                run_study(name, self.out, quick=True)
            self._done.add(name)
        return Results.load(self.out / name)


@pytest.fixture(scope="session")
def quick_runs(request, tmp_path_factory) -> QuickRuns:
    """The session's :class:`QuickRuns` (one quick run per study, shared by every test)."""
    run_all = any("quick_run_all" in item.fixturenames for item in request.session.items)
    return QuickRuns(tmp_path_factory.mktemp("quick_runs"), run_all)


@pytest.fixture(scope="session")
def quick_run_all(quick_runs) -> tuple[Path, int, str]:
    """``powerassist run all --quick --strict``, once: (its --out folder, exit status, stdout)."""
    code, stdout = quick_runs.run_all()
    return quick_runs.out, code, stdout
