"""The sweep engine shared by the studies: cases over a ``concurrent.futures.Executor``.

- ``local`` (default): a process pool over all cores (Drake holds the GIL while Python systems
  run, so threads would not help); its workers die with their parent (a parent-death signal) and
  are replaced by fresh ones every ``max_tasks_per_child`` cases (bounded memory: pydrake never
  frees Python systems, drake#22515);
- ``dask-local``: a dask.distributed ``LocalCluster`` on this machine;
- ``dask://HOST:PORT``: an existing dask.distributed scheduler, for users who outgrow one
  machine.

Dask is the optional extra ``powerassist[cluster]``. Results are appended to a JSON-lines store
as each case completes (flushed), so an interrupted sweep keeps what it finished and
``resume=True`` runs only the rest. Every record carries a *fingerprint* of everything that
determines it: the case's key and arguments, the sweep's ``context`` (the study
and its config) and the code (package version, git commit and a digest of the sources). On
resume a record whose fingerprint differs is redone, and so is any malformed line (not JSON, not
an object, no key or result, invalid UTF-8, or a key stored twice with different values), and
any record whose *checksum* (a digest of its key, fingerprint and result, stored in it) does
not match its content: a value edited by hand or flipped on disk is redone, not trusted. How
many of each is reported. The store is rewritten atomically on resume; appends are flushed
line by line, so a crash leaves at most one partial last line (malformed, redone). A write
that fails (a full disk) raises one line naming the store. A tqdm bar shows progress.
"""

from __future__ import annotations

import hashlib
import json
import os
import signal
import sys
from collections.abc import Callable, Iterable
from concurrent.futures import (
    FIRST_COMPLETED,
    CancelledError,
    Executor,
    Future,
    ProcessPoolExecutor,
    wait,
)
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager, suppress
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

from tqdm import tqdm

from powerassist.core.atomic import AtomicWriteError, atomic_open, describe_os_error
from powerassist.core.progress import progress, quiet

EXECUTORS = ("local", "dask-local", "dask://HOST:PORT")

#: Cases a local pool's worker runs before the pool is replaced by fresh workers.
MAX_TASKS_PER_CHILD = 50


def one_line_of(err: BaseException) -> str:
    return " ".join((str(err) or type(err).__name__).split())


class DaskClusterLost(RuntimeError):
    """The dask scheduler stopped answering, or lost every worker, during a sweep."""


class SweepInterrupted(KeyboardInterrupt):
    """Raised in the main process by SIGTERM (see :func:`terminate_as_interrupt`)."""


def check_executor_spec(spec: str | None, probe: bool = False) -> str:
    """Return ``spec`` normalised, or raise ``ValueError`` naming the allowed forms (no work done).

    With ``probe``, a ``dask://`` scheduler must also accept a TCP connection within 3 s
    (``RuntimeError`` otherwise), so an unreachable one is refused before any work.
    """
    spec = "local" if spec is None else spec
    if spec in ("local", "dask-local"):
        return spec
    if isinstance(spec, str) and spec.startswith("dask://"):
        host, _, port = spec.removeprefix("dask://").rpartition(":")
        if not host or not port.isdigit() or not 0 < int(port) < 65536:
            raise ValueError(f"executor {spec!r}: expected dask://HOST:PORT with a port 1-65535")
        if probe:
            import socket

            try:
                socket.create_connection((host, int(port)), timeout=3).close()
            except OSError as err:
                raise RuntimeError(
                    f"executor {spec!r}: no dask scheduler answers at {host}:{port} ({err})"
                ) from err
        return spec
    raise ValueError(
        f"unknown executor {spec!r}; expected 'local', 'dask-local' or 'dask://HOST:PORT'"
    )


def _die_with_parent(parent_pid: int) -> None:
    """Pool-worker initializer: the kernel kills this worker when its parent dies (Linux)."""
    from powerassist.core.supervise import die_with_parent

    die_with_parent(parent_pid)
    # SIGINT goes to the whole process group on Ctrl-C: the parent decides, workers go on
    signal.signal(signal.SIGINT, signal.SIG_IGN)


_CASE_AT = 512  # the case key's place in a worker's breadcrumb page (after supervise's)


