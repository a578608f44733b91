"""core.parallel: work on the second core in a forked helper (issue #22), and its fallbacks.

A pytest-xdist worker has other Python threads (execnet's), so there ``Background`` never
forks: the forked path is tested in a fresh single-threaded interpreter (a subprocess), the
inline path here. ``analyze fspac`` forked against serial: tests/studies/test_fspac_studies.py.
"""

import json
import os
import subprocess
import sys
import textwrap
import time

import pytest

from powerassist.core import parallel

FORKED = textwrap.dedent(
    r"""
    import json, os, signal, sys, time
    from powerassist.core.parallel import Background, can_fork

    out = {"can_fork": can_fork()}
    with Background(lambda a, b=0: (a + b, os.getpid()), 2, b=3) as job:
        forked = job.forked
        value, pid = job.result()
    out["sum"], out["forked"], out["other_pid"] = value, forked, pid != os.getpid()

    def fail():
        raise ValueError("bad velocity -1 rad/s")

    try:
        Background(fail, label="the scan").result()
    except ValueError as err:
        out["error"] = [str(err), list(getattr(err, "__notes__", []))]

    def crash():
        os.kill(os.getpid(), signal.SIGSEGV)

    try:
        Background(crash, label="the scan").result()
    except RuntimeError as err:
        out["crash"] = str(err)

    def nested():
        inner = Background(os.getpid)
        return inner.forked, inner.result() == os.getpid()

    out["nested"] = Background(nested).result()

    job = Background(time.sleep, 60)
    helper = job._pid
    t0 = time.monotonic()
    job.close()
    try:
        os.kill(helper, 0)
        out["killed"] = False
    except ProcessLookupError:
        out["killed"] = True
    out["close_s"] = time.monotonic() - t0

    os.environ["POWERASSIST_SERIAL"] = "1"
    out["serial_forks"] = Background(os.getpid).forked
    print(json.dumps(out))
    """
)


def _run(script: str, timeout: float = 300) -> dict:
    env = dict(os.environ)
    env.pop("POWERASSIST_SERIAL", None)
    p = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=timeout, env=env
    )
    assert p.returncode == 0, p.stderr[-3000:]
    return json.loads(p.stdout.strip().splitlines()[-1])


@pytest.mark.skipif(not hasattr(os, "fork"), reason="os.fork: POSIX only (inline there)")
def test_background_forks_and_reports_like_a_call():
    out = _run(FORKED)
    cpus = len(os.sched_getaffinity(0))
    assert out["can_fork"] is (cpus > 1)
    assert out["sum"] == 5
    assert out["forked"] is out["other_pid"] is (cpus > 1)
    # the helper's exception is raised here, same type and message, noted as the helper's
    assert out["error"][0] == "bad velocity -1 rad/s"
    if cpus > 1:
        assert out["error"][1] == ["(raised in the helper process of the scan)"]
        assert out["crash"] == "the scan: the helper process died (SIGSEGV)"
        assert out["nested"] == [False, True]  # a helper's own Background runs inline in it
        assert out["killed"] and out["close_s"] < 5  # SIGKILL and reap: no helper outlives us
    assert out["serial_forks"] is False  # POWERASSIST_SERIAL=1


ORPHAN = textwrap.dedent(
    r"""
    import sys, time
    from powerassist.core.parallel import Background

    job = Background(time.sleep, 120)
    print(job._pid, flush=True)
    time.sleep(120)
    """
)


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] not in ("Z", "X")  # a zombie is dead
    except FileNotFoundError:
        return False


@pytest.mark.skipif(not os.path.exists("/proc/self/stat"), reason="PR_SET_PDEATHSIG: Linux")
def test_a_command_killed_outright_takes_its_helper_with_it():
    p = subprocess.Popen([sys.executable, "-c", ORPHAN], stdout=subprocess.PIPE, text=True)
    try:
        helper = int(p.stdout.readline())
        assert _alive(helper)
        p.kill()  # SIGKILL: no clean-up in the command runs
        p.wait()
        deadline = time.monotonic() + 10  # the kernel's SIGKILL, then reaping: milliseconds
        while _alive(helper) and time.monotonic() < deadline:
            time.sleep(0.02)
        assert not _alive(helper)
    finally:
        p.kill()
        p.wait()
        p.stdout.close()


def test_background_inline_where_it_must_not_fork(monkeypatch):
    monkeypatch.setenv("POWERASSIST_SERIAL", "1")
    assert not parallel.can_fork()
    calls = []

    def work(x):
        calls.append(x)
        return 2 * x

    with parallel.Background(work, 21) as job:
        assert not job.forked and calls == []  # inline: run when the result is asked for
        assert job.result() == 42 and job.result() == 42
    assert calls == [21]  # once


def test_threads_prevent_the_fork(monkeypatch):
    # a process with a second Python thread runs the work inline (a fork could copy a held lock)
    import threading

    monkeypatch.delenv("POWERASSIST_SERIAL", raising=False)
    stop = threading.Event()
    t = threading.Thread(target=stop.wait)
    t.start()
    try:
        assert not parallel.can_fork()
    finally:
        stop.set()
        t.join()
