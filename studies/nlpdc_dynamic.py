"""PDC vs NLPDC in closed loop (NLPDC paper, Figs. 7-9).

===============  ================  ======  ===========  ==========================
Artefact         Metric            Paper   Reproduced   Note
===============  ================  ======  ===========  ==========================
Fig. 7, Sec. VI  pdc_st_90         1.22    1.2234 s
Fig. 7           pdc_errtot_90     0.0045  0.00453 m s
Fig. 7           nlpdc_st_90       0.95    0.9483 s
Fig. 7           nlpdc_errtot_90   0.0025  0.00254 m s
Fig. 8           pdc_st_max_15     1.81    1.800 s      ERRATA
Fig. 8           pdc_errconf_15    0.0030  0.00300
Fig. 8           nlpdc_st_max_15   0.98    0.949 s      not reproduced (ERRATA)
Fig. 8           nlpdc_errconf_15  0.0025  0.00254
Fig. 9           per-theta2 lists  plots   simulated    theta2 = 15..165 deg x 360
===============  ================  ======  ===========  ==========================

The Fig. 7 step runs are Drake diagrams (plant native, MultibodyPlant or FMU). The grid (22,320
runs of 3 s) is one batch of 360 directions per theta2 and method, integrated by the compiled
per-arm adaptive Dormand-Prince of :mod:`powerassist.diagrams.arm_batch` (same equations, tested
against the Drake systems; ``NlpdcConfig(engine="drake")`` runs each batch as one Drake ensemble
diagram instead). Settling times come from the continuous extension on a 1 ms grid, interpolated.
The batches are spread over the CPU cores with the sweep engine's executor.
``powerassist run nlpdc_dynamic [--quick]``.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from powerassist.core.results import Check, Results
from powerassist.core.study import Computed, RunOptions, Study, option

NAME = "nlpdc_dynamic"
TITLE = "NLPDC vs PDC in closed loop: settling time and position error"
ARTEFACTS = (
    "NLPDC paper Fig. 7 (step at theta = (0, 15 deg), theta_des = 90 deg: st, errtot; ERRATA 9)",
    "NLPDC paper Fig. 8 (theta_des = 0..359 deg at theta2 = 15 deg: st_max, errconf)",
    "NLPDC paper Fig. 9 (theta2 = 15..165 deg x theta_des = 0..359 deg, 11,160 runs per method)",
)


@dataclass(frozen=True)
class NlpdcConfig:
    dist: float = 0.01  # m, paper Sec. V
    theta2_deg: tuple = tuple(range(15, 166, 5))  # paper Sec. V
    theta_des_step_deg: float = 1.0  # paper Sec. V
    duration: float = 3.0  # s
    # The grid's integrator. "compiled": per-arm adaptive Dormand-Prince 5(4), numba
    # (diagrams/arm_batch.py), relative tolerances below (settling times within 0.05 ms of an
    # rtol = 1e-12 reference, measured; tests check 1 ms against a fixed-step reference).
    # "drake": one Drake ensemble diagram per theta2, RK3 at `accuracy` (slower; the cross-check).
    engine: str = "compiled"
    rtol_pdc: float = 1e-8
    rtol_nlpdc: float = 1e-7
    accuracy: float = 1e-6
    # the plant of the single (Fig. 7) runs: a kind of diagrams.plants.make_plant("arm", ...)
    # ("native", "multibody", "fmu", "fmu3", "cs" or an .fmu path)
    plant: str = option("native", "the plant of the Fig. 7 single runs (--plant)")

    @classmethod
    def quick(cls):
        return cls(theta2_deg=(15, 75, 135), theta_des_step_deg=10.0)


def sweep_case(args):
    """One case of the grid for :func:`~powerassist.core.sweep.run_sweep`: one theta2, all directions.

    ``args = (method, theta2_deg, step_deg, dist, duration, tol, engine)``; see
    :func:`~powerassist.diagrams.arm_closed_loop.settling_over_directions`.
    """
    from powerassist.diagrams.arm_closed_loop import settling_over_directions

    st, et = settling_over_directions(*args)
    return {"st": st.tolist(), "errtot": et.tolist()}


def _single(method, dist, duration, log=None, plant="native"):
    from powerassist.diagrams.arm_closed_loop import make_arm_diagram, simulate_arms
    from powerassist.diagrams.plants import make_plant
    from powerassist.systems.arm.arm_controllers import desired_positions
    from powerassist.systems.arm.arm_dynamics import Q, forward_kinematics

    q0 = np.radians([0.0, 15.0])
    Xd = desired_positions(q0, np.radians(90.0), dist)
    if log is not None:
        log.begin_run(f"fig7_{method}")  # topics /fig7_pdc/arm0/..., /fig7_nlpdc/arm0/...
    run = simulate_arms(
        make_arm_diagram(method, 1, plant=make_plant("arm", plant)), q0, Xd, duration, 1e-8, log=log
    )
    ts = np.arange(0.0, duration + 5e-4, 1e-3)
    X = forward_kinematics(run.states_at(ts)[:, 0, Q], run.params.lengths)
    return run, ts, X, Xd[0]


_SRC7 = "NLPDC paper Fig. 7, Sec. VI (ERRATA 9: the case is theta_des = 90 deg)"
_SRC8 = "NLPDC paper Fig. 8, Sec. VI"
#: NLPDC paper Fig. 7: (settling time s, errtot m s) of the step run.
FIG7 = {"pdc": (1.22, 0.0045), "nlpdc": (0.95, 0.0025)}


def checks(cfg: NlpdcConfig) -> dict[str, Check]:
    """The checks table: the only home of each document value (Fig. 8's need theta2 = 15)."""
    table = {}
    for m, (st_doc, et_doc) in FIG7.items():
        table[f"{m}_st_90"] = Check(st_doc, "abs", _SRC7, 5e-3, "s; the paper gives two decimals")
        table[f"{m}_errtot_90"] = Check(
            et_doc, "abs", _SRC7, 5e-5, "m s; the paper gives two significant digits"
        )
    for m in ("pdc", "nlpdc"):
        table[f"unsettled_runs_{m}"] = Check(
            0, "equal", "every run settles within the simulated 3 s", None, ""
        )
    if 15 in cfg.theta2_deg:
        table["pdc_st_max_15"] = Check(
            1.81, "report", _SRC8, None, "s; re-derived 1.800 (ERRATA), checked below"
        )
        table["pdc_st_max_15_vs_errata"] = Check(
            1.800,
            "abs",
            "ERRATA (re-derived; the paper's 1.81)",
            2e-3 if cfg.theta_des_step_deg <= 1 else 0.05,
            "s",
        )
        table["pdc_errconf_15"] = Check(0.0030, "abs", _SRC8, 5e-5, "m s")
        table["nlpdc_st_max_15"] = Check(
            0.98,
            "report",
            _SRC8,
            None,
            "s; not reproduced by any reading (ERRATA): NLPDC is exactly inertia-compensated PD, "
            "whose settling time is 0.949 s in every configuration",
        )
        table["nlpdc_st_max_15_vs_pd"] = Check(
            0.9483, "abs", "ERRATA: ideal PD with P = 39.5, D = 8.9 settles at 0.9483 s", 2e-3, "s"
        )
        table["nlpdc_errconf_15"] = Check(0.0025, "abs", _SRC8, 5e-5, "m s")
    table["nlpdc_st_max_all_configurations_spread"] = Check(
        0.01,
        "lt",
        "NLPDC paper Fig. 9: NLPDC's settling time is the same in every configuration",
        None,
        "s",
    )
    table["pdc_slower_than_nlpdc_everywhere"] = Check(
        True, "equal", "NLPDC paper Fig. 9 and conclusions", None, ""
    )
    return table


NOTES = [
    "F^v of eq. (19) meets the inertia compensation of Fig. 6 through the equivalent force "
    "F_eq = J^-T I J^-1 (F^v - Jdot qdot), whose direction is resolved and scaled by eq. (20) "
    "(ERRATA); resolving F^v itself does not reproduce Fig. 7.",
    "Muscle maxima are set far above what the 0.01 m steps need (the paper: 'big enough not to saturate').",
]


def step_runs(cfg: NlpdcConfig, log=None) -> tuple[dict, dict]:
    """Fig. 7: the two step runs (Drake diagrams on ``cfg.plant``): metrics and series."""
    from powerassist.diagrams.arm_closed_loop import settling

    metrics, series = {}, {}
    for m in FIG7:
        r, ts, X, Xd = _single(m, cfg.dist, cfg.duration, log, cfg.plant)
        st, et = settling(r, cfg.dist)
        metrics[f"{m}_st_90"] = float(st[0])
        metrics[f"{m}_errtot_90"] = float(et[0])
        series[f"step_{m}"] = {
            "time_s": ts,
            "x_m": X[:, 0],
            "y_m": X[:, 1],
            "err_m": np.hypot(Xd[0] - X[:, 0], Xd[1] - X[:, 1]),
        }
    return metrics, series


def grid(cfg: NlpdcConfig, options: RunOptions) -> dict:
    """Figs. 8-9: the grid through the sweep engine; ``(method, theta2) -> (st, errtot)``."""
    from powerassist.core.sweep import run_sweep

    cases = {
        f"{m}/theta2={t2}/step={cfg.theta_des_step_deg}/{cfg.engine}": (
            m,
            t2,
            cfg.theta_des_step_deg,
            cfg.dist,
            cfg.duration,
            cfg.accuracy if cfg.engine == "drake" else getattr(cfg, f"rtol_{m}"),
            cfg.engine,
        )
        for t2 in cfg.theta2_deg
        for m in ("pdc", "nlpdc")
    }
    work_dir = options.work_dir
    store = Path(work_dir) / "sweep.jsonl" if work_dir is not None else None
    if cfg.engine == "compiled":
        from powerassist.diagrams.arm_batch import warm_up

        warm_up()  # compile once here; forked workers inherit the compiled kernels
    res = run_sweep(
        sweep_case,
        cases,
        store=store,
        executor=options.executor,
        resume=options.resume,
        desc="NLPDC grid",
        context={"study": NAME, "config": cfg.__dict__},
    )
    return {
        (a[0], a[1]): (
            np.asarray(res[k]["st"], dtype=float),
            np.asarray(res[k]["errtot"], dtype=float),
        )
        for k, a in cases.items()
    }


def compute(cfg: NlpdcConfig, options: RunOptions) -> Computed:
    """The step runs, the theta2 = 15 deg sweep and the full grid.

    ``options.executor``, ``resume`` and ``work_dir`` go to
    :func:`powerassist.core.sweep.run_sweep` (the grid is stored in ``work_dir/sweep.jsonl``);
    ``options.log`` (an open McapLog) records the two step runs.
    """
    metrics, series = step_runs(cfg, options.log)
    grid_m, grid_s = grid_metrics(cfg, grid(cfg, options))
    metrics |= grid_m
    series |= grid_s
    if "pdc_st_max_15" in metrics:
        metrics["pdc_st_max_15_vs_errata"] = metrics["pdc_st_max_15"]
        metrics["nlpdc_st_max_15_vs_pd"] = metrics["nlpdc_st_max_15"]
    metrics["nlpdc_st_max_all_configurations_spread"] = float(np.ptp(metrics["st_max_nlpdc"]))
    metrics["pdc_slower_than_nlpdc_everywhere"] = bool(
        np.all(np.array(metrics["st_max_pdc"]) >= np.array(metrics["st_max_nlpdc"]))
    )
    params = {"config": cfg.__dict__, "units": "s, m, m s"}
    return Computed(metrics, series, params, list(NOTES))


def grid_metrics(cfg: NlpdcConfig, got: dict) -> tuple[dict, dict]:
    """Figs. 8-9 metrics and series of the grid :func:`grid` returned (``(method, theta2) -> (st, errtot)``)."""
    metrics, series = {}, {}
    th2 = list(cfg.theta2_deg)
    for m in ("pdc", "nlpdc"):
        metrics[f"st_max_{m}"] = [float(np.nanmax(got[(m, t)][0])) for t in th2]
        metrics[f"errconf_{m}"] = [float(np.nanmean(got[(m, t)][1])) for t in th2]
        metrics[f"unsettled_runs_{m}"] = int(sum(np.isnan(got[(m, t)][0]).sum() for t in th2))
        if 15 in th2:
            st15, et15 = got[(m, 15)]
            metrics[f"{m}_st_max_15"] = float(np.nanmax(st15))
            metrics[f"{m}_errconf_15"] = float(np.nanmean(et15))
            series[f"theta2_15_{m}"] = {
                "theta_des_deg": np.arange(0.0, 360.0, cfg.theta_des_step_deg),
                "st_s": st15,
                "errtot_m_s": et15,
            }
    metrics["theta2_deg"] = th2
    return metrics, series


def plot(results: Results, out_dir: Path) -> list[str]:
    from powerassist.core.plotting import pyplot, save

    plt = pyplot()

    out_dir = Path(out_dir)
    files = []
    fig, ax = plt.subplots(1, 2, figsize=(11, 4))
    for m, col in (("pdc", "tab:orange"), ("nlpdc", "tab:green")):
        s = results.series[f"step_{m}"]
        ax[0].plot(s["x_m"], s["y_m"], color=col, label=m.upper())
        ax[1].plot(
            s["time_s"],
            s["err_m"],
            color=col,
            label=f"{m.upper()}: st = {results.metrics[f'{m}_st_90']:.3f} s",
        )
    ax[1].axhline(0.02 * 0.01, color="k", lw=0.6, ls="--", label="2 % band")
    ax[0].set_xlabel("x [m]")
    ax[0].set_ylabel("y [m]")
    ax[0].set_aspect("equal", adjustable="datalim")
    ax[1].set_xlabel("time [s]")
    ax[1].set_ylabel("err [m]")
    ax[1].set_yscale("log")
    for a in ax:
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    fig.suptitle("NLPDC paper Fig. 7: step at θ = (0°, 15°), θ_des = 90°")
    fig.tight_layout()
    files.append(save(fig, out_dir, "fig7_step.png"))
    if "theta2_15_pdc" in results.series:
        fig, ax = plt.subplots(1, 2, figsize=(11, 4))
        for m, col in (("pdc", "tab:orange"), ("nlpdc", "tab:green")):
            s = results.series[f"theta2_15_{m}"]
            ax[0].plot(s["theta_des_deg"], s["st_s"], color=col, label=m.upper())
            ax[1].plot(s["theta_des_deg"], s["errtot_m_s"], color=col, label=m.upper())
        ax[0].set_ylabel("settling time [s]")
        ax[1].set_ylabel("errtot [m s]")
        for a in ax:
            a.set_xlabel("θ_des [deg]")
            a.grid(alpha=0.3)
            a.legend()
        fig.suptitle("NLPDC paper Fig. 8: θ2 = 15°")
        fig.tight_layout()
        files.append(save(fig, out_dir, "fig8_theta2_15.png"))
    th2 = results.metrics["theta2_deg"]
    fig, ax = plt.subplots(1, 2, figsize=(11, 4))
    for m, col in (("pdc", "tab:orange"), ("nlpdc", "tab:green")):
        ax[0].plot(th2, results.metrics[f"st_max_{m}"], "o-", color=col, label=m.upper())
        ax[1].plot(th2, results.metrics[f"errconf_{m}"], "o-", color=col, label=m.upper())
    ax[0].set_ylabel("max settling time [s]")
    ax[1].set_ylabel("errconf (23) [m s]")
    for a in ax:
        a.set_xlabel("θ2 [deg]")
        a.grid(alpha=0.3)
        a.legend()
    fig.suptitle("NLPDC paper Fig. 9: every configuration, 360 directions each")
    fig.tight_layout()
    files.append(save(fig, out_dir, "fig9_configurations.png"))
    return files


STUDY = Study(
    name=NAME,
    title=TITLE,
    artefacts=ARTEFACTS,
    config=NlpdcConfig,
    compute=compute,
    checks=checks,
    plot=plot,
    sweeps=True,
    logs=True,
)
run = STUDY.run  # run(config=None, quick=False, *, executor, resume, work_dir, log, plant)