def _worker_init(parent_pid: int, crumb_dir: str) -> None:
    """Pool-worker initializer: die with the parent; keep a breadcrumb page in a file."""
    _die_with_parent(parent_pid)
    import mmap

    from powerassist.core import supervise

    path = os.path.join(crumb_dir, f"{os.getpid()}.crumb")
    try:
        with open(path, "wb") as fh:
            fh.truncate(mmap.PAGESIZE)
        fd = os.open(path, os.O_RDWR)
        try:
            supervise._crumb = mmap.mmap(fd, mmap.PAGESIZE)
        finally:
            os.close(fd)
    except OSError:  # no breadcrumb: a crash is then reported without the case
        pass


def _run_case(fn, key: str, args):
    """Run one case in a pool worker with its key in the worker's breadcrumb."""
    from powerassist.core import supervise

    crumb = supervise._crumb
    if crumb is not None:
        data = key.encode()[:2048]
        crumb[_CASE_AT : _CASE_AT + 2] = len(data).to_bytes(2, "little")
        crumb[_CASE_AT + 2 : _CASE_AT + 2 + len(data)] = data
        crumb[0] = 0
        crumb[16:161] = bytes(145)  # no FMU call noted yet in this case
    try:
        return fn(args)
    finally:
        if crumb is not None:
            crumb[_CASE_AT : _CASE_AT + 2] = b"\0\0"


def _read_crumb_file(crumb_dir: str, pid: int):
    try:
        with open(os.path.join(crumb_dir, f"{pid}.crumb"), "rb") as fh:
            return fh.read()
    except OSError:
        return bytes(4096)


def _read_case(path: str) -> str | None:
    try:
        with open(path, "rb") as fh:
            page = fh.read()
    except OSError:
        return None
    n = int.from_bytes(page[_CASE_AT : _CASE_AT + 2], "little")
    return page[_CASE_AT + 2 : _CASE_AT + 2 + n].decode(errors="replace") if n else None


class SweepCaseCrashed(RuntimeError):
    """A case's process died of a signal (a segfault or abort in an FMU); the others ran."""


class RecyclingProcessPool(Executor):
    """A fork-based process pool replaced by fresh workers every ``max_tasks_per_child`` cases.

    Python 3.11's own ``max_tasks_per_child`` needs the spawn start method (a fresh interpreter
    per worker) and hung in our trial on 3.11.7 (spawn and forkserver alike); this pool forks, and when its workers have run
    ``max_workers * max_tasks_per_child`` cases it waits for the running ones and starts a new
    pool. Workers die with their parent (``PR_SET_PDEATHSIG``).
    """

    def __init__(self, max_workers: int | None = None, max_tasks_per_child: int = 50):
        import tempfile

        self.max_workers = max_workers or os.cpu_count() or 1
        self.limit = self.max_workers * max_tasks_per_child
        self._pool = None
        self._count = 0
        # each worker's breadcrumb (its case and FMU call) in a file-backed page: readable
        # after the worker died of a segfault (see crashed_cases)
        self.crumb_dir = tempfile.mkdtemp(prefix="powerassist_sweep_")
        self._procs: dict = {}

    def _new_pool(self):
        return ProcessPoolExecutor(
            max_workers=self.max_workers,
            initializer=_worker_init,
            initargs=(os.getpid(), self.crumb_dir),
        )

    def crashed_cases(self) -> dict[str, str]:
        """After the pool broke: ``{case key: one line}`` for each worker that died of a
        signal while running a case ("FMU X crashed (SIGSEGV) in fmi2DoStep at t = ...")."""
        from powerassist.core import supervise

        procs = dict(self._procs)
        if self._pool is not None:
            procs.update(getattr(self._pool, "_processes", None) or {})
        out = {}
        for pid, proc in procs.items():
            code = getattr(proc, "exitcode", None)
            if code is None:
                with suppress(Exception):
                    proc.join(timeout=2)
                code = getattr(proc, "exitcode", None)
            if code is None or code >= 0 or -code == signal.SIGTERM:
                continue  # alive, exited, or terminated by the executor after the break
            key = _read_case(os.path.join(self.crumb_dir, f"{pid}.crumb"))
            if key is None:
                continue
            who, where = supervise._where(_read_crumb_file(self.crumb_dir, pid))
            name = (
                signal.Signals(-code).name
                if -code in signal.Signals._value2member_map_
                else str(-code)
            )
            subject = who if who.startswith("FMU") else "its worker"
            out[key] = f"case {key}: {subject} crashed ({name}){where}"
        return out

    def _remember_processes(self) -> None:
        if self._pool is not None:
            self._procs.update(getattr(self._pool, "_processes", None) or {})

    def submit(self, fn, /, *args, **kwargs) -> Future:
        if self._pool is not None and self._count >= self.limit:
            self._pool.shutdown(wait=True)  # let the running cases finish, then recycle
            self._pool = None
        if self._pool is None:
            self._pool, self._count = self._new_pool(), 0
        self._count += 1
        fut = self._pool.submit(fn, *args, **kwargs)
        self._remember_processes()
        return fut

    def kill(self) -> None:
        """Stop at once: cancel what has not started and kill the workers."""
        if self._pool is not None:
            procs = list((getattr(self._pool, "_processes", None) or {}).values())
            self._pool.shutdown(wait=False, cancel_futures=True)
            for p in procs:
                if p.is_alive():
                    p.kill()
            for p in procs:
                p.join(timeout=5)
            self._pool = None

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=wait, cancel_futures=cancel_futures)
            self._pool = None
        import shutil

        shutil.rmtree(self.crumb_dir, ignore_errors=True)

    def restart(self) -> None:
        """After the pool broke: kill what is left and start afresh at the next submit."""
        self.kill()
        self._procs.clear()
        for f in os.listdir(self.crumb_dir):
            with suppress(OSError):
                os.unlink(os.path.join(self.crumb_dir, f))


