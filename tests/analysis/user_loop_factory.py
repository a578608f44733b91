"""A user's own diagram factory for ``powerassist analyze MODULE:FACTORY`` (used by the tests).

``make_loop()``: the sampled-data loop of a first-order plant ``x' = -3 x + 2 u``, a zero-order
hold and a discrete integrator of ``-y`` (10 ms). ``operating_points(diagram)``: two Contexts.
"""

from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Gain, LinearSystem, ZeroOrderHold

T = 0.01  # s


def make_loop():
    b = DiagramBuilder()
    plant = b.AddNamedSystem("plant", LinearSystem([[-3.0]], [[2.0]], [[1.0]], [[0.0]]))
    integ = b.AddNamedSystem(
        "integrator", LinearSystem([[1.0]], [[T * 5.0]], [[1.0]], [[0.0]], time_period=T)
    )
    hold = b.AddNamedSystem("hold", ZeroOrderHold(T, 1))
    neg = b.AddNamedSystem("negate", Gain(-1.0, 1))
    b.Connect(plant.get_output_port(), neg.get_input_port())
    b.Connect(neg.get_output_port(), integ.get_input_port())
    b.Connect(integ.get_output_port(), hold.get_input_port())
    b.Connect(hold.get_output_port(), plant.get_input_port())
    return b  # a DiagramBuilder is fine too


def operating_points(diagram):
    out = {}
    for x in (0.0, 1.0):
        ctx = diagram.CreateDefaultContext()
        ctx.get_mutable_continuous_state_vector().SetFromVector([x])
        out[f"x = {x:g}"] = ctx
    return out
