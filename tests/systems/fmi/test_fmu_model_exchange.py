"""FMUs in Drake (issue #5): the project's own test FMUs, built from C sources as FMI 2.0 and 3.0.

The ``ball`` fixture runs each of its tests on both builds of the bouncing ball.
"""

import ctypes
import functools
import gc
import re
import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

from powerassist.fmus.build import cached_fmu
from powerassist.systems.fmi.fmu_model_exchange_system import FmuError, FmuModelExchangeSystem

HERE = Path(__file__).resolve().parents[2]  # tests/


@pytest.fixture(scope="module", params=["2.0", "3.0"], ids=["fmi2", "fmi3"])
def ball(request):
    return cached_fmu(HERE / "fmus" / "bouncing_ball", request.param)  # built once per content


@functools.cache
def _native_fspac(name: str):
    """The native FSPAC door run (VD-TG, weight, 1 s) the FMU plants are compared with.

    One per apparatus for the whole module: the ME tests (both FMI versions) and the
    Co-Simulation tests compare against the same run, which is only read.
    """
    from powerassist.diagrams.fspac_door import make_fspac_door_diagram, simulate_fspac
    from powerassist.systems.door.door_apparatus import door_apparatus

    app = door_apparatus(name)
    return simulate_fspac(make_fspac_door_diagram(app, "vdtg", "weight"), 1.0, np.radians(67.0))


@functools.cache
def _native_study(study: str):
    """A study's single runs on the native plant, shared by the tests of both FMU builds."""
    if study == "nlpdc_dynamic":
        from powerassist.studies import nlpdc_dynamic

        return nlpdc_dynamic.run(NLPDC_CONFIG).metrics
    from powerassist.studies import infnorm_dynamic

    return infnorm_dynamic.run(INFNORM_CONFIG).metrics


def _configs():
    from powerassist.studies import infnorm_dynamic, nlpdc_dynamic

    return (
        nlpdc_dynamic.NlpdcConfig(theta2_deg=(15,), theta_des_step_deg=90.0),
        # the compared peaks (tau_max, acc_max) all occur in the first 0.15 s: the metrics of
        # 0.25 s and 0.5 s responses are identical to 1e-9 (measured), so 0.25 s
        infnorm_dynamic.InfnormConfig(sweep_configs_deg=(), response_time=0.25),
    )


NLPDC_CONFIG, INFNORM_CONFIG = _configs()


def _simulate(system, port, t_end, accuracy=1e-8):
    b = DiagramBuilder()
    s = b.AddSystem(system)
    lg = LogVectorOutput(s.GetOutputPort(port), b, 1e-3)
    d = b.Build()
    sim = Simulator(d)
    sim.get_mutable_integrator().set_target_accuracy(accuracy)
    sim.get_mutable_context().SetAccuracy(accuracy)  # witness functions isolate events to this
    sim.Initialize()
    sim.AdvanceTo(t_end)
    log = lg.FindLog(sim.get_context())
    return log.sample_times(), log.data()[0]


def test_structure(ball):
    s = FmuModelExchangeSystem(ball)
    assert s.num_continuous_states() == 2
    assert [s.get_output_port(i).get_name() for i in range(s.num_output_ports())] == [
        "h",
        "v",
        "fmu_state",
    ]
    assert s.GetOutputPort("fmu_state").size() == 2
    assert s.num_input_ports() == 0  # an FMU with no inputs
    s.free()


def test_bouncing_ball_matches_fmpy(ball):
    t, h = _simulate(FmuModelExchangeSystem(ball, outputs=["h"]), "h", 3.0)
    ref = fmpy.simulate_fmu(
        str(ball),
        fmi_type="ModelExchange",
        stop_time=3.0,
        output=["h"],
        output_interval=1e-3,
        relative_tolerance=1e-8,
    )
    # first bounce: t = sqrt(2 h0 / g); between bounces the two agree closely
    assert h.min() >= -1e-6
    k = np.searchsorted(t, np.sqrt(2 / 9.81))
    assert h[k - 5] > 0 and abs(h[k]) < 1e-2
    for tc in (0.3, 1.0, 1.3):
        assert np.interp(tc, t, h) == pytest.approx(np.interp(tc, ref["time"], ref["h"]), abs=1e-6)


