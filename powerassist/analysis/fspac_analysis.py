"""The FSPAC stability analysis of one apparatus: margins, K_max(v), circle criterion, describing
function, each validated by simulating the non-linear diagram; and its figures.

Library code of the ``fspac_stability`` study and of ``powerassist analyze fspac``, built on
:func:`powerassist.diagrams.fspac_linearization.fspac_loop` (the generic
:func:`powerassist.analysis.loops.open_loop` on the FSPAC diagram) and
:mod:`powerassist.analysis.stability`.

Assumptions (stated with every verdict): the friction is linearised at each velocity; for
``|v| >= v1`` it is viscous plus a constant Coulomb term (Stribeck has decayed, thesis Sec. 3.2),
so the circle criterion is applied there, where the VD-TG acts; below ``v1`` the VD-TG is zero
and the open loop itself is checked. The door angle is frozen (the transmission varies slowly).
Quantisation and the force limit are outside the linear part.
"""

from __future__ import annotations

import dataclasses
import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from powerassist.analysis import stability as st
from powerassist.core.parallel import Background
from powerassist.core.results import finite_or_none
from powerassist.systems.door.door_apparatus import DoorApparatus, door_apparatus
from powerassist.systems.fspac.velocity_dependent_triangular_gain import (
    VdtgParameters,
    vdtg_gain,
)


def configure_apparatus(
    apparatus: str | DoorApparatus, gain: float | None = None, vdtg=None
) -> DoorApparatus:
    """The apparatus (``"low"``, ``"high"`` or a DoorApparatus) with another constant gain
    (N m s/rad) and/or VD-TG ``(v1, v2, v3, VGmax)`` (rad/s, rad/s, rad/s, N m s/rad)."""
    app = door_apparatus(apparatus) if isinstance(apparatus, str) else apparatus
    c = app.controller
    if gain is not None:
        if not np.isfinite(gain) or gain <= 0:
            raise ValueError(f"gain must be a positive number of N m s/rad; got {gain}")
        c = dataclasses.replace(c, constant_gain=float(gain))
    if vdtg is not None:
        if len(vdtg) != 4:
            raise ValueError(f"vdtg is v1,v2,v3,VGmax (four numbers); got {list(vdtg)}")
        v1, v2, v3, vg = (float(x) for x in vdtg)
        c = dataclasses.replace(c, vdtg=VdtgParameters(vg_max=vg, v1=v1, v2=v2, v3=v3))
    return app if c is app.controller else dataclasses.replace(app, controller=c)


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
    loop: object = None  # the reduced L at the nominal velocity (control.StateSpace)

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
    apparatus: str | DoorApparatus,
    gain: float | str,
    velocity: float,
    duration: float = 0.6,
    kick: float = 0.05,
    plant=None,
    feedback_gain=None,
) -> dict:
    """Simulate the non-linear loop at ``velocity`` with a constant gain (or ``"vdtg"``).

    ``plant``: a door plant system to use instead of the native ``DoorPlant`` (e.g. the FMU).
    ``feedback_gain``: your own gain system instead (``gain`` is then the gain's value at
    ``velocity``, N m s/rad, for the steady state).

    Plant and controller start at the steady state of ``velocity`` (external torque holding it),
    with the door ``kick`` (relative) faster; encoder quantisation, friction and the force limit
    are all in. The oscillation is the rail force minus its 21 ms moving average; its
    peak-to-peak in the first and last 0.1 s gives the verdict: "oscillating" if the force
    saturates or the oscillation grows to more than 1 N, else "settled".
    """
    from powerassist.diagrams.fspac_door import make_fspac_door_diagram, simulate_fspac
    from powerassist.diagrams.fspac_linearization import operating_point, set_controller_state
    from powerassist.systems.fspac.velocity_dependent_triangular_gain import ConstantFeedbackGain

    app = door_apparatus(apparatus) if isinstance(apparatus, str) else apparatus
    if feedback_gain is not None:
        K = float(gain)
        d = make_fspac_door_diagram(app, user="none", feedback_gain=feedback_gain, plant=plant)
    elif gain == "vdtg":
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


PLANTS = ("native", "fmu", "fmu3", "fmu_cs")


