"""The sweep engine (executors, resume) and MCAP logs."""

import json

import numpy as np
import pytest

from powerassist.core.logs import McapLog, McapTruncatedWarning, partial_path, read_mcap
from powerassist.core.sweep import load_store, run_sweep, store_line


def square(x):
    return x * x


def flaky(x):
    if x == 3:
        raise RuntimeError("case 3 failed")
    return x * x


def never(x):
    raise AssertionError(f"case {x} was already done and must not run again")


def test_local_sweep_in_order(tmp_path):
    out = run_sweep(square, {f"c{i}": i for i in range(6)}, store=tmp_path / "s.jsonl")
    assert out == {f"c{i}": i * i for i in range(6)}
    assert len((tmp_path / "s.jsonl").read_text().splitlines()) == 6


def test_interrupted_sweep_keeps_what_finished_and_resumes(tmp_path):
    store = tmp_path / "s.jsonl"
    cases = {f"c{i}": i for i in range(6)}
    with pytest.raises(RuntimeError, match="case 3 failed"):
        run_sweep(flaky, cases, store=store, executor="local")
    kept = load_store(store)
    assert "c3" not in kept and all(v == int(k[1:]) ** 2 for k, v in kept.items())
    with store.open("a") as fh:
        fh.write('{"key": "c9", "res')  # a crash mid-line is tolerated
    out = run_sweep(square, cases, store=store, resume=True)
    assert out == {f"c{i}": i * i for i in range(6)}
    assert load_store(store) == out
    # each case is stored exactly once: the resumed sweep ran only what was missing
    keys = [
        json.loads(line)["key"] for line in store.read_text().splitlines() if line.endswith("}")
    ]
    assert sorted(keys) == sorted(cases)


def test_resume_runs_nothing_when_complete(tmp_path):
    store = tmp_path / "s.jsonl"
    cases = {"c0": 0, "c1": 1}
    run_sweep(square, cases, store=store)
    assert run_sweep(never, cases, store=store, resume=True) == {"c0": 0, "c1": 1}


def test_a_sweep_in_parts_shares_one_store(tmp_path):
    """keep_others: a study whose sweep runs in parts (vdtg_design) keeps one store for all of
    them. A fresh first part starts it anew; each later part keeps the others' records, and a
    resumed part reuses its own without touching the rest."""
    store = tmp_path / "s.jsonl"
    store.write_text(store_line("old", None, 1))  # an earlier run's record: dropped anew
    assert run_sweep(square, {"a": 2, "b": 3}, store=store) == {"a": 4, "b": 9}
    assert run_sweep(square, {"c": 4}, store=store, keep_others=True) == {"c": 16}
    assert load_store(store) == {"a": 4, "b": 9, "c": 16}
    said = []
    part1 = run_sweep(never, {"a": 2, "b": 3}, store=store, resume=True, keep_others=True,
                      report=said.append)  # fmt: skip
    part2 = run_sweep(never, {"c": 4}, store=store, resume=True, keep_others=True,
                      report=said.append)  # fmt: skip
    assert (part1, part2) == ({"a": 4, "b": 9}, {"c": 16})
    assert "2 of 2 cases kept, 0 redone" in said[0] and "1 of 1 cases kept, 0 redone" in said[1]
    assert load_store(store) == {"a": 4, "b": 9, "c": 16}
    # without keep_others a sweep's store holds its own cases only (as before)
    run_sweep(square, {"c": 4}, store=store, resume=True)
    assert load_store(store) == {"c": 16}


def test_dask_local_cluster():
    pytest.importorskip("dask.distributed")
    out = run_sweep(square, {f"c{i}": i for i in range(4)}, executor="dask-local")
    assert out == {f"c{i}": i * i for i in range(4)}


def test_unknown_executor():
    with pytest.raises(ValueError, match="unknown executor 'gpu'"):
        run_sweep(square, {"a": 1}, executor="gpu")


