"""FSPAC of the door: constant impedance vs VD-TG, low vs high friction, weight vs hand.

Reproduces, by simulation of the modelled apparatus, thesis Figs. 4.7 and 4.10 (the gains),
4.8-4.9 (low friction) and 4.11-4.12 (high friction), and the crossing velocities of Sec. 4.3.1
(ERRATA 8).

===========================  ==================================  ==========  =========  ================
Artefact                     Metric                              Document    Model      Note
===========================  ==================================  ==========  =========  ================
Sec. 4.3.1, ERRATA 8         crossing_low_rise / _fall           .0368 .388  exact      from Tab. 4.4
Sec. 4.3.1, ERRATA 8         crossing_high_rise / _fall          .0390 .443  exact      from Tab. 4.6
Fig. 4.12, Sec. 4.2.2        torque_at_0_5s_const_high           ~0          ~0.4 N m   read off a plot
Fig. 4.12, Sec. 4.2.2        torque_at_0_5s_vdtg_high            ~0.7        ~1.0 N m   read off a plot
Fig. 4.12, Sec. 4.2.2        weight_home_time_vdtg_high          ~1.3 s      ~1.36 s
===========================  ==================================  ==========  =========  ================

The real plants (inertia, friction, drive geometry, encoder) are not in the thesis; they are
assumptions documented in :mod:`powerassist.systems.door.door_apparatus`. The experiments' numbers
are read off plots of measurements, so the study checks the claims they support (VD-TG gives
more torque early, reaches the home limit sooner) and reports the values beside the documents'.

Run it with ``powerassist run fspac_door [--quick] [--out DIR]``.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from pathlib import Path

import numpy as np

from powerassist.core.results import Check, Results
from powerassist.core.study import Computed, RunOptions, Study, option
from powerassist.systems.door.door_apparatus import door_apparatus
from powerassist.systems.fspac.velocity_dependent_triangular_gain import vdtg_crossings, vdtg_gain

NAME = "fspac_door"
TITLE = "FSPAC door: constant impedance vs VD-TG on the low- and high-friction apparatus"
ARTEFACTS = (
    "thesis Figs. 4.7, 4.10, 4.13 and Sec. 4.3.1 (VD-TG vs constant gain, crossing velocities; ERRATA 8)",
    "thesis Figs. 4.8, 4.11 (user input: contact, oscillation when stopping)",
    "thesis Figs. 4.9, 4.12 (constant-magnitude-force input: torque at 0.5 s, home time)",
)

APPARATUS = ("low", "high")
GAINS = ("constant", "vdtg")
INPUTS = ("weight", "hand")


@dataclass(frozen=True)
class FspacDoorConfig:
    """Durations and start angles of the simulated experiments."""

    weight_duration: float = 3.0  # s
    hand_duration: dict | None = None  # s per apparatus; default covers the whole schedule
    hand_start_angle_deg: float = 50.0
    stop_window: float = 1.0  # s after the weight's home limit, for oscillation metrics
    deadband_velocity: float = 1e-3  # rad/s: sign changes smaller than this are not counted
    deadband_torque: float = 0.02  # N m
    # the door: "native", or the door FMU ("fmu": FMI 2.0, "fmu3": FMI 3.0), --plant
    plant: str = option("native", "the door plant (--plant)")

    def durations(self):
        return self.hand_duration or {"low": 11.0, "high": 9.5}

    @classmethod
    def quick(cls) -> FspacDoorConfig:
        """Shorter hand runs (the first push and pull only)."""
        return cls(hand_duration={"low": 4.5, "high": 4.5})


def _simulate_case(args):
    app_name, gain, user, duration, start_deg, *rest = args
    return _to_lists(
        _simulate(app_name, gain, user, duration, start_deg, rest[0] if rest else "native")
    )


def _to_lists(log):
    return {k: np.asarray(v).tolist() for k, v in log.items()}


def _simulate(app_name, gain, user, duration, start_deg, plant="native"):
    from powerassist.diagrams.fspac_door import simulate_fspac

    app = door_apparatus(app_name)
    th0 = np.radians(app.release_angle_deg if user == "weight" else start_deg)
    if plant == "native":
        return simulate_fspac(_diagram(app_name, gain, user), duration, th0)
    # an FMU plant is freed after its run (instance, library, unzipped folder): a cached one
    # would keep its folder, since pool workers leave through os._exit
    d = _diagram.__wrapped__(app_name, gain, user, plant)
    try:
        return simulate_fspac(d, duration, th0)
    finally:
        fmu_plant = d.GetSubsystemByName("plant")
        if hasattr(fmu_plant, "free"):
            fmu_plant.free()


@cache
def _diagram(app_name, gain, user, plant="native"):
    """One closed-loop diagram per case kind and process, reused by every run of that kind.

    pydrake never frees Python systems (drake#22515): building a diagram per case grew the
    process by ~3.6 MB per case; ``simulate_fspac`` resets the reused diagram's Context.
    """
    from powerassist.diagrams.fspac_door import make_fspac_door_diagram
    from powerassist.diagrams.plants import make_plant

    app = door_apparatus(app_name)
    return make_fspac_door_diagram(app, gain, user, plant=make_plant("door", plant, app.plant))


def _write_logs(log, logs, plant):
    """Each case's signals as a run of ``log`` (units: an FMU plant's as it declares them)."""
    from powerassist.diagrams.fspac_door import write_fspac_log
    from powerassist.systems.fmi.fmu_units import port_units

    for (a, g, u), signals in logs.items():
        units = (
            {}
            if plant == "native"
            else port_units(_diagram(a, g, u, plant).GetSubsystemByName("plant"))
        )
        log.begin_run(f"{a}_{g}_{u}")
        write_fspac_log(log, signals, units)


def _sign_changes(x, deadband):
    """Sign changes of ``x`` ignoring excursions within ``+-deadband``."""
    s = np.sign(np.where(np.abs(x) > deadband, x, 0.0))
    s = s[s != 0]
    return int(np.count_nonzero(np.diff(s)))


#: Thesis Sec. 4.3.1 with ERRATA 8: the VD-TG's crossing velocities with the constant gain (rad/s).
CROSSINGS_DOC = {"low_rise": 0.0368, "low_fall": 0.388, "high_rise": 0.0390, "high_fall": 0.443}

#: The checks table: the only home of each document value (the tests iterate it).
CHECKS: dict[str, Check] = {
    **{
        f"crossing_{k}": Check(
            val,
            "abs",
            "thesis Sec. 4.3.1, Figs. 4.7, 4.10, 4.13 (ERRATA 8: v_lb and v_hb swapped)",
            5e-5 if k.endswith("rise") else 5e-4,  # the documents' last digit
            "rad/s",
        )
        for k, val in CROSSINGS_DOC.items()
    },
    "torque_at_0_5s_const_high": Check(
        0.0,
        "report",
        "thesis Sec. 4.2.2, Fig. 4.12(a): 'about 0'",
        None,
        "N m; measured, read off a plot. The model's constant-gain torque is already ~0.4 N m: "
        "the real ballscrew's stiction (not modelled beyond Stribeck) delays it",
    ),
    "torque_at_0_5s_vdtg_high": Check(
        0.7,
        "report",
        "thesis Sec. 4.2.2, Fig. 4.12(b): 'about 0.7 N m'",
        None,
        "N m; measured, read off a plot",
    ),
    "torque_at_0_5s_ratio_vdtg_over_const_high": Check(
        1.5,
        "ge",
        "thesis Sec. 4.2.2: 'the assistance torque rises faster' with VD-TG",
        None,
        "ratio of |T1| at 0.5 s, VD-TG over constant gain",
    ),
    "weight_home_time_constant_high": Check(
        1.5,
        "report",
        "thesis Sec. 4.2.2, Fig. 4.12(a): 'around seconds 1.5'",
        None,
        "calibration target of the pulley position (see DoorApparatus)",
    ),
    "weight_home_time_vdtg_high": Check(
        1.3,
        "abs",
        "thesis Sec. 4.2.2, Fig. 4.12(b): 'around seconds 1.3'",
        0.1,
        "s; not calibrated: follows from the model. Tolerance: a reading of 'around' off a plot",
    ),
    "weight_home_earlier_vdtg_high_s": Check(
        0.0,
        "ge",
        "thesis Sec. 4.2.2: VD-TG 'allows the system to better track the input'",
        None,
        "s",
    ),
}

NOTES = [
    "The plants' inertia, friction, linkage, encoders and the pulley are assumptions "
    "(systems/door/door_apparatus.py); the controller parameters are the thesis' Tabs. 4.3-4.6.",
    "With the thesis' gains (0.6 and 1.7 N m s/rad against B_n = 4.4 and 29.15 N m s/rad) the "
    "assist is a small fraction of the input torque: the steady-state door admittance rises by "
    "about 2 % (low friction); most assistance comes in transients, where v_m leads v_a.",
    "The thesis' oscillation of the constant-gain torque when the low-friction door stops "
    "(Fig. 4.8(a), 2.1-2.7 s) comes from friction non-linearities of the real guide; the "
    "stop_* metrics report how many sign changes the modelled friction produces.",
]


def _without_plant(cfg: FspacDoorConfig) -> dict:
    """The config without its plant (stored beside it, as before the plant was a config field)."""
    return {k: v for k, v in cfg.__dict__.items() if k != "plant"}


def compute(cfg: FspacDoorConfig, options: RunOptions) -> Computed:
    """Simulate the 8 cases (2 apparatus x 2 gains x 2 inputs) and compute the metrics.

    With ``options.log`` (an open McapLog, ``--log``) each case's signals are logged as run
    ``APPARATUS_GAIN_USER`` (``/low_vdtg_weight/door/plant`` ...), with units.

    The cases run through :func:`powerassist.core.sweep.run_sweep` (``options.executor``,
    ``resume``, ``work_dir/sweep.jsonl``). ``cfg.plant="fmu"`` (``"fmu3"``: its FMI 3.0 build)
    swaps the native door for the door FMU (Model Exchange, built from ``fmus/door`` on first use).
    """
    from powerassist.core.sweep import run_sweep

    plant, log = cfg.plant, options.log
    from powerassist.diagrams.plants import plant_fmu

    plant_fmu("door", plant)  # checks the kind; builds the FMU here once, not in every worker
    cases = {}
    for a in APPARATUS:
        for u in INPUTS:
            for g in GAINS:
                d = cfg.weight_duration if u == "weight" else cfg.durations()[a]
                cases[f"{a}/{g}/{u}/{d}s/{plant}"] = (a, g, u, d, cfg.hand_start_angle_deg, plant)
    store = Path(options.work_dir) / "sweep.jsonl" if options.work_dir is not None else None
    res = run_sweep(
        _simulate_case,
        cases,
        store=store,
        executor=options.executor,
        resume=options.resume,
        desc="FSPAC door cases",
        context={"study": NAME, "config": _without_plant(cfg)},
    )
    logs = {
        args[:3]: {k: np.asarray(v) for k, v in res[key].items()} for key, args in cases.items()
    }
    if log is not None:
        _write_logs(log, logs, plant)

    metrics: dict = {}
    series: dict = {}
    for a in APPARATUS:
        app = door_apparatus(a)
        c = app.controller
        rise, fall = vdtg_crossings(c.vdtg, c.constant_gain)
        metrics[f"crossing_{a}_rise"] = rise
        metrics[f"crossing_{a}_fall"] = fall
        v = np.linspace(0, c.vdtg.v3 * 1.1, 500)
        series[f"gain_{a}"] = {
            "velocity_rad_s": v,
            "vdtg": vdtg_gain(v, c.vdtg),
            "constant": np.full_like(v, c.constant_gain),
        }
    for (a, g, u), log in logs.items():
        t = log["time"]
        key = f"{g}_{a}"
        series[f"{u}_{a}_{g}"] = {
            "time_s": t,
            "door_angle_rad": log["door_angle"],
            "door_velocity_rad_s": log["door_velocity"],
            "measured_velocity_rad_s": log["measured_velocity"],
            "drive_torque_T1_Nm": log["drive_torque"],
            "estimated_disturbance_Nm": log["estimated_disturbance"],
            "model_velocity_rad_s": log["model_velocity"],
            "feedback_gain_Nms_rad": log["feedback_gain"],
            "external_torque_Nm": log["external_torque"],
            **(
                {
                    "hand_contact": log["hand_contact"],
                    "hand_force_N": log["hand_force"],
                    "hand_stroke_active": log["hand_stroke_active"],
                }
                if u == "hand"
                else {}
            ),
        }
        vel, T1 = log["door_velocity"], log["drive_torque"]
        if u == "weight":
            k05 = int(np.searchsorted(t, 0.5))
            metrics[f"torque_at_0_5s_{key}"] = float(abs(T1[k05]))
            home = np.flatnonzero(log["door_angle"] <= np.radians(door_apparatus(a).home_angle_deg))
            t_home = float(t[home[0]]) if home.size else float("nan")
            metrics[f"weight_home_time_{key}"] = t_home
            w = (t >= t_home) & (t <= t_home + cfg.stop_window) if home.size else t >= t[-1]
            metrics[f"stop_torque_sign_changes_{key}"] = _sign_changes(T1[w], cfg.deadband_torque)
            metrics[f"stop_velocity_sign_changes_{key}"] = _sign_changes(
                vel[w], cfg.deadband_velocity
            )
            last = t >= t_home + 0.5 * cfg.stop_window
            metrics[f"stop_torque_peak_to_peak_{key}"] = (
                float(np.ptp(T1[w & last])) if np.any(w & last) else 0.0
            )
            metrics[f"weight_peak_velocity_{key}"] = float(np.max(np.abs(vel)))
        else:
            active = log["hand_stroke_active"] > 0.5
            lost = active & (log["hand_contact"] < 0.5)
            dt = np.diff(t, prepend=t[0])
            metrics[f"hand_out_of_contact_s_{key}"] = float(np.sum(dt[lost]))
            metrics[f"hand_out_of_contact_fraction_{key}"] = float(
                np.sum(dt[lost]) / max(np.sum(dt[active]), 1e-12)
            )
            metrics[f"hand_peak_velocity_{key}"] = float(np.max(np.abs(vel)))
            metrics[f"hand_peak_force_N_{key}"] = float(np.max(log["hand_force"]))
            metrics[f"hand_peak_assist_torque_{key}"] = float(np.max(np.abs(T1)))
            idle = ~active
            metrics[f"hand_idle_torque_sign_changes_{key}"] = _sign_changes(
                T1[idle], cfg.deadband_torque
            )

    metrics["torque_at_0_5s_const_high"] = metrics["torque_at_0_5s_constant_high"]
    metrics["torque_at_0_5s_vdtg_high"] = metrics["torque_at_0_5s_vdtg_high"]
    metrics["torque_at_0_5s_ratio_vdtg_over_const_high"] = metrics[
        "torque_at_0_5s_vdtg_high"
    ] / max(metrics["torque_at_0_5s_const_high"], 1e-12)
    metrics["weight_home_earlier_vdtg_high_s"] = (
        metrics["weight_home_time_constant_high"] - metrics["weight_home_time_vdtg_high"]
    )
    params = {"config": _without_plant(cfg), "plant": plant, "units": "SI; gains N m s/rad"}
    return Computed(metrics, series, params, list(NOTES))


def plot(results: Results, out_dir: Path) -> list[str]:
    """Figures like thesis Figs. 4.7-4.12 (time plots) and 4.13 (gains)."""
    from powerassist.core.plotting import pyplot, save

    plt = pyplot()

    out_dir = Path(out_dir)
    files = []
    figno = {
        ("low", "hand"): "4_8",
        ("low", "weight"): "4_9",
        ("high", "hand"): "4_11",
        ("high", "weight"): "4_12",
    }
    for a in APPARATUS:
        for u in INPUTS:
            fig, ax = plt.subplots(3, 2, figsize=(12, 8), sharex=True, squeeze=False)
            for j, g in enumerate(GAINS):
                s = results.series[f"{u}_{a}_{g}"]
                t = s["time_s"]
                ax[0, j].plot(t, s["door_velocity_rad_s"], label="$v_a$ (true)")
                ax[0, j].plot(t, s["model_velocity_rad_s"], "--", label="$v_m$")
                ax[0, j].set_ylabel("velocity [rad/s]")
                ax[1, j].plot(t, s["drive_torque_T1_Nm"], label="$T_1$ (assist)")
                ax[1, j].plot(t, s["estimated_disturbance_Nm"], label="estimated disturbance")
                ax[1, j].plot(
                    t, s["external_torque_Nm"], ":", color="0.4", label="input torque (true)"
                )
                ax[1, j].set_ylabel("torque [N m]")
                ax2 = ax[2, j]
                ax2.plot(t, s["feedback_gain_Nms_rad"], color="tab:purple", label="gain")
                ax2.set_ylabel("gain [N m s/rad]")
                ax2.set_ylim(
                    bottom=0.0, top=1.15 * max(float(np.max(s["feedback_gain_Nms_rad"])), 1e-9)
                )
                if u == "hand":
                    ax2b = ax2.twinx()
                    ax2b.fill_between(
                        t,
                        0,
                        s["hand_contact"],
                        color="tab:green",
                        alpha=0.2,
                        step="post",
                        label="hand in contact",
                    )
                    ax2b.plot(t, s["hand_stroke_active"], color="tab:green", lw=0.8, label="stroke")
                    ax2b.set_ylim(0, 4)
                    ax2b.set_yticks([])
                    ax2b.legend(loc="upper right", fontsize=7)
                ax[0, j].set_title(
                    f"{a} friction, {'constant gain' if g == 'constant' else 'VD-TG'}, {u} input"
                )
                ax[2, j].set_xlabel("time [s]")
                for r in range(3):
                    ax[r, j].grid(alpha=0.3)
                    ax[r, j].legend(loc="upper left", fontsize=7)
            fig.suptitle(f"Thesis Fig. {figno[(a, u)].replace('_', '.')} (simulated)")
            fig.tight_layout()
            name = f"fig{figno[(a, u)]}_{a}_{u}.png"
            files.append(save(fig, out_dir, name))
    fig, ax = plt.subplots(1, 2, figsize=(11, 4))
    for j, a in enumerate(APPARATUS):
        s = results.series[f"gain_{a}"]
        v = s["velocity_rad_s"]
        ax[j].plot(v, s["vdtg"], label="VD-TG")
        ax[j].plot(v, s["constant"], label="constant gain")
        r, f = results.metrics[f"crossing_{a}_rise"], results.metrics[f"crossing_{a}_fall"]
        ax[j].axvspan(
            r, f, color="tab:orange", alpha=0.15, label=f"VD-TG > constant: {r:.4f}-{f:.3f} rad/s"
        )
        ax[j].set_xlabel("|v_a| [rad/s]")
        ax[j].set_ylabel("gain [N m s/rad]")
        ax[j].set_title(f"{a} friction (Tab. {'4.4' if a == 'low' else '4.6'})")
        ax[j].legend(fontsize=8)
        ax[j].grid(alpha=0.3)
    fig.suptitle("Thesis Figs. 4.7, 4.10, 4.13: constant gain and VD-TG")
    fig.tight_layout()
    files.append(save(fig, out_dir, "fig4_13_gains.png"))
    return files


STUDY = Study(
    name=NAME,
    title=TITLE,
    artefacts=ARTEFACTS,
    config=FspacDoorConfig,
    compute=compute,
    checks=CHECKS,
    plot=plot,
    sweeps=True,
    logs=True,
)
run = STUDY.run  # run(config=None, quick=False, *, executor, resume, work_dir, log, plant)
