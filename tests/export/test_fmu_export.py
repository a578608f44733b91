"""``powerassist export --fmu``: an exported diagram equals the diagram, run by three masters.

Three diagrams, each exported as FMI 2.0 and 3.0: the low-friction VD-TG FSPAC controller
driven by the encoder signal recorded from a closed-loop run, an arm controller (eq. (17),
infinity norm, vector ports), and a hand-built diagram (continuous state and a zero-order
hold). Each FMU is run by fmpy's ``simulate_fmu``, by libcosim (libcosimpy) and by our
``FmuCoSimulationSystem``, and compared with the diagram simulated by Drake at the same
communication step (``masters.drake_reference``). The FMUs run in one subprocess
(``masters.py``): a process that used a pythonfmu FMU inside a Drake diagram was seen to abort
at exit ("corrupted double-linked list").
"""

import json
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from powerassist.app.cli import main
from powerassist.export.fmu_export import CONFIG_MEMBER, describe, export_fmu

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))  # hand_built, the user's module

FMI = ("2.0", "3.0")
MASTERS = ("fmpy", "libcosim", "fmu_cs")


def masters(fmi: str) -> tuple[str, ...]:
    """libcosim 0.11 (libcosimpy 0.0.6) runs FMI 1.0/2.0 only: it segfaults loading any FMI
    3.0 FMU, the Reference FMUs' Dahlquist too (measured), so FMI 3.0 runs by two masters."""
    return MASTERS if fmi == "2.0" else ("fmpy", "fmu_cs")


#: case -> (target, communication step s, steps)
CASES = {
    "fspac_low_vdtg": ("fspac_controller_low_vdtg", 1e-3, 100),
    "arm_infinity_norm": ("arm_controller_infinity_norm", 1e-3, 60),
    "hand_built": ("hand_built:make_filtered_hold", 1e-2, 30),
}


def _encoder_record(n: int) -> np.ndarray:
    """The measured door angle (rad) at 1 kHz of the low-friction VD-TG loop with the weight:
    the recorded plant angle through the door's encoder (quantised slider position)."""
    from powerassist.diagrams.fspac_door import make_fspac_door_diagram, simulate_fspac
    from powerassist.systems.door.door_apparatus import LOW_FRICTION
    from powerassist.systems.door.door_encoder import DoorEncoder

    run = simulate_fspac(make_fspac_door_diagram(LOW_FRICTION, "vdtg", "weight"), n * 1e-3)
    enc = DoorEncoder(LOW_FRICTION.plant, True)
    ctx = enc.CreateDefaultContext()
    out = []
    for theta in run["door_angle"][: n + 1]:
        enc.get_input_port().FixValue(ctx, [LOW_FRICTION.plant.linkage.slider_position(theta)])
        out.append(enc.get_output_port().Eval(ctx)[0])
    return np.array(out)


def _inputs(case: str) -> dict:
    _, h, n = CASES[case]
    t = np.arange(n + 1) * h
    if case == "fspac_low_vdtg":
        return {"measured_door_angle": _encoder_record(n)}
    if case == "arm_infinity_norm":
        q = np.column_stack(
            [
                -0.5 + 0.1 * np.sin(3 * t),
                1.6 + 0.2 * np.cos(2 * t),
                0.3 * np.cos(3 * t),
                -0.4 * np.sin(2 * t),
            ]
        )
        xd = np.column_stack([0.05 + 0.02 * np.sin(t), 0.45 + 0.01 * t])
        return {"state": q, "desired_position": xd}
    return {"command": np.column_stack([np.sign(np.sin(7 * t)), 0.3 * np.cos(4 * t)])}


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """{(case, fmi): (path, interface)}: the six FMUs (exports are cached by content)."""
    out = tmp_path_factory.mktemp("fmus")
    return {
        (case, v): export_fmu(target, out / f"{case}_{v[0]}.fmu", v)
        for case, (target, _, _) in CASES.items()
        for v in FMI
    }


#: A changed parameter: the case, FMI variable, value.
PARAMETER_CHANGE = ("fspac_low_vdtg", "vdtg_vg_max", 1.7)