def test_mcap_round_trip_and_valid_after_error(tmp_path):
    path = tmp_path / "log.mcap"
    with pytest.raises(ZeroDivisionError):
        with McapLog(path) as log:
            log.channel("/arm0/joint", ("q1", "q2"), {"q1": "rad", "q2": "rad"})
            for k in range(5):
                log.write("/arm0/joint", 0.1 * k, [k, -k])
            _ = 1 / 0
    d = read_mcap(path)
    np.testing.assert_allclose(d["/arm0/joint"]["time"], [0.0, 0.1, 0.2, 0.3, 0.4])
    np.testing.assert_allclose(d["/arm0/joint"]["q2"], [0, -1, -2, -3, -4])


def test_mcap_channels_are_json_schema(tmp_path):
    from mcap.reader import make_reader

    path = tmp_path / "log.mcap"
    with McapLog(path) as log:
        log.channel("/a/b", ("x",))
        log.write("/a/b", 0.0, [1.0])
    with open(path, "rb") as fh:
        summary = make_reader(fh).get_summary()
    (schema,) = summary.schemas.values()
    assert schema.encoding == "jsonschema"
    assert json.loads(schema.data)["properties"]["x"]["type"] == "number"
    (channel,) = summary.channels.values()
    assert channel.message_encoding == "json"


# ---- resume knows what changed (issue #12, item 1) ------------------------------------------


def test_resume_redoes_cases_whose_arguments_or_context_changed(tmp_path):
    store = tmp_path / "s.jsonl"
    said = []
    run_sweep(square, {"c0": 2, "c1": 3}, store=store, context={"config": {"dist": 0.01}})
    # the same keys with another argument, or another config: nothing stale is reused
    out = run_sweep(
        square,
        {"c0": 5, "c1": 3},
        store=store,
        resume=True,
        report=said.append,
        context={"config": {"dist": 0.01}},
    )
    assert out == {"c0": 25, "c1": 9}
    assert "1 of 2 cases kept, 1 redone" in said[-1]
    out = run_sweep(
        square,
        {"c0": 5, "c1": 3},
        store=store,
        resume=True,
        report=said.append,
        context={"config": {"dist": 0.005}},
    )
    assert "0 of 2 cases kept, 2 redone" in said[-1]


def test_resume_redoes_cases_after_a_code_change(tmp_path, monkeypatch):
    from powerassist.core import sweep

    store = tmp_path / "s.jsonl"
    run_sweep(square, {"c0": 2}, store=store)
    monkeypatch.setattr(sweep, "code_identity", lambda: {"version": "x", "commit": "other"})
    said = []
    run_sweep(square, {"c0": 2}, store=store, resume=True, report=said.append)
    assert "0 of 1 cases kept, 1 redone" in said[-1]


def test_resume_skips_and_counts_malformed_store_lines(tmp_path):
    store = tmp_path / "s.jsonl"
    cases = {f"c{i}": i for i in range(4)}
    run_sweep(square, cases, store=store)
    lines = store.read_bytes().splitlines()
    c3 = json.loads(lines[3])
    bad = [
        b"123",
        b"null",
        b"{}",
        b'{"key": "c1"}',  # a record without a result
        b"\xff\xfe{not utf-8",
        # c3 again with another value (and its own valid checksum)
        store_line(c3["key"], c3["fingerprint"], -1).strip().encode(),
    ]
    store.write_bytes(b"\n".join(lines[:3] + bad + lines[3:]) + b"\n")
    said = []
    out = run_sweep(flaky_free_square, cases, store=store, resume=True, report=said.append)
    assert out == {f"c{i}": i * i for i in range(4)}
    assert "3 of 4 cases kept" in said[-1] and "6 malformed store lines skipped" in said[-1]
    assert "(1 keys with conflicting values)" in said[-1]
    # the store is clean again: a second resume keeps everything and skips nothing
    run_sweep(never, cases, store=store, resume=True, report=said.append)
    assert "4 of 4 cases kept, 0 redone" in said[-1] and " 0 malformed" in said[-1]


