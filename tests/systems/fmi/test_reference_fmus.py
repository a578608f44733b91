"""Every Modelica Association Reference FMU (FMI 2.0 and 3.0) through both wrappers and the CLI (issue #9).

The FMUs are third-party binaries whose FMI layer checks the call sequence strictly. They are
found at ``$POWERASSIST_REFERENCE_FMUS`` or at ``../shared/reference-fmus`` from the project
root; without them these tests skip with a message, unless ``POWERASSIST_REQUIRE_REFERENCE_FMUS=1``
(set by ``.ci/run``), which turns the skip into a failure.

Each FMU and interface is one test id. Compared with ``fmpy.simulate_fmu`` at the same settings:

- Co-Simulation at the same communication step: every output within 1e-9 (they agree to
  round-off), the same number of samples, the termination at the same time;
- Model Exchange (Drake's RK3 at accuracy 1e-8 vs fmpy's CVode at rtol 1e-10): every output
  within 1e-5 of the output's range at the regular output times away from events, and the
  event times within 1e-5 s;
- the FMU's own reference result (``extra/org.fmi-standard.fmi-ls-ref/MODEL_out.csv``, the
  Reference FMUs' Co-Simulation of the default experiment) within 1e-9 of each column's range.
"""

from __future__ import annotations

import csv
import functools
import zipfile

import fmpy
import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from powerassist.fmus import reference
from powerassist.systems.fmi.fmu_co_simulation_system import FmuCoSimulationSystem
from powerassist.systems.fmi.fmu_common import NUMERIC_TYPES, open_model_description, port_name
from powerassist.systems.fmi.fmu_model_exchange_system import FmuModelExchangeSystem

ROOT = reference.PROJECT_ROOT


def _fmus():
    folder = reference.reference_fmus_folder()
    found = sorted(folder.glob("[23].0/*.fmu")) if folder is not None else []
    if found:
        return [pytest.param(p, id=f"{p.parent.name}-{p.stem}") for p in found]
    return [pytest.param(None, id="reference-fmus-missing")]


FMUS = _fmus()


def _need(path):
    if path is None:
        reference.need()  # skips, or fails under POWERASSIST_REQUIRE_REFERENCE_FMUS=1
    return path


#: short stop times where the model allows (s); None: the default experiment's
STOP = {"Dahlquist": 2.0, "VanDerPol": 3.0, "StateSpace": 2.0, "Feedthrough": 1.0}
#: non-default inputs, to see them applied before the first outputs are read
FEEDTHROUGH_INPUTS = {
    "Float64_continuous_input": 1.5,
    "Float64_discrete_input": 2.5,
    "Int32_input": 3,
    "Boolean_input": True,
    "Enumeration_input": 2,
}
# issue #20 audit. CS_TOL: same code path: the same FMU binary's doStep with the same step
# and inputs at the same communication points (Reference FMUs integrate with fixed steps of
# +, *): bit-identical on any IEEE machine (measured 0 on every FMU, times too); the CLI's CSV
# holds repr() of each float (exact round trip). CSV_TOL: the same FMU arithmetic, printed
# with 17 significant digits (a single rounding, 5.6e-17 relative); 1e-9 of the range.
# ME_TOL and EVENT_TOL: two integrators (RK3 at 1e-8, CVODE at rtol 1e-10), see the docstring.
CS_TOL, ME_TOL, EVENT_TOL, CSV_TOL = 1e-9, 1e-5, 1e-5, 1e-9


def _settings(path):
    md = open_model_description(path)
    de = md.defaultExperiment
    stop = STOP.get(path.stem, float(de.stopTime))
    h = float(de.stepSize) if de.stepSize else 0.1 if stop >= 1 else stop / 10
    inputs = {}
    for v in md.modelVariables:
        if v.causality == "input" and v.type in NUMERIC_TYPES:
            inputs[v.name] = FEEDTHROUGH_INPUTS.get(v.name, None)
    return md, stop, h, inputs


def _held(md, inputs):
    from powerassist.systems.fmi.fmu_common import parse_start_value

    out = {}
    for v in md.modelVariables:
        if v.name in inputs:
            value = inputs[v.name]
            if value is None:
                value = parse_start_value(md, v.name, str(v.start), "test") if v.start else 0.0
            out[v.name] = np.asarray(value, dtype=float).ravel()
    return out


