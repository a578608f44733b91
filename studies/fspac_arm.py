"""FSPAC on the bi-articularly actuated arm: the thesis' two halves in one loop.

The two-link arm of thesis ch. 5-6 (Tab. 6.1 geometry) with its six actuators and their limits,
encoders only, assisted by the generic FSPAC controller in task space
(:mod:`powerassist.diagrams.fspac_arm`): a joint-space disturbance observer, the hand force
estimated at the end effector through the Jacobian, a task-space model impedance, a constant
gain or a VD-TG on the end-effector speed, the joint command spread over the actuators by
NLPDC, the infinity norm, the 2-norm, or by the mono-articular actuators alone. A simulated
user, a spring-damper hand, pulls the end effector along a straight minimum-jerk path.

What it reports
---------------
- per case (gain law x distribution, and the unassisted arm): the hand effort
  ``int |F_hand|^2 dt``, the tracking error, the overshoot past the end point, the hand force
  estimated by the observer against the true one, and how long an actuator is saturated;
- a stability certificate: the loop linearised (``powerassist.open_loop``, the generic
  linearisation) at postures over the workspace and end-effector velocities, cut at the gain
  (a 2 x 2 loop: the gain acts on both task axes), through
  :func:`~powerassist.analysis.design.robust_gain_limit`: ``K_max`` for the gain ``K I``
  (the top of the stable range from 0) and the MIMO circle criterion's sector for a
  time-varying ``k(t) I``, the smallest over the grid and where each binds. The constant gain
  and the VD-TG's peak are certified when below ``K_max`` at rest (a frozen-gain
  certificate: the VD-TG varies slowly against the loop; the circle sector covers any
  variation);
- the certificate checked: at the binding point a gain 10 % above ``K_max`` grows in
  simulation and one 10 % below settles;
- the distributions compared: the largest assist force the actuators give in every direction
  (the worst direction, along the path's postures), at equal limits: NLPDC and the infinity
  norm give the hexagon's full force, the 2-norm less, the mono-articular actuators alone
  (the bi-articular pair removed) less again.

Documents -> this study
-----------------------
All with ``powerassist run fspac_arm [--quick]``; reproduced values of the full run
(2026-12-24); the quick run gives the same where it computes them.

=================================  =============================  ==========  =============  =========
document artefact                  metric                         document    reproduced     tolerance
=================================  =============================  ==========  =============  =========
thesis Tab. 6.1 (BiWi geometry)    links 112 mm, pulleys 44 mm    as given    as given       exact
thesis Sec. 6.4.1 (inf >= 2-norm)  infnorm_over_two_norm_min...   >= 1        1.040          1e-9
ERRATA (NLPDC = inf-norm F^m)      nlpdc_over_infnorm_min...      1           1.000          1e-9
thesis Sec. 3.1 (observer)         force_estimate_residual...     ~0          0.047          < 0.10
thesis Sec. 3.1 (steady state)     force_estimate_error_hold_rel  ~0          0.039          < 0.05
purpose of power assist            hand effort, assisted/unass.   < 1         0.22           --
ours: certificate at rest          k_max_at_rest_min_N_s_m        --          694.8 N s/m    --
ours: circle criterion at rest     circle_sector_at_rest_min...   --          340.9 N s/m    --
ours: K_max, postures x speeds     k_max_workspace_min_N_s_m      --          0 (moving)     --
ours: certificate not vacuous      probes at 1.1 / 0.9 K_max      grow/decay  x132 / x0.005  >2 / <0.5
ours: bi-articular pair            effort mono / NLPDC            --          1.93           --
=================================  =============================  ==========  =============  =========

Known deviation: the documents never combine FSPAC with the bi-articular arm, so every number
but the two resolver facts is ours, not a reproduction; the moving-arm (frozen-posture)
loops are reported, not certified (notes of the results).

Everything else is ours and marked so in :class:`~powerassist.diagrams.fspac_arm.
ArmFspacParameters` (masses, payload, damping, limits, FSPAC parameters, the hand, the path,
the saturation rule, the task-space FSPAC itself).

Run it with ``powerassist run fspac_arm [--quick] [--out DIR]``.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from powerassist.core.results import Check, Results, finite_or_none
from powerassist.core.study import Computed, RunOptions, Study
from powerassist.diagrams.fspac_arm import ArmFspacParameters

NAME = "fspac_arm"
TITLE = "FSPAC on the bi-articular arm: encoders only, hand force estimated, resolvers compared"
ARTEFACTS = (
    "thesis ch. 3 (FSPAC) on thesis ch. 5-6's arm (Tab. 6.1 geometry): a combination the "
    "documents do not make",
    "thesis Sec. 6.4.1 (infinity norm vs 2-norm maximum force)",
)

#: The gain laws compared.
LAWS = ("constant", "vdtg")


@dataclass(frozen=True)
class FspacArmConfig:
    """Parameters of the study (the arm's are :class:`ArmFspacParameters`)."""

    arm: ArmFspacParameters = field(default_factory=ArmFspacParameters)
    distributions: tuple[str, ...] = ("nlpdc", "infinity_norm", "two_norm", "mono")
    # the certificate's grid: joint angles (deg) and end-effector speeds (m/s) in 2 directions
    theta1_deg: tuple[float, ...] = (-40.0, 5.0, 50.0)
    theta2_deg: tuple[float, ...] = (40.0, 95.0, 150.0)
    speeds: tuple[float, ...] = (0.0, 0.05, 0.2)
    directions_deg: tuple[float, ...] = (0.0, 90.0)
    # the assist forces' direction grid (deg) and postures along the path
    force_directions: int = 360
    path_postures: int = 9
    # constant gains (N s/m) run with every distribution: the largest stable assist per
    # distribution (at the equal limits the actuators saturate at the higher ones)
    assist_gains: tuple[float, ...] = (20.0, 60.0, 150.0, 300.0)

    @classmethod
    def quick(cls) -> FspacArmConfig:
        """NLPDC only in simulation, a 2 x 2 posture grid at rest and at one speed."""
        return cls(
            distributions=("nlpdc",),
            theta1_deg=(-30.0, 30.0),
            theta2_deg=(60.0, 120.0),
            speeds=(0.0, 0.3),
            directions_deg=(45.0,),
            force_directions=72,
            path_postures=5,
            assist_gains=(),
        )


# --------------------------------------------------------------------------------------------
# Cases (top-level, picklable: run by the sweep engine)
# --------------------------------------------------------------------------------------------
def _simulate_case(args) -> dict:
    """One hand run: ``(params dict, law, distribution)`` -> its signals as lists."""
    from powerassist.diagrams.fspac_arm import make_fspac_arm_diagram, simulate_fspac_arm

    pdict, law, dist = args
    p = _params(pdict)
    d = make_fspac_arm_diagram(p, law, dist)
    s = simulate_fspac_arm(d, p.move_time + p.hold_time)
    return {k: np.asarray(v).tolist() for k, v in s.items()}


def _params(pdict: dict) -> ArmFspacParameters:
    from powerassist.systems.fspac.velocity_dependent_triangular_gain import VdtgParameters

    d = dict(pdict)
    d["vdtg"] = VdtgParameters(**d["vdtg"])
    for k in ("lengths", "start", "end"):
        d[k] = tuple(d[k])
    return ArmFspacParameters(**d)


_LOOP_DIAGRAMS: dict = {}


def loop_diagram(p: ArmFspacParameters):
    """The loop the certificate linearises: unit constant gain, 2-norm, no user, no limits."""
    from powerassist.diagrams.fspac_arm import make_fspac_arm_diagram

    key = repr(p)
    if key not in _LOOP_DIAGRAMS:  # one per parameter set and process (pydrake keeps systems)
        _LOOP_DIAGRAMS[key] = make_fspac_arm_diagram(
            p, 1.0, "two_norm", "none", saturate=False, log_period=None
        )
    return _LOOP_DIAGRAMS[key]


#: Held at the operating point: the posture the controller's M(q), J(q) see (frozen posture).
HOLD = tuple(
    ("controller/" + s, "position")
    for s in ("disturbance_observer", "task_map", "task_command", "drive")
)
#: Frozen in the plant's own dynamics: the joint angles (states 0 and 1).
FREEZE = (("plant", 0), ("plant", 1))
#: Where the certificate cuts the loop: the gain's input (the task-space velocity error), one
#: cut per task axis.
CUT = ["controller/error_join.u0", "controller/error_join.u1"]


def arm_open_loop(p: ArmFspacParameters, q, velocity):
    """``powerassist.open_loop`` of the arm's loop at joint angles ``q`` (rad) moving at the
    end-effector ``velocity`` (m/s, 2-vector); frozen posture (:data:`HOLD`, :data:`FREEZE`)."""
    from powerassist.analysis.loops import open_loop
    from powerassist.diagrams.fspac_arm import ArmModel
    from powerassist.systems.arm.arm_dynamics import bias_torque

    d = loop_diagram(p)
    arm = p.arm()
    model = ArmModel(arm)
    q = np.asarray(q, float)
    J = model.jacobian(q)
    qd = np.linalg.solve(J, np.asarray(velocity, float))

    def at(diagram, ctx):
        plant = diagram.GetSubsystemByName("plant")
        plant.set_arm_states(plant.GetMyMutableContextFromRoot(ctx), np.concatenate([q, qd]))
        # the external torque that keeps the motion steady against Coriolis and damping
        tau = bias_torque(q, qd, arm) + np.asarray(arm.joint_damping) * qd
        diagram.GetInputPort("external_joint_torque").FixValue(ctx, tau)
        ctl = diagram.GetSubsystemByName("controller")
        vel = ctl.GetSubsystemByName("velocity_estimator")
        vel.set_initial_position(vel.GetMyMutableContextFromRoot(ctx), q, qd)
        dob = ctl.GetSubsystemByName("disturbance_observer")
        dob.set_steady_state(dob.GetMyMutableContextFromRoot(ctx), q, qd, tau)

    return open_loop(d, CUT, operating_point=at, hold=HOLD, freeze_states=FREEZE)


def range_holding(ranges, k: float):
    """The range holding ``k`` (``None`` if ``k`` is unstable)."""
    for lo, hi in ranges:
        if lo <= k < hi or (lo == 0.0 and k == 0.0):
            return lo, hi
    return None


def _limits_row(lim) -> dict:
    """A :class:`~powerassist.analysis.design.LoopLimits` as JSON (``inf`` as None)."""

    def f(x):
        return float(x) if np.isfinite(x) else None

    return {
        "k_max": f(lim.k_max),
        "open_loop_stable": bool(lim.open_loop_stable),
        "circle_sector": f(lim.circle_sector),
        "circle_frequency": float(lim.circle_frequency),
        "ranges": [[float(lo), f(hi)] for lo, hi in lim.gain_ranges],
    }


def _limits_of(row: dict):
    from powerassist.analysis.design import LoopLimits

    def g(x):
        return np.inf if x is None else float(x)

    return LoopLimits(
        g(row["k_max"]),
        bool(row["open_loop_stable"]),
        g(row["circle_sector"]),
        float(row["circle_frequency"]),
        tuple((float(lo), g(hi)) for lo, hi in row["ranges"]),
    )


def _loop_case(args) -> dict:
    """The certificate at one posture: ``(params dict, q deg, [(speed, direction deg), ...])``.

    One case per posture, its velocities together: the loop diagram is built (and converted to
    AutoDiffXd) once per worker process, so the posture's loops share it. Each loop's limits
    come from :func:`powerassist.analysis.design.robust_gain_limit` (the 2 x 2 loop, gain
    ``K I``: ``K_max``, every stable range, the MIMO circle sector).
    """
    from powerassist.analysis.design import robust_gain_limit

    pdict, q_deg, velocities = args
    p = _params(pdict)
    q = np.radians(q_deg)

    def loop_of(sv):
        speed, direction = sv
        v = speed * np.array([np.cos(np.radians(direction)), np.sin(np.radians(direction))])
        return arm_open_loop(p, q, v)

    res = robust_gain_limit(loop_of, [tuple(sv) for sv in velocities])
    return {"limits": [_limits_row(lim) for lim in res.limits]}


def _probe_case(args) -> dict:
    """The free arm at ``q`` with a constant gain ``K``, from a small velocity: growth ratio."""
    from pydrake.systems.analysis import ResetIntegratorFromFlags, Simulator

    from powerassist.diagrams.fspac_arm import make_fspac_arm_diagram
    from powerassist.systems.fspac.fspac_controller import set_initial_position

    pdict, q_deg, gain, seconds = args
    p = _params(pdict)
    d = make_fspac_arm_diagram(p, float(gain), "two_norm", "none", saturate=False, log_period=None)
    sim = Simulator(d)
    ctx = sim.get_mutable_context()
    q = np.radians(q_deg)
    qd = np.array([0.02, -0.02])  # rad/s: the perturbation (ours)
    plant = d.GetSubsystemByName("plant")
    plant.set_arm_states(plant.GetMyMutableContextFromRoot(ctx), np.concatenate([q, qd]))
    d.GetInputPort("external_joint_torque").FixValue(ctx, [0.0, 0.0])
    set_initial_position(d.GetSubsystemByName("controller"), ctx, q, qd)
    ResetIntegratorFromFlags(sim, "runge_kutta2", p.sample_period)
    sim.Initialize()
    w = []
    n = round(seconds / p.sample_period)
    for k in range(1, n + 1):
        sim.AdvanceTo(k * p.sample_period)
        w.append(plant.GetOutputPort("state").Eval(plant.GetMyContextFromRoot(ctx))[2:].copy())
    w = np.asarray(w)
    # the fast part of the joint velocity (minus a 21-sample moving mean), first vs last 50 ms
    k = np.ones(21) / 21
    fast = np.stack([w[10:-10, i] - np.convolve(w[:, i], k, mode="valid") for i in range(2)], 1)
    first = float(np.max(np.abs(fast[:50])))
    last = float(np.max(np.abs(fast[-50:])))
    return {"first": first, "last": last, "ratio": last / first if first > 0 else None}


# --------------------------------------------------------------------------------------------
# Metrics of a run
# --------------------------------------------------------------------------------------------
def run_metrics(s: dict, p: ArmFspacParameters) -> dict:
    """Hand effort, tracking, overshoot, force estimate and saturation of one hand run."""
    t = np.asarray(s["time"])
    F = np.asarray(s["hand_force"])
    Fh = np.asarray(s["user_force_estimate"])
    x = np.asarray(s["end_effector_position"])
    ref = np.asarray(s["reference_position"])
    tau = np.asarray(s["actuator_torque"])
    err = np.linalg.norm(x - ref, axis=1)
    a, b = np.asarray(p.start), np.asarray(p.end)
    u = (b - a) / np.linalg.norm(b - a)
    overshoot = float(max(0.0, np.max((x - b) @ u)))
    # the observer is a first-order filter of the true force (time constant T0): compare its
    # estimate with the true force passed through the same filter, so the lag by design is
    # not counted as an error; what is left is model error, velocity estimation, Coriolis
    T0, Ts = p.observer_time_constant, p.sample_period
    a_f = np.exp(-Ts / T0)
    Ff = np.zeros_like(F)
    for k in range(1, len(F)):
        Ff[k] = a_f * Ff[k - 1] + (1 - a_f) * F[k - 1]
    peak = float(np.max(np.linalg.norm(F, axis=1)))
    resid = np.linalg.norm(Fh - Ff, axis=1)
    raw = np.linalg.norm(Fh - F, axis=1)
    moving = t <= p.move_time
    util = np.max(np.abs(tau), axis=1) / p.tau_max
    hold = t >= t[-1] - 0.1
    return {
        "hand_effort_N2s": float(np.trapezoid(np.sum(F**2, axis=1), t)),
        "hand_force_peak_N": peak,
        "tracking_error_max_m": float(err.max()),
        "tracking_error_rms_m": float(np.sqrt(np.mean(err**2))),
        "final_error_m": float(err[-1]),
        "overshoot_m": overshoot,
        "force_estimate_error_rms_N": float(np.sqrt(np.mean(raw[moving] ** 2))),
        "force_estimate_residual_max_rel": float(np.max(resid[moving]) / peak)
        if peak > 0
        else None,
        "force_estimate_error_hold_N": float(np.max(raw[hold])),
        "force_estimate_error_hold_rel": float(np.max(raw[hold]) / peak) if peak > 0 else None,
        "hand_force_hold_N": float(np.max(np.linalg.norm(F[hold], axis=1))),
        "saturated_fraction": float(np.mean(util >= 1.0 - 1e-9)),
        "utilisation_max": float(util.max()),
    }


def assist_forces(p: ArmFspacParameters, n_dir: int, n_post: int) -> dict:
    """The largest end-effector force each distribution gives, in the worst direction (N)."""
    from powerassist.systems.arm.arm_kinematics import inverse_kinematics, joint_torque_direction
    from powerassist.systems.redundancy import resolution as rr

    theta = np.linspace(0, 2 * np.pi, n_dir, endpoint=False)
    lim = p.limits()
    out = {m: [] for m in ("nlpdc", "infinity_norm", "two_norm", "mono")}
    for s in np.linspace(0.0, 1.0, n_post):
        X = (1 - s) * np.asarray(p.start) + s * np.asarray(p.end)
        q = np.asarray(inverse_kinematics(X, p.lengths, 1.0), float)
        for m in ("nlpdc", "infinity_norm", "two_norm"):
            out[m].append(float(np.min(rr.max_force(m, theta, q, lim, p.lengths).magnitude)))
        b = joint_torque_direction(theta, q, p.lengths)  # T = F b; mono: |T_i| <= tau_max
        out["mono"].append(float(np.min(p.tau_max / np.max(np.abs(b), axis=1))))
    return {m: np.asarray(v) for m, v in out.items()}


# --------------------------------------------------------------------------------------------
# The study
# --------------------------------------------------------------------------------------------
CHECKS: dict[str, Check] = {
    "force_estimate_residual_max_rel_constant_nlpdc": Check(
        0.10,
        "lt",
        "thesis Sec. 3.1 (the observer estimates the external force; here through J^-T)",
        None,
        "max over the motion of |F_hat - F_lag| / max |F|, F_lag the true hand force through the "
        "observer's own first-order filter (its designed lag); the rest is velocity estimation "
        "(2 ms filter, one-sample delay) and Coriolis terms. 10 %: ours",
    ),
    "force_estimate_error_hold_rel_constant_nlpdc": Check(
        0.05,
        "lt",
        "thesis Sec. 3.1 (steady state: the estimate is the external force)",
        None,
        "max |F_hat - F| over the last 0.1 s of the hold (the arm settling at the end point) "
        "over the run's peak |F|; the hand's force has itself decayed there "
        "(hand_force_hold_N), so this says the estimate has no bias at rest. 5 %: ours",
    ),
    "assisted_effort_below_unassisted_constant": Check(
        True, "equal", "the purpose of power assist", None, "constant gain, NLPDC"
    ),
    "certificate_binds_gain_above_fails": Check(
        2.0,
        "ge",
        "design requirement: a non-vacuous certificate",
        None,
        "growth of the fast joint-velocity oscillation over the run at 1.1 K_max at the binding "
        "posture (no actuator limits): > 2 means it grows",
    ),
    "certificate_binds_gain_below_settles": Check(
        0.5,
        "lt",
        "design requirement: a non-vacuous certificate",
        None,
        "the same at 0.9 K_max: < 0.5 means it decays",
    ),
    "constant_gain_certified_at_rest": Check(
        True, "equal", "ours: the design's gain is below K_max over the postures at rest", None
    ),
    "vdtg_peak_certified_at_rest": Check(
        True, "equal", "ours: the VD-TG's peak below K_max over the postures at rest", None
    ),
    "constant_gain_stable_moving_fraction": Check(
        None,
        "report",
        "ours: frozen-posture loops of the moving arm",
        None,
        "the share of moving (posture, velocity) points where the constant gain lies in a "
        "stable range; see the notes: the frozen-posture model of the moving arm is at its "
        "limit, so this is reported, not certified",
    ),
    "infnorm_over_two_norm_min_force_ratio": Check(
        1.0 - 1e-9,
        "ge",
        "thesis Sec. 6.4.1: the infinity norm's maximum force is never below the 2-norm's",
        None,
        "worst direction along the path's postures",
    ),
    "nlpdc_over_infnorm_min_force_ratio": Check(
        1.0,
        "abs",
        "ERRATA: LP, infinity norm and NLPDC give the same maximum force",
        1e-9,
        "worst direction along the path's postures",
    ),
    "biarticular_gain_over_mono_min_force_ratio": Check(
        None, "report", "thesis ch. 5-6 (what the bi-articular pair adds), at equal limits"
    ),
    "k_max_at_rest_min_N_s_m": Check(
        None, "report", "ours: the certificate over the postures at rest (N s/m)"
    ),
    "circle_sector_at_rest_min_N_s_m": Check(
        None,
        "report",
        "ours: the MIMO circle criterion over the postures at rest (N s/m)",
        None,
        "robust_gain_limit: -1 / min_w lambda_min((L + L^H)/2), the largest time-varying "
        "k(t) I certified at every posture at rest (frozen posture)",
    ),
    "k_max_workspace_min_N_s_m": Check(
        None,
        "report",
        "ours: K_max over every posture and speed (N s/m)",
        None,
        "robust_gain_limit over the whole grid; the moving points are frozen-posture loops "
        "(see the notes), so reported, not certified",
    ),
}


def compute(cfg: FspacArmConfig, options: RunOptions) -> Computed:
    """Simulate the cases, certify the loop, compare the distributions (pure: returns data)."""
    from powerassist.core.sweep import run_sweep

    p = cfg.arm
    pdict = asdict(p)
    t0 = time.perf_counter()
    sims = {f"sim/{law}/{dist}": (pdict, law, dist) for law in LAWS for dist in cfg.distributions}
    sims["sim/unassisted/nlpdc"] = (pdict, 0.0, "nlpdc")
    for g in cfg.assist_gains:
        for dist in cfg.distributions:
            sims[f"sim/K{g:g}/{dist}"] = (pdict, float(g), dist)
    velocities = [
        (sp, dr) for sp in cfg.speeds for dr in (cfg.directions_deg if sp > 0 else (0.0,))
    ]
    postures = [(t1, t2) for t1 in cfg.theta1_deg for t2 in cfg.theta2_deg]
    points = [(t1, t2, sp, dr) for t1, t2 in postures for sp, dr in velocities]
    loops = {f"loop/{t1:g}/{t2:g}": (pdict, (t1, t2), velocities) for t1, t2 in postures}
    cases = {**sims, **loops}
    store = Path(options.work_dir) / "sweep.jsonl" if options.work_dir is not None else None
    context = {"study": NAME, "config": finite_or_none(asdict(cfg))}
    res = run_sweep(
        _case,
        {k: (k.split("/")[0], a) for k, a in cases.items()},
        store=store,
        executor=options.executor,
        resume=options.resume,
        desc="FSPAC arm cases",
        context=context,
    )
    metrics: dict = {}
    series: dict = {}
    per = {}
    for key in sims:
        s = {k: np.asarray(v) for k, v in res[key].items()}
        m = run_metrics(s, p)
        _, law, dist = key.split("/")
        per[(law, dist)] = m
        for name, value in m.items():
            metrics[f"{name}_{law}_{dist}"] = value
        series[f"run_{law}_{dist}"] = {
            "time_s": s["time"],
            "x_m": s["end_effector_position"][:, 0],
            "y_m": s["end_effector_position"][:, 1],
            "x_ref_m": s["reference_position"][:, 0],
            "y_ref_m": s["reference_position"][:, 1],
            "F_hand_x_N": s["hand_force"][:, 0],
            "F_hand_y_N": s["hand_force"][:, 1],
            "F_est_x_N": s["user_force_estimate"][:, 0],
            "F_est_y_N": s["user_force_estimate"][:, 1],
            "feedback_gain_N_s_m": s["feedback_gain"][:, 0],
            "utilisation": np.max(np.abs(s["actuator_torque"]), axis=1) / p.tau_max,
        }
    # the largest stable assist per distribution: the largest gain of the sweep whose run
    # settles at the end point (final error < 2 mm, the hand's force at the end < 10 % of its
    # peak; ours), and the largest that never saturates an actuator
    for dist in cfg.distributions if cfg.assist_gains else ():
        settled, unsat = [], []
        for g in cfg.assist_gains:
            m = per[(f"K{g:g}", dist)]
            if m["final_error_m"] < 2e-3 and m["hand_force_hold_N"] < 0.1 * m["hand_force_peak_N"]:
                settled.append(g)
            if m["saturated_fraction"] == 0.0:
                unsat.append(g)
        metrics[f"largest_settled_assist_gain_N_s_m_{dist}"] = max(settled) if settled else 0.0
        metrics[f"largest_unsaturated_assist_gain_N_s_m_{dist}"] = max(unsat) if unsat else 0.0
    # what the distributions change at the design's gains: the hand effort, against NLPDC's
    for law in LAWS:
        ref = per[(law, "nlpdc")]["hand_effort_N2s"]
        for dist in cfg.distributions:
            if dist != "nlpdc":
                metrics[f"hand_effort_over_nlpdc_{law}_{dist}"] = (
                    per[(law, dist)]["hand_effort_N2s"] / ref
                )
    un = per[("unassisted", "nlpdc")]["hand_effort_N2s"]
    metrics["assisted_effort_below_unassisted_constant"] = bool(
        per[("constant", "nlpdc")]["hand_effort_N2s"] < un
    )
    metrics["assisted_effort_below_unassisted_vdtg"] = bool(
        per[("vdtg", "nlpdc")]["hand_effort_N2s"] < un
    )
    # the certificate: at each point the stable gain ranges; the design's gain (constant, or
    # the VD-TG's value at that speed) must lie in one; K_max = the top of the range holding it.
    # Each point's LoopLimits were computed by robust_gain_limit in the sweep's loop cases;
    # here robust_gain_limit takes them from its cache (no loop is linearised again) and gives
    # the limits over the set: at rest, and over every posture and speed.
    from powerassist.analysis.design import robust_gain_limit
    from powerassist.systems.fspac.multi_dof import speed_gain

    cache = dict(
        zip(
            [tuple(pt) for pt in points],
            [_limits_of(row) for key in loops for row in res[key]["limits"]],
            strict=True,
        )
    )

    def not_swept(pt):
        raise RuntimeError(f"fspac_arm: no loop limits for {pt} from the sweep")

    rest = [pt for pt in points if pt[2] == 0.0]
    at_rest = robust_gain_limit(not_swept, rest, cache=cache)
    overall = robust_gain_limit(not_swept, points, cache=cache)
    point_ranges = [list(cache[pt].gain_ranges) for pt in points]

    top, inside, vd_in = [], [], []
    for r, pt in zip(point_ranges, points, strict=True):
        hold = range_holding(r, p.constant_gain)
        inside.append(hold is not None)
        top.append(hold[1] if hold is not None else 0.0)
        g = float(speed_gain(pt[2], p.vdtg))
        vd_in.append(range_holding(r, g) is not None)
    # K_max at rest: the top of the stable range from 0 (LoopLimits.k_max), the smallest over
    # the postures where robust_gain_limit says it binds
    k_rest = [lim.k_max for lim in at_rest.limits]
    j = at_rest.worst_k_max
    top = np.asarray(top)
    moving = np.array([pt[2] > 0 for pt in points])
    metrics["k_max_at_rest_min_N_s_m"] = float(k_rest[j])
    metrics["k_max_at_rest_max_N_s_m"] = float(np.max(k_rest))
    metrics["k_max_at_rest_binding_theta_deg"] = [rest[j][0], rest[j][1]]
    metrics["constant_gain_certified_at_rest"] = bool(p.constant_gain < k_rest[j])
    metrics["vdtg_peak_certified_at_rest"] = bool(p.vdtg.vg_max < k_rest[j])
    if moving.any():
        i = int(np.argmin(np.where(moving, top, np.inf)))
        bind = points[i]
        metrics["k_max_moving_min_N_s_m"] = float(top[i])
        metrics["k_max_moving_binding_point"] = {
            "theta_deg": [bind[0], bind[1]],
            "speed_m_s": bind[2],
            "direction_deg": bind[3],
        }
        metrics["constant_gain_stable_moving_fraction"] = float(np.mean(np.asarray(inside)[moving]))
        metrics["vdtg_stable_moving_fraction"] = float(np.mean(np.asarray(vd_in)[moving]))
    metrics["certificate_points"] = len(points)
    # robust_gain_limit over the whole grid (postures x speeds): K_max of the gain K I and the
    # MIMO circle criterion's sector (any time-varying k(t) I in [0, sector)), where they bind
    metrics["circle_sector_at_rest_min_N_s_m"] = at_rest.sector
    metrics["circle_sector_at_rest_binding_theta_deg"] = list(rest[at_rest.worst_sector][:2])
    metrics["circle_sector_at_rest_frequency_rad_s"] = at_rest.limits[
        at_rest.worst_sector
    ].circle_frequency
    metrics["vdtg_peak_circle_certified_at_rest"] = bool(p.vdtg.vg_max < at_rest.sector)

    def where(pt):
        return {"theta_deg": [pt[0], pt[1]], "speed_m_s": pt[2], "direction_deg": pt[3]}

    metrics["k_max_workspace_min_N_s_m"] = overall.k_max
    metrics["k_max_workspace_binding_point"] = where(points[overall.worst_k_max])
    metrics["circle_sector_workspace_min_N_s_m"] = overall.sector
    metrics["circle_sector_workspace_binding_point"] = where(points[overall.worst_sector])
    series["certificate"] = {
        "theta1_deg": np.array([pt[0] for pt in points]),
        "theta2_deg": np.array([pt[1] for pt in points]),
        "speed_m_s": np.array([pt[2] for pt in points]),
        "direction_deg": np.array([pt[3] for pt in points]),
        "k_max_N_s_m": np.where(np.isfinite(top), top, -1.0),  # -1: none up to 1e6
        "lower_limit_N_s_m": np.array([r[0][0] if r else -1.0 for r in point_ranges]),
    }
    # the certificate is not vacuous: above it the loop grows in simulation
    # (at rest, at the posture where K_max at rest binds: the probe starts from rest)
    k_probe, q_probe = float(k_rest[j]), (rest[j][0], rest[j][1])
    probes = {f"probe/{f:g}": ("probe", (pdict, q_probe, f * k_probe, 0.4)) for f in (0.9, 1.1)}
    pr = run_sweep(
        _case,
        probes,
        store=None,
        executor=options.executor,
        desc="FSPAC arm certificate probes",
        context=context,
    )
    metrics["certificate_binds_gain_below_settles"] = pr["probe/0.9"]["ratio"]
    metrics["certificate_binds_gain_above_fails"] = pr["probe/1.1"]["ratio"]
    # the distributions: the largest assist force in the worst direction
    forces = assist_forces(p, cfg.force_directions, cfg.path_postures)
    for m, v in forces.items():
        metrics[f"assist_force_worst_direction_min_N_{m}"] = float(v.min())
    metrics["infnorm_over_two_norm_min_force_ratio"] = float(
        np.min(forces["infinity_norm"] / forces["two_norm"])
    )
    metrics["nlpdc_over_infnorm_min_force_ratio"] = float(
        np.min(forces["nlpdc"] / forces["infinity_norm"])
    )
    metrics["biarticular_gain_over_mono_min_force_ratio"] = float(
        np.min(forces["infinity_norm"] / forces["mono"])
    )
    series["assist_forces"] = {
        "path_fraction": np.linspace(0.0, 1.0, cfg.path_postures),
        **{f"F_min_{m}_N": v for m, v in forces.items()},
    }
    top_force = max(float(v.min()) for v in forces.values())
    # the distributions whose worst-direction force is the largest, to round-off (NLPDC and
    # the infinity norm tie: the same maximum force, ERRATA)
    metrics["largest_assist_distribution"] = ", ".join(
        m for m, v in forces.items() if float(v.min()) >= top_force * (1 - 1e-9)
    )
    metrics["seconds"] = time.perf_counter() - t0
    notes = [
        "Every parameter but the link lengths and pulleys (thesis Tab. 6.1) is ours: masses, "
        "payload, damping, actuator limits, FSPAC parameters, the hand and its path "
        "(ArmFspacParameters).",
        "Inside the actuator limits every distribution realises the joint command exactly, so "
        "the loop and its certificate do not depend on it; the certificate is computed with "
        "the 2-norm (which converts to AutoDiffXd). The distributions differ in the assist "
        "they can give before saturating (assist_force_worst_direction_min_N_*).",
        f"At rest, K_max over {len(rest)} postures is {metrics['k_max_at_rest_min_N_s_m']:.4g} "
        f"to {metrics['k_max_at_rest_max_N_s_m']:.4g} N s/m: the one-sample delay and the model "
        "impedance set it, the posture hardly (the observer's model is the arm's own, ours). "
        f"The constant gain {p.constant_gain:g} and the VD-TG peak {p.vdtg.vg_max:g} N s/m lie "
        f"{metrics['k_max_at_rest_min_N_s_m'] / max(p.constant_gain, p.vdtg.vg_max):.3g}x below; "
        "1.1 K_max grows in simulation, 0.9 K_max settles (the probes). The circle criterion "
        "(robust_gain_limit's MIMO sector, any time-varying k(t) I) certifies up to "
        f"{metrics['circle_sector_at_rest_min_N_s_m']:.4g} N s/m at rest, binding at theta = "
        f"{tuple(metrics['circle_sector_at_rest_binding_theta_deg'])} deg near "
        f"{metrics['circle_sector_at_rest_frequency_rad_s']:.3g} rad/s.",
        "Moving, some frozen-posture loops (the free arm, no hand) are unstable or stable only "
        "for small gains (e.g. [0, 2.1) N s/m at theta = (-30, 60) deg moving along x at "
        "0.05 m/s): the linearised Coriolis terms grow at about speed / link length, as fast "
        "as the posture itself changes, so the frozen-posture model is at its limit there and "
        "is not taken as a certificate. Simulation does not bear it out: with the hand pulling "
        "from theta = (-30, 60) deg along -x (peak 0.11 m/s) and +x (0.04 m/s), K = 20 N s/m "
        "tracks to 1 mm and settles (measured 2026-12-24), where the frozen-posture loop "
        "allows K < 2.1 only (constant_gain_stable_moving_fraction).",
        "The certificate goes through powerassist.analysis.design.robust_gain_limit on the "
        "loops powerassist.open_loop gives: the gain acts on both task axes (a 2 x 2 loop, "
        "u = -K I y), so K_max is the top of the stable range from 0 of the MIMO closed-loop "
        "spectrum (every range is kept: loops.stable_gain_ranges) and the circle sector is "
        "-1 / min_w lambda_min((L + L^H)/2), the multivariable circle criterion for a "
        "time-varying k(t) I in [0, sector) (Khalil Thm. 7.1). Over the moving points it "
        "carries the frozen-posture caveat below (k_max_workspace_*, circle_sector_workspace_*: "
        "reported).",
        "The certificate is a frozen-gain, frozen-posture one: the VD-TG and the posture vary "
        "slowly against the loop's modes. Saturation is outside it.",
    ]
    if "hand_effort_over_nlpdc_constant_mono" in metrics:
        notes.append(
            "At equal actuator limits and the design's constant gain, the hand's effort is "
            f"{metrics.get('hand_effort_over_nlpdc_constant_infinity_norm', float('nan')):.3g}x "
            "NLPDC's with the infinity norm, "
            f"{metrics.get('hand_effort_over_nlpdc_constant_two_norm', float('nan')):.3g}x with "
            f"the 2-norm and {metrics['hand_effort_over_nlpdc_constant_mono']:.3g}x with the "
            "mono-articular actuators alone: what the bi-articular pair adds, once the assist "
            "saturates the actuators."
        )
    params = finite_or_none(asdict(cfg))
    params["units"] = {
        "lengths": "m",
        "tau_max": "N m",
        "gains": "N s/m",
        "speeds": "m/s",
        "angles": "deg (names say _deg)",
    }
    # inf (no upper gain limit up to the scan's 1e6) is reported as None
    return Computed(finite_or_none(metrics), series, params, notes)


def _case(args):
    kind, a = args
    return {"sim": _simulate_case, "loop": _loop_case, "probe": _probe_case}[kind](a)


# --------------------------------------------------------------------------------------------
# Figures (read results only)
# --------------------------------------------------------------------------------------------
def plot(results: Results, out_dir: Path) -> list[str]:
    """Paths and forces per case, the certificate over the grid, the assist forces."""
    from powerassist.core.plotting import pyplot, save

    plt = pyplot()
    out_dir = Path(out_dir)
    files = []
    runs = sorted(k for k in results.series if k.startswith("run_"))
    fig, ax = plt.subplots(1, 3, figsize=(15, 4.5))
    for k in runs:
        s = results.series[k]
        label = k[4:]
        ax[0].plot(s["x_m"], s["y_m"], label=label)
        ax[1].plot(s["time_s"], np.hypot(s["F_hand_x_N"], s["F_hand_y_N"]), label=label)
        ax[2].plot(s["time_s"], s["utilisation"], label=label)
    if runs:
        s = results.series[runs[0]]
        ax[0].plot(s["x_ref_m"], s["y_ref_m"], "k--", lw=1, label="reference")
    ax[0].set(xlabel="x [m]", ylabel="y [m]", title="end-effector path", aspect="equal")
    ax[1].set(xlabel="t [s]", ylabel="|F_hand| [N]", title="hand force")
    ax[2].set(xlabel="t [s]", ylabel="max |tau_i| / tau_max", title="actuator utilisation")
    ax[1].legend(fontsize=7)
    fig.tight_layout()
    files.append(save(fig, out_dir, "fspac_arm_runs.png"))

    key = "run_constant_nlpdc"
    if key in results.series:
        s = results.series[key]
        fig, ax = plt.subplots(figsize=(7, 4))
        for c, col in (("x", "tab:blue"), ("y", "tab:red")):
            ax.plot(s["time_s"], s[f"F_hand_{c}_N"], color=col, label=f"F_{c} true")
            ax.plot(s["time_s"], s[f"F_est_{c}_N"], "--", color=col, label=f"F_{c} estimated")
        ax.set(xlabel="t [s]", ylabel="N", title="hand force: true vs observer (constant, NLPDC)")
        ax.legend(fontsize=8)
        fig.tight_layout()
        files.append(save(fig, out_dir, "fspac_arm_force_estimate.png"))

    c = results.series.get("certificate")
    if c is not None:
        fig, ax = plt.subplots(figsize=(7, 4.5))
        k = np.asarray(c["k_max_N_s_m"], float)
        sc = ax.scatter(
            c["theta2_deg"],
            c["theta1_deg"] + 2 * c["speed_m_s"],
            c=np.log10(np.where(k > 0, k, np.nan)),
            cmap="viridis",
        )
        fig.colorbar(sc, ax=ax, label="log10 K_max [N s/m]")
        ax.set(
            xlabel="theta2 [deg]",
            ylabel="theta1 [deg] (+2 x speed [m/s] offset)",
            title="certificate: K_max over postures and speeds",
        )
        fig.tight_layout()
        files.append(save(fig, out_dir, "fspac_arm_certificate.png"))

    f = results.series.get("assist_forces")
    if f is not None:
        fig, ax = plt.subplots(figsize=(7, 4))
        for m in ("nlpdc", "infinity_norm", "two_norm", "mono"):
            if f"F_min_{m}_N" in f:
                ax.plot(f["path_fraction"], f[f"F_min_{m}_N"], "o-", label=m)
        ax.set(
            xlabel="fraction of the path",
            ylabel="N",
            title="largest assist force in the worst direction (equal limits)",
        )
        ax.legend()
        fig.tight_layout()
        files.append(save(fig, out_dir, "fspac_arm_assist_forces.png"))
    return files


STUDY = Study(
    name=NAME,
    title=TITLE,
    artefacts=ARTEFACTS,
    config=FspacArmConfig,
    compute=compute,
    checks=CHECKS,
    plot=plot,
    sweeps=True,
)
run = STUDY.run  # run(config=None, quick=False, *, executor, resume, work_dir)
