"""``fmu simulate`` against ``fmpy.simulate_fmu`` at the same settings, FMU by FMU (issue #17 sec. 1).

The FMUs come from other tools: ``../shared/third-party-fmus`` (Dymola, 20-sim, Simulink FMI
Kit, the quarter truck, Reference FMUs v0.0.31), ``../shared/reference-fmus`` (the Reference
FMUs v0.0.41, FMI 2.0 and 3.0) and pythonfmu3 exports built here (Robertson's stiff problem).
Each case is one test id. Tolerances, by how the two runs relate:

- ``SAME``: the same algorithm and the same sequence of FMI calls on both sides (Co-Simulation
  doSteps at the same communication points; CVODE with the same tolerances, called with the
  same output points, events and restarts; explicit Euler at the same fixed step). The runs
  then differ by floating-point round-off only (a few ulps of each value, amplified at most
  by the sum of the step count): 1e-9 of each output's range.
- ``ROBERTSON``: the issue's target, 1e-4 of each output's range against fmpy's CVode at
  rtol 1e-8 (CVODE's own global error at that tolerance is ~1e-7 of y2's range).

Stop times are short (0.5-3 s) to keep the module quick. The folders are found as
``tests/systems/fmi/test_reference_fmus.py`` finds the Reference FMUs (third-party FMUs at
``$POWERASSIST_THIRD_PARTY_FMUS`` or ``../shared/third-party-fmus``); without them the tests
skip, unless ``POWERASSIST_REQUIRE_REFERENCE_FMUS=1`` (CI), which makes that a failure.
"""

from __future__ import annotations

import functools
import os
from pathlib import Path

import fmpy
import numpy as np
import pytest

from powerassist.app.fmu_cli import fmu_simulate
from powerassist.fmus import reference
from powerassist.systems.fmi.fmu_common import port_name

HERE = Path(__file__).resolve().parents[2] / "fmus" / "third_party"
SAME = 1e-9  # of each output's range: the same algorithm and FMI calls (module docstring)
ROBERTSON = 1e-4  # of each output's range: the target against CVode at rtol 1e-8


def third_party_folder() -> Path | None:
    env = os.environ.get("POWERASSIST_THIRD_PARTY_FMUS")
    candidates = [Path(env)] if env else []
    candidates += [p.parent / "third-party-fmus" for p in reference.candidates()]
    for folder in candidates:
        if (folder / "README.md").exists():
            return folder
    return None


def need_third_party(name: str) -> Path:
    folder = third_party_folder()
    path = folder / name if folder is not None else None
    if path is None or not path.exists():
        msg = f"the third-party FMUs are not here ({name}; set POWERASSIST_THIRD_PARTY_FMUS)"
        if reference.required():
            pytest.fail(f"{reference.REQUIRE_ENV}=1 and {msg}")
        pytest.skip(msg)
    return path


def _compare(ours: dict, ref, tol: float, skip=()):
    """Every output fmpy recorded, row by row, within ``tol`` of its range (at least 1e-300)."""
    assert len(ours["time"]) == len(ref), (len(ours["time"]), len(ref))
    # output times start + k h on both sides, each within n u t <= 3.3e-13 (n <= 1000, t <= 3)
    np.testing.assert_allclose(ours["time"], ref["time"], rtol=0, atol=1e-12)
    checked = 0
    for name in ref.dtype.names[1:]:
        if name in skip:
            continue
        want = np.asarray(ref[name], dtype=float).reshape(len(ref), -1)
        if want.shape[1] == 1:
            got = np.asarray(ours[port_name(name)], dtype=float).reshape(-1, 1)
        else:  # an FMI 3.0 array: one column per element
            got = np.column_stack([ours[f"{port_name(name)}[{k}]"] for k in range(want.shape[1])])
        scale = np.maximum(np.ptp(want, axis=0), 1e-300)
        assert np.all(np.abs(got - want) <= tol * scale), (
            f"{name}: worst {np.max(np.abs(got - want) / scale):.3g} of range > {tol:g}"
        )
        checked += 1
    assert checked >= 1