@pytest.fixture(scope="module")
def runs(exported, tmp_path_factory):
    """``{"case/fmi/master/output": array (N + 1, size)}`` from one subprocess."""
    work = tmp_path_factory.mktemp("masters")
    jobs = []
    for (case, v), res in exported.items():
        _, h, n = CASES[case]
        inputs = {k: np.asarray(x).tolist() for k, x in _inputs(case).items()}
        cfg = json.loads(zipfile.ZipFile(res.path).read(CONFIG_MEMBER))
        common = dict(inputs=inputs, step=h, steps=n, fmi_version=v, fmu=str(res.path))
        if v == "2.0":  # the reference once per case
            jobs.append(
                dict(
                    common,
                    key=f"{case}/drake",
                    master="drake",
                    factory=res.interface.factory,
                    parameters=res.interface.parameters,
                    config=cfg,
                )
            )
        for m in masters(v):
            jobs.append(dict(common, key=f"{case}/{v}/{m}", master=m))
        if case in ("fspac_low_vdtg", "hand_built"):
            jobs.append(dict(common, key=f"{case}/{v}/rollback", master="rollback"))
        if case == "fspac_low_vdtg":
            jobs.append(dict(common, key=f"{case}/{v}/bad", master="bad_environment"))
        pc, name, value = PARAMETER_CHANGE
        if case == pc:
            jobs.append(
                dict(
                    common,
                    key=f"{case}/{v}/fmpy_changed",
                    master="fmpy",
                    start_values={name: value},
                )
            )
            if v == "2.0":
                jobs.append(
                    dict(
                        common,
                        key=f"{case}/drake_changed",
                        master="drake",
                        factory=res.interface.factory,
                        parameters={**res.interface.parameters, name: value},
                        config=cfg,
                    )
                )
    # libcosim in a process of its own: a pythonfmu FMU loaded by libcosim after fmpy had run
    # one in the same process segfaulted (measured), as did fmpy's second run of an FMU after
    # its freeInstance had unloaded the binary (masters.run_fmpy keeps it loaded)
    groups = {
        "drake_libcosim": ("drake", "libcosim"),
        "fmpy": ("fmpy", "fmu_cs", "rollback"),
        "bad_environment": ("bad_environment",),  # where the FMU was not loaded before
    }
    out = {}
    for name, members in groups.items():
        job_file, result = work / f"{name}.json", work / f"{name}.npz"
        job_file.write_text(json.dumps([j for j in jobs if j["master"] in members]))
        proc = subprocess.run(
            [sys.executable, str(HERE / "masters.py"), str(job_file), str(result)],
            capture_output=True,
            text=True,
            timeout=240,
        )
        assert proc.returncode == 0, f"{name}: {proc.stderr[-3000:]}"
        with np.load(result) as z:
            out.update({k: z[k] for k in z.files})
    return out


def _outputs(runs, key):
    return {k.removeprefix(key + "/"): v for k, v in runs.items() if k.startswith(key + "/")}


@pytest.mark.slow  # the module's runs take ~15 s (three processes import pydrake)
@pytest.mark.parametrize(
    "fmi, master", [(v, m) for v in FMI for m in masters(v)], ids=lambda x: str(x)
)
@pytest.mark.parametrize("case", CASES)
def test_exported_fmu_equals_the_diagram(runs, case, fmi, master):
    ref = _outputs(runs, f"{case}/drake")
    got = _outputs(runs, f"{case}/{fmi}/{master}")
    assert set(got) == set(ref)
    for name, r in ref.items():
        assert got[name].shape == r.shape, name
        span = r.max(axis=0) - r.min(axis=0)
        # the FMU runs the same Drake simulation step by step; what the masters add is the
        # exchange of doubles, so 1e-9 of each output's range (the bound) is loose
        err = np.abs(got[name] - r).max(axis=0)
        assert np.all(err <= 1e-9 * span + 1e-300), (name, err, span)
    # the runs move: a comparison of constants would show nothing
    assert max(np.ptp(r) for r in ref.values()) > 0


@pytest.mark.slow
@pytest.mark.parametrize("fmi", FMI)
def test_a_changed_parameter_takes_effect(runs, fmi):
    case, _, value = PARAMETER_CHANGE
    ref = _outputs(runs, f"{case}/drake_changed")
    default = _outputs(runs, f"{case}/drake")
    got = _outputs(runs, f"{case}/{fmi}/fmpy_changed")
    span = np.ptp(ref["feedback_gain"])
    # as in test_exported_fmu_equals_the_diagram: the same AdvanceTo loop inside the FMU
    assert np.abs(got["feedback_gain"] - ref["feedback_gain"]).max() <= 1e-9 * span
    # VD-TGmax 0.85 -> 1.7 N m s/rad: the gain is VD-TGmax times a shape of the velocity, so
    # the peak gain doubles (rel 0.05: the velocities, and so where the shape is read, differ)
    assert ref["feedback_gain"].max() == pytest.approx(
        value / 0.85 * default["feedback_gain"].max(), rel=0.05
    )


@pytest.mark.slow
@pytest.mark.parametrize("fmi", FMI)
@pytest.mark.parametrize("case", ["fspac_low_vdtg", "hand_built"])
def test_set_fmu_state_rolls_back(runs, case, fmi):
    """getFMUState half-way, step on, setFMUState, step again: the same outputs, bit for bit
    (the FSPAC controller is discrete; the hand-built diagram's filter is integrated again
    from the restored Context by an integrator that starts afresh, to its accuracy 1e-8)."""
    got = _outputs(runs, f"{case}/{fmi}/rollback")
    names = [k.removeprefix("first/") for k in got if k.startswith("first/")]
    assert names
    for n in names:
        a, b = got[f"first/{n}"], got[f"again/{n}"]
        tol = 0.0 if case == "fspac_low_vdtg" else 1e-6 * max(np.ptp(a), 1e-12)
        assert np.abs(a - b).max() <= tol, n
    assert max(np.ptp(got[f"first/{n}"]) for n in names) > 0