def _run_wrapper(path, interface, stop, h, inputs, accuracy=1e-8):
    md = open_model_description(path)
    b = DiagramBuilder()
    if interface == "cs":
        s = b.AddSystem(FmuCoSimulationSystem(path, h))
    else:
        s = b.AddSystem(FmuModelExchangeSystem(path))
    for n, value in _held(md, inputs).items():
        src = b.AddSystem(ConstantVectorSource(value))
        b.Connect(src.get_output_port(0), s.GetInputPort(port_name(n)))
    names = [
        s.get_output_port(i).get_name()
        for i in range(s.num_output_ports())
        if s.get_output_port(i).get_name() != "fmu_state"
    ]
    logs = {n: LogVectorOutput(s.GetOutputPort(n), b, h) for n in names}
    sim = Simulator(b.Build())
    sim.get_mutable_integrator().set_target_accuracy(accuracy)
    sim.get_mutable_context().SetAccuracy(accuracy)
    sim.Initialize()
    status = sim.AdvanceTo(stop)
    res = {n: lg.FindLog(sim.get_context()) for n, lg in logs.items()}
    out = {
        "time": next(iter(res.values())).sample_times(),
        **{n: lg.data() for n, lg in res.items()},
        "terminated_at": s.terminated_at,
        "stopped": status.reason().name,
        "events": list(getattr(s, "event_times", [])),
    }
    s.free()
    return out


def _fmpy(path, interface, stop, h, inputs, **kw):
    md = open_model_description(path)
    start = {n: v for n, v in inputs.items() if v is not None}
    return fmpy.simulate_fmu(
        str(path),
        fmi_type="CoSimulation" if interface == "cs" else "ModelExchange",
        stop_time=stop,
        output_interval=h,
        start_values=start,
        output=[
            v.name for v in md.modelVariables if v.causality == "output" and v.type in NUMERIC_TYPES
        ],
        **kw,
    )


@functools.cache
def _fmpy_reference(path, interface):
    """fmpy's run of ``path`` at :func:`_settings` (ME with CVODE at rtol 1e-10), once per FMU and
    interface: the wrapper test and the CLI test of that interface compare against the same run.
    Read-only, so that no test can change what another one compares against."""
    _md, stop, h, inputs = _settings(path)
    kw = {"relative_tolerance": 1e-10} if interface == "me" else {}
    ref = _fmpy(path, interface, stop, h, inputs, **kw)
    ref.flags.writeable = False
    return ref


def _as_matrix(col) -> np.ndarray:
    a = np.asarray(col, dtype=float)
    return a.reshape(len(a), -1)


@pytest.mark.parametrize("path", FMUS)
def test_co_simulation_wrapper_matches_fmpy(path):
    path = _need(path)
    _md, stop, h, inputs = _settings(path)
    ours = _run_wrapper(path, "cs", stop, h, inputs)
    ref = _fmpy_reference(path, "cs")
    n_ours = len(ours["time"])
    # times: t0 + k h here and fmpy's, each within n u t <= 100 * 1.1e-16 * 10 = 1.1e-13 of
    # k h (measured equal); 1e-12 leaves 10x and is far below h
    if ours["terminated_at"] is not None:  # the outputs at the last successful time, kept
        assert ref["time"][-1] == pytest.approx(ours["terminated_at"], abs=1e-12)
        assert ours["stopped"] == "kReachedTerminationCondition"
        n_ref = len(ref) - 1  # fmpy's last row is the termination time's (our next update)
    else:
        n_ref = len(ref)
    assert n_ours == n_ref, (n_ours, n_ref)
    np.testing.assert_allclose(ours["time"], ref["time"][:n_ref], atol=1e-12)
    for name in ref.dtype.names[1:]:
        y = ours[port_name(name)].T
        np.testing.assert_allclose(
            y, _as_matrix(ref[name])[:n_ref], rtol=0, atol=CS_TOL, err_msg=name
        )


def _regular(ref, h):
    """fmpy ME rows on the output grid that are not event rows (fmpy records both sides of an event)."""
    t = ref["time"]
    dup = np.zeros(len(t), bool)
    # fmpy writes both sides of an event with the same time value: a classification, any
    # threshold between 0 and h works (1e-12 is above a time's rounding, 1e-13)
    dup[1:] |= np.isclose(t[1:], t[:-1], rtol=0, atol=1e-12)
    dup[:-1] |= dup[1:]
    on_grid = np.isclose(t / h, np.round(t / h), rtol=0, atol=1e-6)
    return ~dup & on_grid, np.unique(t[dup])


