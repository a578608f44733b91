"""Supervised runs: FMU code runs in a child process, so a crash or a hang cannot take powerassist down.

An FMU's binary runs inside our process. A segfault or an ``abort()`` in it kills the process
with no message, and a hang inside one of its calls ignores Python's signal handlers (and
``--timeout``, which is checked between steps). :func:`run_supervised` runs a function in a
child process and watches it:

- the child's stdout and stderr are the parent's (its prints appear as they are made);
- the child may stream messages to the parent (:func:`emit`: progress, anything picklable),
  which the parent hands to ``on_message`` as they come;
- rows of numbers the child writes to a :func:`row_sink` (``fmu simulate``, ``ssp simulate``)
  are in a file-backed page of the child's temporary folder: every row written before a crash
  or a kill is kept (no flush is needed, the kernel holds the pages), and comes back on the
  error as :attr:`SupervisedError.rows`;
- every FMI call made through the FMU wrappers notes, in a file-backed page of shared memory,
  the FMU, the call and the simulation time (:func:`note_call`, a few hundred ns), so a crash
  is reported as one line::

      FMU faulty.fmu crashed (SIGSEGV) in fmi2DoStep at t = 0.5 s

- ``timeout`` (s of wall clock) kills the child with SIGKILL at the limit, whatever it is
  doing (a C loop with every signal blocked included): :class:`SupervisedTimeout`;
- the child's temporary files (the FMU's unzip folder, the breadcrumb, the rows) live in a
  folder of their own that the parent removes however the child ended.

The result of the function (its return value, pickled) comes back to the parent; an exception
in the child comes back as :class:`SupervisedError` with the child's one-line message (and its
exit status); ``SystemExit`` with an integer status is raised again in the parent. A crash is
:class:`FmuCrashed`.

**Which child.** A process whose only Python thread is the main one (the ``powerassist``
command) forks: the child starts in microseconds with everything imported (native pools such
as OpenBLAS's are fork-aware; ``gc.freeze()`` before the fork keeps the child from running the
finalizers of inherited objects). A process with other Python threads (pytest-xdist's execnet,
Jupyter, dask, a user's own) must not be forked: a thread may hold a lock (malloc's, the
import lock, a C++ mutex) that the child then finds held forever, or the child crashes in
state the other threads were changing. There the child comes from multiprocessing's
``forkserver``: a server started once from a fresh, single-threaded interpreter (numpy, fmpy
and pydrake preloaded; the first run pays ~1.5 s, later ones ~30 ms). The target is serialized
with ``cloudpickle`` (a lambda or closure works), the environment, working folder, ``sys.path``
and warning filters are the caller's, and the caller's file descriptors 1 and 2 are the
child's. As with any forkserver or spawn child, a script run as ``__main__`` is imported again
in the child: guard its top level with ``if __name__ == "__main__":``. The preload list is set
on multiprocessing's (global) forkserver when powerassist first starts it.

Reuse: ``run_supervised(lambda: simulate_my_ssp(...), timeout=..., label="ssp.ssp")`` from any
command (``ssp simulate``, a study's single FMU run); :func:`supervised_command` wraps a CLI
command function ``func(args) -> int`` so the dispatcher can run it supervised.
"""

from __future__ import annotations

import contextlib
import faulthandler
import gc
import json
import mmap
import os
import pickle
import select
import shutil
import signal
import struct
import sys
import tempfile
import threading
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

__all__ = [
    "FmuCrashed",
    "KeptRows",
    "RowSink",
    "SupervisedError",
    "SupervisedTimeout",
    "emit",
    "in_supervised_child",
    "note_call",
    "row_sink",
    "run_supervised",
    "supervised_command",
]

# ---- the breadcrumb: which FMU call is running, at what time (shared memory) ------------------

# in_call, t (aligned at byte 8), fmi major, FMU name, function
_CRUMB = struct.Struct("<B7xdB96s48s")
_CRUMB_FILE = "crumb"  # in the child's folder: a page the child maps and the parent reads
_crumb: mmap.mmap | None = None  # set in a supervised child (and in a sweep's pool workers)
_channel = None  # the child's end of the message pipe
_folder: str | None = None  # the child's temporary folder (its rows and breadcrumb are there)