def test_parameter_by_name_changes_the_bounce(ball):
    t, h = _simulate(FmuModelExchangeSystem(ball, outputs=["h"], parameters={"e": 0.5}), "h", 1.5)
    t2, h2 = _simulate(FmuModelExchangeSystem(ball, outputs=["h"], parameters={"e": 0.9}), "h", 1.5)
    assert h.max() == pytest.approx(1.0) and np.max(h[t > 0.5]) < np.max(h2[t2 > 0.5])
    # apex after the first bounce: e^2 h0
    assert np.max(h[t > 0.5]) == pytest.approx(0.25, rel=1e-3)


def test_unknown_variable_names_it(ball):
    with pytest.raises(FmuError, match=r"bouncing_ball\.fmu: unknown variable 'height'"):
        FmuModelExchangeSystem(ball, outputs=["height"])


def test_invalid_parameter_fails_at_initialisation(ball):
    with pytest.raises(FmuError, match=r"exitInitializationMode failed"):
        FmuModelExchangeSystem(ball, parameters={"e": 2.0})


def test_corrupt_zip(tmp_path):
    bad = tmp_path / "broken.fmu"
    bad.write_bytes(b"not a zip at all")
    with pytest.raises(FmuError, match=r"broken\.fmu: not a zip archive"):
        FmuModelExchangeSystem(bad)


def test_fmi1_is_refused(tmp_path, ball):
    with zipfile.ZipFile(ball) as zf:
        xml = re.sub(
            r'fmiVersion="[0-9.]+"', 'fmiVersion="1.0"', zf.read("modelDescription.xml").decode()
        )
    old = tmp_path / "old.fmu"
    with zipfile.ZipFile(old, "w") as zf:
        zf.writestr("modelDescription.xml", xml)
    with pytest.raises(FmuError, match=r"old\.fmu: FMI 1\.0 is not supported"):
        FmuModelExchangeSystem(old)


def test_missing_binary_for_this_platform(tmp_path, ball):
    stripped = tmp_path / "nobinary.fmu"
    with zipfile.ZipFile(ball) as src, zipfile.ZipFile(stripped, "w") as dst:
        for item in src.infolist():
            if not item.filename.startswith("binaries/"):
                dst.writestr(item, src.read(item))
    with pytest.raises(FmuError, match=r"nobinary\.fmu: cannot load the binary for this platform"):
        FmuModelExchangeSystem(stripped)


def test_co_simulation_matches_fmpy_and_rewinds(ball):
    from powerassist.systems.fmi.fmu_co_simulation_system import FmuCoSimulationSystem

    b = DiagramBuilder()
    s = b.AddSystem(FmuCoSimulationSystem(ball, 0.01, outputs=["h"]))
    lg = LogVectorOutput(s.GetOutputPort("h"), b, 0.01)
    d = b.Build()
    sim = Simulator(d)
    sim.Initialize()
    sim.AdvanceTo(1.0)
    log = lg.FindLog(sim.get_context())
    ref = fmpy.simulate_fmu(
        str(ball), fmi_type="CoSimulation", stop_time=1.0, output=["h"], output_interval=0.01
    )
    # issue #20 audit: the FMU's own RK4 doStep on both sides; fmpy's step (n + 1) h - t is off
    # h by <= ulp(1) = 2.2e-16: over 100 steps a time shift <= 2.2e-14 s times |v| <= 4.4 m/s
    # (bounces shrink it by e = 0.7): <= 1e-13 (measured 9.4e-16); sample times equal
    np.testing.assert_allclose(
        np.interp(ref["time"], log.sample_times(), log.data()[0]), ref["h"], atol=1e-12
    )
    # the FMU state lives in the Context: a fresh context from t = 0 reproduces the run
    ctx = d.CreateDefaultContext()
    sim2 = Simulator(d, ctx)
    sim2.AdvanceTo(0.5)
    h05 = s.GetOutputPort("h").Eval(s.GetMyContextFromRoot(ctx))[0]
    # the same comparison at 0.5 s (a rerun from t = 0 is the same doStep sequence)
    assert h05 == pytest.approx(np.interp(0.5, ref["time"], ref["h"]), abs=1e-12)