def flaky_free_square(x):
    return x * x


def test_a_record_edited_in_the_store_fails_its_checksum_and_is_redone(tmp_path):
    # issue #20: a value edited in sweep.jsonl was trusted (turned 12 passing checks into 10)
    store = tmp_path / "s.jsonl"
    cases = {f"c{i}": i for i in range(4)}
    run_sweep(square, cases, store=store)
    lines = store.read_text().splitlines()
    at = {json.loads(ln)["key"]: i for i, ln in enumerate(lines)}  # in completion order
    rec = json.loads(lines[at["c2"]])
    assert rec["result"] == 4 and len(rec["checksum"]) == 16
    lines[at["c2"]] = json.dumps({**rec, "result": 5})  # edited by hand, checksum kept as it was
    c3 = json.loads(lines[at["c3"]])
    lines[at["c3"]] = json.dumps({k: v for k, v in c3.items() if k != "checksum"})
    store.write_text("\n".join(lines) + "\n")
    said = []
    out = run_sweep(square, cases, store=store, resume=True, report=said.append)
    assert out == {f"c{i}": i * i for i in range(4)}  # c2 recomputed, not the edited 5
    assert "2 of 4 cases kept" in said[-1]
    assert "2 records failed their checksum (redone)" in said[-1]
    run_sweep(never, cases, store=store, resume=True, report=said.append)
    assert "4 of 4 cases kept" in said[-1] and "0 records failed their checksum" in said[-1]


def test_resume_without_a_store_says_so():
    said = []
    assert run_sweep(square, {"a": 2}, resume=True, report=said.append, executor="local") == {
        "a": 4
    }
    assert "has no store" in said[-1]


@pytest.mark.parametrize("spec", ["bogus", "dask://", "dask://host", "dask://host:0", "dask://h:x"])
def test_bad_executor_refused_before_work(spec, tmp_path):
    with pytest.raises(ValueError, match="executor"):
        run_sweep(never, {"a": 1}, executor=spec, store=tmp_path / "s.jsonl")
    assert not (tmp_path / "s.jsonl").exists()


def test_unreachable_dask_scheduler_is_a_clean_error():
    pytest.importorskip("dask.distributed")
    with pytest.raises(RuntimeError, match="no dask scheduler answers"):
        run_sweep(square, {"a": 1}, executor="dask://127.0.0.1:9")


# ---- logs that survive a kill, runs kept apart (items 2 and 4) ------------------------------


def test_runs_get_their_own_topics(tmp_path):
    from powerassist.core.logs import read_mcap_runs

    path = tmp_path / "log.mcap"
    with McapLog(path) as log:
        for run, sign in (("pdc", 1.0), ("nlpdc", -1.0)):
            log.begin_run(run)
            log.channel("/arm0/joint", ("q1",))
            for k in range(3):
                log.write("/arm0/joint", 0.1 * k, [sign * k])
    d = read_mcap(path)
    assert sorted(d) == ["/nlpdc/arm0/joint", "/pdc/arm0/joint"]
    np.testing.assert_allclose(d["/pdc/arm0/joint"]["q1"], [0, 1, 2])
    runs = read_mcap_runs(path)
    np.testing.assert_allclose(runs["nlpdc"]["/arm0/joint"]["q1"], [0, -1, -2])


def test_a_second_run_on_the_same_topic_needs_begin_run(tmp_path):
    with McapLog(tmp_path / "log.mcap") as log:
        log.channel("/arm0/joint", ("q1",))
        with pytest.raises(ValueError, match="begin_run"):
            log.channel("/arm0/joint", ("q1",))