@pytest.mark.slow
@pytest.mark.parametrize("fmi", FMI)
def test_another_python_gets_an_instantiate_error(runs, fmi):
    got = _outputs(runs, f"fspac_low_vdtg/{fmi}/bad")
    raised, log = str(got["raised"]), str(got["log"])
    assert raised, "instantiate succeeded in a Python the FMU was not exported for"
    assert "runs a Drake diagram in Python 3.99" in log and "export the FMU again" in log


@pytest.mark.parametrize("fmi", FMI)
@pytest.mark.parametrize("case", CASES)
def test_model_description_is_valid(exported, case, fmi):
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(exported[(case, fmi)].path)) == []


def test_interface_of_the_fspac_controller(exported):
    from fmpy import read_model_description

    md = read_model_description(str(exported[("fspac_low_vdtg", "2.0")].path))
    v = {x.name: x for x in md.modelVariables}
    assert v["measured_door_angle"].causality == "input"
    assert v["measured_door_angle"].unit == "rad"
    assert v["actuator_force"].unit == "N"
    assert v["feedback_gain"].unit == "N.m.s/rad"
    assert v["vdtg_vg_max"].causality == "parameter"
    assert float(v["vdtg_vg_max"].start) == 0.85  # thesis Tab. 4.6
    assert v["vdtg_vg_max"].unit == "N.m.s/rad" and v["nominal_inertia"].unit == "kg.m2"
    assert md.defaultExperiment.stepSize == "0.001"  # the controller's sample period
    cs = md.coSimulation
    assert cs.canGetAndSetFMUstate and not cs.canHandleVariableCommunicationStepSize
    md3 = read_model_description(str(exported[("arm_infinity_norm", "3.0")].path))
    v3 = {x.name: x for x in md3.modelVariables}
    assert v3["state"].dimensions[0].start == 4  # an array in FMI 3.0
    md2 = read_model_description(str(exported[("arm_infinity_norm", "2.0")].path))
    assert "state[3]" in {x.name for x in md2.modelVariables}  # scalars in FMI 2.0


def test_export_is_cached_by_content(exported, tmp_path):
    first = exported[("hand_built", "2.0")]
    again = export_fmu(CASES["hand_built"][0], tmp_path / "again.fmu", "2.0")
    assert again.cached and again.digest == first.digest
    assert again.path.read_bytes() == first.path.read_bytes()
    other = export_fmu(CASES["hand_built"][0], tmp_path / "other.fmu", "2.0", step=0.02)
    assert other.digest != first.digest


def test_step_comes_from_the_sample_period():
    assert describe("fspac_controller_high_constant").step == 1e-3
    assert describe("hand_built:make_filtered_hold").step == 1e-2
    assert describe("hand_built:make_filtered_hold", step=0.03).step == 0.03


@pytest.mark.parametrize(
    "argv, words",
    [
        (["export", "nope", "--fmu", "x.fmu"], "unknown diagram 'nope'"),
        (
            ["export", "fspac_controller_low_vdtg", "--fmu", "x.fmu", "--step", "0.0015"],
            "whole multiple",
        ),
        (["export", "fspac_controller_low_vdtg", "--fmu", "x.zip"], "must end in .fmu"),
        (["export", "fspac_controller_low_vdtg"], "--fmu OUT.fmu or --ssp"),
        (
            ["export", "fspac_controller_low_vdtg", "--fmu", "x.fmu", "--model-name", "a b"],
            "must be an identifier",
        ),
    ],
)
def test_bad_input_is_one_line_and_status_2(argv, words, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert words in err and err.count("\n") == 1


def test_list_names_the_targets(capsys):
    assert main(["export", "--list"]) == 0
    out = capsys.readouterr().out
    assert "fspac_controller_low_vdtg:" in out and "arm_controller_two_norm:" in out


def test_a_factory_argument_without_default_is_refused():
    from powerassist.export.fmu_export import ExportError, factory_parameters

    def factory(gain, period: float = 0.01, name: str = "x", flag: bool = True):
        return None

    with pytest.raises(ExportError, match="argument 'gain' has no default"):
        factory_parameters(factory, "m:factory")

    def ok(period: float = 0.01, steps: int = 3, name: str = "x", flag: bool = True):
        return None

    # numeric defaults only: a str or bool argument is no FMU parameter
    assert factory_parameters(ok, "m:ok") == {"period": 0.01, "steps": 3}


def test_a_step_from_the_wrong_time_names_the_rollback(exported):
    """The runtime refuses a doStep that does not continue from where the diagram is."""
    from powerassist.export.runtime import DiagramCore

    cfg = json.loads(zipfile.ZipFile(exported[("hand_built", "2.0")].path).read(CONFIG_MEMBER))
    core = DiagramCore(cfg)
    core.setup(0.0)
    core.enter_initialization()
    core.exit_initialization()
    core.do_step(0.0, 0.01)
    with pytest.raises(RuntimeError, match=r"doStep from t = 0.05 s, but the diagram is at"):
        core.do_step(0.05, 0.01)
    state = core.get_state()
    core.do_step(0.01, 0.01)
    core.set_state(state)
    core.do_step(0.01, 0.01)  # after setFMUState the step from the saved time is accepted
