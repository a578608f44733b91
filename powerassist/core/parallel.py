"""The second core for one command: a piece of its work in a forked helper process.

A command such as ``powerassist analyze fspac`` is one Python process doing GIL-bound work
(Drake's Python systems, python-control, matplotlib), so a second core sits idle. Where the
work splits into independent parts, :class:`Background` runs one of them in a fork of this
process while this process does the others::

    with Background(scan, app, velocities, label="K_max scan") as job:
        other = the_rest()
        scanned = job.result()

**When it forks.** Only when this process has one Python thread (forking a threaded process
can leave the child a lock held forever: the same rule as :mod:`powerassist.core.supervise`),
``os.fork`` exists, more than one CPU is available to this process, and
``POWERASSIST_SERIAL`` is not set. Otherwise, and inside a helper (no nesting), the call runs
in this process when :meth:`Background.result` is asked for: the same result, one core.

**Results.** The helper sends the return value back pickled; an exception raised there is
raised again here (same type, a note saying it came from the helper). A helper that dies of
a signal is a ``RuntimeError`` naming the signal and ``label``. Leaving the ``with`` block
early (an error here, Ctrl-C) kills and reaps the helper, and a command killed outright takes
its helper with it (``PR_SET_PDEATHSIG`` on Linux): none outlives the command.

The helper starts with everything this process imported and computed (copy-on-write): its
work runs 10-20 % slower than here (page faults of the copy), and a fork costs ~10 ms
(benchmarks/bench_supervise.py measures the same fork). Worth it for parts of 0.3 s and more.
"""

from __future__ import annotations

import contextlib
import os
import pickle
import signal
import struct
import sys
import threading
from collections.abc import Callable
from typing import Any

__all__ = ["Background", "can_fork"]

_in_helper = False  # set in a helper process: it runs its own Background calls inline


def _cpus() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # not Linux
        return os.cpu_count() or 1


def can_fork() -> bool:
    """Whether :class:`Background` would fork here (see the module's docstring)."""
    return (
        hasattr(os, "fork")
        and not _in_helper
        and not os.environ.get("POWERASSIST_SERIAL")
        and threading.active_count() == 1
        and _cpus() > 1
    )


def _helper(fn: Callable, args: tuple, kwargs: dict, wfd: int, parent: int) -> None:
    global _in_helper
    _in_helper = True
    status = 1
    from powerassist.core.supervise import die_with_parent

    die_with_parent(parent)  # a command killed outright (SIGKILL) leaves no helper running
    with contextlib.suppress(Exception):  # Ctrl-C is the parent's to handle (it kills us)
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        try:
            outcome = ("result", fn(*args, **kwargs))
        except BaseException as err:  # every outcome goes back to the parent
            outcome = ("error", err)
        try:
            data = pickle.dumps(outcome, protocol=pickle.HIGHEST_PROTOCOL)
        except Exception as err:  # an unpicklable result or exception: its one line
            kind, value = outcome
            what = f"{type(err).__name__}: {err}" if kind == "result" else repr(value)
            data = pickle.dumps(("error", RuntimeError(f"the helper's {kind}: {what}")))
        with os.fdopen(wfd, "wb") as fh:
            fh.write(struct.pack("<Q", len(data)) + data)
        status = 0
    finally:
        with contextlib.suppress(Exception):
            sys.stdout.flush()
            sys.stderr.flush()
        os._exit(status)  # no interpreter teardown: it is this process's, copied


class Background:
    """``fn(*args, **kwargs)`` in a forked helper process, its value at :meth:`result`.

    ``label`` names the work in the error of a helper that died. Use it as a context manager
    (or call :meth:`close`) so that a helper whose result is not needed any more is killed.
    """

    def __init__(self, fn: Callable, *args: Any, label: str = "background work", **kwargs: Any):
        self.label = label
        self._call = (fn, args, kwargs)
        self._pid: int | None = None
        self._rfd: int | None = None
        self._done = False
        self._value: Any = None
        if can_fork():
            from powerassist.core.supervise import fork_with_pipe

            for stream in (sys.stdout, sys.stderr):  # buffered text must not be written twice
                with contextlib.suppress(Exception):
                    stream.flush()
            parent = os.getpid()
            self._pid, self._rfd = fork_with_pipe(
                lambda wfd: _helper(fn, args, kwargs, wfd, parent)
            )

    @property
    def forked(self) -> bool:
        """Whether the work runs in a helper process (else here, at :meth:`result`)."""
        return self._pid is not None

    def result(self) -> Any:
        """The return value (waits for the helper); the helper's exception is raised here."""
        if self._done:
            return self._value
        if self._pid is None:
            fn, args, kwargs = self._call
            self._value = fn(*args, **kwargs)
            self._done = True
            return self._value
        chunks = []
        try:
            while True:
                chunk = os.read(self._rfd, 1 << 20)
                if not chunk:
                    break
                chunks.append(chunk)
        finally:
            os.close(self._rfd)
            self._rfd = None
            _, wstatus = os.waitpid(self._pid, 0)
            self._pid = None
        code = os.waitstatus_to_exitcode(wstatus)
        data = b"".join(chunks)
        if code < 0:
            name = signal.Signals(-code).name if -code in signal.Signals._value2member_map_ else ""
            raise RuntimeError(f"{self.label}: the helper process died ({name or -code})")
        if len(data) < 8 or len(data) != 8 + struct.unpack("<Q", data[:8])[0]:
            raise RuntimeError(
                f"{self.label}: the helper process ended (exit status {code}) without its result"
            )
        kind, value = pickle.loads(data[8:])
        if kind == "error":
            if isinstance(value, BaseException):
                value.add_note(f"(raised in the helper process of {self.label})")
            raise value
        self._value = value
        self._done = True
        return value

    def close(self) -> None:
        """Kill and reap a helper whose result was not taken (a no-op otherwise)."""
        if self._pid is not None:
            with contextlib.suppress(OSError):
                os.kill(self._pid, signal.SIGKILL)
            with contextlib.suppress(OSError):
                os.waitpid(self._pid, 0)
            self._pid = None
        if self._rfd is not None:
            with contextlib.suppress(OSError):
                os.close(self._rfd)
            self._rfd = None

    def __enter__(self) -> Background:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