def _plant_factory(app, plant: str):
    """``None`` (the native DoorPlant) or a maker of door FMU plants.

    ``fmu``/``fmu3``: Model Exchange (FMI 2.0 / 3.0); ``fmu_cs``: Co-Simulation (FMI 2.0) at
    the controller's sample period.
    """
    if plant == "native":
        return None
    if plant in PLANTS:
        from powerassist.fmus.build import ensure_fmu
        from powerassist.systems.door.fmu_door_plant import (
            FmuDoorPlant,
            FmuDoorPlantCoSimulation,
        )

        path = ensure_fmu("door", fmi_version="3.0" if plant == "fmu3" else "2.0")
        if plant == "fmu_cs":
            Ts = app.controller.sample_period
            return lambda: FmuDoorPlantCoSimulation(app.plant, path, Ts)
        return lambda: FmuDoorPlant(app.plant, path)
    raise ValueError(f"plant must be one of {PLANTS}; got {plant!r}")


def _kmax_scan(app: DoorApparatus, velocities, make_plant) -> tuple[list, list, list, list]:
    """K_max, open-loop stability, the circle criterion's sector and the linearised VD-TG
    loop's stability at each velocity (:func:`analyze`'s scan)."""
    from powerassist.diagrams.fspac_linearization import fspac_loop

    vg_max = app.controller.vdtg.vg_max
    kmax, ol, csec, vstab = [], [], [], []
    for v in velocities:
        lp = fspac_loop(app, v, plant=make_plant)
        k, ok = st.stable_gain_limit(lp.L)
        kmax.append(k)
        ol.append(ok)
        csec.append(st.circle_criterion(lp.L, vg_max).max_sector if ok else 0.0)
        vstab.append(st.spectral_radius(np.asarray(lp.closed_loop_vdtg.A)) < 1.0)
    return kmax, ol, csec, vstab


