"""The sweep engine (executors, resume) and MCAP logs."""

import json

import numpy as np
import pytest

from powerassist.core.logs import McapLog, read_mcap
from powerassist.core.sweep import load_store, run_sweep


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
