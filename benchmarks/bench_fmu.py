"""Benchmark the overhead of running an FMU inside a Drake diagram against fmpy's own loop.

The same FMU plant (the project's door FMU, Model Exchange, constant inputs) is simulated two
ways with the same fixed-step explicit Euler integration: ``fmpy.simulate_fmu`` (solver
"Euler") and a Drake diagram holding ``FmuModelExchangeSystem`` (Drake's explicit Euler, fixed
step). Prints the median wall time of each over ``--repeat`` runs and their ratio.

    python benchmarks/bench_fmu.py [--stop-time 2] [--step 1e-3] [--repeat 5]

Then the Reference FMUs' VanDerPol and BouncingBall (FMI 3.0, Model Exchange; from
``$POWERASSIST_REFERENCE_FMUS`` or ``../shared/reference-fmus``): fmpy's Euler loop (which records
the outputs every step) against our diagram with a logger at the same interval, equal steps.

Targets: door (issue #5) at most 2x fmpy's loop; VanDerPol and BouncingBall (issue #9) 1.2x.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from pathlib import Path

import fmpy
import numpy as np
from pydrake.systems.analysis import ResetIntegratorFromFlags, Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from powerassist.fmus.build import ensure_fmu
from powerassist.systems.door.door_apparatus import HIGH_FRICTION
from powerassist.systems.door.fmu_door_plant import FmuDoorPlant, door_fmu_parameters

FORCE, TORQUE = 20.0, 2.0


def run_fmpy(path, stop, step):
    start = {
        **door_fmu_parameters(HIGH_FRICTION.plant),
        "actuator_force": FORCE,
        "external_torque": TORQUE,
    }
    r = fmpy.simulate_fmu(
        str(path),
        fmi_type="ModelExchange",
        solver="Euler",
        step_size=step,
        output_interval=step,
        stop_time=stop,
        start_values=start,
        output=["door_angle"],
    )
    return float(r["door_angle"][-1])


def run_drake(path, stop, step):
    b = DiagramBuilder()
    pl = b.AddSystem(FmuDoorPlant(HIGH_FRICTION.plant, path))
    f = b.AddSystem(ConstantVectorSource([FORCE]))
    tq = b.AddSystem(ConstantVectorSource([TORQUE]))
    b.Connect(f.get_output_port(0), pl.GetInputPort("actuator_force"))
    b.Connect(tq.get_output_port(0), pl.GetInputPort("external_torque"))
    d = b.Build()
    sim = Simulator(d)
    integ = ResetIntegratorFromFlags(sim, "explicit_euler", step)
    integ.set_fixed_step_mode(True)
    sim.Initialize()
    sim.AdvanceTo(stop)
    return float(pl.GetOutputPort("door_angle").Eval(pl.GetMyContextFromRoot(sim.get_context()))[0])


REFERENCE = Path(
    os.environ.get("POWERASSIST_REFERENCE_FMUS")
    or Path(__file__).resolve().parents[1].parent / "shared" / "reference-fmus"
)


def run_fmpy_reference(path, stop, step):
    r = fmpy.simulate_fmu(
        str(path),
        fmi_type="ModelExchange",
        solver="Euler",
        step_size=step,
        output_interval=step,
        stop_time=stop,
    )
    return float(r[r.dtype.names[1]][-1])


def run_drake_reference(path, stop, step):
    from powerassist.systems.fmi.fmu_model_exchange_system import FmuModelExchangeSystem

    b = DiagramBuilder()
    s = b.AddSystem(FmuModelExchangeSystem(path))
    name = s.get_output_port(0).get_name()
    lg = LogVectorOutput(s.get_output_port(0), b, step)
    sim = Simulator(b.Build())
    integ = ResetIntegratorFromFlags(sim, "explicit_euler", step)
    integ.set_fixed_step_mode(True)
    sim.get_mutable_context().SetAccuracy(1e-6)
    sim.Initialize()
    sim.AdvanceTo(stop)
    y = float(lg.FindLog(sim.get_context()).data()[0][-1])
    s.free()
    return y, name


def bench_reference(name, stop, step, repeat):
    path = REFERENCE / "3.0" / f"{name}.fmu"
    if not path.exists():
        print(f"{name}: not found at {path} (set POWERASSIST_REFERENCE_FMUS); skipped")
        return
    tf, td = [], []
    for _ in range(repeat):
        t0 = time.perf_counter()
        a = run_fmpy_reference(path, stop, step)
        tf.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        b, var = run_drake_reference(path, stop, step)
        td.append(time.perf_counter() - t0)
    n = round(stop / step)
    mf, md = statistics.median(tf), statistics.median(td)
    print(
        f"{name} (FMI 3.0 ME), {n} explicit Euler steps of {step} s, outputs every step; "
        f"final {var} {a:.6g} (fmpy) {b:.6g} (Drake)"
    )
    print(f"  fmpy.simulate_fmu:          {mf * 1e3:8.1f} ms  ({n / mf:9.0f} steps/s)")
    print(f"  Drake + FmuModelExchange:   {md * 1e3:8.1f} ms  ({n / md:9.0f} steps/s)")
    print(f"  ratio Drake / fmpy: {md / mf:.2f}x   (target <= 1.2x)")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--stop-time", type=float, default=2.0)
    ap.add_argument("--step", type=float, default=1e-3)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    path = ensure_fmu("door")
    tf, td = [], []
    for _ in range(args.repeat):
        t0 = time.perf_counter()
        a = run_fmpy(path, args.stop_time, args.step)
        tf.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        b = run_drake(path, args.stop_time, args.step)
        td.append(time.perf_counter() - t0)
    n = round(args.stop_time / args.step)
    mf, md = statistics.median(tf), statistics.median(td)
    print(
        f"{n} explicit Euler steps of {args.step} s on the door FMU (ME); final angles {a:.9f} (fmpy) {b:.9f} (Drake)"
    )
    print(f"fmpy.simulate_fmu:          {mf * 1e3:8.1f} ms  ({n / mf:9.0f} steps/s)")
    print(f"Drake + FmuModelExchange:   {md * 1e3:8.1f} ms  ({n / md:9.0f} steps/s)")
    print(f"ratio Drake / fmpy: {md / mf:.2f}x   (target <= 2x)")
    assert np.isclose(a, b, rtol=1e-6, atol=1e-9), "the two runs disagree"
    bench_reference("VanDerPol", 10.0, 1e-3, args.repeat)
    bench_reference("BouncingBall", 3.0, 1e-3, args.repeat)


if __name__ == "__main__":
    main()
