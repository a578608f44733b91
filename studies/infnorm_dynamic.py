"""2-norm vs infinity norm in closed loop (infinity-norm paper, Figs. 5-7, Sec. VII).

=================  ===========================  ===========  ==========  =======================
Artefact           Metric                       Paper        Reproduced  Note
=================  ===========================  ===========  ==========  =======================
Fig. 5, Sec. VI.A  tau_max_2norm / _infnorm     .7681 .5760  same        I = 5/3 kg m^2 (ERRATA)
Fig. 5             tau_ratio                    0.75         0.75
Fig. 6             acc_max_2norm_limited        0.2964       0.2963      the paper's 0.1 % loop
Fig. 6             acc_max_infnorm_limited      0.3941       0.3946      0.13 % gap (ERRATA)
Fig. 6             acc_ratio                    1.33         1.33
Fig. 7             tau_ratio_min/max_30/90/150  0.75/1.0     same        3,600 directions each
=================  ===========================  ===========  ==========  =======================

Every number comes from simulating the closed loop (eq. (17), plant with Coriolis terms) with
Drake: one simulation per configuration and norm holds all 3,600 directions as an ensemble of
arms. ``powerassist run infnorm_dynamic [--quick]``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from powerassist.core.progress import progress
from powerassist.core.results import Check, Results
from powerassist.core.study import Computed, RunOptions, Study, option
from powerassist.diagrams.arm_closed_loop import make_arm_diagram, simulate_arms, time_chunks
from powerassist.systems.arm.arm_control import operational_space_pd, resolve_with_limit
from powerassist.systems.arm.arm_controllers import PAPER_GAINS, desired_positions
from powerassist.systems.arm.arm_dynamics import (
    QD,
    Q,
    TwoLinkArmParameters,
    forward_dynamics,
    forward_kinematics,
    jacobian_dot_qdot,
)
from powerassist.systems.arm.arm_kinematics import TRANSMISSION, jacobian

NAME = "infnorm_dynamic"
TITLE = "Infinity norm vs 2-norm in closed loop: actuator torque and end-effector acceleration"
ARTEFACTS = (
    "infinity-norm paper Fig. 5 (time response, actuator_lim = 1: tau_max, tau_ratio)",
    "infinity-norm paper Fig. 6 (actuator_lim = 2: |acc| max, acc_ratio)",
    "infinity-norm paper Fig. 7 and Sec. VII (tau_ratio, acc_ratio vs theta_des; tau_ratio = 1/acc_ratio)",
)


@dataclass(frozen=True)
class InfnormConfig:
    dist: float = 0.01  # m, paper Sec. V
    q0_deg: tuple[float, float] = (0.0, 90.0)  # paper Sec. VI.A
    theta_des_deg: float = 0.0
    tau_limit: float = 0.5760  # Nm, paper Sec. VI.A (tau_inf^max)
    sweep_configs_deg: tuple = ((0.0, 30.0), (0.0, 90.0), (0.0, 150.0))  # paper Fig. 7
    sweep_step_deg: float = 0.1  # paper Sec. VI.B: 0.1 deg
    response_time: float = 2.0  # s
    sweep_time: float = 0.3  # s: the peaks are at the step (t = 0) or within 0.05 s
    dt: float = 1e-3  # s, evaluation grid of the dense output
    # the plant of the single (Figs. 5-6) runs: a kind of diagrams.plants.make_plant("arm", ...)
    plant: str = option("native", "the plant of the Figs. 5-6 single runs (--plant)")

    @classmethod
    def quick(cls):
        return cls(sweep_step_deg=3.0)


def _signals(run, method, tau_max, mode, p, dt):
    """Actuator torques and |acc| along a run, from the dense output (arms x time).

    Vectorised over the evaluation times (in chunks): each time's values are those of the
    functions applied to that time's states alone.
    """
    ts = np.arange(0.0, run.t_final + 0.5 * dt, dt)
    n = run.desired_position.shape[0]
    taus, accs, Xs = np.empty((n, len(ts), 3)), np.empty((n, len(ts))), np.empty((n, len(ts), 2))
    for j0, j1 in time_chunks(len(ts), n):
        x = run.states_at(ts[j0:j1])  # (times, arms, 4)
        tau = resolve_with_limit(
            operational_space_pd(x, run.desired_position, p, *PAPER_GAINS), method, tau_max, mode
        )
        q, qd = x[..., Q], x[..., QD]
        qdd = forward_dynamics(q, qd, tau @ TRANSMISSION.T, p)
        J = jacobian(q, p.lengths).reshape(-1, 2, 2)
        acc = np.einsum("nij,nj->ni", J, qdd.reshape(-1, 2)).reshape(qdd.shape)
        acc = acc + jacobian_dot_qdot(q, qd, p.lengths)
        taus[:, j0:j1] = tau.transpose(1, 0, 2)
        accs[:, j0:j1] = np.hypot(acc[..., 0], acc[..., 1]).T
        Xs[:, j0:j1] = forward_kinematics(q, p.lengths).transpose(1, 0, 2)
    return ts, taus, accs, Xs


def special_directions(q0, p: TwoLinkArmParameters, dist: float) -> tuple[np.ndarray, np.ndarray]:
    """The directions theta_des of paper Tab. II (A..F, tau_ratio = 0.75) and a..f (= 1), rad.

    At the step the arm is at rest, so eq. (17) gives ``T = P dist I(q) J^-1 u(theta_des)``:
    a linear map of the direction. A..F are where ``T1 = T2``, ``T1 = 0`` or ``T2 = 0``; a..f
    where the 2-norm solution is also the infinity-norm one: ``T1 = -T2``, ``T2 = T1/2`` or
    ``T1 = T2/2`` (equal limits).
    """
    from powerassist.systems.arm.arm_dynamics import mass_matrix

    q0 = np.asarray(q0, dtype=float)
    K = PAPER_GAINS[0] * dist * mass_matrix(q0, p) @ np.linalg.inv(jacobian(q0, p.lengths))
    Kinv = np.linalg.inv(K)

    def dirs(ts):
        out = []
        for t in ts:
            for sgn in (1.0, -1.0):
                u = Kinv @ (sgn * np.asarray(t, dtype=float))
                out.append(np.arctan2(u[1], u[0]) % (2 * np.pi))
        return np.array(out)

    return dirs([(1, 1), (0, 1), (1, 0)]), dirs([(1, -1), (2, 1), (1, 2)])


_SRC5 = "infinity-norm paper Fig. 5, Sec. VI.A"
_SRC6 = "infinity-norm paper Fig. 6, Sec. VI.A"
_SRC7 = "infinity-norm paper Fig. 7, Sec. VII"


def checks(cfg: InfnormConfig) -> dict[str, Check]:
    """The checks table: the only home of each document value (one Fig. 7 set per config)."""
    table = {
        "tau_max_2norm": Check(
            0.7681, "abs", _SRC5, 5e-5, "Nm; needs I = 5/3 kg m^2 exactly (ERRATA)"
        ),
        "tau_max_infnorm": Check(0.5760, "abs", _SRC5, 5e-5, "Nm"),
        "tau_ratio": Check(0.75, "abs", _SRC5, 5e-3),
        "acc_max_2norm_limited": Check(
            0.2964,
            "abs",
            _SRC6,
            2e-4,
            "m/s^2; the paper's loop scales T by 0.1 % steps, so its result may sit up to 0.1 % "
            "(3e-4) below the exact scaling's; the exact variant gives 0.29641",
        ),
        "acc_max_infnorm_limited": Check(
            0.3941,
            "report",
            _SRC6,
            None,
            "m/s^2; reproduced 0.3946 with the paper's loop: a 0.13 % gap nobody has explained "
            "(ERRATA)",
        ),
        "acc_max_infnorm_limited_vs_errata": Check(
            0.3946,
            "abs",
            "ERRATA (reproduced with the paper's loop; the paper's 0.3941)",
            5e-5,
            "m/s^2; pins the reproduced value beside the paper's",
        ),
        "acc_ratio": Check(1.33, "abs", _SRC6, 5e-3),
        "acc_max_2norm_limited_exact": Check(
            0.2964, "abs", _SRC6 + " (exact scaling variant)", 5e-5, "m/s^2"
        ),
    }
    n_grid = round(360 / cfg.sweep_step_deg)
    extremes = (
        f"over the {n_grid} directions of the {cfg.sweep_step_deg} deg grid and the 12 of "
        "Tab. II, where the extremes are"
    )
    for qdeg in cfg.sweep_configs_deg:
        key = int(qdeg[1])
        table[f"tau_ratio_min_{key}"] = Check(0.75, "abs", _SRC7, 1e-9, extremes)
        table[f"tau_ratio_max_{key}"] = Check(1.0, "abs", _SRC7, 1e-9, extremes)
        table[f"tau_ratio_at_A_to_F_{key}"] = Check(
            [0.75] * 6, "abs", "infinity-norm paper Tab. II, points A-F", 1e-9
        )
        table[f"tau_ratio_at_a_to_f_{key}"] = Check(
            [1.0] * 6, "abs", "infinity-norm paper Tab. II and eq. (19), points a-f", 1e-9
        )
        table[f"tau_ratio_times_acc_ratio_max_dev_{key}"] = Check(
            0.01,
            "lt",
            "infinity-norm paper Sec. VII: tau_ratio = 1/acc_ratio",
            None,
            "exact at the step; the small deviation is the acceleration peak moving off t = 0 "
            "under the limit",
        )
    return table


NOTES = [
    "The 2-norm acceleration peak under the limit is not at t = 0 but ~0.03 s later (0.2963 vs "
    "0.2959 at the step): the configuration changes while the torque stays saturated.",
    "In the sweeps the actuator limit of each direction is its own infinity-norm peak (the rule "
    "of Fig. 6), applied with the exact scaling.",
]


def compute(cfg: InfnormConfig, options: RunOptions) -> Computed:
    """Time responses (single runs, on ``cfg.plant``) and the Fig. 7 sweeps (native ensembles).

    With ``options.log`` (an open McapLog, ``--log``) each time response is logged as run
    ``response_MODE_METHOD`` (``/response_exact_infinity_norm/arm0/joint`` ...).
    """
    from powerassist.diagrams.plants import make_plant

    log = options.log
    p = TwoLinkArmParameters()
    metrics, series = {}, {}
    q0 = np.radians(cfg.q0_deg)
    Xd = desired_positions(q0, np.radians(cfg.theta_des_deg), cfg.dist)
    peak = {}
    for mode, lim in (("none", 1), ("loop", 2), ("exact", 2)):
        for m in ("two_norm", "infinity_norm"):
            if log is not None:
                log.begin_run(f"response_{mode}_{m}")
            r = simulate_arms(
                make_arm_diagram(
                    m, 1, limit_mode=mode, tau_max=cfg.tau_limit, plant=make_plant("arm", cfg.plant)
                ),
                q0,
                Xd,
                cfg.response_time,
                log=log,
            )
            ts, tau, acc, X = _signals(r, m, cfg.tau_limit, mode, p, cfg.dt)
            peak[(m, mode)] = (float(np.max(np.abs(tau))), float(np.max(acc)))
            series[f"response_lim{lim}_{mode}_{m}"] = {
                "time_s": ts,
                "x_m": X[0, :, 0],
                "y_m": X[0, :, 1],
                "tau1_Nm": tau[0, :, 0],
                "tau2_Nm": tau[0, :, 1],
                "tau3_Nm": tau[0, :, 2],
                "acc_m_s2": acc[0],
            }
    metrics["tau_max_2norm"] = peak[("two_norm", "none")][0]
    metrics["tau_max_infnorm"] = peak[("infinity_norm", "none")][0]
    metrics["tau_ratio"] = metrics["tau_max_infnorm"] / metrics["tau_max_2norm"]
    metrics["acc_max_2norm_limited"] = peak[("two_norm", "loop")][1]
    metrics["acc_max_infnorm_limited"] = peak[("infinity_norm", "loop")][1]
    metrics["acc_ratio"] = metrics["acc_max_infnorm_limited"] / metrics["acc_max_2norm_limited"]
    metrics["acc_max_2norm_limited_exact"] = peak[("two_norm", "exact")][1]
    metrics["acc_max_infnorm_limited_exact"] = peak[("infinity_norm", "exact")][1]
    metrics["acc_max_infnorm_limited_vs_errata"] = metrics["acc_max_infnorm_limited"]

    # Fig. 7: the sweeps
    ratios = {}
    for qdeg in progress(cfg.sweep_configs_deg, desc="infnorm sweeps", unit="config"):
        n_grid = round(360 / cfg.sweep_step_deg)
        big, small = special_directions(np.radians(qdeg), p, cfg.dist)
        # the grid plus the 12 directions where the ratios take their extremes exactly
        th = np.concatenate([np.radians(np.arange(n_grid) * 360.0 / n_grid), big, small])
        n = len(th)
        qa = np.tile(np.radians(qdeg), (n, 1))
        Xd_n = desired_positions(qa, th, cfg.dist)
        tmax = {}
        for m in ("two_norm", "infinity_norm"):
            r = simulate_arms(make_arm_diagram(m, n), qa, Xd_n, cfg.sweep_time, accuracy=1e-6)
            _, tau, _, _ = _signals(r, m, 1.0, "none", p, cfg.dt)
            tmax[m] = np.max(np.abs(tau), axis=(1, 2))
        # actuator_lim = 2 with the limit at each direction's infinity-norm peak (Fig. 6's rule)
        amax = {}
        for m in ("two_norm", "infinity_norm"):
            r = simulate_arms(
                make_arm_diagram(m, n, limit_mode="exact", tau_max=tmax["infinity_norm"]),
                qa,
                Xd_n,
                cfg.sweep_time,
                accuracy=1e-6,
            )
            _, _, acc, _ = _signals(r, m, tmax["infinity_norm"], "exact", p, cfg.dt)
            amax[m] = np.max(acc, axis=1)
        tr = tmax["infinity_norm"] / tmax["two_norm"]
        ar = amax["infinity_norm"] / amax["two_norm"]
        key = int(qdeg[1])
        ratios[key] = (tr, ar)
        metrics[f"tau_ratio_min_{key}"] = float(tr.min())
        metrics[f"tau_ratio_max_{key}"] = float(tr.max())
        metrics[f"acc_ratio_max_{key}"] = float(ar.max())
        metrics[f"tau_ratio_times_acc_ratio_max_dev_{key}"] = float(np.max(np.abs(tr * ar - 1)))
        metrics[f"tau_ratio_at_A_to_F_{key}"] = tr[n_grid : n_grid + 6]
        metrics[f"tau_ratio_at_a_to_f_{key}"] = tr[n_grid + 6 :]
        series[f"sweep_{key}"] = {
            "theta_des_deg": np.degrees(th[:n_grid]),
            "tau_ratio": tr[:n_grid],
            "acc_ratio": ar[:n_grid],
        }
    return Computed(metrics, series, {"config": cfg.__dict__, "units": "SI"}, list(NOTES))


def plot(results: Results, out_dir: Path) -> list[str]:
    from powerassist.core.plotting import pyplot, save

    plt = pyplot()

    out_dir = Path(out_dir)
    files = []
    for lim, mode, fig_no in ((1, "none", "5"), (2, "loop", "6")):
        fig, ax = plt.subplots(1, 3, figsize=(15, 4))
        for m, col in (("two_norm", "tab:blue"), ("infinity_norm", "tab:red")):
            s = results.series[f"response_lim{lim}_{mode}_{m}"]
            t = s["time_s"]
            ax[0].plot(t, s["x_m"], color=col, label=f"x, {m}")
            for i, ls in enumerate(("-", "--", ":")):
                ax[1].plot(t, s[f"tau{i + 1}_Nm"], ls, color=col, label=f"τ{i + 1} {m}")
            ax[2].plot(t, s["acc_m_s2"], color=col, label=m)
        ax[0].set_ylabel("x [m]")
        ax[1].set_ylabel("actuator torque [Nm]")
        ax[2].set_ylabel("|acc| [m/s²]")
        for a in ax:
            a.set_xlabel("time [s]")
            a.grid(alpha=0.3)
            a.legend(fontsize=7)
        ax[1].set_xlim(0, 1)
        ax[2].set_xlim(0, 0.5)
        fig.suptitle(
            f"Infinity-norm paper Fig. {fig_no}: θ = (0°, 90°), θ_des = 0°, actuator_lim = {lim}"
        )
        fig.tight_layout()
        name = f"fig{fig_no}_response_lim{lim}.png"
        files.append(save(fig, out_dir, name))
    fig, ax = plt.subplots(1, 2, figsize=(12, 4))
    for key in (30, 90, 150):
        if f"sweep_{key}" not in results.series:
            continue
        s = results.series[f"sweep_{key}"]
        ax[0].plot(s["theta_des_deg"], s["tau_ratio"], label=f"θ = (0°, {key}°)")
        ax[1].plot(s["theta_des_deg"], s["acc_ratio"], label=f"θ = (0°, {key}°)")
    ax[0].set_ylabel("τ_ratio (15)")
    ax[1].set_ylabel("acc_ratio (16)")
    for a in ax:
        a.set_xlabel("θ_des [deg]")
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
        a.set_xticks(range(0, 361, 60))
    fig.suptitle("Infinity-norm paper Fig. 7 (simulated, 0.1° steps)")
    fig.tight_layout()
    files.append(save(fig, out_dir, "fig7_ratios.png"))
    return files


STUDY = Study(
    name=NAME,
    title=TITLE,
    artefacts=ARTEFACTS,
    config=InfnormConfig,
    compute=compute,
    checks=checks,
    plot=plot,
    logs=True,
)
run = STUDY.run  # run(config=None, quick=False, *, log=None, plant=None) -> Results