# ---- third-party FMUs ------------------------------------------------------------------------

#: (file, fmpy keyword arguments, fmu_simulate keyword arguments, tolerance)
THIRD_PARTY = {
    "Dahlquist-me-cvode": ("RefFMUs0031_Dahlquist.fmu", {}, {}, SAME),
    "Ticker-me-cvode": ("Dymola2022x_Ticker.fmu", {}, {}, SAME),
    # fmpy's CVode refuses these two ("ewt ... zero": they answer nominal 0); Euler runs them
    "Controller-me-euler": (
        "Dymola2021x_Controller.fmu",
        {"solver": "Euler", "step_size": 1e-3},
        {"integrator": "euler"},
        SAME,
    ),
    "Drivetrain-me-euler": (
        "Dymola2021x_Drivetrain.fmu",
        {"solver": "Euler", "step_size": 1e-3},
        {"integrator": "euler"},
        SAME,
    ),
    "CraneController-cs": ("20sim471_CraneController.fmu", {}, {}, SAME),
    "QuarterTruck_Chassis-cs": ("QuarterTruck_Chassis.fmu", {}, {}, SAME),
    "QuarterTruck_Wheel-cs": ("QuarterTruck_Wheel.fmu", {}, {}, SAME),
    "StateInitExample-cs": ("SimulinkFMIKit31_StateInitExample.fmu", {}, {}, SAME),
}


@pytest.mark.parametrize("case", list(THIRD_PARTY))
def test_third_party_fmu_equals_fmpy(case):
    name, fmpy_kw, our_kw, tol = THIRD_PARTY[case]
    path = need_third_party(name)
    md = fmpy.read_model_description(str(path), validate=False)
    kind = "ModelExchange" if md.modelExchange is not None else "CoSimulation"
    stop, h = 0.5, 1e-3
    ref = fmpy.simulate_fmu(
        str(path),
        fmi_type=kind,
        stop_time=stop,
        output_interval=h,
        validate=False,
        record_events=False,
        **fmpy_kw,
    )
    ours = fmu_simulate(path, stop_time=stop, step=h, **our_kw)
    assert ours["_info"]["interface"] == ("me" if kind == "ModelExchange" else "cs")
    _compare(ours, ref, tol)