def test_co_simulation_bad_step(ball):
    from powerassist.systems.fmi.fmu_co_simulation_system import FmuCoSimulationSystem

    with pytest.raises(ValueError, match="step must be > 0"):
        FmuCoSimulationSystem(ball, 0.0)


def test_fmu_cli_info_and_simulate(ball, tmp_path, capsys):
    from powerassist.app.cli import main

    assert main(["fmu", "info", str(ball)]) == 0
    out = capsys.readouterr().out
    assert "Model Exchange: modelIdentifier bouncing_ball" in out
    assert re.search(r"\n  e +(Real|Float64) +parameter +tunable +1 +0\.7", out)  # type, size
    assert "binaries: " in out and "linux64" in out
    csv_path = tmp_path / "bb.csv"
    assert (
        main(
            [
                "fmu",
                "simulate",
                str(ball),
                "--stop-time",
                "0.4",
                "--step",
                "0.01",
                "--start",
                "e=0.5",
                "--out",
                str(csv_path),
            ]
        )
        == 0
    )
    rows = csv_path.read_text().splitlines()
    assert rows[0] == "time,h,v" and len(rows) == 42
    t, h = np.loadtxt(csv_path, delimiter=",", skiprows=1, usecols=(0, 1), unpack=True)
    np.testing.assert_allclose(
        h, 1 - 0.5 * 9.81 * t**2, atol=1e-6
    )  # free fall before the first bounce
    mc = tmp_path / "bb.mcap"
    assert (
        main(
            [
                "fmu",
                "simulate",
                str(ball),
                "--interface",
                "cs",
                "--stop-time",
                "0.2",
                "--step",
                "0.01",
                "--mcap",
                str(mc),
            ]
        )
        == 0
    )
    from powerassist.core.logs import read_mcap

    logged = read_mcap(mc)["/fmu/outputs"]
    assert len(logged["h"]) == 21 and logged["h"][0] == 1.0
    assert main(["fmu", "simulate", str(ball), "--start", "e"]) == 2
    # bad input: a clear one-line error and exit code 2, no traceback
    assert main(["fmu", "simulate", str(ball), "--start", "mass=1"]) == 2
    assert "unknown variable 'mass'" in capsys.readouterr().err
    assert main(["fmu", "info", str(tmp_path / "bb.csv")]) == 2
    assert "not a zip archive" in capsys.readouterr().err


@pytest.mark.parametrize("fmi", ["2.0", "3.0"], ids=["fmi2", "fmi3"])
def test_fmu_cli_holds_inputs_and_reads_flags_from_the_xml(tmp_path, capsys, fmi):
    from powerassist.app.cli import main
    from powerassist.fmus.build import ensure_fmu
    from powerassist.systems.arm.arm_dynamics import TwoLinkArmParameters, mass_matrix

    arm = ensure_fmu("two_link_arm", fmi_version=fmi)
    assert main(["fmu", "info", str(arm)]) == 0
    flag = "providesDirectionalDerivative" + ("s" if fmi == "3.0" else "")
    assert flag in capsys.readouterr().out  # fmpy misreads FMI 3.0's flag; we read the XML
    out = tmp_path / "arm.csv"
    args = ["fmu", "simulate", str(arm), "--stop-time", "0.1", "--step", "0.01"]
    assert main([*args, "--start", "T1=0.5", "--out", str(out)]) == 0
    data = np.genfromtxt(out, delimiter=",", names=True)
    # from rest at the FMU's start configuration, a constant torque T1 = 0.5 Nm (T2 = 0):
    # the end effector's initial acceleration is J M^-1 T
    p = TwoLinkArmParameters()
    from fmpy import read_model_description

    start = {v.name: v.start for v in read_model_description(str(arm)).modelVariables}
    q = np.array([float(start["q1"]), float(start["q2"])])
    acc = np.linalg.solve(mass_matrix(q, p), [0.5, 0.0])
    from powerassist.systems.arm.arm_kinematics import jacobian

    a_ee = jacobian(q, p.lengths) @ acc
    np.testing.assert_allclose(
        [data["xdot"][1] / 0.01, data["ydot"][1] / 0.01], a_ee, rtol=1e-2, atol=1e-6
    )


