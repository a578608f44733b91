"""Stability before margins, steady operating points, named states (issue 19 sec. 3).

The loops are in tests/analysis/user_loop_factory.py; each case asserts the statement the
analysis makes instead of a number that means nothing.
"""

import json
from pathlib import Path

import control
import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Gain, LinearSystem

import powerassist
from powerassist.analysis.loops import (
    _build,
    _range_holding,
    operating_contexts,
    stable_gain_ranges,
)
from powerassist.app.cli import main

HERE = Path(__file__).parent


@pytest.fixture
def factories(monkeypatch):
    monkeypatch.syspath_prepend(str(HERE))
    import user_loop_factory

    return user_loop_factory


# ---- stability first ----------------------------------------------------------------------------


def test_unstable_loop_states_it_and_gives_no_margins(factories, tmp_path, capsys):
    # issue 19: this loop printed "K_max 0 (L stable: False), gain margin inf, phase margin
    # -90 deg, disk margin x3.0e+15". L = 0.5 / (s - 1): closed-loop pole 1 - 0.5 K, stable
    # exactly for K > 2 (bisection to 1e-6 relative)
    argv = ["analyze", "user_loop_factory:make_unstable_loop", "--break-at", "negate.y0"]
    assert main([*argv, "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "closed loop at gain 1: UNSTABLE (largest Re s 0.5)" in out
    assert "L has 1 pole(s) outside the left half-plane" in out
    assert "stable for gain factors in (2, inf)" in out
    assert "closed loop unstable at gain 1: margins not defined" in out
    assert "gain margin" not in out and "phase margin" not in out and "disk margin" not in out
    m = json.loads((tmp_path / "margins.json").read_text())["operating_points"][0]
    assert m["closed_loop_stable"] is False and m["open_loop_poles_outside"] == 1
    # exact: the 1 x 1 closed-loop matrix 1 - 0.5 * 1 = 0.5 (one exact subtraction), JSON
    # written with repr()
    assert m["closed_loop_poles"] == [[pytest.approx(0.5, abs=1e-12), 0.0]]
    ((lo, hi),) = m["stable_gain_ranges"]
    assert lo == pytest.approx(2.0, rel=1e-5) and hi is None  # null: no upper bound
    assert "gain_margin" not in m and "disk_margin" not in m and m["k_max"] == 0
    # at a gain factor inside the range the margins are there, relative to the range's edges
    lp = powerassist.open_loop(factories.make_unstable_loop(), "negate.y0")
    v = lp.stability(4.0)
    assert v.closed_loop_stable and v.margins["gain_reduction_margin"] == pytest.approx(
        0.5, rel=1e-5
    )
    assert v.margins["gain_margin"] == float("inf")


def test_a_zero_loop_says_so_with_the_operating_point_hint(factories, tmp_path, capsys):
    # issue 19: a VD-TG loop at rest printed "K_max inf ... gain margin inf" (the gain is 0 and
    # flat at v = 0, so L = 0); now one line, no plot of an empty Bode
    argv = ["analyze", "user_loop_factory:make_vdtg_cart", "--break-at", "vdtg.force"]
    assert main([*argv, "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out.splitlines()
    assert len(out) == 3, out  # header, the one line, what was written
    assert out[1].startswith("  default: L is identically zero at this operating point")
    assert "set an operating point (--operating-point MODULE:FUNC or steady" in out[1]
    assert not (tmp_path / "bode.png").exists()
    m = json.loads((tmp_path / "margins.json").read_text())["operating_points"][0]
    assert m["identically_zero"] is True and "k_max" not in m and "gain_margin" not in m


def _v_star():
    # the steady speed of the VD-TG cart: 2 N = (b + VDTG(v)) v on the rising edge, where
    # VDTG(v) = 50 (v - 0.1): 50 v^2 - v - 2 = 0
    return (1 + np.sqrt(1 + 400)) / 100


@pytest.mark.parametrize("method", ["simulate", "solve"])
def test_steady_state_finds_the_operating_point(factories, method):
    d = _build(factories.make_vdtg_cart)
    ctx = powerassist.steady_state(d, d.CreateDefaultContext(), method=method)
    v = ctx.get_continuous_state_vector()[0]
    # solve: to its residual 1e-10 N / 3 kg; simulate: at rest to rtol 1e-8 over a 0.1 s window,
    # the state is within 1e-8 / (0.1 s x 6.7 /s) of v*, relative
    assert v == pytest.approx(_v_star(), rel=1e-6)
    lp = powerassist.open_loop(d, "vdtg.force", ctx)
    # L = (VDTG(v*) + VDTG'(v*) v*) / (m s + b): d(VDTG(v) v)/dv = 100 v* - 5 (N s/m)
    dc = (100 * _v_star() - 5) / 4.0
    assert float(np.real(control.evalfr(lp.L, 0))) == pytest.approx(dc, rel=1e-5)  # FD, 1e-6 step
    assert lp.stability().closed_loop_stable


def test_the_cli_takes_steady_as_the_operating_point(factories, tmp_path, capsys):
    argv = ["analyze", "user_loop_factory:make_vdtg_cart", "--break-at", "vdtg.force"]
    assert main([*argv, "--operating-point", "steady", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "steady: closed loop at gain 1: stable" in out and "phase margin" in out
    m = json.loads((tmp_path / "margins.json").read_text())["operating_points"][0]
    assert m["identically_zero"] is False and m["closed_loop_stable"] is True


def test_steady_state_says_why_it_found_none(factories):
    d = factories.make_unstable_loop()
    ctx = d.CreateDefaultContext()
    ctx.get_mutable_continuous_state_vector().SetFromVector([1.0])
    # x grows as e^{0.5 t}: never at rest
    with pytest.raises(ValueError, match=r"is not at rest after 2 s: plant:x\[0\] still moves"):
        powerassist.steady_state(d, ctx, t_max=2.0)
    with pytest.raises(ValueError, match="method must be 'simulate' or 'solve'"):
        powerassist.steady_state(d, method="newton")
    with pytest.raises(ValueError, match=r"no state 'x'; the diagram's states: \['plant:x\[0\]'\]"):
        powerassist.steady_state(d, moving=["x"])
    # x = 0 is its equilibrium (unstable, but an equilibrium): the solve finds it
    ctx = powerassist.steady_state(d, ctx, method="solve")
    # issue #20 audit: the solve accepts |x'| = 0.5 |x| <= atol + rtol |x| (1e-10, 1e-8), so
    # its contract is |x| <= 1e-10 / (0.5 - 1e-8) = 2.0e-10; the old 1e-10 was half of it
    assert ctx.get_continuous_state_vector()[0] == pytest.approx(0.0, abs=2e-10)


def test_several_stable_gain_ranges():
    # L = (s^2 + 0.1 s + 9.0025) / (s^4 + 4.71 s^3 + 6.21 s^2 + 0.767 s - 1.62): unstable,
    # stabilised by gains in a middle band and again above ~419 (conditionally stable);
    # checked by the roots of den + K num, which the eigenvalue scan does not use
    num = [1.0, 0.1, 9.0025]
    den = [1.0, 4.71345251, 6.21100175, 0.7674126, -1.62113605]
    ranges = stable_gain_ranges(control.ss(control.tf(num, den)))
    assert len(ranges) == 2 and ranges[1][1] == float("inf")

    def stable(k):
        return bool(np.all(np.roots(np.polyadd(den, k * np.asarray(num))).real < 0))

    for lo, hi in ranges:
        top = hi if np.isfinite(hi) else 10 * lo
        assert stable(np.sqrt(lo * top))
        assert not stable(lo * (1 - 1e-4)) and stable(lo * (1 + 1e-4))  # edges to 1e-6
        if np.isfinite(hi):
            assert stable(hi * (1 - 1e-4)) and not stable(hi * (1 + 1e-4))
    # the search out from a gain (used when the scan misses a narrow range) finds the same edges
    lo, hi = _range_holding(control.ss(control.tf(num, den)), 0.2)
    assert (lo, hi) == (
        pytest.approx(ranges[0][0], rel=1e-5),
        pytest.approx(ranges[0][1], rel=1e-5),
    )
    lines = powerassist.open_loop(_loop(num, den), "gain.u0").stability().lines()
    assert any(
        line.startswith("stable for gain factors in (") and " and (" in line for line in lines
    )


def _loop(num, den):
    b = DiagramBuilder()
    sys = control.ss(control.tf(num, den))
    plant = b.AddNamedSystem("plant", LinearSystem(sys.A, sys.B, sys.C, sys.D))
    gain = b.AddNamedSystem("gain", Gain(-1.0, 1))
    b.Connect(plant.get_output_port(), gain.get_input_port())
    b.Connect(gain.get_output_port(), plant.get_input_port())
    return b.Build()


# ---- small items --------------------------------------------------------------------------------


def _velocity_loop():
    """A 2 kg cart's position and velocity, velocity fed back: the position is a fixed mode."""
    b = DiagramBuilder()
    plant = b.AddNamedSystem(
        "cart", LinearSystem([[0.0, 1.0], [0.0, -0.5]], [[0.0], [0.5]], [[0.0, 1.0]], [[0.0]])
    )
    gain = b.AddNamedSystem("controller", Gain(-3.0, 1))
    b.Connect(plant.get_output_port(), gain.get_input_port())
    b.Connect(gain.get_output_port(), plant.get_input_port())
    return b.Build()


def test_the_loop_keeps_its_state_names_and_a_short_repr():
    lp = powerassist.open_loop(_velocity_loop(), "controller.u0")
    assert list(lp.L_full.state_labels) == ["cart:x[0]", "cart:x[1]"]
    assert list(lp.L.state_labels) == ["cart:x[1]"]  # the position (a fixed mode) removed
    assert lp.L.name == "L"
    text = repr(lp)
    assert "\n" not in text and len(text) < 300, text
    assert text.startswith("OpenLoop(cut at controller.u0; continuous; L 1x1 with 1 states")
    assert "closed loop at gain 1 stable" in text
    v = lp.stability()
    assert len(v.fixed_modes) == 1 and v.fixed_boundary == 1
    assert (
        "1 fixed mode(s) (s = 0) that no gain at the cut moves: 1 on the boundary (e.g. a "
        "position integrator)" in v.lines()
    )


def test_one_operating_point_signature_for_the_api_and_the_cli(factories, capsys):
    d = _build(factories.make_vdtg_cart)
    for op in (factories.at_rest, powerassist.steady_state, "steady", "user_loop_factory:at_rest"):
        (ctx,) = operating_contexts(d, op).values()
        assert ctx.get_continuous_state_vector()[0] in (0.0, pytest.approx(_v_star(), rel=1e-6))
    two = operating_contexts(_build(factories.make_loop), factories.operating_points)
    assert list(two) == ["x = 0", "x = 1"]  # FUNC(diagram) returning {label: Context}
    with pytest.raises(
        ValueError, match=r"gives 2 Contexts \(x = 0, x = 1\); open_loop analyses one"
    ):
        powerassist.open_loop(
            factories.make_loop, "negate.y0", operating_point=factories.operating_points
        )
    with pytest.raises(ValueError, match=r"must set the context .* got an int \(42\)"):
        operating_contexts(d, lambda diagram, context: 42)
    argv = ["analyze", "user_loop_factory:make_vdtg_cart", "--break-at", "vdtg.force"]
    assert main([*argv, "--operating-point", "user_loop_factory:not_a_diagram"]) == 2
    assert capsys.readouterr().err.strip() == (
        "powerassist analyze: operating point user_loop_factory:not_a_diagram: FUNC must take "
        "(diagram, context) or (diagram); its signature is ()"
    )


def test_a_factory_that_returns_no_diagram_is_named(factories, capsys):
    with pytest.raises(
        TypeError, match=r"the factory not_a_diagram returned an int \(42\), not a Diagram"
    ):
        powerassist.open_loop(factories.not_a_diagram, "a.b")
    assert main(["analyze", "user_loop_factory:not_a_diagram", "--break-at", "a.b"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == (
        "powerassist analyze: the factory not_a_diagram returned an int (42), not a Diagram or a "
        "DiagramBuilder"
    )


def test_diagram_cli_takes_a_builder_and_names_what_else_it_got(factories, tmp_path, capsys):
    out = tmp_path / "cart.dot"
    assert main(["diagram", "user_loop_factory:make_vdtg_cart", "--dot", "--out", str(out)]) == 0
    assert "vdtg" in out.read_text()
    assert main(["diagram", "user_loop_factory:not_a_diagram", "--dot"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [
        "powerassist diagram: diagram 'user_loop_factory:not_a_diagram': user_loop_factory:"
        "not_a_diagram returned an int (42), not a Diagram or a DiagramBuilder"
    ]


def _pushed_cart():
    """``x' = v, v' = -0.5 v + 0.5 F`` with F = 1 N held: v* = 1 m/s while x ramps."""
    from pydrake.systems.primitives import ConstantVectorSource

    b = DiagramBuilder()
    plant = b.AddNamedSystem(
        "cart", LinearSystem([[0.0, 1.0], [0.0, -0.5]], [[0.0], [0.5]], [[0.0, 1.0]], [[0.0]])
    )
    force = b.AddNamedSystem("force", ConstantVectorSource([1.0]))
    b.Connect(force.get_output_port(), plant.get_input_port())
    return b.Build()


@pytest.mark.parametrize("method", ["simulate", "solve"])
def test_a_state_that_moves_at_the_operating_point_is_named_in_moving(method):
    d = _pushed_cart()
    if method == "simulate":  # the position never rests: said, by name
        with pytest.raises(ValueError, match=r"cart:x\[0\] still moves .* name it in moving="):
            powerassist.steady_state(d, t_max=5.0)
    ctx = powerassist.steady_state(d, method=method, moving=["cart:x[0]"])
    # simulate: the rate of x constant to 1e-8 per 0.1 s window (v within ~1e-6 of 1 after
    # the 2 s time constant has decayed); solve: to its residual
    assert ctx.get_continuous_state_vector()[1] == pytest.approx(1.0, rel=1e-6)


def test_two_cuts_state_stability_and_give_only_disk_margins(factories, tmp_path, capsys):
    # a MIMO L: one common gain factor on both cuts scales the loop by K^2, so the range ends
    # at sqrt(30) (the SISO loop's K_max is 30); gain and phase margins are SISO, disk is not
    argv = ["analyze", "user_loop_factory:make_loop", "--break-at", "negate.y0"]
    assert main([*argv, "--break-at", "plant.u0", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "closed loop at gain 1: stable" in out
    assert f"stable for gain factors in [0, {np.sqrt(30):.4g})" in out
    assert "disk margin: gain x" in out and "gain margin" not in out
