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

``powerassist analyze fspac --apparatus low|high`` runs :func:`analyze` for one apparatus and
writes bode.png, nyquist.png, gain_vs_margin.png and margins.json.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from powerassist.analysis import stability as st
from powerassist.core.results import Check, Results
from powerassist.systems.door.door_apparatus import door_apparatus
from powerassist.systems.fspac.velocity_dependent_triangular_gain import vdtg_gain

NAME = "fspac_stability"
TITLE = "FSPAC with VD-TG: margins, K_max(v), circle criterion, describing function, validated by simulation"
ARTEFACTS = (
    "thesis Sec. 4.3.1 and Fig. 4.13 (stability of the VD-TG, beyond the gain-margin approach)",
)


@dataclass
class FspacAnalysis:
    """Everything :func:`analyze` found for one apparatus (SI units; gains in N m s/rad)."""

    apparatus: str
    velocities: np.ndarray
    k_max: np.ndarray
    open_loop_stable: np.ndarray
    circle_max_sector: np.ndarray
    vdtg_linear_stable: np.ndarray
    nominal_velocity: float
    constant_gain: float
    vg_max: float
    v1: float
    v3: float
    gain_margin: float  # of the constant-gain loop at the nominal velocity (factor)
    phase_margin_deg: float
    phase_crossover: float  # rad/s
    gain_crossover: float  # rad/s
    circle_sector: float  # min over v >= v1 of the certified sector bound
    circle_holds: bool
    df_intersections: list
    df_amplitudes: np.ndarray
    df_values: np.ndarray
    frequencies: np.ndarray
    loop_response: np.ndarray  # L(e^{jw dt}) at the nominal velocity
    validation: dict = field(default_factory=dict)
    seconds: float = 0.0

    def margins_json(self) -> dict:
        finite = np.isfinite(self.k_max)
        return {
            "apparatus": self.apparatus,
            "units": {
                "gain": "N m s/rad",
                "velocity": "rad/s",
                "frequency": "rad/s",
                "phase": "deg",
            },
            "nominal_velocity": self.nominal_velocity,
            "constant_gain": self.constant_gain,
            "gain_margin": self.gain_margin,
            "gain_margin_dB": float(20 * np.log10(self.gain_margin))
            if np.isfinite(self.gain_margin)
            else None,
            "phase_margin_deg": self.phase_margin_deg,
            "phase_crossover_rad_s": self.phase_crossover,
            "gain_crossover_rad_s": self.gain_crossover,
            "k_max": [
                {
                    "velocity": float(v),
                    "k_max": float(k) if f else None,
                    "open_loop_stable": bool(o),
                }
                for v, k, f, o in zip(
                    self.velocities, self.k_max, finite, self.open_loop_stable, strict=True
                )
            ],
            "circle_criterion": {
                "sector": [0.0, self.vg_max],
                "certified_sector": [0.0, self.circle_sector],
                "velocity_range": [self.v1, self.v3],
                "holds": self.circle_holds,
                "assumptions": (
                    "linear part = the loop linearised for |v| >= v1 (viscous friction, Coulomb as a "
                    "bounded disturbance), door angle frozen, quantisation and force limit outside; "
                    "the VD-TG is any time-varying gain in the sector"
                ),
            },
            "describing_function": {
                "nonlinearity": "u = VDTG(|e|) e (door coming to a stop, v_m << v_a)",
                "limit_cycles": [
                    {"amplitude_rad_s": a, "frequency_rad_s": w} for a, w in self.df_intersections
                ],
            },
            "validation": self.validation,
            "seconds": self.seconds,
        }


def _velocity_grid(v1: float, v3: float, n: int) -> np.ndarray:
    return np.unique(
        np.concatenate([[0.0], np.logspace(np.log10(v1 / 20), np.log10(v3), n), [v1, v3 * 0.999]])
    )