def test_crane_alone_diverges_with_a_clean_error_naming_the_time(capsys):
    from powerassist.app.cli import main

    path = need_third_party("20sim471_KnuckleBoomCrane.fmu")
    assert main(["fmu", "simulate", str(path), "--stop-time", "3", "--step", "0.01"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert "not finite" in err and "t = 1." in err  # fmpy writes NaN after about 1.3 s


def test_cs_only_fmu_runs_co_simulation_and_says_so(capsys):
    from powerassist.app.cli import main

    path = need_third_party("SimulinkFMIKit31_StateInitExample.fmu")
    assert main(["fmu", "simulate", str(path), "--stop-time", "0.1"]) == 0
    out = capsys.readouterr().out
    assert "(cs: the FMU has no Model Exchange interface, only Co-Simulation)" in out


def test_start_time_rows_are_start_plus_k_step():
    # issue #17: with --start-time 1.3 --step 0.1 the first row was at 1.4, 0.011 of range off
    path = need_third_party("RefFMUs0031_Dahlquist.fmu")
    ours = fmu_simulate(path, start_time=1.3, stop_time=2.0, step=0.1)
    assert ours["time"][0] == 1.3 and ours["x"][0] == 1.0  # the start value, at the start
    ref = fmpy.simulate_fmu(
        str(path),
        fmi_type="ModelExchange",  # fmpy would take Co-Simulation first
        start_time=1.3,
        stop_time=2.0,
        output_interval=0.1,
        validate=False,
        record_events=False,
    )
    _compare(ours, ref, SAME)
    cs = fmu_simulate(path, interface="cs", start_time=1.3, stop_time=2.0, step=0.1)
    ref_cs = fmpy.simulate_fmu(
        str(path),
        fmi_type="CoSimulation",
        start_time=1.3,
        stop_time=2.0,
        output_interval=0.1,
        validate=False,
        record_events=False,
    )
    _compare(cs, ref_cs, SAME)


# ---- inputs from a table ---------------------------------------------------------------------


def _table_csv(tmp_path, rows, names):
    p = tmp_path / "input.csv"
    lines = [",".join(["time", *names])] + [",".join(repr(float(x)) for x in r) for r in rows]
    p.write_text("\n".join(lines) + "\n")
    dtype = [("time", float)] + [(n, float) for n in names]
    return p, np.array([tuple(r) for r in rows], dtype=dtype)


def test_input_table_drives_a_dymola_controller_as_in_fmpy(tmp_path):
    # steps on u_s (0.1 s) and u_m (0.3 s): two rows at one time each; fmpy's Euler at 1 ms.
    # Steps, not ramps: fmpy's Euler evaluates the event indicators after a step before it
    # sets the new time and inputs, so with a ramp a limiter event comes one step later there
    path = need_third_party("Dymola2021x_Controller.fmu")
    rows = [(0, 0, 0), (0.1, 0, 0), (0.1, 2, 0), (0.3, 2, 0), (0.3, 2, 1), (0.5, 2, 1)]
    csv_path, signals = _table_csv(tmp_path, rows, ["u_s", "u_m"])
    ref = fmpy.simulate_fmu(
        str(path),
        fmi_type="ModelExchange",
        stop_time=0.5,
        output_interval=1e-3,
        solver="Euler",
        step_size=1e-3,
        input=signals,
        validate=False,
        record_events=False,
    )
    ours = fmu_simulate(path, stop_time=0.5, step=1e-3, integrator="euler", input_file=csv_path)
    assert np.ptp(ref["y"]) == pytest.approx(24.0)  # the inputs drive it to both limits
    _compare(ours, ref, SAME)


@pytest.mark.parametrize("interface", ["me", "cs"])
def test_input_table_feedthrough_continuous_and_discrete(tmp_path, interface):
    # continuous: interpolated, a step at 0.3 s; discrete Float64 and Int32: held, changes on
    # the output grid (fmpy's CS adds communication points at input events off the grid)
    path = reference.need("3.0", "Feedthrough.fmu")
    names = ["Float64_continuous_input", "Float64_discrete_input", "Int32_input"]
    rows = [(0.0, 0.0, 1.0, 0), (0.3, 3.0, 1.0, 0), (0.3, -1.0, 2.0, 5), (1.0, 2.5, 2.0, 5)]
    csv_path, signals = _table_csv(tmp_path, rows, names)
    kind = "ModelExchange" if interface == "me" else "CoSimulation"
    ref = fmpy.simulate_fmu(
        str(path),
        fmi_type=kind,
        stop_time=1.0,
        output_interval=0.1,
        input=signals,
        validate=False,
        record_events=False,
    )
    ours = fmu_simulate(path, interface=interface, stop_time=1.0, step=0.1, input_file=csv_path)
    for out in ["Float64_continuous_output", "Float64_discrete_output"]:
        np.testing.assert_allclose(
            ours[out], ref[out], rtol=0, atol=SAME * max(np.ptp(ref[out]), 1.0), err_msg=out
        )
    np.testing.assert_array_equal(ours["Int32_output"], ref["Int32_output"])
    assert set(ours["Int32_output"]) == {0.0, 5.0}
    # the same table from Python, as fmpy takes it: the same rows
    again = fmu_simulate(path, interface=interface, stop_time=1.0, step=0.1, input=signals)
    for name in ("Float64_continuous_output", "Float64_discrete_output", "Int32_output"):
        np.testing.assert_array_equal(again[name], ours[name])


def test_input_file_errors_are_one_line(tmp_path, capsys):
    from powerassist.app.cli import main

    path = reference.need("3.0", "Feedthrough.fmu")
    good = tmp_path / "good.csv"
    good.write_text("time,Float64_continuous_input\n0,1\n1,3\n")
    out = tmp_path / "out.csv"
    args = ["fmu", "simulate", str(path), "--input", str(good), "--step", "0.5", "--stop-time", "1"]
    assert main([*args, "--out", str(out)]) == 0
    data = np.genfromtxt(out, delimiter=",", names=True)
    # exact: linear interpolation of 1..3 at t = 0, 0.5, 1 (a single rounding, results exact),
    # the feedthrough copies it, the CSV holds repr()
    np.testing.assert_allclose(data["Float64_continuous_output"], [1.0, 2.0, 3.0], rtol=1e-15)
    capsys.readouterr()
    bad = tmp_path / "bad.csv"
    for text, said in (
        ("t,Float64_continuous_input\n0,1\n", "no 'time' column"),
        ("time,nope\n0,1\n", "column 'nope' is not a numeric input"),
        ("time,Float64_continuous_input\n1,1\n0,2\n", "time decreases at row 3"),
        ("time,Int32_input\n0,1.5\n", "takes integers"),
    ):
        bad.write_text(text)
        assert main(["fmu", "simulate", str(path), "--input", str(bad)]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and said in err, err


# ---- the Reference FMUs ----------------------------------------------------------------------

REFERENCE_STOP = {
    "BouncingBall": 1.5,
    "Stair": 10.0,
    "VanDerPol": 2.0,
    "Dahlquist": 2.0,
}  # Stair stops at 9 s


def _reference_cases():
    folder = reference.reference_fmus_folder()
    found = sorted(folder.glob("[23].0/*.fmu")) if folder is not None else []
    return [pytest.param(p, id=f"{p.parent.name}-{p.stem}") for p in found] or [
        pytest.param(None, id="reference-fmus-missing")
    ]


@pytest.mark.parametrize("path", _reference_cases())
def test_reference_fmu_default_run_equals_fmpy(path):
    # CVODE with CVODE's difference-quotient Jacobian, as fmpy's: the same algorithm
    if path is None:
        reference.need()
    stop = REFERENCE_STOP.get(path.stem, 1.0)
    h = 0.01
    ref = fmpy.simulate_fmu(
        str(path),
        fmi_type="ModelExchange",
        stop_time=stop,
        output_interval=h,
        validate=False,
        record_events=False,
    )
    ours = fmu_simulate(path, stop_time=stop, step=h, jacobian="difference")
    assert ours["_info"]["interface"] == "me" and ours["_info"]["integrator"] == "cvode"
    if ours["_info"]["terminated_by_fmu"]:
        # Stair asks to stop at 9 s: our last row is there, with the values before that
        # event (fmpy's row there with record_events=True); fmpy's rows end one step before
        assert path.stem == "Stair" and ours["time"][-1] == pytest.approx(9.0)
        assert ours["counter"][-1] == 9
        ours = {k: v[:-1] for k, v in ours.items() if k != "_info"}
    _compare(ours, ref, SAME)


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_directional_derivative_jacobian_agrees_within_cvode_error(version):
    # VanDerPol provides directional derivatives: CVODE's Newton iterations then differ from
    # fmpy's (difference quotients), each run within CVODE's error of the solution; CVODE keeps
    # the local error below rtol (weighted), the global one is a few rtol here: 10 rtol
    path = reference.need(version, "VanDerPol.fmu")
    rtol = 1e-6
    ref = fmpy.simulate_fmu(
        str(path),
        fmi_type="ModelExchange",
        stop_time=2.0,
        output_interval=0.01,
        relative_tolerance=rtol,
        validate=False,
        record_events=False,
    )
    ours = fmu_simulate(path, stop_time=2.0, step=0.01, tolerance=rtol)
    assert ours["_info"]["jacobian"] == "directional"  # the summary line says so too
    _compare(ours, ref, 10 * rtol)


# ---- a stiff FMU of our own ------------------------------------------------------------------


@pytest.fixture(scope="module")
def robertson(tmp_path_factory):
    from pythonfmu3 import FmuBuilder

    return FmuBuilder.build_FMU(HERE / "Robertson.py", dest=tmp_path_factory.mktemp("stiff"))


def test_robertson_stiff_me_agrees_with_fmpy_cvode(robertson):
    # Robertson's problem to 40 s; fmpy's CVode at rtol 1e-8; ours: the default integrator
    # (CVODE) at the same tolerance. Wall time against fmpy: benchmarks/bench_fmu.py --stiff
    ref = fmpy.simulate_fmu(
        str(robertson),
        fmi_type="ModelExchange",
        stop_time=40.0,
        output_interval=0.04,
        relative_tolerance=1e-8,
        validate=False,
        record_events=False,
    )
    ours = fmu_simulate(robertson, stop_time=40.0, step=0.04, tolerance=1e-8)
    assert ours["_info"]["integrator"] == "cvode"
    assert float(np.max(ref["y2"])) == pytest.approx(3.65e-5, rel=1e-2)  # the fast transient
    _compare(ours, ref, ROBERTSON)


@pytest.fixture(scope="module")
def pythonfmu_dahlquist(tmp_path_factory):
    from pythonfmu import FmuBuilder

    return FmuBuilder.build_FMU(HERE / "Dahlquist.py", dest=tmp_path_factory.mktemp("fmi2"))


def test_pythonfmu_cs_from_half_a_second_rows_hold_their_own_outputs(pythonfmu_dahlquist):
    # issue #17: from 0.5 s, 25 of 251 rows held the next step's outputs (rows at k*h from 0
    # against doSteps at 0.5 + j*h); now both are 0.5 + k*h
    ours = fmu_simulate(pythonfmu_dahlquist, start_time=0.5, stop_time=3.0, step=0.01)
    assert ours["_info"]["interface"] == "cs" and len(ours["time"]) == 251
    ref = fmpy.simulate_fmu(
        str(pythonfmu_dahlquist),
        start_time=0.5,
        stop_time=3.0,
        output_interval=0.01,
        validate=False,
        record_events=False,
    )
    _compare(ours, ref, SAME)


#: Drake's integrators at accuracy 1e-6 against fmpy's CVode at rtol 1e-10 (VanDerPol, 2 s),
#: within what each method's error control gives: the higher-order ones keep the global
#: error within ~10 x the accuracy; the first-order implicit ones (radau1 = implicit Euler
#: with a two-stage error estimate, implicit_euler with step doubling) control a local error
#: estimate of O(h^2) only, their global error is O(h): 1e-2 (measured 8e-4 and 6e-4)
DRAKE_INTEGRATORS = {
    "rk3": 1e-5,
    "rk5": 1e-5,
    "bs3": 1e-5,
    "radau3": 1e-5,
    "radau1": 1e-2,
    "implicit_euler": 1e-2,
}


@functools.cache
def _vanderpol_cvode_reference(path):
    """fmpy's CVode run of VanDerPol at rtol 1e-10, once for every integrator compared with it
    (the same call each time); read-only, so that no case can change another's reference."""
    ref = fmpy.simulate_fmu(
        str(path),
        fmi_type="ModelExchange",
        stop_time=2.0,
        output_interval=0.01,
        relative_tolerance=1e-10,
        validate=False,
        record_events=False,
    )
    ref.flags.writeable = False
    return ref


@pytest.mark.parametrize("integrator", list(DRAKE_INTEGRATORS))
def test_drake_integrators_agree_with_fmpy_within_their_accuracy(integrator):
    path = reference.need("3.0", "VanDerPol.fmu")
    ref = _vanderpol_cvode_reference(path)
    ours = fmu_simulate(path, stop_time=2.0, step=0.01, integrator=integrator, tolerance=1e-6)
    assert ours["_info"]["integrator"] == integrator
    _compare(ours, ref, DRAKE_INTEGRATORS[integrator])