@pytest.mark.parametrize("path", FMUS)
def test_model_exchange_wrapper_matches_fmpy(path):
    path = _need(path)
    _md, stop, h, inputs = _settings(path)
    ours = _run_wrapper(path, "me", stop, h, inputs)
    ref = _fmpy_reference(path, "me")
    keep, ref_events = _regular(ref, h)
    ev_ours = np.array(ours["events"], dtype=float)
    ev_ours = ev_ours[ev_ours > 0]  # the initial event iteration is not an event row in fmpy
    if ours["terminated_at"] is not None:  # fmpy records the termination event's time once
        ref_events = np.append(ref_events, ref["time"][-1])
    assert len(ev_ours) == len(ref_events), (ev_ours, ref_events)
    np.testing.assert_allclose(ev_ours, ref_events, atol=EVENT_TOL)
    t_ref = ref["time"][keep]
    idx = np.searchsorted(ours["time"], t_ref - 1e-9)  # a lookup: > time rounding, << h
    ok = idx < len(ours["time"])
    near = np.array([np.min(np.abs(t - ref_events)) if len(ref_events) else np.inf for t in t_ref])
    ok &= near > 2 * h  # away from events (their isolation differs within EVENT_TOL)
    assert ok.sum() >= 5
    if ours["terminated_at"] is not None:
        assert ours["terminated_at"] == pytest.approx(ref["time"][-1], abs=EVENT_TOL)
    for name in ref.dtype.names[1:]:
        want = _as_matrix(ref[name])[keep][ok]
        got = ours[port_name(name)].T[idx[ok]]
        scale = max(1.0, float(np.max(np.abs(want))) if want.size else 1.0)
        np.testing.assert_allclose(got, want, rtol=0, atol=ME_TOL * scale, err_msg=name)


def _reference_csv(path):
    with zipfile.ZipFile(path) as zf:
        member = f"extra/org.fmi-standard.fmi-ls-ref/{path.stem}_out.csv"
        text = zf.read(member).decode()
    rows = list(csv.reader(text.splitlines()))
    return rows[0], rows[1:]


@pytest.mark.parametrize("path", FMUS)
def test_co_simulation_matches_the_fmus_own_reference_result(path):
    path = _need(path)
    md = open_model_description(path)
    header, rows = _reference_csv(path)
    t = np.array([float(r[0]) for r in rows])
    h = float(np.round(t[1] - t[0], 12))
    types = {v.name: v.type for v in md.modelVariables}
    start_inputs = {n: None for n in _settings(path)[3]}  # held at their start values
    ours = _run_wrapper(path, "cs", float(t[-1]), h, start_inputs)
    n = len(ours["time"])
    # times: k h accumulated (n u t <= 1.1e-13) vs the CSV's 17 digits (exact round trip)
    if ours["terminated_at"] is not None:
        assert ours["terminated_at"] == pytest.approx(t[-1], abs=1e-12)
    else:
        assert n == len(t)
    np.testing.assert_allclose(ours["time"], t[:n], atol=1e-9)
    checked = 0
    for k, name in enumerate(header[1:], start=1):
        if types.get(name) not in NUMERIC_TYPES:
            continue  # String and Binary columns: not ports

        def value(s):
            return [1.0 if x == "true" else 0.0 if x == "false" else float(x) for x in s.split()]

        want = np.array([value(r[k]) for r in rows])[:n]
        got = ours[port_name(name)].T
        scale = max(1.0, float(np.max(np.abs(want))))
        np.testing.assert_allclose(got, want, rtol=0, atol=CSV_TOL * scale, err_msg=name)
        checked += 1
    assert checked >= 1