def validate_by_simulation(
    apparatus_name: str,
    gain: float | str,
    velocity: float,
    duration: float = 0.6,
    kick: float = 0.05,
    plant=None,
) -> dict:
    """Simulate the non-linear loop at ``velocity`` with a constant gain (or ``"vdtg"``).

    ``plant``: a door plant system to use instead of the native ``DoorPlant`` (e.g. the FMU).

    Plant and controller start at the steady state of ``velocity`` (external torque holding it),
    with the door ``kick`` (relative) faster; encoder quantisation, friction and the force limit
    are all in. The oscillation is the rail force minus its 21 ms moving average; its
    peak-to-peak in the first and last 0.1 s gives the verdict: "oscillating" if the force
    saturates or the oscillation grows to more than 1 N, else "settled".
    """
    from powerassist.diagrams.fspac_door import make_fspac_door_diagram, simulate_fspac
    from powerassist.diagrams.fspac_linearization import operating_point, set_controller_state
    from powerassist.systems.fspac.velocity_dependent_triangular_gain import ConstantFeedbackGain

    app = door_apparatus(apparatus_name)
    if gain == "vdtg":
        K = float(vdtg_gain(velocity, app.controller.vdtg))
        d = make_fspac_door_diagram(app, "vdtg", "none", plant=plant)
    else:
        K = float(gain)
        d = make_fspac_door_diagram(
            app, user="none", feedback_gain=ConstantFeedbackGain(K), plant=plant
        )
    op = operating_point(app, velocity, K)
    try:
        log = simulate_fspac(
            d,
            duration,
            op.angle,
            initial_velocity=velocity * (1 + kick),
            external_torque=op.external_torque,
            initialize=lambda dg, ctx: set_controller_state(
                app, dg.GetSubsystemByName("controller"), ctx, op
            ),
        )
    except RuntimeError as err:
        return {"gain": K, "velocity": velocity, "verdict": "diverged", "detail": str(err)}
    t, F = log["time"], log["actuator_force"]
    osc = F - np.convolve(F, np.ones(21) / 21, mode="same")
    first = float(np.ptp(osc[(t >= 0.02) & (t < 0.12)]))
    last = float(np.ptp(osc[(t >= duration - 0.12) & (t < duration - 0.02)]))
    sat = bool(np.any(np.abs(F) >= app.plant.force_limit * 0.999))
    verdict = "oscillating" if sat or (last > first and last > 1.0) else "settled"
    return {
        "gain": K,
        "velocity": velocity,
        "force_oscillation_first_N": first,
        "force_oscillation_last_N": last,
        "force_saturated": sat,
        "verdict": verdict,
    }


def _plant_factory(app, plant: str):
    """``None`` (the native DoorPlant) or a maker of door FMU plants (Model Exchange)."""
    if plant == "native":
        return lambda: None
    if plant in ("fmu", "fmu3"):
        from powerassist.fmus.build import ensure_fmu
        from powerassist.systems.door.fmu_door_plant import FmuDoorPlant

        path = ensure_fmu("door", fmi_version="3.0" if plant == "fmu3" else "2.0")
        return lambda: FmuDoorPlant(app.plant, path)
    raise ValueError(f"plant must be 'native', 'fmu' or 'fmu3'; got {plant!r}")