def in_supervised_child() -> bool:
    return _channel is not None


def note_call(fmu_name: str, fn: str, t: float | None, fmi3: bool, in_call: bool = True) -> None:
    """Record the FMI call about to run (``in_call``) or just finished; cheap, a no-op unless
    supervised. ``t`` None keeps the last time noted.

    The FMU's name and the call go in pre-packed (one packing per FMU and call, as
    :func:`noting` does), then the time, then the in-call flag: a crash between two of these
    writes still leaves a readable breadcrumb."""
    crumb = _crumb
    if crumb is None:
        return
    key = (fmu_name, fn, fmi3)
    head = _HEADS.get(key)
    if head is None:
        head = _HEADS[key] = _HEAD.pack(3 if fmi3 else 2, fmu_name.encode()[:96], fn.encode()[:48])
    crumb[16:161] = head
    if t is not None:
        _TIME.pack_into(crumb, 8, float(t))
    crumb[0] = 1 if in_call else 0


_HEAD = struct.Struct("<B96s48s")  # fmi major, FMU name, function: bytes 16..161 of the crumb
_TIME = struct.Struct("<d")  # the time: bytes 8..16
_HEADS: dict = {}  # (FMU name, call, fmi3) -> its packed head (a few per FMU)


def noting(
    fn: Callable,
    fmu_name: str,
    call: str,
    fmi3: bool,
    t_of: Callable | None = None,
    t_index: int | None = None,
):
    """``fn`` (a raw FMI call of a fast path) noting itself in the breadcrumb; ``fn`` itself
    when not supervised. The simulation time is ``args[t_index]`` or ``t_of(args)``. Costs a
    few hundred ns a call when supervised (pre-packed name, the time through a double view)."""
    if _crumb is None:
        return fn
    crumb = _crumb
    head = _HEAD.pack(3 if fmi3 else 2, fmu_name.encode()[:96], call.encode()[:48])
    tview = memoryview(crumb)[8:16].cast("d")

    def noted(*args):
        crumb[16:161] = head
        if t_index is not None:
            tview[0] = args[t_index]
        elif t_of is not None:
            tview[0] = t_of(args)
        crumb[0] = 1
        status = fn(*args)
        crumb[0] = 0
        return status

    return noted


def _read_crumb(crumb) -> tuple[bool, float, str, str] | None:
    if crumb is None or len(crumb) < _CRUMB.size:
        return None
    in_call, t, major, name, fn = _CRUMB.unpack_from(crumb, 0)
    name = name.rstrip(b"\0").decode(errors="replace")
    if not name:
        return None
    fn = fn.rstrip(b"\0").decode(errors="replace")
    api = f"fmi{major}{fn[:1].upper()}{fn[1:]}" if fn and not fn.startswith("fmi") else fn
    return bool(in_call), t, name, api


def _where(crumb) -> tuple[str, str]:
    """('FMU X', ' in fmi2DoStep at t = 0.5 s') from the breadcrumb, or a generic subject."""
    got = _read_crumb(crumb)
    if got is None:
        return "the supervised run", ""
    in_call, t, name, api = got
    when = f"at t = {t:.6g} s"
    return f"FMU {name}", (f" in {api} {when}" if in_call else f" {when} (after {api})")


def _map_file(path: str, size: int) -> mmap.mmap:
    """A shared, writable map of ``size`` bytes of ``path`` (created or grown to that size)."""
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o600)
    try:
        if os.fstat(fd).st_size < size:
            os.ftruncate(fd, size)
        return mmap.mmap(fd, size)
    finally:
        os.close(fd)


def _read_file(path: str) -> bytes | None:
    try:
        with open(path, "rb") as fh:
            return fh.read()
    except OSError:
        return None


# ---- rows that survive a crash -----------------------------------------------------------------

_ROWS_FILE, _ROWS_META = "rows.f64", "rows.json"
_ROWS_AT = 64  # the rows start here; the count (int64) is at byte 0