@pytest.mark.parametrize("interface", ["me", "cs"])
@pytest.mark.parametrize("path", FMUS)
def test_cli_simulate_matches_fmpy(path, interface, tmp_path, capsys):
    from powerassist.app.cli import main

    path = _need(path)
    _md, stop, h, inputs = _settings(path)
    args = ["fmu", "simulate", str(path), "--interface", interface, "--stop-time", str(stop)]
    args += ["--step", repr(h), "--out", str(tmp_path / "out.csv")]
    if interface == "me":  # the default integrator (CVODE) at 1e-8 against fmpy's at 1e-10
        args += ["--tolerance", "1e-8"]
    for n, v in inputs.items():
        if v is not None:
            args += ["--start", f"{n}={str(v).lower()}"]
    assert main(args) == 0
    said = capsys.readouterr().out
    data = np.genfromtxt(tmp_path / "out.csv", delimiter=",", names=True)
    ref = _fmpy_reference(path, interface)
    if path.stem == "Stair":
        assert "stopped by the FMU at t = 9 s" in said
        assert data["time"][-1] == pytest.approx(9.0)
    else:
        assert f"simulated to {stop:g} s" in said
        assert data["time"][-1] == pytest.approx(stop)
    if interface == "me":
        keep, events = _regular(ref, h)
    else:
        keep, events = np.ones(len(ref), bool), np.array([])
    for name in ref.dtype.names[1:]:
        want = _as_matrix(ref[name])
        cols = [name] if want.shape[1] == 1 else [f"{name}[{k}]" for k in range(want.shape[1])]
        cols = [c.replace("[", "").replace("]", "") for c in cols]  # genfromtxt's names
        got = np.column_stack([data[c] for c in cols])
        for j, t in enumerate(ref["time"]):
            if not keep[j] or (len(events) and np.min(np.abs(t - events)) <= 2 * h):
                continue
            k = int(np.argmin(np.abs(data["time"] - t)))
            if abs(data["time"][k] - t) > 1e-9:  # a lookup: > time rounding, << h
                continue
            tol = CS_TOL if interface == "cs" else ME_TOL * max(1.0, float(np.max(np.abs(want))))
            np.testing.assert_allclose(got[k], want[j], rtol=0, atol=tol, err_msg=f"{name} at {t}")


@pytest.mark.parametrize("path", FMUS)
def test_cli_info_shows_every_variable_and_interface(path, capsys):
    from powerassist.app.cli import main

    path = _need(path)
    md = open_model_description(path)
    assert main(["fmu", "info", str(path)]) == 0
    out = capsys.readouterr().out
    assert "binaries: " in out and "linux64" in out
    assert "Model Exchange: modelIdentifier" in out and "Co-Simulation: modelIdentifier" in out
    for v in md.modelVariables:
        size = "x".join(str(s) for s in v.shape) if v.shape else "1"
        tokens = next(ln.split() for ln in out.splitlines() if ln.split()[:1] == [v.name])
        assert tokens[1:4] == [v.type, v.causality, v.variability]
        assert size in tokens[4:6]  # after the unit, where there is one


def test_the_folder_is_found_from_the_project_root_not_the_cwd(monkeypatch, tmp_path):
    monkeypatch.delenv(reference.ENV, raising=False)
    monkeypatch.chdir(tmp_path)
    assert reference.candidates()[0] == ROOT.parent / "shared" / "reference-fmus"
    monkeypatch.setenv(reference.ENV, str(tmp_path))
    assert reference.candidates() == [tmp_path]
    assert reference.reference_fmus_folder() is None  # no 2.0/ or 3.0/ inside
    (tmp_path / "3.0").mkdir()
    assert reference.reference_fmus_folder() == tmp_path


def test_a_clone_finds_the_folder_beside_its_local_origin(monkeypatch, tmp_path):
    monkeypatch.delenv(reference.ENV, raising=False)
    origin = tmp_path / "work" / "main"
    (tmp_path / "work" / "shared" / "reference-fmus" / "2.0").mkdir(parents=True)
    clone = tmp_path / "elsewhere" / "clone"
    clone.mkdir(parents=True)
    (clone / "pyproject.toml").write_text("")  # a checkout (an installed package has none)
    monkeypatch.setattr(reference, "PROJECT_ROOT", clone)
    monkeypatch.setattr(
        reference, "_origin_folder", lambda: origin.parent / "shared" / "reference-fmus"
    )
    assert reference.reference_fmus_folder() == tmp_path / "work" / "shared" / "reference-fmus"


def test_an_installed_package_looks_only_at_the_variable(monkeypatch, tmp_path):
    monkeypatch.delenv(reference.ENV, raising=False)
    monkeypatch.setattr(reference, "PROJECT_ROOT", tmp_path / "site-packages")  # no pyproject
    assert reference.candidates() == []
    assert reference.ENV in reference.missing_message()
