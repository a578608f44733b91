"""Non-redundant arms with a bi-articular actuator: mono-mono vs mono-bi (thesis appendix E).

- Statics (Fig. E.3): maximum end-effector force of BiWi (l = 0.112 m, limits 1.5 Nm) in the
  three postures, every 10 deg, for T = (tau1, tau2) (E.1)-(E.2) and T = (tau1 + tau3, tau3)
  (E.3)-(E.4). The thesis: the same force perpendicular to the ground, more force horizontally
  with mono-bi.
- Dynamics (Figs. E.4-E.6): the cubic path (E.13) from x = 1 to 1.8 m in 5 s, a 3.5 N vertical
  disturbance for 0.5 s at t = 3 s, joint PID and the saturation algorithms (E.11)/(E.12),
  Tab. E.1 parameters. The PID gains are not given; the ones used are documented in
  :class:`NonredundantConfig`.

``powerassist run nonredundant [--quick]``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from powerassist.core.results import Check, Results
from powerassist.core.study import Computed, RunOptions, Study
from powerassist.systems.arm.nonredundant_arm import max_force_two_actuators

NAME = "nonredundant"
TITLE = "Non-redundant arms: mono-mono vs mono-bi, statics and tracking with a disturbance"
ARTEFACTS = (
    "thesis appendix E, Fig. E.3 (maximum force, three postures)",
    "thesis appendix E, Figs. E.4-E.6 (cubic path, saturation (E.11)/(E.12), 3.5 N disturbance)",
)


@dataclass(frozen=True)
class NonredundantConfig:
    postures_deg: tuple = ((-135.0, 90.0), (-120.0, 60.0), (-104.5, 29.0))  # thesis App. E
    biwi_lengths: tuple = (0.112, 0.112)  # m, thesis Tab. 6.1
    static_limit: float = 1.5  # Nm, thesis App. E
    static_step_deg: float = 10.0  # thesis App. E
    dynamic_limit: float = 1.0  # Nm, thesis Tab. E.1
    inertia: float = 2.25  # kg m^2, thesis Tab. E.1
    damping: float = 0.01  # N m s/rad, thesis Tab. E.1
    pid: tuple = (
        30.0,
        3.0,
        30.0,
    )  # kp [N m/rad], ki [N m/(rad s)], kd [N m s/rad]: chosen, see notes
    duration: float = 20.0  # s
    disturbance_N: float = 3.5  # thesis App. E
    disturbance_window: tuple = (3.0, 3.5)  # s

    @classmethod
    def quick(cls):
        return cls(duration=8.0)


def static_max_force(theta_f, q, lengths, limit: float, configuration: str):
    """Largest force (N) in direction ``theta_f`` (rad) with two actuators of ``limit`` Nm.

    :func:`powerassist.systems.arm.nonredundant_arm.max_force_two_actuators`.
    """
    return max_force_two_actuators(theta_f, q, lengths, limit, configuration)


def simulate_tracking(configuration: str, cfg: NonredundantConfig, log=None):
    """The Fig. E.6 run with the study's parameters
    (:func:`powerassist.diagrams.nonredundant_tracking.simulate_tracking`; ``log``: an McapLog)."""
    from powerassist.diagrams.nonredundant_tracking import simulate_tracking as simulate

    return simulate(
        configuration,
        inertia=cfg.inertia,
        damping=cfg.damping,
        pid=cfg.pid,
        limit=cfg.dynamic_limit,
        duration=cfg.duration,
        disturbance_N=cfg.disturbance_N,
        disturbance_window=cfg.disturbance_window,
        log=log,
    )


def checks(cfg: NonredundantConfig) -> dict[str, Check]:
    """The checks table (one pair per posture of ``cfg``): the only home of the document values."""
    table = {}
    for k in range(1, len(cfg.postures_deg) + 1):
        table[f"vertical_force_ratio_posture{k}"] = Check(
            1.0,
            "abs",
            "thesis App. E, Fig. E.3: the same force perpendicular to the ground",
            1e-9,
            "mono-bi / mono-mono at theta_f = 90 deg",
        )
        table[f"horizontal_force_ratio_posture{k}"] = Check(
            1.0,
            "ge",
            "thesis App. E, Fig. E.3: bigger horizontally with mono-bi",
            None,
            "mono-bi / mono-mono at theta_f = 0 deg",
        )
    table["theta1_final_error_smaller_mono_bi"] = Check(
        True,
        "equal",
        "thesis App. E, Fig. E.6 (weaker form, see notes): theta1_err is the one that does not converge with mono-mono",
        None,
        "|theta1 error| at the end of the run",
    )
    table["disturbance_joint_torque_demand_Nm"] = Check(
        None,
        "report",
        "J^T F on the path at the disturbance's onset",
        None,
        "Nm; limits 1 Nm (mono-mono T1 <= 1, mono-bi T1 <= 2)",
    )
    return table


NOTES = [
    "Fig. E.6 is not reproduced in its strong form (mono-mono never converges, mono-bi does): "
    "with Tab. E.1 (5 kg links, I = 2.25 kg m^2, 1 Nm limits) following the path needs up to "
    "1.1 Nm at joint 1, and the 3.5 N disturbance asks 5.3 and 2.7 Nm, so both configurations "
    "saturate long and both recover slowly; mono-bi, with up to 2 Nm at joint 1, tracks better. "
    "The PID gains (30, 3, 30) are chosen (the thesis gives none); gains tried from (10, 1, 15) "
    "to (200, 50, 60) change the errors, not this conclusion.",
]


def static_metrics(cfg: NonredundantConfig) -> tuple[dict, dict]:
    """Fig. E.3: the force ratios per posture (metrics) and the polar curves (series)."""
    metrics, series = {}, {}
    th = np.radians(np.arange(0.0, 360.0, cfg.static_step_deg))
    for k, qdeg in enumerate(cfg.postures_deg, start=1):
        q = np.radians(qdeg)
        Fmm = static_max_force(th, q, cfg.biwi_lengths, cfg.static_limit, "mono-mono")
        Fmb = static_max_force(th, q, cfg.biwi_lengths, cfg.static_limit, "mono-bi")
        series[f"static_posture{k}"] = {
            "theta_f_deg": np.degrees(th),
            "F_mono_mono_N": Fmm,
            "F_mono_bi_N": Fmb,
        }
        i0, i90 = 0, round(90 / cfg.static_step_deg)
        metrics[f"vertical_force_ratio_posture{k}"] = float(Fmb[i90] / Fmm[i90])
        metrics[f"horizontal_force_ratio_posture{k}"] = float(Fmb[i0] / Fmm[i0])
    return metrics, series


def tracking_metrics(cfg: NonredundantConfig, log=None) -> tuple[dict, dict]:
    """Figs. E.4-E.6: the two tracking runs (``log``: an open McapLog, runs ``figE6_*``)."""
    metrics, series, final = {}, {}, {}
    for c in ("mono-mono", "mono-bi"):
        if log is not None:
            log.begin_run(f"figE6_{c.replace('-', '_')}")
        r = simulate_tracking(c, cfg, log)
        err = r["xd"][:2] - r["x"][:2]
        key = c.replace("-", "_")
        final[c] = np.abs(err[:, -1])
        metrics[f"final_error_deg_{key}"] = np.degrees(final[c]).tolist()
        metrics[f"max_error_deg_{key}"] = np.degrees(np.max(np.abs(err), axis=1)).tolist()
        metrics[f"saturated_fraction_{key}"] = float(
            np.mean(np.any(np.abs(r["Td"] - r["T"]) > 1e-9, axis=0))
        )
        series[f"tracking_{key}"] = {
            "time_s": r["t"],
            "theta1_des_rad": r["xd"][0],
            "theta2_des_rad": r["xd"][1],
            "theta1_rad": r["x"][0],
            "theta2_rad": r["x"][1],
            "T1_des_Nm": r["Td"][0],
            "T2_des_Nm": r["Td"][1],
            "T1_Nm": r["T"][0],
            "T2_Nm": r["T"][1],
        }
    metrics["theta1_final_error_smaller_mono_bi"] = bool(
        final["mono-bi"][0] < final["mono-mono"][0]
    )
    return metrics, series


def disturbance_demand(cfg: NonredundantConfig) -> list[float]:
    """J^T F (Nm) on the path at the disturbance's onset."""
    from powerassist.systems.arm.arm_kinematics import inverse_kinematics, jacobian
    from powerassist.systems.arm.nonredundant_arm import cubic_path

    x3 = cubic_path(cfg.disturbance_window[0], 1.0, 1.8, 5.0)[0]
    q3 = inverse_kinematics(np.array([x3, 0.0]), (1.0, 1.0))
    return (jacobian(q3, (1.0, 1.0)).T @ [0.0, cfg.disturbance_N]).tolist()


