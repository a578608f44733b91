"""Frequency-domain stability of FSPAC with the VD-TG, beyond the gain-margin argument.

Thesis Sec. 4.3.1: "FSPAC with Variable Impedance has a velocity range where the stability can
not be proof[ed] using the gain margin approach", because the VD-TG exceeds the constant gain
that was found stable by experiment. Here, from the Drake diagrams of :mod:`fspac_door`:

1. the loop is linearised at operating velocities across ``[0, v3]`` and broken at the gain;
   python-control gives Bode and Nyquist plots, gain and phase margins, and ``K_max(v)``, the
   largest stable constant gain (closed-loop eigenvalues; equal to the gain margin where the
   loop is open-loop stable);
2. the circle criterion treats the VD-TG as what it is, a gain that varies in time within the
   sector ``[0, VGmax]``: if the linear part is stable and ``Re L > -1/VGmax`` on the unit
   circle, the loop is absolutely stable however the gain varies;
3. a describing-function check looks for limit cycles of the VD-TG non-linearity;
4. each prediction is checked by simulating the non-linear diagram (friction, quantisation,
   force limit): a constant gain just below ``K_max`` settles, one above oscillates, and the
   VD-TG settles.

Assumptions (stated with every verdict): the friction is linearised at each velocity; for
``|v| >= v1`` it is viscous plus a constant Coulomb term (Stribeck has decayed, thesis Sec. 3.2),
so the circle criterion is applied there, where the VD-TG acts; below ``v1`` the VD-TG is zero
and the open loop itself is checked. The door angle is frozen (the transmission varies slowly).
Quantisation and the force limit are outside the linear part.

``powerassist analyze fspac --apparatus low|high`` runs
:func:`powerassist.analysis.fspac_analysis.analyze` for one apparatus and writes bode.png,
nyquist.png, gain_vs_margin.png and margins.json.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from powerassist.analysis.fspac_analysis import (  # the library code; this study composes it
    analyze,
    write_analysis,
)
from powerassist.core.results import Check, Results, finite_or_none
from powerassist.core.study import Computed, RunOptions, Study

NAME = "fspac_stability"
TITLE = "FSPAC with VD-TG: margins, K_max(v), circle criterion, describing function, validated by simulation"
ARTEFACTS = (
    "thesis Sec. 4.3.1 and Fig. 4.13 (stability of the VD-TG, beyond the gain-margin approach)",
)


APPARATUS = ("low", "high")


@dataclass(frozen=True)
class FspacStabilityConfig:
    """Parameters of the study."""

    n_velocities: int = 40  # operating velocities across [0, v3] per apparatus

    @classmethod
    def quick(cls) -> FspacStabilityConfig:
        """A reduced sweep for smoke tests: 12 velocities."""
        return cls(n_velocities=12)


_SRC_431 = (
    "thesis Sec. 4.3.1: VD-TG stability 'can not be proof[ed] using the gain margin approach'"
)

#: The checks table: the only home of each document value (the tests iterate it).
CHECKS: dict[str, Check] = {
    key: check
    for a in APPARATUS
    for key, check in (
        (
            f"circle_criterion_holds_{a}",
            Check(
                True,
                "equal",
                _SRC_431,
                None,
                "extension: absolute stability for any gain in [0, VGmax] where |v| >= v1; "
                "assumptions in margins.json",
            ),
        ),
        (
            f"df_limit_cycles_{a}",
            Check(
                0,
                "equal",
                "thesis Secs. 4.2-4.3: VD-TG avoids oscillation when stopping",
                None,
                "describing function of u = VDTG(|e|) e",
            ),
        ),
        (
            f"sim_below_k_max_{a}",
            Check(
                "settled",
                "equal",
                "validation of K_max by simulation",
                None,
                "constant gain 0.8 K_max, non-linear diagram",
            ),
        ),
        (
            f"sim_above_k_max_{a}",
            Check(
                "oscillating",
                "equal",
                "validation of K_max by simulation",
                None,
                "constant gain 1.2 K_max, non-linear diagram",
            ),
        ),
        (
            f"sim_vdtg_{a}",
            Check("settled", "equal", "validation of the circle criterion by simulation", None, ""),
        ),
        (
            f"vdtg_max_over_k_max_{a}",
            Check(
                None,
                "report",
                "thesis Sec. 4.3.1",
                None,
                "in the model the linear loop tolerates gains far above VGmax; the thesis' "
                "constant gains were found by experiment and reflect what the model lacks (see "
                "notes)",
            ),
        ),
    )
}

NOTES = [
    "K_max(v) of the modelled loop is orders of magnitude above VGmax for |v| >= v1: with the "
    "thesis' parameters the gain-margin argument itself is not binding in the model. The thesis' "
    "limit (the constant gains 0.6 and 1.7 'experimentally determined') comes from what the model "
    "lacks: structural modes of door and link, amplifier bandwidth, sensor noise.",
    "The circle criterion answers the thesis' real question: it covers any time variation of the "
    "gain inside [0, VGmax], which a frozen-gain margin cannot.",
    "Below v1 the linearised open loop is unstable at some velocities (negative slope of the "
    "Stribeck friction: stick-slip); the VD-TG is zero there, so no gain choice changes it.",
    "K_max(v) is numerically sensitive near v3 (slow modes near z = 1): a random 1e-12 relative "
    "perturbation of the loop matrix moved K_max(v3) by up to 8e-4 (measured with the high-"
    "friction door). The margins at v2 and the circle sector are not; the conclusions above "
    "do not depend on K_max's last digits (it is ~800x VGmax).",
]


#: The analyses of the last compute() in this process, by (apparatus, n_velocities): plot()
#: draws these instead of linearising every loop again, and drops each once drawn (one entry
#: per apparatus at most; a plot from results alone, in another process, recomputes them).
_ANALYSES: dict = {}


def compute(cfg: FspacStabilityConfig, options: RunOptions) -> Computed:
    """Analyse both apparatus; the metrics state the margins and verdicts."""
    n = cfg.n_velocities
    metrics, series = {}, {}
    params = {"n_velocities": n, "units": "gains N m s/rad, velocities rad/s"}
    for a in APPARATUS:
        r = analyze(a, n_velocities=n, validate=True)
        _ANALYSES[(a, n)] = r
        active = r.velocities >= r.v1
        metrics[f"k_max_min_vdtg_region_{a}"] = float(np.min(r.k_max[active]))
        metrics[f"vdtg_max_over_k_max_{a}"] = r.vg_max / float(np.min(r.k_max[active]))
        metrics[f"gain_margin_constant_{a}"] = r.gain_margin
        # inf when |K L| < 1 at every frequency (no gain crossover): reported as None
        metrics[f"phase_margin_constant_deg_{a}"] = (
            r.phase_margin_deg if np.isfinite(r.phase_margin_deg) else None
        )
        metrics[f"circle_sector_bound_{a}"] = r.circle_sector
        metrics[f"circle_criterion_holds_{a}"] = r.circle_holds
        metrics[f"vdtg_linearised_stable_all_{a}"] = bool(np.all(r.vdtg_linear_stable[active]))
        unstable = r.velocities[~r.open_loop_stable]
        metrics[f"open_loop_unstable_velocity_range_{a}"] = (
            [float(unstable.min()), float(unstable.max())] if unstable.size else []
        )
        metrics[f"df_limit_cycles_{a}"] = len(r.df_intersections)
        for k in ("below_k_max", "above_k_max", "vdtg"):
            metrics[f"sim_{k}_{a}"] = r.validation[k]["verdict"]
        metrics[f"analysis_seconds_{a}"] = r.seconds
        series[f"k_max_{a}"] = {
            "velocity_rad_s": r.velocities,
            "k_max_Nms_rad": np.where(np.isfinite(r.k_max), r.k_max, -1.0),
            "open_loop_stable": r.open_loop_stable.astype(float),
            "circle_sector_bound": r.circle_max_sector,
        }
        series[f"loop_{a}"] = {
            "frequency_rad_s": r.frequencies,
            "L_real": r.loop_response.real,
            "L_imag": r.loop_response.imag,
        }
        params[f"margins_{a}"] = finite_or_none(r.margins_json())
    return Computed(metrics, series, params, list(NOTES))


def plot(results: Results, out_dir: Path) -> list[str]:
    """The figures of both apparatus: from this process's compute() when it ran here, else from
    the linear analysis run again (no simulation)."""
    files = []
    n = int(results.parameters.get("n_velocities", 12))
    for a in APPARATUS:
        r = _ANALYSES.pop((a, n), None) or analyze(a, n_velocities=n, validate=False)
        files += write_analysis(r, out_dir, suffix=f"_{a}")
    return files


STUDY = Study(
    name=NAME,
    title=TITLE,
    artefacts=ARTEFACTS,
    config=FspacStabilityConfig,
    compute=compute,
    checks=CHECKS,
    plot=plot,
)
run = STUDY.run  # run(config=None, quick=False) -> Results