@contextmanager
def executor_from_spec(spec: str | None = None):
    """Yield an Executor for ``spec`` (``None``/``"local"``, ``"dask-local"``, ``"dask://HOST:PORT"``)."""
    spec = check_executor_spec(spec, probe=True)  # an unreachable scheduler fails at once
    if spec == "local":
        ex = RecyclingProcessPool(os.cpu_count(), MAX_TASKS_PER_CHILD)
        try:
            yield ex
        except BaseException:
            ex.kill()
            raise
        ex.shutdown(wait=True)
        return
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError as err:
        raise RuntimeError(
            f"executor {spec!r} needs dask.distributed: pip install 'powerassist[cluster]'"
        ) from err
    import logging

    # distributed logs every lost connection with its traceback (~130 lines when the scheduler
    # goes): the sweep says it in one line instead
    quiet_logs = {n: logging.getLogger(n).level for n in ("distributed", "tornado")}
    for n in quiet_logs:
        logging.getLogger(n).setLevel(logging.CRITICAL)
    cluster = None
    try:
        if spec == "dask-local":
            from importlib.util import find_spec

            # loopback only, the dashboard too (on a free port; only if bokeh is installed)
            cluster = LocalCluster(
                n_workers=os.cpu_count() or 1,
                threads_per_worker=1,
                processes=True,
                host="127.0.0.1",
                dashboard_address="127.0.0.1:0" if find_spec("bokeh") else None,
                silence_logs=logging.CRITICAL,
            )
            client = Client(cluster)
        else:
            address = "tcp://" + spec.removeprefix("dask://")
            try:
                client = Client(address, timeout="5s")
            except (OSError, TimeoutError) as err:
                raise RuntimeError(
                    f"executor {spec!r}: no dask scheduler answers at {address} ({err})"
                ) from err
        ex = client.get_executor()
        ex._powerassist_health = _DaskHealth(client, spec)
        try:
            yield ex
        finally:
            with suppress(Exception):
                client.close(timeout=2)
            if cluster is not None:
                with suppress(Exception):
                    cluster.close(timeout=5)
    finally:
        for n, level in quiet_logs.items():
            logging.getLogger(n).setLevel(level)


#: A dask sweep whose scheduler does not answer, or that has no worker, for this long (s) stops
#: with one line (the finished cases are kept in the store).
DASK_LOST_SECONDS = 10.0


class _DaskHealth:
    """Polled by the sweep while it waits: a reason to stop, or None while the cluster works."""

    def __init__(self, client, spec: str, grace: float | None = None):
        self.client, self.spec = client, spec
        self.grace = DASK_LOST_SECONDS if grace is None else grace
        self.bad_since: float | None = None

    def __call__(self) -> str | None:
        import time

        try:
            n = len(self.client.nthreads(callback_timeout=2))  # one round trip to the scheduler
            reason = None if n else "has no workers left"
        except Exception as err:
            reason = f"does not answer ({type(err).__name__})"
        now = time.monotonic()
        if reason is None:
            self.bad_since = None
            return None
        if self.bad_since is None:
            self.bad_since = now
        if now - self.bad_since >= self.grace:
            return f"dask cluster {self.spec!r}: the scheduler {reason} for {self.grace:g} s"
        return None


# ---- fingerprints --------------------------------------------------------------------------