@pytest.mark.parametrize("name", ["low", "high"])
@pytest.mark.parametrize("fmi", ["2.0", "3.0"], ids=["fmi2", "fmi3"])
def test_door_fmu_reproduces_the_native_plant(name, tmp_path, fmi):
    # issue #5: a Model Exchange plant reproduces the native result to 1e-6 relative
    from powerassist.diagrams.fspac_door import make_fspac_door_diagram, simulate_fspac
    from powerassist.fmus.build import ensure_fmu
    from powerassist.systems.door.door_apparatus import door_apparatus
    from powerassist.systems.door.fmu_door_plant import FmuDoorPlant

    app = door_apparatus(name)
    fmu = ensure_fmu("door", fmi_version=fmi)
    a = _native_fspac(name)
    b = simulate_fspac(
        make_fspac_door_diagram(app, "vdtg", "weight", plant=FmuDoorPlant(app.plant, fmu)),
        1.0,
        np.radians(67.0),
    )
    for k in ("door_angle", "door_velocity", "drive_torque", "estimated_disturbance"):
        assert np.max(np.abs(a[k] - b[k])) <= 1e-6 * np.max(np.abs(a[k]))


def test_door_fmu_checks_its_parameters(tmp_path):
    import dataclasses

    from powerassist.fmus.build import ensure_fmu
    from powerassist.systems.door.door_apparatus import LOW_FRICTION
    from powerassist.systems.door.fmu_door_plant import FmuDoorPlant

    fmu = ensure_fmu("door")
    bad = dataclasses.replace(
        LOW_FRICTION.plant, linkage=dataclasses.replace(LOW_FRICTION.plant.linkage, branch=-1)
    )
    with pytest.raises(ValueError, match="door FMU: the linkage must be"):
        FmuDoorPlant(bad, fmu)


def test_run_plant_option_is_for_one_study(capsys):
    from powerassist.app.cli import main

    assert main(["run", "all", "--plant", "fmu", "--out", "unused"]) == 2
    assert "--plant applies to one study" in capsys.readouterr().err


def test_no_leak_over_250_instantiate_free_cycles(ball, tmp_path):
    # issue #5: measured on the FMU's own lifecycle (load, instantiate, initialise, terminate,
    # free, unload), which is what the wrappers do per system
    from fmpy import read_model_description

    from powerassist.systems.fmi.fmi_versions import fmpy_class

    md = read_model_description(str(ball))
    FmuModel = fmpy_class(md.fmiVersion, "modelExchange")  # FMU2Model or the FMI 3.0 one
    with zipfile.ZipFile(ball) as zf:
        zf.extractall(tmp_path)

    def cycle():
        f = FmuModel(
            guid=md.guid,
            unzipDirectory=str(tmp_path),
            modelIdentifier="bouncing_ball",
            instanceName="leak",
        )
        f.instantiate()
        f.setupExperiment(startTime=0.0)
        f.enterInitializationMode()
        f.exitInitializationMode()
        f.terminate()
        f.freeInstance()
        f.freeLibrary()

    # What the FMU's C code and fmpy allocate lives on glibc's heap: its bytes in use
    # (mallinfo2: uordblks, plus hblkhd for mmap'd blocks) measure a leak directly. The RSS
    # measured before cannot: it moves in page and arena steps (3.7 MB over 500 cycles in one
    # xdist worker, 0.5 MB in a fresh process), and an instance left unfreed (about 300 B a
    # cycle, measured by skipping freeInstance) hardly moves it at all.
    class _Mallinfo2(ctypes.Structure):
        _fields_ = [
            (n, ctypes.c_size_t)
            for n in "arena ordblks smblks hblks hblkhd usmblks fsmblks uordblks fordblks "
            "keepcost".split()
        ]

    libc = ctypes.CDLL("libc.so.6")
    libc.mallinfo2.restype = _Mallinfo2

    def heap_bytes():
        gc.collect()
        m = libc.mallinfo2()
        return m.uordblks + m.hblkhd

    def mapped_copies():  # this test's copy of the library, still mapped after freeLibrary
        # (only this folder's: other tests' FMU systems may hold their own copies, which on
        # drake 1.51 are never freed with their immortal leaf systems)
        return Path("/proc/self/maps").read_text().count(str(tmp_path))

    for _ in range(50):  # fmpy's and ctypes' caches fill on the first cycles
        cycle()
    before = heap_bytes()
    n = 200  # an unfreed instance: ~60 kB over these; the noise: ~6 kB (rates below)
    for _ in range(n):
        cycle()
    per_cycle = (heap_bytes() - before) / n
    # Measured in a fresh process: 29 B/cycle of noise (Python's own caches); an unfreed
    # instance: ~300 B/cycle. 150 B/cycle is half the smallest leak of the instance.
    assert per_cycle < 150, f"the heap grew by {per_cycle:.0f} B per cycle over {n} cycles"
    assert mapped_copies() == 0, "freeLibrary left the FMU's shared library mapped"