def analyze(
    apparatus_name: str, n_velocities: int = 40, validate: bool = True, plant: str = "native"
) -> FspacAnalysis:
    """Linearise, compute margins, K_max(v), circle criterion and describing function; validate.

    Parameters
    ----------
    apparatus_name : {"low", "high"}
    n_velocities : int
        Operating velocities, log-spaced over ``[v1/20, v3]`` plus 0, v1 and v3.
    validate : bool
        Also run the three non-linear simulations (a few seconds).
    plant : {"native", "fmu", "fmu3"}
        The door plant of the linearised and simulated loops: ``DoorPlant`` or the door FMU
        (FMI 2.0, or its FMI 3.0 build)
        (linearised through its FMI directional derivatives by :func:`powerassist.linearize`).
    """
    from powerassist.diagrams.fspac_linearization import fspac_loop

    t0 = time.perf_counter()
    app = door_apparatus(apparatus_name)
    make_plant = _plant_factory(app, plant)
    c = app.controller
    p = c.vdtg
    vs = _velocity_grid(p.v1, p.v3, n_velocities)
    kmax, ol, csec, vstab = [], [], [], []
    loops = {}
    for v in vs:
        lp = fspac_loop(app, v, plant=make_plant())
        loops[float(v)] = lp
        k, ok = st.stable_gain_limit(lp.L)
        kmax.append(k)
        ol.append(ok)
        csec.append(st.circle_criterion(lp.L, p.vg_max).max_sector if ok else 0.0)
        vstab.append(st.spectral_radius(np.asarray(lp.closed_loop_vdtg.A)) < 1.0)
    kmax, ol, csec, vstab = map(np.asarray, (kmax, ol, csec, vstab))
    active = vs >= p.v1
    circle_sector = float(np.min(csec[active]))
    circle_holds = bool(np.all(ol[active]) and p.vg_max < circle_sector)

    v_nom = p.v2  # the velocity of maximum assistance
    L = fspac_loop(app, v_nom, with_vdtg=False, plant=make_plant()).L
    w = st.unit_circle_frequencies(c.sample_period, 3000)
    H = st.frequency_response(L, w)
    gm, pm, wpc, wgc = st.margins_from_response(c.constant_gain * H, w)

    def f(x):
        return float(vdtg_gain(x, p)) * x if np.isfinite(x) else 0.0

    # N(a) = 0 inside the dead zone (a <= v1): start just above it
    amps = np.logspace(np.log10(1.05 * p.v1), np.log10(p.v3 * 2), 60)
    inter, nvals = st.describing_function_check(L, f, amps)

    res = FspacAnalysis(
        apparatus=apparatus_name,
        velocities=vs,
        k_max=kmax,
        open_loop_stable=ol,
        circle_max_sector=csec,
        vdtg_linear_stable=vstab,
        nominal_velocity=v_nom,
        constant_gain=c.constant_gain,
        vg_max=p.vg_max,
        v1=p.v1,
        v3=p.v3,
        gain_margin=float(gm),
        phase_margin_deg=float(pm),
        phase_crossover=float(wpc),
        gain_crossover=float(wgc),
        circle_sector=circle_sector,
        circle_holds=circle_holds,
        df_intersections=inter,
        df_amplitudes=amps,
        df_values=np.real(nvals),
        frequencies=w,
        loop_response=H,
    )
    if validate:
        k_nom = float(kmax[np.argmin(np.abs(vs - v_nom))])
        res.validation = {
            "below_k_max": validate_by_simulation(
                apparatus_name, 0.8 * k_nom, v_nom, plant=make_plant()
            ),
            "above_k_max": validate_by_simulation(
                apparatus_name, 1.2 * k_nom, v_nom, plant=make_plant()
            ),
            "vdtg": validate_by_simulation(apparatus_name, "vdtg", v_nom, plant=make_plant()),
            "k_max_at_nominal_velocity": k_nom,
        }
    res.seconds = time.perf_counter() - t0
    return res