def compute(cfg: NonredundantConfig, options: RunOptions) -> Computed:
    """Statics (Fig. E.3) and the two tracking runs (Figs. E.4-E.6).

    With ``options.log`` (an open McapLog, ``--log``) the tracking runs are logged as runs
    ``figE6_mono_mono`` and ``figE6_mono_bi`` (arm channels; Meshcat replays follow).
    """
    metrics, series = static_metrics(cfg)
    m, s = tracking_metrics(cfg, options.log)
    metrics |= m
    series |= s
    metrics["disturbance_joint_torque_demand_Nm"] = disturbance_demand(cfg)
    params = {"config": cfg.__dict__, "units": "SI; angles in deg where named"}
    return Computed(metrics, series, params, list(NOTES))


def plot(results: Results, out_dir: Path) -> list[str]:
    from powerassist.core.plotting import pyplot, save

    plt = pyplot()

    out_dir = Path(out_dir)
    files = []
    fig, ax = plt.subplots(1, 3, figsize=(14, 4.5), subplot_kw={"projection": "polar"})
    for k in range(3):
        s = results.series[f"static_posture{k + 1}"]
        th = np.radians(np.r_[s["theta_f_deg"], s["theta_f_deg"][:1]])
        ax[k].plot(th, np.r_[s["F_mono_mono_N"], s["F_mono_mono_N"][:1]], label="mono-mono")
        ax[k].plot(th, np.r_[s["F_mono_bi_N"], s["F_mono_bi_N"][:1]], label="mono-bi")
        q = results.parameters["config"]["postures_deg"][k]
        ax[k].set_title(f"θ = ({q[0]:g}°, {q[1]:g}°), max force [N]", fontsize=9)
    ax[0].legend(fontsize=8)
    fig.suptitle("Thesis Fig. E.3 (calculated): maximum end-effector force, BiWi, 1.5 Nm limits")
    fig.tight_layout()
    files.append(save(fig, out_dir, "figE3_static_force.png"))
    fig, ax = plt.subplots(2, 2, figsize=(12, 7), sharex=True)
    for j, key in enumerate(("mono_mono", "mono_bi")):
        s = results.series[f"tracking_{key}"]
        t = s["time_s"]
        for i, col in ((1, "tab:blue"), (2, "tab:orange")):
            ax[0, j].plot(t, np.degrees(s[f"theta{i}_des_rad"]), "--", color=col, label=f"θ{i}*")
            ax[0, j].plot(t, np.degrees(s[f"theta{i}_rad"]), color=col, label=f"θ{i}")
            ax[1, j].plot(t, s[f"T{i}_des_Nm"], "--", color=col, lw=0.8, label=f"T{i}*")
            ax[1, j].plot(t, s[f"T{i}_Nm"], color=col, label=f"T{i}")
        ax[0, j].set_title(key.replace("_", "-"))
        ax[0, j].set_ylabel("joint angle [deg]")
        ax[1, j].set_ylabel("joint torque [Nm]")
        ax[1, j].set_xlabel("time [s]")
        ax[1, j].set_ylim(-3, 3)
        for a in ax[:, j]:
            a.axvspan(3.0, 3.5, color="tab:red", alpha=0.1)
            a.grid(alpha=0.3)
            a.legend(fontsize=7)
    fig.suptitle(
        "Thesis Figs. E.4-E.6 (simulated): cubic path, 3.5 N disturbance at 3-3.5 s (shaded)"
    )
    fig.tight_layout()
    files.append(save(fig, out_dir, "figE6_tracking.png"))
    return files


STUDY = Study(
    name=NAME,
    title=TITLE,
    artefacts=ARTEFACTS,
    config=NonredundantConfig,
    compute=compute,
    checks=checks,
    plot=plot,
    logs=True,
)
run = STUDY.run  # run(config=None, quick=False, *, log=None) -> Results