def test_wrapper_frees_its_instance_and_files(ball):
    s = FmuModelExchangeSystem(ball)
    tmp = Path(s._tmp)
    assert tmp.exists()
    s.free()
    assert not tmp.exists()
    s.free()  # safe twice


@pytest.mark.parametrize("fmi", ["2.0", "3.0"], ids=["fmi2", "fmi3"])
def test_linearize_through_an_fmu_plant(tmp_path, fmi, monkeypatch):
    # issue #5 sec. 2: Drake's Taylor approximation where AutoDiff converts; through an FMU,
    # the FMU's directional derivatives (it provides them) composed with the other systems;
    # the FSPAC analysis works with the FMU plant
    import powerassist
    from powerassist.analysis import stability as st
    from powerassist.diagrams.fspac_linearization import (
        fspac_loop,
        linearize_plant,
        operating_point,
    )
    from powerassist.fmus.build import ensure_fmu
    from powerassist.systems.door.door_apparatus import HIGH_FRICTION as app
    from powerassist.systems.door.door_plant import DoorPlant
    from powerassist.systems.door.fmu_door_plant import FmuDoorPlant

    fmu = ensure_fmu("door", fmi_version=fmi)
    calls = []
    original = FmuDoorPlant.jacobians
    monkeypatch.setattr(
        FmuDoorPlant, "jacobians", lambda self, c: calls.append(1) or original(self, c)
    )
    models = []
    for pl, method in (
        (DoorPlant(app.plant), "auto"),
        (FmuDoorPlant(app.plant, fmu), "auto"),
        (FmuDoorPlant(app.plant, fmu), "finite_difference"),
    ):
        ctx = pl.CreateDefaultContext()
        pl.set_door_state(ctx, np.radians(60.0), 0.1)
        pl.GetInputPort("actuator_force").FixValue(ctx, [20.0])
        pl.GetInputPort("external_torque").FixValue(ctx, [1.0])
        models.append(
            powerassist.linearize(
                pl,
                ctx,
                pl.GetInputPort("actuator_force"),
                pl.GetOutputPort("drive_torque"),
                method=method,
            )
        )
    assert len(calls) == 1  # "auto" took the FMU's directional derivatives, once
    # issue #20 audit: native AutoDiff vs the FMU's directional derivatives (Richardson of
    # central differences of model_evaluate at h_o = 1e-6 (1 + 20), whose inner dh is itself a
    # central difference at 1e-6: its rounding ~1.2e-16 / 1e-6 -> m h omega^2 / M * 1.2e-10 =
    # eps ~ 4.4e-13 in the acceleration; 3 eps / h_o ~ 6.3e-8 in A[1, 0] (measured 6.2e-8),
    # under rtol 1e-6 * 0.18 + 1e-8 = 1.9e-7); our central differences: measured 1.9e-9.
    # Zero entries are structural (exact) on every path
    for other in models[1:]:
        for m in ("A", "B", "C", "D"):
            np.testing.assert_allclose(
                getattr(other, m), getattr(models[0], m), rtol=1e-6, atol=1e-8
            )
    with pytest.raises(ValueError, match="not every subsystem converts to AutoDiffXd"):
        powerassist.linearize(pl, ctx, method="autodiff")
    # a diagram: FMU plant + encoder, composed from the FMU's and the encoder's Jacobians
    op = operating_point(app, 0.08, 0.0)
    native = linearize_plant(app, op)
    with_fmu = linearize_plant(app, op, plant=FmuDoorPlant(app.plant, fmu))
    assert len(calls) == 2
    # as above, at another operating point (measured 1.4e-10 of entries up to 4.6)
    for m in ("A", "B", "C", "D"):
        np.testing.assert_allclose(getattr(with_fmu, m), getattr(native, m), rtol=1e-6, atol=1e-9)
    k_native = st.stable_gain_limit(fspac_loop(app, 0.08, with_vdtg=False).L)[0]
    k_fmu = st.stable_gain_limit(
        fspac_loop(app, 0.08, with_vdtg=False, plant=FmuDoorPlant(app.plant, fmu)).L
    )[0]
    assert k_fmu == pytest.approx(k_native, rel=1e-3)