def write_analysis(res: FspacAnalysis, out_dir: Path, suffix: str = "") -> list[str]:
    """bode.png, nyquist.png, gain_vs_margin.png and margins.json (names get ``suffix``)."""
    from powerassist.core.plotting import pyplot, save

    plt = pyplot()

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    files = []
    w, H = res.frequencies, res.loop_response
    Kc = res.constant_gain
    title = f"{res.apparatus} friction, v = {res.nominal_velocity:g} rad/s"

    fig, ax = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for K, lab, ls in (
        (Kc, f"constant gain K = {Kc:g}", "-"),
        (res.vg_max, f"VGmax = {res.vg_max:g}", "--"),
    ):
        ax[0].semilogx(w, 20 * np.log10(np.abs(K * H)), ls, label=lab)
        ax[1].semilogx(w, np.degrees(np.unwrap(np.angle(K * H))), ls, label=lab)
    ax[0].axhline(0, color="k", lw=0.6)
    ax[1].axhline(-180, color="k", lw=0.6)
    if np.isfinite(res.phase_crossover):
        ax[0].axvline(res.phase_crossover, color="tab:red", lw=0.8)
        ax[0].annotate(
            f"GM = {20 * np.log10(res.gain_margin):.1f} dB",
            (res.phase_crossover, -20 * np.log10(res.gain_margin)),
            color="tab:red",
            fontsize=8,
        )
    if np.isfinite(res.gain_crossover):
        ax[1].axvline(res.gain_crossover, color="tab:green", lw=0.8)
        ax[1].annotate(
            f"PM = {res.phase_margin_deg:.1f}°",
            (res.gain_crossover, -180 + res.phase_margin_deg),
            color="tab:green",
            fontsize=8,
        )
    ax[0].set_ylabel("|K L| [dB]")
    ax[1].set_ylabel("phase [deg]")
    ax[1].set_xlabel("frequency [rad/s] (up to Nyquist)")
    ax[0].legend(fontsize=8)
    for a in ax:
        a.grid(alpha=0.3, which="both")
    fig.suptitle(f"Bode of the loop broken at the gain, {title}")
    fig.tight_layout()
    name = f"bode{suffix}.png"
    files.append(save(fig, out_dir, name))

    fig, ax = plt.subplots(1, 2, figsize=(12, 5))
    for a, zoom in zip(ax, (False, True), strict=True):
        a.plot(H.real, H.imag, color="tab:blue", label="L(e^{jωT})")
        a.plot(H.real, -H.imag, color="tab:blue", lw=0.5, ls=":")
        for K, col, lab in (
            (Kc, "tab:orange", f"-1/K (constant, {Kc:g})"),
            (res.vg_max, "tab:red", f"-1/VGmax ({res.vg_max:g})"),
        ):
            a.plot([-1 / K], [0], "x", color=col, ms=9, label=lab)
        a.axvline(
            -1 / res.circle_sector,
            color="tab:purple",
            ls="--",
            label=f"circle criterion bound Re = -1/{res.circle_sector:.3g}",
        )
        if np.isfinite(res.gain_margin):
            a.plot(
                [-1 / (res.gain_margin * Kc)],
                [0],
                "o",
                color="k",
                ms=4,
                label=f"crossing -1/K_max, K_max = {res.gain_margin * Kc:.4g}",
            )
        a.axhline(0, color="k", lw=0.5)
        a.axvline(0, color="k", lw=0.5)
        a.grid(alpha=0.3)
        if zoom:
            r = 3 * max(abs(H.real.min()), 1e-3)
            a.set_xlim(-r, r)
            a.set_ylim(-r, r)
            a.set_title("zoom at the origin")
        else:
            a.set_title(f"Nyquist of L, {title}")
        a.set_xlabel("Re")
        a.set_ylabel("Im")
    ax[0].legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    name = f"nyquist{suffix}.png"
    files.append(save(fig, out_dir, name))

    fig, ax = plt.subplots(figsize=(8, 5))
    vs = res.velocities
    vv = np.linspace(0, res.v3 * 1.05, 600)
    from powerassist.systems.fspac.velocity_dependent_triangular_gain import VdtgParameters

    p = door_apparatus(res.apparatus).controller.vdtg
    assert isinstance(p, VdtgParameters)
    g = vdtg_gain(vv, p)
    ax.plot(vv, np.maximum(g, 1e-3), label="VD-TG(v)")
    ax.axhline(Kc, color="tab:orange", label=f"constant gain {Kc:g}")
    kplot = np.where(np.isfinite(res.k_max) & (res.k_max > 0), res.k_max, np.nan)
    ax.plot(vs, kplot, "o-", ms=3, color="k", label="K_max(v), linearised loop")
    ax.axhline(
        res.circle_sector,
        color="tab:purple",
        ls="--",
        label=f"circle-criterion sector bound {res.circle_sector:.3g} (|v| >= v1)",
    )
    ax.fill_between(
        vv, 1e-3, 1e5, where=g > Kc, color="tab:orange", alpha=0.12, label="VD-TG > constant gain"
    )
    bad = ~res.open_loop_stable
    if bad.any():
        ax.fill_between(
            vs,
            1e-3,
            1e5,
            where=bad,
            color="tab:red",
            alpha=0.12,
            step="mid",
            label="open loop unstable (Stribeck friction)",
        )
    ax.set_yscale("log")
    ax.set_ylim(1e-2, 1e5)
    ax.set_xlabel("door velocity |v_a| [rad/s]")
    ax.set_ylabel("gain [N m s/rad]")
    ax.set_title(f"Gains against the largest stable gain, {res.apparatus} friction")
    ax.legend(fontsize=7, loc="upper right")
    ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    name = f"gain_vs_margin{suffix}.png"
    files.append(save(fig, out_dir, name))

    (out_dir / f"margins{suffix}.json").write_text(
        json.dumps(_clean(res.margins_json()), indent=2) + "\n"
    )
    return files


