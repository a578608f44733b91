"""Linear models that cannot see an input's effect are refused, never returned (issue 19 sec. 3).

The Co-Simulation FMUs are pythonfmu / pythonfmu3 exports of a 3 kg cart (tests/analysis/fmus/),
built at test time like tests/systems/fmi/test_fmu_third_party.py's.
"""

from pathlib import Path

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ZeroOrderHold

import powerassist
from powerassist.systems.fmi.fmu_co_simulation_system import FmuCoSimulationSystem

HERE = Path(__file__).resolve().parent / "fmus"
H = 1e-3  # s, the communication step


@pytest.fixture(scope="module")
def cart_fmu(tmp_path_factory):
    from pythonfmu import FmuBuilder

    return FmuBuilder.build_FMU(HERE / "Cart.py", dest=tmp_path_factory.mktemp("cart"))


@pytest.fixture(scope="module")
def lagged_cart_fmu(tmp_path_factory):
    from pythonfmu3 import FmuBuilder

    return FmuBuilder.build_FMU(HERE / "LaggedCart.py", dest=tmp_path_factory.mktemp("lagged"))


def _held_cart(fmu):
    """The cart FMU behind a zero-order hold at its step: a diagram with a periodic update."""
    b = DiagramBuilder()
    cart = b.AddNamedSystem("cart", FmuCoSimulationSystem(fmu, H))
    hold = b.AddNamedSystem("hold", ZeroOrderHold(H, 1))
    b.Connect(hold.get_output_port(), cart.GetInputPort("F"))
    b.ExportInput(hold.get_input_port(), "F")
    b.ExportOutput(cart.GetOutputPort("v"), "v")
    d = b.Build()
    ctx = d.CreateDefaultContext()
    d.get_input_port(0).FixValue(ctx, [1.0])
    return d, ctx


@pytest.mark.parametrize("method", ["auto", "finite_difference"])
def test_a_cosimulation_fmu_without_declared_states_is_refused_by_every_method(cart_fmu, method):
    # issue 19: finite differences returned A = [[1, 0], [0, 0]] with F acting on nothing (the
    # true map is v+ = 0.99867 v + 3.3e-4 F); now both methods refuse, with the same reason
    d, ctx = _held_cart(cart_fmu)
    with pytest.raises(ValueError, match="cart: the Co-Simulation FMU lists no continuous states"):
        powerassist.linearize(d, ctx, method=method)


@pytest.mark.parametrize("method", ["auto", "finite_difference"])
def test_declared_states_that_do_not_move_with_the_input_are_refused(lagged_cart_fmu, method):
    # the force reaches the declared state v one step late (through an undeclared F_prev): the
    # step's Jacobian has a zero column for F, yet v responds from the second step on, by
    # h / m = 3.33e-4 m/s per N (explicit Euler, exact to rounding)
    d, ctx = _held_cart(lagged_cart_fmu)
    with pytest.raises(
        ValueError, match=r"input 'F' moves none of its declared states \['v'\]"
    ) as e:
        powerassist.linearize(d, ctx, method=method)
    assert "0.0003333 after 2 steps" in str(e.value)


def test_open_loop_refuses_it_too(lagged_cart_fmu):
    # the same leaf check guards the loop transfer: a cut into the FMU's input
    b = DiagramBuilder()
    cart = b.AddNamedSystem("cart", FmuCoSimulationSystem(lagged_cart_fmu, H))
    hold = b.AddNamedSystem("hold", ZeroOrderHold(H, 1))
    b.Connect(hold.get_output_port(), cart.GetInputPort("F"))
    b.Connect(cart.GetOutputPort("v"), hold.get_input_port())
    with pytest.raises(ValueError, match="moves none of its declared states"):
        powerassist.open_loop(b.Build(), "hold.u")