def test_non_finite_value_stops_the_run_naming_it(tmp_path):
    with McapLog(tmp_path / "log.mcap") as log:
        log.channel("/a", ("x", "y"))
        with pytest.raises(ValueError, match=r"/a\.y is not finite \(nan\) at t = 0\.5 s"):
            log.write("/a", 0.5, [1.0, np.nan])


_WRITER = """
import sys, time
from powerassist.core.logs import McapLog
with McapLog(sys.argv[1], chunk_bytes=4096) as log:
    log.begin_run("r")
    log.channel("/sig", ("x",))
    k = 0
    while True:
        log.write("/sig", k * 1e-3, [float(k)])
        k += 1
        if k == 2000:
            print("ready", flush=True)
        if k > 2000:
            time.sleep(1e-4)
"""


def test_mcap_of_a_sigkilled_run_is_readable(tmp_path):
    import signal
    import subprocess
    import sys

    from mcap.reader import NonSeekingReader

    path = tmp_path / "killed.mcap"
    with subprocess.Popen(
        [sys.executable, "-c", _WRITER, str(path)], stdout=subprocess.PIPE, text=True
    ) as proc:
        try:
            assert proc.stdout.readline().strip() == "ready"
        finally:
            proc.send_signal(signal.SIGKILL)
            proc.wait(timeout=10)
    # the killed log was never finished: it is named .partial, and reading it says what was cut
    assert not path.exists()
    path = partial_path(path)
    with pytest.warns(McapTruncatedWarning, match=r"cut short.*messages read, the last \d+ of"):
        d = read_mcap(path)["/r/sig"]
    assert len(d["x"]) >= 1500  # all but the last chunk(s) of 2000+ messages
    np.testing.assert_array_equal(d["x"], np.arange(len(d["x"])))
    # mcap's own streaming reader (in file order) yields them all before it meets the cut
    seen = 0
    with open(path, "rb") as fh:
        try:
            for _ in NonSeekingReader(fh).iter_messages(log_time_order=False):
                seen += 1
        except Exception:  # the truncated last chunk
            pass
    assert seen == len(d["x"])


_POOL = """
import sys, time
from powerassist.core.sweep import run_sweep
import os

def slow(x):
    with open(sys.argv[1] + f".{os.getpid()}", "w"):
        pass
    time.sleep(60)
    return x

if __name__ == "__main__":
    run_sweep(slow, {"a": 1, "b": 2})
"""


def test_pool_workers_die_with_their_parent(tmp_path):
    import os
    import signal
    import subprocess
    import sys
    import time

    script = tmp_path / "pool.py"
    script.write_text(_POOL)
    marker = tmp_path / "worker"
    proc = subprocess.Popen([sys.executable, str(script), str(marker)], stderr=subprocess.DEVNULL)
    # (no `with`: the parent is SIGKILLed below and waited for)
    deadline = time.monotonic() + 30
    while len(list(tmp_path.glob("worker.*"))) < 2 and time.monotonic() < deadline:
        time.sleep(0.1)
    pids = [int(p.suffix[1:]) for p in tmp_path.glob("worker.*")]
    assert len(pids) == 2
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=10)

    def alive(pid):
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return False
        with open(f"/proc/{pid}/stat") as fh:  # a zombie waiting for init counts as dead
            return fh.read().split()[2] != "Z"

    deadline = time.monotonic() + 10
    while any(alive(p) for p in pids) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not any(alive(p) for p in pids)


def _pid(_):
    import os

    return os.getpid()


def test_local_pool_is_recycled_after_max_tasks_per_child():
    from powerassist.core.sweep import RecyclingProcessPool

    pool = RecyclingProcessPool(max_workers=2, max_tasks_per_child=2)
    try:
        pids = run_sweep(_pid, {f"c{i}": i for i in range(12)}, executor=pool)
    finally:
        pool.shutdown()
    # 12 cases, at most 2 x 2 per pool: at least 3 pools, so more than 2 distinct workers
    assert len(set(pids.values())) > 2
