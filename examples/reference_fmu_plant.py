"""An FMU from another tool as the plant of a Drake diagram: the Reference FMUs' VanDerPol.

The Modelica Association's Reference FMUs (``../shared/reference-fmus`` beside the project, or
the folder in ``$POWERASSIST_REFERENCE_FMUS``) were exported by their own C framework, not by
powerassist. Here the Model Exchange FMU is the plant, ``x0'' = mu (1 - x0^2) x0' - x0``, and a
Drake system is its sensor: a first-order low-pass filter (``tau y' = x0 - y``, 50 ms). Drake's
integrator advances the FMU's states and the filter's together. The script checks both against
the same equations solved by scipy, and the limit cycle's amplitude (about 2.01 for mu = 1).

    python examples/reference_fmu_plant.py [--fmi 2.0|3.0] [--mu MU]
"""

import argparse
import sys

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import FirstOrderLowPassFilter, LogVectorOutput, Multiplexer
from scipy.integrate import solve_ivp

from powerassist.fmus.reference import missing_message, reference_fmus_folder
from powerassist.systems import FmuModelExchangeSystem

SKIP = 77  # exit status: the Reference FMUs are not on this machine
TAU = 0.05  # s, the sensor's time constant


def main(fmi_version: str, mu: float, stop: float = 20.0) -> None:
    folder = reference_fmus_folder()  # $POWERASSIST_REFERENCE_FMUS or ../shared/reference-fmus
    if folder is None:
        print(f"skipped: {missing_message()}")
        sys.exit(SKIP)
    path = folder / fmi_version / "VanDerPol.fmu"

    b = DiagramBuilder()
    plant = b.AddNamedSystem("plant", FmuModelExchangeSystem(path, parameters={"mu": mu}))
    sensor = b.AddNamedSystem("sensor", FirstOrderLowPassFilter(TAU, 1))
    mux = b.AddNamedSystem("signals", Multiplexer([1, 1, 1]))
    b.Connect(plant.GetOutputPort("x0"), sensor.get_input_port())
    b.Connect(plant.GetOutputPort("x0"), mux.get_input_port(0))
    b.Connect(plant.GetOutputPort("x1"), mux.get_input_port(1))
    b.Connect(sensor.get_output_port(), mux.get_input_port(2))
    logger = LogVectorOutput(mux.get_output_port(0), b, 0.01)
    diagram = b.Build()
    sim = Simulator(diagram)
    sim.get_mutable_integrator().set_target_accuracy(1e-8)
    sim.AdvanceTo(stop)
    log = logger.FindLog(sim.get_context())
    t, (x0, x1, y) = log.sample_times(), log.data()
    plant.free()  # Python systems are never collected (drake#22515): free the FMU instance

    def rhs(_t, s):
        return [s[1], mu * (1 - s[0] ** 2) * s[1] - s[0], (s[0] - s[2]) / TAU]

    ref = solve_ivp(rhs, (0, stop), [2.0, 0.0, 0.0], t_eval=t, rtol=1e-11, atol=1e-12).y
    err = np.max(np.abs(np.vstack([x0, x1, y]) - ref))
    amplitude = np.max(np.abs(x0[t > stop / 2]))
    print(f"{path.parent.name}/{path.name} in a Drake diagram, mu = {mu}, {len(t)} samples")
    print(f"max |Drake - scipy| over x0, x1 and the sensor: {err:.2e}")
    print(f"limit-cycle amplitude of x0: {amplitude:.4f}")
    assert err < 1e-5, err
    if mu == 1.0:
        assert abs(amplitude - 2.0086) < 1e-3, amplitude  # van der Pol, mu = 1: 2.0086


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fmi", choices=("2.0", "3.0"), default="2.0", help="FMI version")
    ap.add_argument("--mu", type=float, default=1.0, help="the FMU's parameter mu")
    args = ap.parse_args()
    main(args.fmi, args.mu)
    print("OK")