def test_composed_linearisation_equals_autodiff_in_a_feedback_loop():
    # a plant with direct feedthrough, a gain and an adder in a loop closed by an integrator,
    # composed leaf by leaf vs Drake's Taylor approximation of the whole diagram
    from pydrake.systems.primitives import Adder, Gain, Integrator, LinearSystem

    import powerassist

    b = DiagramBuilder()
    plant = b.AddSystem(
        LinearSystem([[0.0, 1.0], [-4.0, -0.5]], [[0.0], [1.0]], [[1.0, 0.0]], [[0.3]])
    )
    k = b.AddSystem(Gain(-2.0, 1))
    add = b.AddSystem(Adder(2, 1))
    integ = b.AddSystem(Integrator(1))
    b.Connect(integ.get_output_port(), k.get_input_port())
    b.Connect(k.get_output_port(), add.get_input_port(0))
    b.Connect(add.get_output_port(), plant.get_input_port())
    b.Connect(plant.get_output_port(), integ.get_input_port())
    b.ExportInput(add.get_input_port(1), "r")
    b.ExportOutput(plant.get_output_port(), "y")
    d = b.Build()
    ctx = d.CreateDefaultContext()
    d.get_input_port(0).FixValue(ctx, [0.5])
    ctx.get_mutable_continuous_state_vector().SetFromVector([0.1, -0.2, 0.3])
    a = powerassist.linearize(d, ctx, method="autodiff")
    c = powerassist.linearize(d, ctx, method="composed")
    assert np.any(np.asarray(a.D) != 0)  # the feedthrough reaches the output
    # exact paths: AutoDiff and the composition of the leaves' exact matrices (entries <= 4),
    # a few roundings each: ~1e-15
    for m in ("A", "B", "C", "D"):
        np.testing.assert_allclose(getattr(c, m), getattr(a, m), rtol=1e-7, atol=1e-9)


@pytest.mark.parametrize("fmi", ["2.0", "3.0"], ids=["fmi2", "fmi3"])
def test_time_events(tmp_path, fmi):
    # x' = -k x with a time event resetting x to x0 every period
    fmu = cached_fmu(HERE / "fmus" / "reset_decay", fmi)
    t, x = _simulate(FmuModelExchangeSystem(fmu), "x", 2.5)
    for tc, expected in (
        (0.99, np.exp(-2 * 0.99)),
        (1.005, np.exp(-2 * 0.005)),
        (1.5, np.exp(-1.0)),
        (2.25, np.exp(-0.5)),
    ):
        assert np.interp(tc, t, x) == pytest.approx(expected, rel=1e-5)
    ref = fmpy.simulate_fmu(
        str(fmu),
        fmi_type="ModelExchange",
        stop_time=2.5,
        output=["x"],
        output_interval=1e-3,
        relative_tolerance=1e-8,
    )
    assert np.interp(1.7, t, x) == pytest.approx(np.interp(1.7, ref["time"], ref["x"]), rel=1e-5)