class RowSink:
    """Rows of ``len(header)`` floats written into a file-backed shared map in the child's
    folder. A row is in the kernel's page cache as soon as :meth:`put` returns, so the parent
    reads every row written before the child died, however it died. ~1 us a row."""

    def __init__(self, folder: str, header: Sequence[str], meta: dict | None = None):
        import numpy as np

        self._np = np
        self.header = [str(h) for h in header]
        self.width = len(self.header)
        with open(os.path.join(folder, _ROWS_META), "w") as fh:  # before any row
            json.dump({"header": self.header, "meta": meta or {}}, fh)
        self._path = os.path.join(folder, _ROWS_FILE)
        self.count = 0
        self._cap = 0
        self._grow(256)

    def _grow(self, cap: int) -> None:
        np = self._np
        size = _ROWS_AT + 8 * self.width * cap
        self._map = _map_file(self._path, size)
        self._n = np.ndarray((1,), dtype=np.int64, buffer=self._map, offset=0)
        self._n[0] = self.count
        self._rows = np.ndarray(
            (cap, self.width), dtype=np.float64, buffer=self._map, offset=_ROWS_AT
        )
        self._cap = cap

    def put(self, k: int, t: float, values) -> None:
        """Row ``k``: time ``t`` and ``values`` (the other ``width - 1`` numbers); a row
        written again replaces the one before (an event handled at a sample time)."""
        if k >= self._cap:
            self._grow(max(2 * self._cap, k + 1))
        r = self._rows[k]
        r[0] = t
        r[1:] = values
        if k >= self.count:
            self.count = k + 1
            self._n[0] = self.count


def row_sink(header: Sequence[str], meta: dict | None = None) -> RowSink | None:
    """A :class:`RowSink` in a supervised child (the parent keeps its rows if the child dies);
    None when not supervised. ``header`` names the columns, time first; ``meta`` (JSON) is
    passed on with the rows (e.g. which columns are integers)."""
    if _folder is None or _channel is None:
        return None
    return RowSink(_folder, header, meta)


@dataclass
class KeptRows:
    """The rows a supervised child wrote to its :func:`row_sink` before it died."""

    header: list[str]
    data: Any  # numpy array (rows, len(header))
    meta: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.data)

    @property
    def end_time(self) -> float:
        return float(self.data[-1, 0])


