"""Your own gain law in the FSPAC door loop, then its Bode plot and margins.

A bell-shaped feedback gain ``K(v) = K_peak exp(-(|v| - v_peak)^2 / (2 w^2))`` (N m s/rad) is a
plain Drake ``LeafSystem`` with the ports of the project's gains (``door_velocity``,
``velocity_error`` -> ``feedback_torque``, ``feedback_gain``); ``make_fspac_door_diagram``
takes it as ``feedback_gain=``. ``powerassist.open_loop`` cuts the loop at the gain's input at
the steady state of ``v_peak`` and gives the sampled-data loop transfer ``L`` (1 kHz, the
plant's zero-order-hold model composed with the digital controller; the bell gain does not
convert to AutoDiffXd and is differentiated by central differences). python-control draws the
Bode plot; the gain margin says by what factor the bell may grow before the loop oscillates.
The script checks that the gain margin equals ``K_max`` from the closed-loop eigenvalues and
that simulating the non-linear loop with the bell scaled to 0.9 and 1.1 times that factor
settles and oscillates (``--no-simulate`` skips the simulations).

    python examples/own_gain_bode.py [--no-simulate]

Writes ``own_gain_bode.png`` in the working directory.
"""

import sys

import control
import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

import powerassist
from powerassist.analysis.fspac_analysis import validate_by_simulation
from powerassist.diagrams.fspac_door import make_fspac_door_diagram
from powerassist.diagrams.fspac_linearization import (
    FREEZE,
    HOLD,
    operating_point,
    set_operating_point,
)
from powerassist.systems.door.door_apparatus import LOW_FRICTION

APP = LOW_FRICTION
V_PEAK = 0.05  # rad/s, the bell's centre (the thesis' v2 of the low-friction door)
WIDTH = 0.03  # rad/s
K_PEAK = 1.0  # N m s/rad


class BellShapedGain(LeafSystem):
    """``feedback_torque = K(|v|) e`` with a Gaussian ``K``; ports as ``ConstantFeedbackGain``."""

    def __init__(self, k_peak=K_PEAK, v_peak=V_PEAK, width=WIDTH):
        super().__init__()
        self.k_peak, self.v_peak, self.width = k_peak, v_peak, width
        self.DeclareVectorInputPort("door_velocity", 1)  # rad/s
        self.DeclareVectorInputPort("velocity_error", 1)  # rad/s
        self.DeclareVectorOutputPort("feedback_torque", 1, self._torque)  # N m
        self.DeclareVectorOutputPort("feedback_gain", 1, self._gain_out)  # N m s/rad

    def gain(self, v):
        return self.k_peak * np.exp(-0.5 * ((abs(v) - self.v_peak) / self.width) ** 2)

    def _gain_out(self, context, out: BasicVector):
        out.SetAtIndex(0, self.gain(self.get_input_port(0).Eval(context)[0]))

    def _torque(self, context, out: BasicVector):
        v = self.get_input_port(0).Eval(context)[0]
        out.SetAtIndex(0, self.gain(v) * self.get_input_port(1).Eval(context)[0])


def loop_at_peak(k_peak=K_PEAK):
    """``open_loop`` of the user's FSPAC loop at the steady state of ``V_PEAK``."""
    diagram = make_fspac_door_diagram(
        APP, user="none", quantize=False, feedback_gain=BellShapedGain(k_peak)
    )
    op = operating_point(APP, V_PEAK, k_peak)  # gain value at v_peak: k_peak
    return powerassist.open_loop(
        diagram,
        "controller/feedback_gain.velocity_error",  # SYSTEM.PORT, nested systems joined with /
        operating_point=lambda d, ctx: set_operating_point(APP, d, ctx, op),
        hold=HOLD,  # the drive's transmission angle frozen at the operating angle
        freeze_states=FREEZE,  # and the angle's slow effect on the door's own dynamics
    )


def main(simulate: bool = True) -> dict:
    lp = loop_at_peak()
    k_max, stable = lp.gain_limit()  # factor on the whole bell, from the closed-loop eigenvalues
    m = lp.margins()
    dm = lp.disk_margins()
    print(f"loop cut at {lp.at[0]}, dt = {lp.dt} s, {lp.L.nstates} states")
    print(
        f"gain margin {m['gain_margin']:.4g} ({m['gain_margin_dB']:.1f} dB) at "
        f"{m['phase_crossover_rad_s']:.4g} rad/s; K_max factor {k_max:.4g} (L stable: {stable}); "
        f"disk margin: gain x{dm.gain_margin:.4g}, phase {dm.phase_margin_deg:.1f} deg"
    )
    assert stable and np.isfinite(m["gain_margin"])
    assert abs(m["gain_margin"] / k_max - 1) < 2e-3, "the gain margin is K_max for a stable L"
    assert 1 < dm.gain_margin <= m["gain_margin"]

    # Bode with python-control, on the frequency-response data of L
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cp = control.bode_plot(
        lp.frequency_response(),
        label=[f"bell gain, peak {K_PEAK:g} N m s/rad"],
        display_margins=True,
        title=f"Bode of $L$, your bell-shaped gain at $v = {V_PEAK:g}$ rad/s",
    )
    cp.figure.savefig("own_gain_bode.png", dpi=90)
    plt.close(cp.figure)

    out = {"k_max_factor": k_max, "gain_margin": m["gain_margin"]}
    if simulate:
        for factor, expected in ((0.9, "settled"), (1.1, "oscillating")):
            peak = factor * k_max * K_PEAK
            res = validate_by_simulation(APP, peak, V_PEAK, feedback_gain=BellShapedGain(peak))
            print(
                f"simulated with the bell's peak at {factor} K_max = {peak:.4g}: {res['verdict']}"
            )
            assert res["verdict"] == expected, res
            out[f"sim_{factor}"] = res["verdict"]
    return out


if __name__ == "__main__":
    main(simulate="--no-simulate" not in sys.argv)
