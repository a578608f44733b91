"""The largest gain that is stable for every plant of a set: your own diagram, any loop.

A velocity loop of your own, built from Drake primitives: a mass ``m`` (kg) with viscous
damping ``b`` (N s/m), ``v' = (F - b v) / m``, driven by a digital proportional controller at
``T = 10 ms`` with a one-sample computation delay (``DiscreteTimeDelay``) through a zero-order
hold. The mass is known only within ``[0.5, 2] kg``. For each mass the generic
``powerassist.open_loop`` cuts the diagram at the controller's input and gives the exact
sampled-data loop ``L`` (plant's zero-order-hold model and the digital parts);
``robust_gain_limit`` returns the largest constant gain stable for every mass (``K_max``) and
the largest sector ``[0, k]`` the circle criterion certifies for any time-varying gain, with a
margin of 2 (6 dB). The script then simulates the worst mass with the gain at 0.9 and 1.1 times
the margin-free ``K_max`` and checks that the first decays and the second grows.

    python examples/robust_gain_your_loop.py
"""

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import DiscreteTimeDelay, Gain, LinearSystem, ZeroOrderHold

from powerassist.analysis.design import robust_gain_limit
from powerassist.analysis.loops import open_loop

T = 0.01  # s, controller period
B = 2.0  # N s/m
MASSES = np.linspace(0.5, 2.0, 7)  # kg, the uncertainty set


def velocity_loop(m: float, k: float = 1.0):
    """Mass-damper velocity ``v`` fed back through ``-k``, a one-sample delay and a ZOH."""
    b = DiagramBuilder()
    plant = b.AddNamedSystem("plant", LinearSystem([[-B / m]], [[1.0 / m]], [[1.0]], [[0.0]]))
    sample = b.AddNamedSystem("sample", ZeroOrderHold(T, 1))
    ctl = b.AddNamedSystem("controller", Gain(-k, 1))
    delay = b.AddNamedSystem("delay", DiscreteTimeDelay(T, 1, 1))
    b.Connect(plant.get_output_port(), sample.get_input_port())
    b.Connect(sample.get_output_port(), ctl.get_input_port())
    b.Connect(ctl.get_output_port(), delay.get_input_port())
    b.Connect(delay.get_output_port(), plant.get_input_port())
    d = b.Build()
    d.set_name(f"velocity_loop_m{m:g}")
    return d


def grows(m: float, k: float, seconds: float = 5.0) -> bool:
    """Simulate the closed loop from v = 1 m/s: does |v| end larger than it started?

    5 s (500 samples) show the growth at 1.1 K_max; much longer runs of the unstable loop
    overflow to inf, where the error-controlled integrator stalls."""
    d = velocity_loop(m, k)
    sim = Simulator(d)
    ctx = sim.get_mutable_context()
    d.GetSubsystemByName("plant").GetMyMutableContextFromRoot(
        ctx
    ).get_mutable_continuous_state_vector().SetFromVector([1.0])
    sim.AdvanceTo(seconds)
    v = (
        d.GetSubsystemByName("plant")
        .get_output_port()
        .Eval(d.GetSubsystemByName("plant").GetMyContextFromRoot(ctx))[0]
    )
    return abs(v) > 1.0


def main() -> None:
    loops = {m: open_loop(velocity_loop(m), "controller.u0") for m in MASSES}
    lim = robust_gain_limit(lambda m: loops[m], list(MASSES), margin=2.0)
    worst = float(lim.points[lim.worst_k_max])
    k_max = lim.k_max * lim.margin
    print(f"masses {MASSES.min():g}-{MASSES.max():g} kg, damping {B:g} N s/m, T = {T * 1e3:g} ms")
    print(
        f"robust K_max {k_max:.4g} N s/m (binds at m = {worst:g} kg); with margin 2: {lim.k_max:.4g}"
    )
    print(f"circle criterion: any time-varying gain in [0, {lim.sector:.4g}] N s/m (margin 2)")
    assert lim.sector <= lim.k_max * (1 + 1e-9)  # the sector never exceeds the constant limit
    assert not grows(worst, 0.9 * k_max), "0.9 K_max should be stable"
    assert grows(worst, 1.1 * k_max), "1.1 K_max should be unstable"
    print("checked by simulation: 0.9 K_max decays, 1.1 K_max grows on the worst mass")


if __name__ == "__main__":
    main()