def _clean(x):
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_clean(v) for v in x]
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float) and not np.isfinite(x):
        return None
    return x


def run(config=None, quick: bool = False) -> Results:
    """Analyse both apparatus; the metrics state the margins and verdicts."""
    n = 12 if quick else 40
    metrics, checks, series, params = (
        {},
        {},
        {},
        {"n_velocities": n, "units": "gains N m s/rad, velocities rad/s"},
    )
    for a in ("low", "high"):
        r = analyze(a, n_velocities=n, validate=True)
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
        params[f"margins_{a}"] = _clean(r.margins_json())
        src = "thesis Sec. 4.3.1: VD-TG stability 'can not be proof[ed] using the gain margin approach'"
        checks[f"circle_criterion_holds_{a}"] = Check(
            True,
            "equal",
            src,
            None,
            "extension: absolute stability for any gain in [0, VGmax] where |v| >= v1; assumptions in margins.json",
        )
        checks[f"df_limit_cycles_{a}"] = Check(
            0,
            "equal",
            "thesis Secs. 4.2-4.3: VD-TG avoids oscillation when stopping",
            None,
            "describing function of u = VDTG(|e|) e",
        )
        checks[f"sim_below_k_max_{a}"] = Check(
            "settled",
            "equal",
            "validation of K_max by simulation",
            None,
            "constant gain 0.8 K_max, non-linear diagram",
        )
        checks[f"sim_above_k_max_{a}"] = Check(
            "oscillating",
            "equal",
            "validation of K_max by simulation",
            None,
            "constant gain 1.2 K_max, non-linear diagram",
        )
        checks[f"sim_vdtg_{a}"] = Check(
            "settled", "equal", "validation of the circle criterion by simulation", None, ""
        )
        checks[f"vdtg_max_over_k_max_{a}"] = Check(
            None,
            "report",
            "thesis Sec. 4.3.1",
            None,
            "in the model the linear loop tolerates gains far above VGmax; the thesis' constant gains "
            "were found by experiment and reflect what the model lacks (see notes)",
        )
    notes = [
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
    return Results(NAME, TITLE, metrics, checks, params, series, notes=notes)


def plot(results: Results, out_dir: Path) -> list[str]:
    """Re-runs the quick linear analysis (no simulation) for the figures of both apparatus."""
    files = []
    n = int(results.parameters.get("n_velocities", 12))
    for a in ("low", "high"):
        files += write_analysis(analyze(a, n_velocities=n, validate=False), out_dir, suffix=f"_{a}")
    return files