class _UnrestrictedIntegrator(LeafSystem):
    """``x += T u`` at each sample by an unrestricted update, ``x' = 0`` between: ``y = x``."""

    T = 0.01  # s

    def __init__(self):
        super().__init__()
        self.DeclareContinuousState(1)
        self.DeclareVectorInputPort("u", 1)
        self.DeclareVectorOutputPort(
            "y",
            1,
            lambda c, o: o.SetFromVector(c.get_continuous_state_vector().CopyToVector()),
            prerequisites_of_calc={self.all_state_ticket()},
        )
        self.DeclarePeriodicUnrestrictedUpdateEvent(self.T, 0.0, self._update)

    def DoCalcTimeDerivatives(self, context, derivatives):
        derivatives.get_mutable_vector().SetFromVector([0.0])

    def _update(self, context, state):
        x = context.get_continuous_state_vector().CopyToVector()
        u = self.get_input_port(0).Eval(context)
        state.get_mutable_continuous_state().get_mutable_vector().SetFromVector(x + self.T * u)


@pytest.mark.parametrize("method", ["auto", "finite_difference"])
def test_an_input_the_model_misses_but_the_outputs_feel_is_an_error(method):
    # the general rule: the linear model (x' = 0, y = x) has u acting on nothing, but the
    # simulated y moves by T u per sample: 50 updates by 0.5 s, so dy/du = 0.5 s (exact)
    s = _UnrestrictedIntegrator()
    ctx = s.CreateDefaultContext()
    s.get_input_port(0).FixValue(ctx, [0.0])
    with pytest.raises(ValueError, match="the input 'u' acts on no output, but") as e:
        powerassist.linearize(s, ctx, method=method)
    assert "d y / d u = 0.5 after 0.5 s" in str(e.value)


class _Square(LeafSystem):
    """``y = u^2``: at ``u = 0`` the output moves with ``u`` at second order only."""

    def __init__(self):
        super().__init__()
        self.DeclareVectorInputPort("u", 1)
        self.DeclareVectorOutputPort(
            "y", 1, lambda c, o: o.SetFromVector(self.get_input_port(0).Eval(c) ** 2)
        )


def test_an_input_that_acts_at_second_order_only_gives_its_zero_model():
    # not an error: the first-order model really is zero there (central differences cancel u^2)
    s = _Square()
    ctx = s.CreateDefaultContext()
    s.get_input_port(0).FixValue(ctx, [0.0])
    lin = powerassist.linearize(s, ctx, method="finite_difference")
    # exact: (+h)^2 and (-h)^2 are the same float, so the central difference is 0
    assert np.asarray(lin.D) == pytest.approx(np.zeros((1, 1)), abs=1e-9)
    s.get_input_port(0).FixValue(ctx, [3.0])
    # central difference of u^2 (h = 1e-6 * 3): no truncation (f''' = 0); rounding u * 9 / h
    # ~ 3.3e-10, 5.5e-11 of 6; rel 1e-9 leaves 18x
    assert float(powerassist.linearize(s, ctx).D[0, 0]) == pytest.approx(6.0, rel=1e-9)


def test_steady_state_of_a_cosimulation_fmu_by_simulation_not_by_solving(cart_fmu):
    # the FMU's state lives in the FMU: simulation finds its rest, a solve cannot see it.
    # b = 40 N s/m (time constant m / b = 75 ms), 2 N held: v* = F / b = 0.05 m/s
    from pydrake.systems.primitives import ConstantVectorSource

    b = DiagramBuilder()
    cart = b.AddNamedSystem("cart", FmuCoSimulationSystem(cart_fmu, H, parameters={"b": 40.0}))
    force = b.AddNamedSystem("force", ConstantVectorSource([2.0]))
    b.Connect(force.get_output_port(), cart.GetInputPort("F"))
    d = b.Build()
    ctx = powerassist.steady_state(d, d.CreateDefaultContext(), rtol=1e-9, atol=1e-12)
    v = cart.GetOutputPort("v").Eval(cart.GetMyContextFromRoot(ctx))[0]
    # explicit Euler's fixed point is exactly F / b; at rest to 1e-9 per 0.1 s window
    assert v == pytest.approx(0.05, rel=1e-6)
    with pytest.raises(
        ValueError, match=r"keeps state outside its vector state .* method='simulate'"
    ):
        powerassist.steady_state(d, d.CreateDefaultContext(), method="solve")