def _canonical(obj) -> str:
    return json.dumps(obj, sort_keys=True, default=repr, separators=(",", ":"))


@lru_cache(maxsize=1)
def code_identity() -> dict[str, str]:
    """Package version, git commit and a digest of the package's sources (.py, .c, .h, .xml)."""
    from powerassist import __version__
    from powerassist.core.results import git_commit

    root = Path(__file__).resolve().parents[1]  # powerassist/
    dirs = [root]
    from importlib.util import find_spec

    for sub in ("systems", "diagrams", "studies", "fmus"):  # located, not imported
        spec = find_spec(f"powerassist.{sub}")
        if spec is not None and spec.submodule_search_locations:
            dirs += [Path(p).resolve() for p in spec.submodule_search_locations]
    h = hashlib.sha256()
    for d in dict.fromkeys(dirs):
        for p in sorted(d.rglob("*")):
            if p.suffix in (".py", ".c", ".h", ".xml", ".urdf") and "__pycache__" not in p.parts:
                h.update(str(p.relative_to(d.parent)).encode())
                h.update(p.read_bytes())
    return {"version": __version__, "commit": git_commit(root), "sources": h.hexdigest()[:16]}


def fingerprint(key: str, args, context=None) -> str:
    """A digest of everything that determines one case's record."""
    blob = _canonical({"key": key, "args": args, "context": context, "code": code_identity()})
    return hashlib.sha256(blob.encode()).hexdigest()[:32]


def record_checksum(key: str, fp: str | None, result) -> str:
    """The digest a store record carries of its own content (key, fingerprint, result)."""
    blob = _canonical({"key": key, "fingerprint": fp, "result": result})
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def store_line(key: str, fp: str | None, result) -> str:
    """One store record as a JSON line (with its checksum and the newline)."""
    rec = {"key": key, "fingerprint": fp, "result": result}
    rec["checksum"] = record_checksum(key, fp, result)
    return json.dumps(rec) + "\n"


# ---- the store -----------------------------------------------------------------------------


@dataclass
class StoreContents:
    """What a JSON-lines store holds: ``records[key] = (fingerprint, result)``."""

    records: dict[str, tuple[str | None, object]] = field(default_factory=dict)
    malformed: int = 0  # lines that are not a record (bad JSON or UTF-8, not an object, ...)
    conflicting: int = 0  # keys stored more than once with different values (all dropped)
    corrupt: int = 0  # records whose checksum does not match their content (dropped: redone)
    failed: int = 0  # cases recorded as crashed (redone)