@pytest.mark.parametrize("method", ["pdc", "nlpdc"])
def test_arm_fmu_reproduces_the_native_plant(method, tmp_path):
    # issue #5 sec. 4: a Model Exchange plant reproduces the native result to 1e-6 relative
    from powerassist.diagrams.arm_closed_loop import make_arm_diagram, settling, simulate_arms
    from powerassist.fmus.build import ensure_fmu
    from powerassist.systems.arm.arm_controllers import desired_positions
    from powerassist.systems.arm.fmu_arm_plant import FmuArmPlant

    fmu = ensure_fmu("two_link_arm")
    q0 = np.radians([0.0, 15.0])
    Xd = desired_positions(q0, np.radians(90.0), 0.01)
    a = simulate_arms(make_arm_diagram(method, 1), q0, Xd, 3.0)
    b = simulate_arms(make_arm_diagram(method, 1, plant=FmuArmPlant(None, fmu)), q0, Xd, 3.0)
    ts = np.linspace(0.0, 3.0, 61)
    xa = np.array([a.states(t)[0] for t in ts])
    xb = np.array([b.states(t)[0] for t in ts])
    assert np.max(np.abs(xa - xb)) <= 1e-6 * np.max(np.abs(xa))
    assert settling(b, 0.01)[0][0] == pytest.approx(settling(a, 0.01)[0][0], abs=1e-6)


@pytest.mark.parametrize("plant", ["fmu", "fmu3"])
def test_nlpdc_single_runs_with_the_arm_fmu(plant):
    from powerassist.studies import nlpdc_dynamic

    a = _native_study("nlpdc_dynamic")
    b = nlpdc_dynamic.run(NLPDC_CONFIG, plant=plant)
    for k in ("pdc_st_90", "pdc_errtot_90", "nlpdc_st_90", "nlpdc_errtot_90"):
        assert b.metrics[k] == pytest.approx(a[k], rel=1e-6)


@pytest.mark.parametrize("plant", ["fmu", "fmu3"])
def test_infnorm_time_responses_with_the_arm_fmu(plant):
    from powerassist.studies import infnorm_dynamic

    a = _native_study("infnorm_dynamic")
    b = infnorm_dynamic.run(INFNORM_CONFIG, plant=plant)
    for k in (
        "tau_max_2norm",
        "tau_max_infnorm",
        "acc_max_2norm_limited",
        "acc_max_infnorm_limited",
    ):
        assert b.metrics[k] == pytest.approx(a[k], rel=1e-6)


@pytest.mark.parametrize("fmi", ["2.0", "3.0"], ids=["fmi2", "fmi3"])
def test_door_co_simulation_error_is_first_order_in_the_step(tmp_path, fmi):
    # issue #5 sec. 4: a Co-Simulation plant agrees within a tolerance that depends on the step:
    # inputs are held over a communication step, so the error is O(h); stated tolerance:
    # max |angle error| <= 0.3 h/s of the angle's range (measured ~0.17 h/s)
    from powerassist.diagrams.fspac_door import make_fspac_door_diagram, simulate_fspac
    from powerassist.fmus.build import ensure_fmu
    from powerassist.systems.door.door_apparatus import HIGH_FRICTION as app
    from powerassist.systems.door.fmu_door_plant import FmuDoorPlantCoSimulation

    fmu = ensure_fmu("door", fmi_version=fmi)
    a = _native_fspac("high")
    errs = {}
    for h in (1e-3, 2.5e-4):
        b = simulate_fspac(
            make_fspac_door_diagram(
                app, "vdtg", "weight", plant=FmuDoorPlantCoSimulation(app.plant, fmu, h)
            ),
            1.0,
            np.radians(67.0),
        )
        errs[h] = np.max(np.abs(a["door_angle"] - b["door_angle"])) / np.ptp(a["door_angle"])
        assert errs[h] <= 0.3 * h
    assert 3.0 < errs[1e-3] / errs[2.5e-4] < 5.0  # first order: 4x smaller for a 4x smaller step