def _read_rows(folder: str) -> KeptRows | None:
    head, data = _read_file(os.path.join(folder, _ROWS_META)), None
    if head is None:
        return None
    data = _read_file(os.path.join(folder, _ROWS_FILE))
    if data is None or len(data) < _ROWS_AT:
        return None
    import numpy as np

    try:
        head = json.loads(head)
    except ValueError:
        return None
    width = len(head["header"])
    (n,) = struct.unpack_from("<q", data, 0)
    n = max(0, min(int(n), (len(data) - _ROWS_AT) // (8 * width) if width else 0))
    if n == 0:
        return None
    rows = np.frombuffer(data, dtype=np.float64, count=n * width, offset=_ROWS_AT)
    return KeptRows(head["header"], rows.reshape(n, width).copy(), head.get("meta") or {})


# ---- errors ------------------------------------------------------------------------------------


class SupervisedError(RuntimeError):
    """The supervised function raised; the message is the child's one line. ``rows``: what
    the child wrote to its :func:`row_sink` (a :class:`KeptRows`), or None."""

    def __init__(self, message: str, status: int = 1, rows: KeptRows | None = None):
        super().__init__(message)
        self.status = status
        self.rows = rows


class FmuCrashed(SupervisedError):
    """The child died of a signal (a segfault or abort in an FMU)."""


class SupervisedTimeout(SupervisedError):
    """The child ran past its wall-clock limit and was killed."""


# ---- the child's side --------------------------------------------------------------------------


def _send(obj) -> None:
    data = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    _channel.write(struct.pack("<Q", len(data)) + data)
    _channel.flush()


def emit(message: Any) -> None:
    """Send ``message`` (picklable) to the supervising parent; a no-op when not supervised."""
    if _channel is not None:
        _send(("message", message))


class _Forward:
    """A text stream that sends what is written to the parent (line by line)."""

    def __init__(self, name: str, like):
        self.name = name
        self.encoding = getattr(like, "encoding", "utf-8")
        self.errors = "replace"

    def write(self, text: str) -> int:
        if text:
            _send((self.name, text))
        return len(text)

    def flush(self) -> None:
        pass

    def isatty(self) -> bool:
        return False

    def fileno(self) -> int:
        raise OSError("a supervised child's stream has no file descriptor")


def _child(target: Callable[[], Any], wfd: int, tmp: str) -> None:
    global _channel, _crumb, _folder
    status = 1
    try:
        _crumb = _map_file(os.path.join(tmp, _CRUMB_FILE), mmap.PAGESIZE)
        _folder = tmp
        _channel = os.fdopen(wfd, "wb")
        tempfile.tempdir = tmp  # the FMU's unzip folder goes here; the parent removes it
        os.environ["TMPDIR"] = tmp
        signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        # the parent reports a crash in one line; a faulthandler inherited from it (pytest
        # enables one) would dump every thread's traceback to the shared stderr first
        faulthandler.disable()
        # Python-level prints go to the parent's sys.stdout / sys.stderr (whatever they are
        # there: a terminal, a pipe, pytest's capture), in order with the other messages
        sys.stdout = _Forward("stdout", sys.stdout)
        sys.stderr = _Forward("stderr", sys.stderr)
        try:
            result = target()
            _send(("result", result))
            status = 0
        except SystemExit as err:
            code = err.code
            status = code if isinstance(code, int) else (0 if code is None else 1)
            if not isinstance(code, int | None):
                _send(("error", " ".join(str(code).split()), status))
            else:
                _send(("exit", status))
        except BaseException as err:
            from powerassist.app.cli_guard import one_line

            status = 2 if isinstance(err, ValueError) else 1
            _send(("error", one_line(err), status))
    finally:
        with contextlib.suppress(Exception):
            sys.stdout.flush()
            sys.stderr.flush()
        # no interpreter teardown: FMU libraries (pythonfmu's embedded interpreter among them)
        # abort in their atexit/destructor order; the work is done and sent
        os._exit(status)


class _PassFd:
    """A file descriptor passed to a forkserver child (multiprocessing's DupFd, at pickling)."""

    def __init__(self, fd: int):
        self.fd = fd

    def __reduce__(self):
        from multiprocessing import reduction

        return (_detach_fd, (reduction.DupFd(self.fd),))


def _detach_fd(dup) -> int:
    return dup.detach()


def _clean_child(
    tmp: str, payload: bytes, wfd: int, out_fd: int | None, err_fd: int | None
) -> None:
    """A forkserver child: the caller's fds 1 and 2, environment, folder, path and warning
    filters, then :func:`_child` with the target (cloudpickled)."""
    for fd, to in ((out_fd, 1), (err_fd, 2)):
        if fd is not None:
            os.dup2(fd, to)
            os.close(fd)
    try:
        env, cwd, path, filters, target_bytes = pickle.loads(payload)
        os.environ.clear()
        os.environ.update(env)
        os.chdir(cwd)
        sys.path[:] = path
        if filters is not None:
            warnings.filters[:] = filters
        target = pickle.loads(target_bytes)  # cloudpickle's output: plain pickle reads it
    except BaseException as err:  # say why in the parent's one line
        message = f"the supervised child could not start: {type(err).__name__}: {err}"

        def target():
            raise RuntimeError(message)

    _child(target, wfd, tmp)


#: what the forkserver imports once, so a child starts in ~30 ms (a missing one is skipped)
PRELOAD = [
    "numpy",
    "cloudpickle",
    "fmpy",
    "pydrake.systems.framework",
    "pydrake.systems.analysis",
    "pydrake.systems.primitives",
    "powerassist.core.supervise",
    "powerassist.app.fmu_cli",
    "powerassist.systems.fmi.fmu_co_simulation_system",
    "powerassist.systems.fmi.fmu_model_exchange_system",
]
_forkserver_ready = False
_forkserver_lock = threading.Lock()

try:  # POSIX: a forkserver Process whose child does not import the main script again
    import io as _io
    from multiprocessing import context as _mp_context
    from multiprocessing import forkserver as _mp_forkserver
    from multiprocessing import popen_forkserver as _mp_popen
    from multiprocessing import reduction as _mp_reduction
    from multiprocessing import spawn as _mp_spawn
    from multiprocessing import util as _mp_util

    class _Popen(_mp_popen.Popen):
        """multiprocessing's forkserver Popen (``_launch`` as in CPython 3.8 to 3.13), but the
        preparation data name no main module and no start method: the target is cloudpickled,
        by value where it lives in ``__main__``, so the child needs no ``__main__`` of the
        caller's, and an unguarded script (no ``if __name__ == "__main__":``) is not run again
        in it."""

        def _launch(self, process_obj):
            prep_data = _mp_spawn.get_preparation_data(process_obj._name)
            prep_data.pop("init_main_from_name", None)
            prep_data.pop("init_main_from_path", None)
            # and the child's own processes (a study's pool) start as a fresh interpreter's
            # would, not from the forkserver (whose children a pool worker's parent check
            # would take for orphans)
            prep_data.pop("start_method", None)
            buf = _io.BytesIO()
            _mp_context.set_spawning_popen(self)
            try:
                _mp_reduction.dump(prep_data, buf)
                _mp_reduction.dump(process_obj, buf)
            finally:
                _mp_context.set_spawning_popen(None)
            self.sentinel, w = _mp_forkserver.connect_to_new_process(self._fds)
            _parent_w = os.dup(w)  # the child's sentinel of this parent, as CPython keeps it
            self.finalizer = _mp_util.Finalize(self, _mp_util.close_fds, (_parent_w, self.sentinel))
            with open(w, "wb", closefd=True) as f:
                f.write(buf.getbuffer())
            self.pid = _mp_forkserver.read_signed(self.sentinel)

    class _ServedProcess(_mp_context.ForkServerProcess):
        _start_method = None  # the child's default start method stays the platform's

        @staticmethod
        def _Popen(process_obj):
            return _Popen(process_obj)

except (ImportError, AttributeError):  # pragma: no cover - not POSIX
    _ServedProcess = None


def _served_process(**kwargs):
    """A Process of multiprocessing's forkserver (started once, :data:`PRELOAD` imported)."""
    global _forkserver_ready
    with _forkserver_lock:
        if not _forkserver_ready:
            import multiprocessing

            multiprocessing.set_forkserver_preload(PRELOAD)
            _forkserver_ready = True
    if _ServedProcess is None:  # pragma: no cover
        import multiprocessing

        return multiprocessing.get_context("forkserver").Process(**kwargs)
    return _ServedProcess(**kwargs)


def die_with_parent(parent_pid: int) -> None:
    """In a child: the kernel kills it (SIGKILL) when its parent dies (Linux; elsewhere a
    no-op). Leaves at once if the parent died before the request took effect."""
    import ctypes

    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGKILL, 0, 0, 0)  # PR_SET_PDEATHSIG = 1
    except (OSError, AttributeError):  # not Linux: the parent's own clean-up still applies
        pass
    if os.getppid() != parent_pid:
        os._exit(1)


def fork_with_pipe(child_main: Callable[[int], None]) -> tuple[int, int]:
    """Fork this (single-threaded) process; the child runs ``child_main(write_fd)`` and must
    leave with ``os._exit``. Returns ``(pid, read_fd)`` in the parent.

    ``gc.freeze()`` around the fork: the child never collects (finalizes) what it inherited.
    Also used by :mod:`powerassist.core.parallel`.
    """
    rfd, wfd = os.pipe()
    with warnings.catch_warnings():
        # Python 3.12 warns when the process has other OS threads; here the only other
        # ones are native pools (OpenBLAS's), which are fork-aware
        warnings.simplefilter("ignore", DeprecationWarning)
        gc.freeze()
        pid = -1
        try:
            pid = os.fork()
        finally:
            if pid != 0:
                gc.unfreeze()
    if pid == 0:  # the child
        os.close(rfd)
        try:
            child_main(wfd)
        finally:
            os._exit(1)  # child_main leaves with its own status; this is the last resort
    os.close(wfd)
    return pid, rfd


class _Forked:
    """The child as a fork of this process (this process has one Python thread)."""

    def __init__(self, target, tmp: str):
        self.pid, self.rfd = fork_with_pipe(lambda wfd: _child(target, wfd, tmp))
        try:
            self.sentinel = os.pidfd_open(self.pid)
        except (AttributeError, OSError):  # no pidfd: the pipe's end-of-file alone
            self.sentinel = None

    def kill(self) -> None:
        with contextlib.suppress(OSError):
            os.kill(self.pid, signal.SIGKILL)

    def wait(self) -> int:
        """The exit code (minus the signal number for a signal), once."""
        try:
            _, wstatus = os.waitpid(self.pid, 0)
        finally:
            if self.sentinel is not None:
                os.close(self.sentinel)
                self.sentinel = None
        return os.waitstatus_to_exitcode(wstatus)


class _Clean:
    """The child from the forkserver (a fresh single-threaded process): this process has
    other threads, which a fork would copy mid-work."""

    def __init__(self, target, tmp: str):
        import cloudpickle

        try:
            filters = pickle.loads(cloudpickle.dumps(list(warnings.filters)))
        except Exception:
            filters = None
        payload = pickle.dumps(
            (
                dict(os.environ),
                os.getcwd(),
                list(sys.path),
                filters,
                cloudpickle.dumps(target, protocol=pickle.HIGHEST_PROTOCOL),
            ),
            protocol=pickle.HIGHEST_PROTOCOL,
        )
        rfd, wfd = os.pipe()
        std = []
        for fd in (1, 2):
            try:
                os.fstat(fd)
                std.append(_PassFd(fd))
            except OSError:
                std.append(None)
        try:
            self.proc = _served_process(
                target=_clean_child,
                args=(tmp, payload, _PassFd(wfd), *std),
                name="powerassist-supervised",
            )
            self.proc.start()
        except BaseException:
            os.close(rfd)
            raise
        finally:
            os.close(wfd)
        self.pid, self.rfd, self.sentinel = self.proc.pid, rfd, self.proc.sentinel

    def kill(self) -> None:
        with contextlib.suppress(OSError, ValueError):
            self.proc.kill()

    def wait(self) -> int:
        self.proc.join()
        code = self.proc.exitcode
        with contextlib.suppress(ValueError):
            self.proc.close()
        return 1 if code is None else code


# ---- the parent's side -------------------------------------------------------------------------


def run_supervised(
    target: Callable[[], Any],
    *,
    timeout: float | None = None,
    grace: float = 0.0,
    on_message: Callable[[Any], None] | None = None,
    label: str = "run",
) -> Any:
    """Run ``target()`` in a child process (see the module's docstring: a fork, or a
    forkserver child when this process has other threads); return its result.

    Raises :class:`FmuCrashed` (the child died of a signal), :class:`SupervisedTimeout`
    (``timeout`` s of wall clock passed, plus ``grace`` s for the child's own limit to act: the
    child is then SIGKILLed, whatever it is doing) or
    :class:`SupervisedError` (``target`` raised; the child's one-line message and status).
    A ``KeyboardInterrupt`` in the parent (Ctrl-C, or SIGTERM made one) kills the child and
    propagates. The child's temporary folder is removed in every case.
    """
    tmp = tempfile.mkdtemp(prefix="powerassist_supervised_")
    child = None
    code = None
    killed_by_us = False
    outcome = None
    crumb = rows = None
    try:
        with open(os.path.join(tmp, _CRUMB_FILE), "wb") as fh:
            fh.truncate(mmap.PAGESIZE)
        for stream in (sys.stdout, sys.stderr):
            with contextlib.suppress(Exception):
                stream.flush()
        # only the main thread: a fork is safe (and fast); else a clean child
        how = _Forked if threading.active_count() == 1 else _Clean
        child = how(target, tmp)
        deadline = None if timeout is None else time.monotonic() + float(timeout) + float(grace)
        outcome, killed_by_us = _watch(child, deadline, on_message)
        code = child.wait()
        child = None
        crumb = _read_file(os.path.join(tmp, _CRUMB_FILE))
        if code != 0 or killed_by_us:
            rows = _read_rows(tmp)
    finally:
        if child is not None:  # interrupted: the child must not outlive us
            child.kill()
            with contextlib.suppress(Exception):
                child.wait()
        shutil.rmtree(tmp, ignore_errors=True)
    who, where = _where(crumb)
    if killed_by_us:
        raise SupervisedTimeout(
            f"{who}: wall-clock limit of {timeout:g} s reached{where}: killed"
            + (f" {grace:g} s after it" if grace else ""),
            status=1,
            rows=rows,
        )
    if code is not None and code < 0:
        sig = -code
        name = signal.Signals(sig).name if sig in signal.Signals._value2member_map_ else str(sig)
        raise FmuCrashed(f"{who} crashed ({name}){where}", status=1, rows=rows)
    if outcome is None:
        raise SupervisedError(
            f"{label}: the supervised process ended without a result (exit status {code})",
            1,
            rows=rows,
        )
    kind = outcome[0]
    if kind == "result":
        return outcome[1]
    if kind == "exit":
        raise SystemExit(outcome[1])
    raise SupervisedError(outcome[1], status=outcome[2], rows=rows)


def _watch(child, deadline, on_message):
    """Read the child's messages until its pipe closes (or it ended, or the deadline passed);
    ``(outcome, killed_by_us)``. Closes the pipe."""
    rfd = child.rfd
    buf = b""
    outcome = None
    killed = False

    def take(chunk):
        nonlocal buf, outcome
        buf += chunk
        while len(buf) >= 8:
            (n,) = struct.unpack_from("<Q", buf, 0)
            if len(buf) < 8 + n:
                break
            msg = pickle.loads(buf[8 : 8 + n])
            buf = buf[8 + n :]
            if msg[0] == "message":
                if on_message is not None:
                    on_message(msg[1])
            elif msg[0] in ("stdout", "stderr"):
                stream = sys.stdout if msg[0] == "stdout" else sys.stderr
                with contextlib.suppress(OSError, ValueError):
                    stream.write(msg[1])
                    stream.flush()
            else:
                outcome = msg

    try:
        watch = [rfd] if child.sentinel is None else [rfd, child.sentinel]
        while True:
            wait = None if deadline is None else max(0.0, deadline - time.monotonic())
            ready, _, _ = select.select(watch, [], [], 0.5 if wait is None else min(wait, 0.5))
            if rfd in ready:
                chunk = os.read(rfd, 1 << 16)
                if not chunk:
                    break
                take(chunk)
                continue
            if ready:  # the child ended, but something else holds the pipe: take what is there
                while select.select([rfd], [], [], 0)[0]:
                    chunk = os.read(rfd, 1 << 16)
                    if not chunk:
                        break
                    take(chunk)
                break
            if deadline is not None and time.monotonic() >= deadline:
                child.kill()
                killed = True
                break
    finally:
        os.close(rfd)
        child.rfd = -1
    return outcome, killed


def supervised_command(
    func: Callable[[Any], int],
    timeout_of: Callable[[Any], float | None] | None = None,
    grace: float = 1.0,
    keep: Callable[[Any, KeptRows], str | None] | None = None,
) -> Callable[[Any], int]:
    """``func(args) -> int`` run supervised: a crash or a timeout is one line on stderr and exit
    status 1. ``timeout_of(args)`` gives the wall-clock limit (s, or None); the child's own
    limit gets ``grace`` s to act before the supervisor kills it. Rows the child wrote to its
    :func:`row_sink` before a crash or a kill are handed to ``keep(args, rows)``, which writes
    them where the user asked and returns what to add to the line (``"; 50 rows ... kept in
    o.csv"``)."""

    def run(args) -> int:
        timeout = timeout_of(args) if timeout_of is not None else None
        try:
            return int(
                run_supervised(
                    lambda: func(args),
                    timeout=timeout,
                    grace=grace,
                    label=getattr(func, "__name__", "run"),
                )
            )
        except SupervisedError as err:
            msg = str(err)
            kept = err.rows
            if (
                kept is not None
                and keep is not None
                and isinstance(err, FmuCrashed | SupervisedTimeout)
            ):
                try:
                    msg += keep(args, kept) or ""
                except OSError as werr:
                    from powerassist.app.cli_guard import one_line

                    msg += f"; the {len(kept)} rows computed could not be written: {one_line(werr)}"
            print(f"powerassist: {msg}", file=sys.stderr)
            return err.status

    run.__name__ = getattr(func, "__name__", "run")
    return run