def read_store(path: Path | None) -> StoreContents:
    """Parse a store, tolerating anything a crash, a disk error or a hand edit leaves behind."""
    out = StoreContents()
    if path is None or not Path(path).exists():
        return out
    seen: dict[str, tuple[str | None, str]] = {}
    bad_keys: set[str] = set()
    for raw in Path(path).read_bytes().split(b"\n"):
        if not raw.strip():
            continue
        try:
            rec = json.loads(raw.decode("utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError):
            out.malformed += 1
            continue
        if isinstance(rec, dict) and isinstance(rec.get("key"), str) and "failed" in rec:
            out.failed += 1  # a case that crashed: redone, not a result
            continue
        if not (isinstance(rec, dict) and isinstance(rec.get("key"), str) and "result" in rec):
            out.malformed += 1
            continue
        key, fp = rec["key"], rec.get("fingerprint")
        if rec.get("checksum") != record_checksum(key, fp, rec["result"]):
            out.corrupt += 1  # edited, flipped on disk, or written before checksums: redone
            continue
        value = (fp, _canonical(rec["result"]))
        if key in seen and seen[key] != value:
            bad_keys.add(key)
            continue
        seen[key] = value
        out.records[key] = (fp, rec["result"])
    for key in bad_keys:
        out.records.pop(key, None)
    out.conflicting = len(bad_keys)
    return out


def load_store(path: Path) -> dict[str, object]:
    """Finished cases in a JSON-lines store, ``{key: result}`` (malformed lines are ignored)."""
    return {k: r for k, (_fp, r) in read_store(path).records.items()}


def _say(msg: str) -> None:
    if not quiet():  # powerassist --quiet: errors only
        tqdm.write(msg, file=sys.stderr)


def run_sweep(
    fn: Callable,
    cases: dict[str, object] | Iterable[tuple[str, object]],
    *,
    store: Path | None = None,
    executor: Executor | str | None = None,
    resume: bool = False,
    desc: str = "sweep",
    context=None,
    report: Callable[[str], None] | None = None,
    keep_others: bool = False,
) -> dict[str, object]:
    """Run ``fn(args)`` for every case and return ``{key: result}`` in the order of ``cases``.

    Parameters
    ----------
    fn : callable
        A picklable top-level function; its result must be JSON-serialisable.
    cases : dict or iterable of (key, args)
        Case keys (str, unique) and the argument passed to ``fn``.
    store : path, optional
        JSON-lines file the results are appended to as they complete.
    executor : Executor or spec string, optional
        See :func:`executor_from_spec`; default: a local process pool.
    resume : bool
        Reuse the cases in ``store`` whose fingerprint matches; redo the rest. Without it an
        existing store is started anew.
    context : JSON-able, optional
        Everything besides a case's arguments that determines its result (the study, its
        config); part of each record's fingerprint.
    report : callable, optional
        Receives the one-line resume summary (default: printed to stderr).
    keep_others : bool
        Keep the store's records of keys that are not cases of this call as they are (a study
        whose sweep runs in parts, one store for all). Without it the store holds this call's
        cases only.
    """
    cases = dict(cases)
    if not isinstance(executor, Executor):
        executor = check_executor_spec(executor)  # refuse a bad spec before any work
    say = report or _say
    fps = {k: fingerprint(k, a, context) for k, a in cases.items()}
    results: dict[str, object] = {}
    if store is not None:
        store = Path(store)
        store.parent.mkdir(parents=True, exist_ok=True)
        got = read_store(store) if (resume or keep_others) else StoreContents()
        others = {k: v for k, v in got.records.items() if k not in cases} if keep_others else {}
        if resume:
            stale = 0
            for k, (fp, r) in got.records.items():
                if k in cases and fp == fps[k]:
                    results[k] = r
                elif k in cases:
                    stale += 1
            say(
                f"{desc}: resume from {store}: {len(results)} of {len(cases)} cases kept, "
                f"{stale} redone (parameters, config or code changed), "
                f"{got.corrupt} records failed their checksum (redone), "
                f"{got.malformed + got.conflicting} malformed store lines skipped "
                f"({got.conflicting} keys with conflicting values)"
            )
        # rewrite the store with only what is kept (atomic), then append
        with atomic_open(store, "w") as fh:
            for k, (fp, r) in others.items():
                fh.write(store_line(k, fp, r))
            for k, r in results.items():
                fh.write(store_line(k, fps[k], r))
    elif resume:
        say(f"{desc}: --resume has no effect: this sweep has no store")
    todo = {k: a for k, a in cases.items() if k not in results}
    if todo:
        try:
            fh = open(store, "a") if store is not None else None
        except OSError as err:
            raise AtomicWriteError(err.errno, describe_os_error(store, err)) from err
        try:
            if isinstance(executor, Executor):
                results.update(_drive(executor, fn, todo, fh, fps, desc, len(cases), len(results)))
            else:
                with executor_from_spec(executor) as ex:
                    results.update(_drive(ex, fn, todo, fh, fps, desc, len(cases), len(results)))
        except BaseException:
            if fh is not None:  # closing flushes again and may fail again: the first error counts
                with suppress(OSError):
                    fh.close()
            raise
        if fh is not None:
            try:
                fh.close()
            except OSError as err:
                raise AtomicWriteError(err.errno, describe_os_error(store, err)) from err
    return {k: results[k] for k in cases}


def _drive(ex: Executor, fn, todo, fh, fps, desc, total, initial):
    """Keep ``2 x workers`` cases in flight (all of them on dask), store each as it completes."""
    out = {}
    pending = iter(todo.items())
    in_flight: dict[Future, str] = {}
    workers = getattr(ex, "max_workers", None) or getattr(ex, "_max_workers", None)
    width = 2 * workers if workers else len(todo)  # a cluster schedules what it is given
    health = getattr(ex, "_powerassist_health", None)  # a dask cluster's watchdog

    ours = isinstance(ex, RecyclingProcessPool)
    crashed: dict[str, str] = {}
    args_of = dict(todo)
    again: list[str] = []  # cases to run again after the pool broke under them

    def submit(key):
        if ours:
            return ex.submit(_run_case, fn, key, args_of[key])
        return ex.submit(fn, args_of[key])

    def fill():
        while again and len(in_flight) < width:
            key = again.pop(0)
            in_flight[submit(key)] = key
        for key, _args in pending:
            in_flight[submit(key)] = key
            if len(in_flight) >= width:
                return

    unnamed = []  # pool breaks with no case to name (a worker died between cases)

    def broken(err):
        """The pool broke: name the crashed case, record it failed, run the others again.

        A break that names no case (a worker died outside any case, or its exit status was
        not in yet) restarts the pool and runs the cases again, once: a case that crashed
        then crashes again and is named. A second such break raises."""
        found = ex.crashed_cases()
        if not found:
            if unnamed:
                raise err
            unnamed.append(err)
            _say(f"{desc}: a worker process died outside any case; its cases run again")
        crashed.update(found)
        for key, msg in found.items():
            if fh is not None:
                try:
                    fh.write(json.dumps({"key": key, "failed": msg}) + "\n")
                    fh.flush()
                except OSError as werr:
                    raise AtomicWriteError(werr.errno, describe_os_error(fh.name, werr)) from werr
            _say(f"{desc}: {msg}; the other cases go on")
        for f in list(in_flight):
            key = in_flight.pop(f)
            if f.done() and not f.cancelled() and f.exception() is None:
                in_flight[f] = key
                record(f)
            elif key not in found:
                again.append(key)
        ex.restart()

    def record(fut):
        key = in_flight.pop(fut)
        try:
            out[key] = fut.result()
        except CancelledError as err:
            if health is None:
                raise
            # dask cancels what the scheduler connection took with it
            raise DaskClusterLost(
                f"dask cluster {health.spec!r}: case {key} was cancelled ({one_line_of(err)}): "
                f"the scheduler connection was lost; {len(out) + initial} finished cases kept"
                + (f" in {fh.name} (--resume continues)" if fh is not None else "")
            ) from err
        if fh is not None:
            try:
                fh.write(store_line(key, fps[key], out[key]))
                fh.flush()
            except OSError as err:  # a full disk: one line naming the store
                raise AtomicWriteError(err.errno, describe_os_error(fh.name, err)) from err

    try:
        fill()  # the first workers fork before the progress bar starts its thread
        with progress(total=total, initial=initial, desc=desc, unit="case") as bar:
            while in_flight:
                done, _ = wait(
                    list(in_flight),
                    timeout=1.0 if health is not None else None,
                    return_when=FIRST_COMPLETED,
                )
                if not done and health is not None and (lost := health()) is not None:
                    raise DaskClusterLost(
                        f"{lost}; {len(out) + initial} finished cases kept"
                        + (f" in {fh.name} (--resume continues)" if fh is not None else "")
                    )
                for fut in done:
                    if fut not in in_flight:
                        continue  # handled with a broken pool
                    err = None if fut.cancelled() else fut.exception()
                    if ours and isinstance(err, BrokenProcessPool):
                        n = len(crashed)
                        broken(err)
                        bar.update(len(crashed) - n)
                        break
                    record(fut)
                    bar.update(1)
                fill()
        if crashed:
            first = next(iter(crashed.values()))
            raise SweepCaseCrashed(
                f"{desc}: {first}"
                + (f" (and {len(crashed) - 1} more cases crashed)" if len(crashed) > 1 else "")
                + f"; recorded as failed, {len(out) + initial} other cases finished"
                + (f" and kept in {fh.name}" if fh is not None else "")
            )
    except KeyboardInterrupt:
        # Ctrl-C or SIGTERM: keep what has finished, do not wait for the rest.
        for f in list(in_flight):
            if f.done() and not f.cancelled() and f.exception() is None:
                record(f)
            else:
                f.cancel()
        raise
    except (DaskClusterLost, SweepCaseCrashed):
        for f in list(in_flight):  # nothing will finish: keep what already did
            if f.done() and not f.cancelled() and f.exception() is None:
                record(f)
        raise
    except BaseException:
        # A failing case: cancel what has not started, keep what still finishes.
        for f in list(in_flight):
            f.cancel()
        for f in list(in_flight):
            if not f.cancelled():
                try:
                    record(f)
                except BaseException:  # the first error is the one re-raised
                    in_flight.pop(f, None)
        raise
    return out


@contextmanager
def terminate_as_interrupt():
    """Within the block, SIGTERM raises :class:`SweepInterrupted` (a ``KeyboardInterrupt``).

    So a terminated run unwinds like Ctrl-C: the store keeps the finished cases and an open
    MCAP log is finished. Only in the main thread; elsewhere a no-op.
    """
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, frame):
        raise SweepInterrupted(f"terminated by signal {signum}")

    old = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)