@pytest.mark.parametrize("fmi", ["2.0", "3.0"], ids=["fmi2", "fmi3"])
def test_directional_derivatives_of_the_door_fmu(tmp_path, fmi):
    from powerassist.fmus.build import ensure_fmu
    from powerassist.systems.door.door_apparatus import HIGH_FRICTION as app
    from powerassist.systems.door.fmu_door_plant import FmuDoorPlant

    pl = FmuDoorPlant(app.plant, ensure_fmu("door", fmi_version=fmi))
    assert pl.provides_directional_derivative
    ctx = pl.CreateDefaultContext()
    pl.set_door_state(ctx, np.radians(60.0), 0.1)
    pl.GetInputPort("actuator_force").FixValue(ctx, [20.0])
    pl.GetInputPort("external_torque").FixValue(ctx, [1.0])
    # d(omega')/d(F): h / M, and d(omega')/d(omega) against central differences of the derivatives
    d_force = pl.directional_derivative(ctx, ["der(omega)"], ["actuator_force"], [1.0])[0]
    h = app.plant.linkage.transmission_ratio(np.radians(60.0))
    assert d_force == pytest.approx(h / app.plant.inertia(np.radians(60.0)), rel=1e-6)
    d_omega = pl.directional_derivative(ctx, ["der(omega)"], ["omega"], [1.0])[0]
    deriv = pl.AllocateTimeDerivatives()

    def acc(om):
        c = ctx.Clone()
        pl.set_door_state(c, np.radians(60.0), om)
        pl.CalcTimeDerivatives(c, deriv)
        return deriv.CopyToVector()[1]

    assert d_omega == pytest.approx((acc(0.1 + 1e-6) - acc(0.1 - 1e-6)) / 2e-6, rel=1e-4)
    with pytest.raises(FmuError, match="unknown variable 'speed'"):
        pl.directional_derivative(ctx, ["speed"], ["omega"], [1.0])


@pytest.mark.parametrize("fmi", ["2.0", "3.0"], ids=["fmi2", "fmi3"])
def test_non_finite_values_stop_with_an_error_naming_the_call(tmp_path, fmi):
    # a NaN start value is refused before the FMU sees it, naming the variable
    fmu = cached_fmu(HERE / "fmus" / "reset_decay", fmi)
    with pytest.raises(FmuError, match=r"reset_decay\.fmu: variable 'k' \(\w+\) must be finite"):
        FmuModelExchangeSystem(fmu, parameters={"k": float("nan")})
    # x' = 1e308 x overflows: the FMU returns an error from its get-derivatives function, which
    # the wrapper reports naming the FMU, the call and what the FMU logged, and frees the instance
    s = FmuModelExchangeSystem(fmu, parameters={"k": -1e308})
    with pytest.raises(FmuError, match=r"reset_decay\.fmu: getDerivatives failed.*not finite"):
        _simulate(s, "x", 0.1)
    assert s._freed


@functools.cache
def _native_fspac_analysis():
    from powerassist.studies.fspac_stability import analyze

    return analyze("high", n_velocities=6, validate=False)  # shared by both FMU builds


@pytest.mark.parametrize("plant", ["fmu", "fmu3"])
def test_fspac_analysis_with_the_door_fmu_equals_the_native_one(plant):
    # issue #5 sec. 2: "The FSPAC analysis uses it with an FMU plant" (analyze fspac --plant fmu)
    from powerassist.studies.fspac_stability import analyze

    nat = _native_fspac_analysis()
    fmu = analyze("high", n_velocities=6, validate=False, plant=plant)
    # the plant Jacobians agree to ~1e-9 (test above); K_max(v) is ill-conditioned in the loop
    # matrix near v3 (measured: a random 1e-12 relative perturbation of L.A moves K_max(v3) by up
    # to 8e-4, slow modes near z = 1), so K_max is compared at 1e-3, the margins at 1e-5
    np.testing.assert_allclose(fmu.k_max, nat.k_max, rtol=1e-3)
    assert fmu.gain_margin == pytest.approx(nat.gain_margin, rel=1e-5)
    assert fmu.phase_crossover == pytest.approx(nat.phase_crossover, rel=1e-5)
    assert fmu.circle_sector == pytest.approx(nat.circle_sector, rel=1e-5)
    assert fmu.circle_holds == nat.circle_holds


def test_directional_derivative_flag_is_read_from_the_xml(ball):
    # fmpy 0.3.32 reads FMI 3.0's providesDirectionalDerivatives as False; we read the XML
    md = fmpy.read_model_description(str(ball))
    s = FmuModelExchangeSystem(ball)
    assert s.provides_directional_derivative
    if md.fmiVersion == "3.0":
        assert not md.modelExchange.providesDirectionalDerivative  # fmpy's misreading, still there
    s.free()
