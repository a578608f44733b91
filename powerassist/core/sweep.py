"""The sweep engine shared by the studies: cases over a ``concurrent.futures.Executor``.

- ``local`` (default): a process pool over all cores (Drake holds the GIL while Python systems
  run, so threads would not help);
- ``dask-local``: a dask.distributed ``LocalCluster`` on this machine;
- ``dask://HOST:PORT``: an existing dask.distributed scheduler, for users who outgrow one
  machine.

Dask is the optional extra ``powerassist[cluster]``. Results are appended to a JSON-lines store
as each case completes (flushed), so an interrupted sweep keeps what it finished and
``resume=True`` runs only the rest. A tqdm bar shows progress.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Iterable
from concurrent.futures import Executor, ProcessPoolExecutor, as_completed
from contextlib import contextmanager
from pathlib import Path

from tqdm import tqdm


@contextmanager
def executor_from_spec(spec: str | None = None):
    """Yield an Executor for ``spec`` (``None``/``"local"``, ``"dask-local"``, ``"dask://HOST:PORT"``)."""
    spec = spec or "local"
    if spec == "local":
        with ProcessPoolExecutor(max_workers=os.cpu_count()) as ex:
            yield ex
        return
    if spec == "dask-local" or spec.startswith("dask://"):
        try:
            from dask.distributed import Client, LocalCluster
        except ImportError as err:
            raise RuntimeError(
                f"executor {spec!r} needs dask.distributed: pip install 'powerassist[cluster]'"
            ) from err
        if spec == "dask-local":
            cluster = LocalCluster(
                n_workers=os.cpu_count() or 1,
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
            )
            client = Client(cluster)
        else:
            cluster = None
            client = Client("tcp://" + spec.removeprefix("dask://"))
        try:
            yield client.get_executor()
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
        return
    raise ValueError(
        f"unknown executor {spec!r}; expected 'local', 'dask-local' or 'dask://HOST:PORT'"
    )


def load_store(path: Path) -> dict[str, object]:
    """Finished cases in a JSON-lines store (a truncated last line, from a crash, is ignored)."""
    done = {}
    if path is None or not Path(path).exists():
        return done
    for line in Path(path).read_text().splitlines():
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:
            continue
        done[rec["key"]] = rec["result"]
    return done


def run_sweep(
    fn: Callable,
    cases: dict[str, object] | Iterable[tuple[str, object]],
    *,
    store: Path | None = None,
    executor: Executor | str | None = None,
    resume: bool = False,
    desc: str = "sweep",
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
        Skip the cases already in ``store``. Without it an existing store is started anew.
    """
    cases = dict(cases)
    if store is not None:
        store = Path(store)
        store.parent.mkdir(parents=True, exist_ok=True)
        if not resume and store.exists():
            store.unlink()
    done = load_store(store) if resume else {}
    todo = {k: a for k, a in cases.items() if k not in done}
    results = {k: v for k, v in done.items() if k in cases}
    if todo:
        fh = open(store, "a") if store is not None else None
        if fh is not None and store.stat().st_size and not store.read_bytes().endswith(b"\n"):
            fh.write("\n")  # end a line cut by a crash, so the next record starts clean
        try:
            if isinstance(executor, Executor):
                results.update(_drive(executor, fn, todo, fh, desc, len(cases), len(results)))
            else:
                with executor_from_spec(executor) as ex:
                    results.update(_drive(ex, fn, todo, fh, desc, len(cases), len(results)))
        finally:
            if fh is not None:
                fh.close()
    return {k: results[k] for k in cases}


def _drive(ex: Executor, fn, todo, fh, desc, total, initial):
    out = {}
    futures = {ex.submit(fn, args): key for key, args in todo.items()}

    def record(fut):
        key = futures[fut]
        out[key] = fut.result()
        if fh is not None:
            fh.write(json.dumps({"key": key, "result": out[key]}) + "\n")
            fh.flush()

    try:
        with tqdm(total=total, initial=initial, desc=desc, unit="case") as bar:
            for fut in as_completed(futures):
                record(fut)
                bar.update(1)
    except BaseException:
        # A failure or an interrupt: cancel what has not started, keep what still finishes.
        for f in futures:
            f.cancel()
        for f in futures:
            if not f.cancelled() and futures[f] not in out:
                try:
                    record(f)
                except BaseException:  # the first error is the one re-raised
                    pass
        raise
    return out