@st.small_linalg()  # BLAS on one thread for the small matrices (issue #22)
def analyze(
    apparatus_name: str | DoorApparatus,
    n_velocities: int = 40,
    validate: bool = True,
    plant: str = "native",
    gain: float | None = None,
    vdtg=None,
) -> FspacAnalysis:
    """Linearise, compute margins, K_max(v), circle criterion and describing function; validate.

    Parameters
    ----------
    apparatus_name : {"low", "high"}
    n_velocities : int
        Operating velocities, log-spaced over ``[v1/20, v3]`` plus 0, v1 and v3.
    validate : bool
        Also run the three non-linear simulations (a few seconds).
    plant : {"native", "fmu", "fmu3", "fmu_cs"}
        The door plant of the linearised and simulated loops: ``DoorPlant`` or the door FMU
        (FMI 2.0, or its FMI 3.0 build; ``fmu_cs``: its Co-Simulation interface)
        (linearised through its FMI directional derivatives by :func:`powerassist.linearize`).
    gain, vdtg
        Another constant gain (N m s/rad) or VD-TG ``(v1, v2, v3, VGmax)``
        (:func:`configure_apparatus`).
    """
    from powerassist.diagrams.fspac_linearization import fspac_loop, fspac_loop_diagram

    t0 = time.perf_counter()
    app = configure_apparatus(apparatus_name, gain, vdtg)
    apparatus_name = app.name
    make_plant = _plant_factory(app, plant)
    c = app.controller
    p = c.vdtg
    vs = _velocity_grid(p.v1, p.v3, n_velocities)
    v_nom = p.v2  # the velocity of maximum assistance
    i_nom = int(np.argmin(np.abs(vs - v_nom)))  # the scan's velocity nearest to it
    # The K_max scan (most of the linearisations) is shared between a helper process, on the
    # second core, and this one (core.parallel). The helper also does the describing
    # function, this process the margins and the simulations; this process scans the last
    # third of the velocities and the one nearest to v2, whose K_max the simulations need
    # (the helper the rest, "theirs"). The nominal loop
    # and both loop diagrams are made before the fork, so that the helper inherits them.
    n = len(vs)
    mine = sorted(set(range(n - n // 3, n)) | {i_nom})
    theirs = [i for i in range(n) if i not in mine]
    L = fspac_loop(app, v_nom, with_vdtg=False, plant=make_plant).L
    fspac_loop_diagram(app, "vdtg", make_plant)

    def f(x):
        return float(vdtg_gain(x, p)) * x if np.isfinite(x) else 0.0

    # N(a) = 0 inside the dead zone (a <= v1): start just above it
    amps = np.logspace(np.log10(1.05 * p.v1), np.log10(p.v3 * 2), 60)

    def helpers_part():
        return (
            _kmax_scan(app, vs[theirs], make_plant),
            st.describing_function_check(L, f, amps),
        )

    with Background(helpers_part, label="the K_max scan and the describing function") as job:
        w = st.unit_circle_frequencies(c.sample_period, 3000)
        H = st.frequency_response(L, w)
        gm, pm, wpc, wgc = st.margins_from_response(c.constant_gain * H, w)
        own = _kmax_scan(app, vs[mine], make_plant)
        validation = {}
        if validate:
            k_nom = float(own[0][mine.index(i_nom)])  # K_max at the scan's velocity nearest v2

            def new_plant():
                return None if make_plant is None else make_plant()

            validation = {
                "below_k_max": validate_by_simulation(app, 0.8 * k_nom, v_nom, plant=new_plant()),
                "above_k_max": validate_by_simulation(app, 1.2 * k_nom, v_nom, plant=new_plant()),
                "vdtg": validate_by_simulation(app, "vdtg", v_nom, plant=new_plant()),
                "k_max_at_nominal_velocity": k_nom,
            }
        other, (inter, nvals) = job.result()
    kmax, ol, csec, vstab = (np.empty(n, dtype=d) for d in (float, bool, float, bool))
    for out, x, y in zip((kmax, ol, csec, vstab), own, other, strict=True):
        out[mine], out[theirs] = x, y
    active = vs >= p.v1
    circle_sector = float(np.min(csec[active]))
    circle_holds = bool(np.all(ol[active]) and p.vg_max < circle_sector)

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
        loop=L,
        validation=validation,
    )
    res.seconds = time.perf_counter() - t0
    return res


#: The figures' legend: outside the axes, on the right.
_LEGEND = {"loc": "upper left", "bbox_to_anchor": (1.02, 1.0), "fontsize": 9, "frameon": False}


def write_analysis(res: FspacAnalysis, out_dir: Path, suffix: str = "") -> list[str]:
    """bode.png, nyquist.png, gain_vs_margin.png and margins.json (names get ``suffix``).

    Bode and Nyquist figures are python-control's (``bode_plot`` on the frequency-response data
    of ``K L``; ``nyquist_response(L).plot()``), with mathtext labels and the legends outside
    the axes. margins.json is written first (a full disk keeps it); then the Bode figure is
    drawn in a helper process (:mod:`powerassist.core.parallel`, where it can fork) while this
    one draws the other two.
    """
    from powerassist.core.atomic import atomic_write_text

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    # the numbers first: a full disk loses no margins.json to a figure
    atomic_write_text(
        out_dir / f"margins{suffix}.json",
        json.dumps(finite_or_none(res.margins_json()), indent=2) + "\n",
    )
    with Background(_bode_figure, res, out_dir, suffix, label="the Bode figure") as job:
        nyquist = _nyquist_figure(res, out_dir, suffix)
        gains = _gain_figure(res, out_dir, suffix)
        return [job.result(), nyquist, gains]


def _common(res: FspacAnalysis) -> tuple:
    """``(frequencies, L(e^{jwT}), constant gain, title)`` of the Bode and Nyquist figures."""
    title = f"{res.apparatus} friction, $v = {res.nominal_velocity:g}$ rad/s"
    return res.frequencies, res.loop_response, res.constant_gain, title


def _bode_figure(res: FspacAnalysis, out_dir: Path, suffix: str) -> str:
    """bode.png: python-control's Bode plot of the frequency-response data of K L."""
    import control

    from powerassist.core.plotting import pyplot, save

    plt = pyplot()
    w, H, Kc, title = _common(res)
    legend = _LEGEND
    # Bode: python-control's plot of the frequency-response data of K L
    fig = plt.figure(figsize=(9.5, 6))
    labels = [f"constant gain $K = {Kc:g}$", f"$\\mathrm{{VG}}_{{max}} = {res.vg_max:g}$"]
    responses = [control.frd(Kc * H, w), control.frd(res.vg_max * H, w)]
    cp = control.bode_plot(
        responses, label=labels, title=f"Bode of $K\\,L(e^{{j\\omega T}})$, {title}"
    )
    ax_mag, ax_ph = cp.axes[0, 0], cp.axes[1, 0]
    for a in (ax_mag, ax_ph):  # one legend, outside the axes
        if a.get_legend() is not None:
            a.get_legend().remove()
    for lg in list(fig.legends):
        lg.remove()
    for line, lab in zip(ax_mag.get_lines()[:2], labels, strict=True):
        line.set_label(lab)
    if np.isfinite(res.phase_crossover):
        ax_mag.axvline(res.phase_crossover, color="tab:red", lw=0.8)
        ax_mag.annotate(
            f"GM = {20 * np.log10(res.gain_margin):.1f} dB",
            (res.phase_crossover, 1.0 / res.gain_margin),
            xytext=(-90, 10),
            textcoords="offset points",
            color="tab:red",
            fontsize=9,
        )
    if np.isfinite(res.gain_crossover):
        ax_ph.axvline(res.gain_crossover, color="tab:green", lw=0.8)
    ax_mag.set_ylabel("$|K\\,L|$")
    ax_ph.set_ylabel("phase [deg]")
    ax_ph.set_xlabel("frequency $\\omega$ [rad/s] (up to Nyquist, $\\pi/T$)")
    ax_mag.legend(handles=ax_mag.get_lines()[:2], **legend)
    fig.tight_layout()
    return save(fig, out_dir, f"bode{suffix}.png")


def _nyquist_figure(res: FspacAnalysis, out_dir: Path, suffix: str) -> str:
    """nyquist.png: python-control's response of L, the -1/K points and the circle bound."""
    import control

    from powerassist.core.plotting import pyplot, save

    plt = pyplot()
    w, H, Kc, title = _common(res)
    legend = _LEGEND
    # Nyquist: python-control's response of L, with the -1/K points and the circle bound
    L = res.loop
    fig, ax = plt.subplots(1, 2, figsize=(13, 5.2))
    for a, zoom in zip(ax, (False, True), strict=True):
        plt.sca(a)
        if L is not None:
            control.nyquist_response(L, omega=w).plot(label="$L(e^{j\\omega T})$", ax=a, title="")
        else:
            a.plot(H.real, H.imag, color="tab:blue", label="$L(e^{j\\omega T})$")
        for K, col, lab in (
            (Kc, "tab:orange", f"$-1/K$, constant gain {Kc:g}"),
            (res.vg_max, "tab:red", f"$-1/\\mathrm{{VG}}_{{max}}$ ({res.vg_max:g})"),
        ):
            a.plot([-1 / K], [0], "x", color=col, ms=9, mew=2, label=lab)
        a.axvline(
            -1 / res.circle_sector,
            color="tab:purple",
            ls="--",
            label=f"circle criterion: Re $= -1/{res.circle_sector:.3g}$",
        )
        if np.isfinite(res.gain_margin):
            a.plot(
                [-1 / (res.gain_margin * Kc)],
                [0],
                "o",
                color="k",
                ms=4,
                label=f"$-1/K_{{max}}$, $K_{{max}} = {res.gain_margin * Kc:.4g}$",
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
            a.set_title(f"Nyquist of $L$, {title}")
        a.set_xlabel("Re $L$")
        a.set_ylabel("Im $L$")
        if a.get_legend() is not None:
            a.get_legend().remove()
    ax[1].legend(**legend)
    fig.tight_layout()
    return save(fig, out_dir, f"nyquist{suffix}.png")


def _gain_figure(res: FspacAnalysis, out_dir: Path, suffix: str) -> str:
    """gain_vs_margin.png: the gains against K_max(v) and the circle bound."""
    from powerassist.core.plotting import pyplot, save

    plt = pyplot()
    Kc = res.constant_gain
    legend = _LEGEND
    fig, ax = plt.subplots(figsize=(10, 5))
    vs = res.velocities
    vv = np.linspace(0, res.v3 * 1.05, 600)
    p = VdtgParameters(vg_max=res.vg_max, v1=res.v1, v2=res.nominal_velocity, v3=res.v3)
    g = vdtg_gain(vv, p)
    ax.plot(vv, np.maximum(g, 1e-3), label="VD-TG$(v)$")
    ax.axhline(Kc, color="tab:orange", label=f"constant gain {Kc:g}")
    kplot = np.where(np.isfinite(res.k_max) & (res.k_max > 0), res.k_max, np.nan)
    ax.plot(vs, kplot, "o-", ms=3, color="k", label="$K_{max}(v)$, linearised loop")
    ax.axhline(
        res.circle_sector,
        color="tab:purple",
        ls="--",
        label=f"circle-criterion sector bound {res.circle_sector:.3g} ($|v| \\geq v_1$)",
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
    ax.set_xlabel("door velocity $|v_a|$ [rad/s]")
    ax.set_ylabel("gain [N m s/rad]")
    ax.set_title(f"Gains against the largest stable gain, {res.apparatus} friction")
    ax.legend(**legend)
    ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    return save(fig, out_dir, f"gain_vs_margin{suffix}.png")
