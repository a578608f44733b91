"""A systematic, robustly certified VD-TG, tested by Monte Carlo over mismatched plants (issue #11).

The thesis designs the VD-TG by rules of thumb (Sec. 3.2) and ends (Sec. 7.2) asking for "a more
systematic approach to design the VD-TG". Its strongest claim (Sec. 4.3.2, "Higher robustness")
is that the VD-TG stayed stable under the nominal-model mismatch that humidity and temperature
caused, while the constant gain needed its nominal model re-tuned. Per apparatus this study

1. takes the uncertainty set of :class:`powerassist.analysis.design.UncertaintySet` (inertia
   ratio ``J/J_n``, friction scale, the amplifier's force lag, extra delay: each an assumption
   with its physical reason, documented there);
2. designs ``(v1, v2, v3, VGmax)`` with :func:`~powerassist.analysis.design.design_vdtg`: ``v1``
   from the friction model, ``v3`` from a door kinetic-energy limit, ``VGmax`` the largest
   certified by the circle criterion on every plant of a grid with a gain margin, ``v2`` the
   least user effort (hand force squared over a push and a pull, simulated by the compiled
   ensemble :mod:`powerassist.diagrams.door_ensemble`);
3. certifies four gain laws on the grid: the thesis' constant gain, its VD-TG (Tabs. 4.4, 4.6),
   the designed VD-TG, and the designed shape with ``VGmax`` above the certified bound;
4. simulates every law on ``mc_plants`` plants drawn from the set, non-linearly (friction with
   Stribeck, encoder quantisation, delay, force limit), with the weight input and the hand input,
   through the sweep engine, and classifies each run (:func:`door_ensemble.classify`);
5. compares: the certificate is never violated by the simulations; the law above the bound makes
   some plants fail (the certificate is not vacuous); how conservative the certificate is; and
   whether the VD-TG is stable over a larger mismatch region than the constant gain.

Run it with ``powerassist run vdtg_design [--quick] [--out DIR]``.
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from powerassist.core.parallel import Background
from powerassist.core.results import Check, Results, finite_or_none
from powerassist.core.study import Computed, RunOptions, Study

NAME = "vdtg_design"
TITLE = "VD-TG: systematic design, robust certificate and Monte Carlo over mismatched plants"
ARTEFACTS = (
    "thesis Sec. 7.2 (future work: a systematic VD-TG design) and Sec. 3.2 (its rules of thumb)",
    "thesis Sec. 4.3.2 ('Higher robustness': the VD-TG against the constant gain under mismatch)",
    "thesis Tabs. 4.4 and 4.6 (the hand-tuned VD-TG parameters), Secs. 4.2.1-4.2.2 (the P gains)",
)

APPARATUS = ("low", "high")
#: The gain laws certified and simulated, in the order of the figures.
LAWS = ("constant", "thesis_vdtg", "designed_vdtg", "above_certified")
LAW_LABELS = {
    "constant": "constant gain (thesis P)",
    "thesis_vdtg": "thesis VD-TG (Tabs. 4.4/4.6)",
    "designed_vdtg": "designed VD-TG",
    "above_certified": "designed shape, VGmax above the bound",
}
USERS = ("weight", "hand")
#: A run's outcome, worst first (:data:`powerassist.diagrams.door_ensemble.OUTCOMES`).
FAILURES = ("diverging", "oscillating")


@dataclass(frozen=True)
class VdtgDesignConfig:
    """Parameters of the study (gains N m s/rad, velocities rad/s, times s)."""

    margin: float = 2.0  # gain factor of the certificate (6 dB)
    # axes of the UncertaintySet fixed to one value (None: its stated default ranges)
    fixed_axes: dict | None = None
    grid: dict = field(
        default_factory=lambda: {"inertia_ratio": 3, "friction_scale": 3, "drive_time_constant": 2}
    )  # points per continuous axis of the certificate's plant grid (x 2 delays, x 3 angles)
    n_velocities: int = 2  # operating velocities per plant: v1 and v3 (the bound sits at v1)
    mc_plants: int = 2000  # plants drawn from the set per apparatus (each law, both inputs)
    over_plants: int = 500  # of them, simulated with the law above the certified bound
    duration: float = 3.0  # s simulated per run
    chunk: int = 500  # runs per sweep case
    seed: int = 11  # of the plants drawn
    hand_start_angle_deg: float = 50.0  # the hand runs start here (as the fspac_door study)
    n_v2: int = 6  # v2 candidates of the design
    # VGmax as multiples of the margin-free bound, simulated on the grid's worst plants; twice
    # the smallest that fails is the 'above_certified' law of the Monte Carlo
    probe_factors: tuple = (1.0, 1.25, 1.5, 2.0, 3.0, 4.0, 6.0, 8.0, 12.0, 16.0, 24.0, 32.0)
    probe_plants: int = 6  # worst plants of the grid probed with those VGmax
    # the thesis' claim at equal peak gain: constant K = g and the designed VD-TG shape with
    # VGmax = g, g these multiples of the margin-free bound, on the first robust_plants plants
    robust_factors: tuple = (0.5, 1.0, 2.0, 4.0, 8.0, 16.0, 32.0)
    robust_plants: int = 100

    def __post_init__(self):
        from powerassist.analysis.design import AXES, UncertaintySet

        unknown = sorted(set(self.fixed_axes or {}) - set(AXES))
        if unknown:
            raise ValueError(
                f"VdtgDesignConfig.fixed_axes: unknown axis {unknown[0]!r}; the axes are "
                f"{', '.join(AXES)}"
            )
        UncertaintySet(**(self.fixed_axes or {}))  # each value checked where it is defined

    @classmethod
    def quick(cls) -> VdtgDesignConfig:
        """CI: the 2 x 2 corners of the mismatch (1 ms lag, 1 extra sample), 2 velocities, 60
        plants (30 above the bound)."""
        return cls(
            # the unmodelled dynamics at the ends of their ranges (they move the bound by < 1 %
            # where the mismatch binds, see design.py), the mismatch axes over their ranges
            fixed_axes={"drive_time_constant": 1e-3, "extra_delay_samples": 1},
            grid={"inertia_ratio": 2, "friction_scale": 2, "drive_time_constant": 2},
            n_velocities=2,
            mc_plants=60,
            over_plants=30,
            chunk=120,
            n_v2=4,
            probe_factors=(1.0, 2.0, 4.0, 8.0, 16.0, 32.0),
            probe_plants=3,
            robust_factors=(1.0, 4.0, 16.0),
            robust_plants=20,
        )


# ---- the gain laws and the sweep case ------------------------------------------------------
def _law_spec(law) -> dict:
    """A JSON-able gain law: ``{"constant": K}`` or ``{"vdtg": [VGmax, v1, v2, v3]}``."""
    from powerassist.systems.fspac.velocity_dependent_triangular_gain import VdtgParameters

    if isinstance(law, VdtgParameters):
        return {"vdtg": [law.vg_max, law.v1, law.v2, law.v3]}
    return {"constant": float(law)}


def _with_law(app, spec: dict):
    """The apparatus with the gain law ``spec``; returns ``(apparatus, gain name)``."""
    from powerassist.analysis.design import with_vdtg
    from powerassist.systems.fspac.velocity_dependent_triangular_gain import VdtgParameters

    if "vdtg" in spec:
        vg, v1, v2, v3 = spec["vdtg"]
        return with_vdtg(app, VdtgParameters(vg_max=vg, v1=v1, v2=v2, v3=v3)), "vdtg"
    c = dataclasses.replace(app.controller, constant_gain=float(spec["constant"]))
    return dataclasses.replace(app, controller=c), "constant"


#: The Monte Carlo's plants, ``UncertaintySet.apply`` of each sampled point, built once per
#: process and shared by the chunks of every law and input (8 chunks a plant).
_PLANTS: dict = {}


def _mc_chunk(args: dict) -> dict:
    """One sweep case: a chunk of plants under one law and one input, in the compiled ensemble.

    ``args``: ``apparatus`` (name), ``law`` (:func:`_law_spec`), ``user``, ``points`` (the
    plants, :meth:`UncertaintyPoint.as_dict`), ``duration``, ``initial_angle_deg``. Returns the
    outcome and the features per plant (JSON-able).
    """
    from powerassist.analysis.design import UncertaintyPoint, UncertaintySet
    from powerassist.diagrams.door_ensemble import run_chunk
    from powerassist.systems.door.door_apparatus import door_apparatus

    fixed = args.get("fixed_axes") or {}
    base = door_apparatus(args["apparatus"])
    unc = UncertaintySet(**fixed)
    where = (args["apparatus"], tuple(sorted(fixed.items())))
    apps, gains = [], []
    for pt in args["points"]:
        key = (where, tuple(pt.items()))
        plant = _PLANTS.get(key)
        if plant is None:  # each sampled plant is built once, for all its laws and inputs
            plant = _PLANTS[key] = unc.apply(base, UncertaintyPoint(**pt))
        app, g = _with_law(plant, args["law"])
        apps.append(app)
        gains.append(g)
    return run_chunk(
        {
            "apparatus": apps,
            "gains": gains,
            "users": args["user"],
            "duration": args["duration"],
            "initial_angle": math.radians(args["initial_angle_deg"]),
        }
    )


@dataclass(frozen=True)
class EnsembleHandEffort:
    """The design's objective: the user's effort through a push and a pull, ``integral F_hand^2
    dt`` (N^2 s) over 4 s of the first two strokes of the default hand schedule (thesis Sec.
    4.2.1 timing), every candidate simulated at once by the compiled ensemble (the same loop as
    the Drake diagram, pinned to it by tests/diagrams/test_door_ensemble.py)."""

    duration: float = 4.0  # s
    strokes: int = 2
    start_angle_deg: float = 50.0
    name: str = "hand_effort_N2s"

    def __call__(self, apparatus_list) -> np.ndarray:
        from powerassist.diagrams.door_ensemble import simulate_door_ensemble
        from powerassist.systems.door.hand_contact_input import default_hand_schedule

        apps = list(apparatus_list)
        hands = []
        for a in apps:
            full = default_hand_schedule(a.name)
            hands.append(dataclasses.replace(full, strokes=full.strokes[: self.strokes]))
        r = simulate_door_ensemble(
            apps,
            "vdtg",
            "hand",
            self.duration,
            hand=hands,
            initial_angle=math.radians(self.start_angle_deg),
        )
        bad = np.flatnonzero(r.features["status"] != 0)
        if bad.size:
            raise RuntimeError(
                f"EnsembleHandEffort: candidate {int(bad[0])} failed in simulation (status "
                f"{int(r.features['status'][bad[0]])})"
            )
        return np.asarray(r.features["hand_force_squared_integral"], dtype=float)


# ---- statistics and the certified region ----------------------------------------------------
def clopper_pearson(k: int, n: int, level: float = 0.95) -> tuple[float, float]:
    """The exact (Clopper-Pearson) confidence interval of a binomial fraction ``k / n``."""
    from scipy.stats import binomtest

    ci = binomtest(int(k), int(n)).proportion_ci(confidence_level=level, method="exact")
    return float(ci.low), float(ci.high)


def in_certified_region(points, certificate) -> np.ndarray:
    """Whether each point lies in a cell of the certificate's grid whose corners are all certified.

    The certificate is computed at the grid's points; a plant between them counts as certified
    only when every corner of its grid cell is (the grid-density test backs this reading).
    """
    import itertools

    from powerassist.analysis.design import AXES, UncertaintyPoint

    vals = certificate.axis_values
    ok = {p.point: p.certified for p in certificate.plants}
    out = np.zeros(len(points), dtype=bool)
    for i, pt in enumerate(points):
        choices = []
        for a in AXES:
            v, x = vals[a], getattr(pt, a)
            if len(v) == 1 or a == "extra_delay_samples":
                choices.append([x if len(v) > 1 else v[0]])
                continue
            j = int(np.clip(np.searchsorted(v, x, side="right") - 1, 0, len(v) - 2))
            choices.append([v[j], v[j + 1]])
        corners = [ok.get(UncertaintyPoint(*c), False) for c in itertools.product(*choices)]
        out[i] = all(corners)
    return out


def _plant_outcome(outcomes_by_user: list[list[str]]) -> list[str]:
    """A plant's outcome under a law: the worst of its runs (weight and hand)."""
    from powerassist.diagrams.door_ensemble import OUTCOMES

    rank = {o: i for i, o in enumerate(OUTCOMES)}
    return [min(col, key=rank.__getitem__) for col in zip(*outcomes_by_user, strict=True)]


# ---- compute ---------------------------------------------------------------------------------
def _design(a: str, cfg: VdtgDesignConfig):
    from powerassist.analysis.design import PlantLoops, UncertaintySet, design_vdtg
    from powerassist.systems.door.door_apparatus import door_apparatus

    app = door_apparatus(a)
    unc = UncertaintySet(**(cfg.fixed_axes or {}))
    loops = PlantLoops(app, unc)
    des = design_vdtg(
        app,
        unc,
        cfg.margin,
        EnsembleHandEffort(start_angle_deg=cfg.hand_start_angle_deg),
        n_v2=cfg.n_v2,
        grid=cfg.grid,
        n_velocities=cfg.n_velocities,
        loops=loops,
    )
    return app, unc, des


def _start_angle_deg(app, user: str, cfg: VdtgDesignConfig) -> float:
    """Where a run starts: the weight's release angle, or the hand's start angle (deg)."""
    return cfg.hand_start_angle_deg if user == "hand" else app.release_angle_deg


def _simulate(app, unc, cfg: VdtgDesignConfig, cases, traces=()):
    """Each case ``(tag, point, law spec)`` with the weight and with the hand, in the compiled
    ensemble: ``[(tag, user, outcome)]`` in that order (two lanes a case), and the result."""
    from powerassist.diagrams.door_ensemble import classify, simulate_door_ensemble

    apps, gains, users, tags = [], [], [], []
    plants: dict = {}  # each distinct point's plant built once (the cases repeat their points)
    for tag, point, spec in cases:
        plant = plants.get(point)
        if plant is None:
            plant = plants[point] = unc.apply(app, point)
        a, g = _with_law(plant, spec)
        for u in USERS:
            apps.append(a)
            gains.append(g)
            users.append(u)
            tags.append(tag)
    angles = [math.radians(_start_angle_deg(app, u, cfg)) for u in users]
    r = simulate_door_ensemble(
        apps, gains, users, cfg.duration, initial_angle=angles, traces=traces
    )
    return list(zip(tags, users, classify(r), strict=True)), r


def _probe(app, unc, des, cfg: VdtgDesignConfig) -> tuple[dict, float | None, int]:
    """Simulate the designed shape with VGmax = each probe factor x the margin-free bound on
    the grid's ``probe_plants`` worst plants (weight and hand): failures per factor, and the
    smallest factor with a failure (None if none up to the largest), and the runs simulated."""
    from powerassist.systems.fspac.velocity_dependent_triangular_gain import VdtgParameters

    worst = sorted(des.certificate.plants, key=lambda p: p.limit)[: cfg.probe_plants]
    bound = des.vg_max * cfg.margin
    cases = [
        (f, p.point, _law_spec(VdtgParameters(vg_max=bound * f, v1=des.v1, v2=des.v2, v3=des.v3)))
        for f in cfg.probe_factors
        for p in worst
    ]
    fails = {f: 0 for f in cfg.probe_factors}
    runs = _simulate(app, unc, cfg, cases)[0]
    for f, _, o in runs:
        fails[f] += int(o in FAILURES)
    return fails, next((f for f in cfg.probe_factors if fails[f] > 0), None), len(runs)


def _robustness(app, unc, des, points, cfg: VdtgDesignConfig, known=()) -> tuple[dict, int, int]:
    """Failure-free fraction of ``points`` under a constant gain K = g and under the designed
    VD-TG shape with VGmax = g, for g = each of ``robust_factors`` x the margin-free bound
    (weight and hand runs; a plant fails when either run diverges or oscillates), the runs
    simulated and the runs taken from ``known``.

    ``known``: ``[(law spec, {user: outcomes})]``, runs already simulated on the first plants
    of ``points`` (the Monte Carlo's, same plants, law, inputs and duration): a (g, law) whose
    spec equals one of them with an outcome for every point reuses those outcomes (the lanes
    of the ensemble are independent, so the outcome is the same) instead of simulating again.
    """
    from powerassist.systems.fspac.velocity_dependent_triangular_gain import VdtgParameters

    bound = des.vg_max * cfg.margin
    n = len(points)
    cases = []
    failed = {(f, law): set() for f in cfg.robust_factors for law in ("constant", "vdtg")}
    reused = 0
    for f in cfg.robust_factors:
        g = bound * f
        for law, spec in (
            ("constant", {"constant": g}),
            ("vdtg", _law_spec(VdtgParameters(vg_max=g, v1=des.v1, v2=des.v2, v3=des.v3))),
        ):
            done = next(
                (by_user for s, by_user in known
                 if s == spec and all(len(by_user[u]) >= n for u in USERS)),
                None,
            )  # fmt: skip
            if done is None:
                cases += [((f, law, i), pt, spec) for i, pt in enumerate(points)]
                continue
            for u in USERS:
                failed[(f, law)].update(i for i, o in enumerate(done[u][:n]) if o in FAILURES)
            reused += len(USERS) * n
    runs = _simulate(app, unc, cfg, cases)[0] if cases else []
    for (f, law, i), _, o in runs:
        if o in FAILURES:
            failed[(f, law)].add(i)
    return (
        {
            law: [1.0 - len(failed[(f, law)]) / n for f in cfg.robust_factors]
            for law in ("constant", "vdtg")
        },
        len(runs),
        reused,
    )


def compute(cfg: VdtgDesignConfig, options: RunOptions) -> Computed:
    """Design, certify, simulate; the metrics state units in their names or notes."""
    from concurrent.futures import ThreadPoolExecutor

    from powerassist.analysis.design import UncertaintySet, certify, compare_with_thesis
    from powerassist.core.sweep import check_executor_spec, run_sweep
    from powerassist.diagrams.door_ensemble import OUTCOMES
    from powerassist.systems.door.door_apparatus import door_apparatus
    from powerassist.systems.fspac.velocity_dependent_triangular_gain import (
        VdtgParameters,
        vdtg_gain,
    )

    metrics: dict = {}
    series: dict = {}
    params: dict = {
        "config": dataclasses.asdict(cfg),
        "units": "gains N m s/rad, velocities rad/s, times s, hand effort N^2 s",
        "outcomes": list(OUTCOMES),
    }
    notes: list[str] = []
    timings: dict = {}
    designs, certs, samples = {}, {}, {}
    # the non-linear door runs simulated, by part (the design's objective runs are 4 s each)
    simulated = {"design_objective": 0, "probes": 0, "monte_carlo": 0, "robustness": 0, "traces": 0}
    t_all = time.perf_counter()
    # the Monte Carlo's plants, and the laws that need no design (constant, thesis VD-TG):
    # their runs start at once, beside the design (issue #22)
    for a in APPARATUS:
        samples[a] = UncertaintySet(**(cfg.fixed_axes or {})).sample(cfg.mc_plants, cfg.seed)
    given = {}
    for a in APPARATUS:
        c = door_apparatus(a).controller
        given[a] = {"constant": _law_spec(c.constant_gain), "thesis_vdtg": _law_spec(c.vdtg)}

    def design_and_certify():
        """1-3: design and certificates (linearisations shared through one PlantLoops per
        apparatus); fills designs, certs, metrics, series, params and timings."""
        for a in APPARATUS:
            t0 = time.perf_counter()
            app, unc, des = _design(a, cfg)
            designs[a] = (app, unc, des)
            th = app.controller.vdtg
            bound = des.vg_max * cfg.margin  # the margin-free bound of the designed shape
            t1 = time.perf_counter()
            fails, first, n_probe = _probe(app, unc, des, cfg)
            simulated["probes"] += n_probe
            simulated["design_objective"] += len(des.v2_candidates)
            timings[f"probes_{a}"] = time.perf_counter() - t1
            # twice the smallest multiple that failed on the grid's worst plants: at that multiple
            # itself the failures sit at the grid's corners, which few sampled plants reach
            # (measured, low friction, 500 sampled plants: 0 fail at 16x, 16 at 32x)
            over = 2.0 * first if first is not None else cfg.probe_factors[-1]
            metrics[f"probe_failures_by_factor_{a}"] = {f"{f:g}": n for f, n in fails.items()}
            metrics[f"smallest_failing_factor_of_bound_{a}"] = first
            # how far above the certified VGmax (with its margin) the first failure was found
            metrics[f"certificate_conservatism_{a}"] = None if first is None else first * cfg.margin
            metrics[f"above_certified_vg_max_{a}"] = bound * over
            laws = {
                "constant": app.controller.constant_gain,
                "thesis_vdtg": th,
                "designed_vdtg": des.params,
                "above_certified": VdtgParameters(
                    vg_max=bound * over, v1=des.v1, v2=des.v2, v3=des.v3
                ),
            }
            loops = des.certificate.loops
            certs[a] = {}
            for law, g in laws.items():
                if law == "designed_vdtg":
                    certs[a][law] = des.certificate
                    continue
                certs[a][law] = certify(
                    app, g, unc, cfg.margin, grid=cfg.grid, velocities=cfg.n_velocities, loops=loops
                )
            timings[f"design_and_certificates_{a}"] = time.perf_counter() - t0
            cmp = compare_with_thesis(des, app)
            for k in ("v1", "v2", "v3", "vg_max"):
                metrics[f"designed_{k}_{a}"] = cmp[k]["designed"]
                metrics[f"thesis_{k}_{a}"] = cmp[k]["thesis"]
                metrics[f"designed_over_thesis_{k}_{a}"] = cmp[k]["ratio"]
                metrics[f"recovered_{k}_{a}"] = cmp[k]["recovered"]
            for k in ("v2_over_v1", "vg_max_over_p"):
                metrics[f"designed_{k}_{a}"] = cmp[k]["designed"]
                metrics[f"rule_of_thumb_{k}_recovered_{a}"] = cmp[k]["recovered"]
            metrics[f"v2_at_edge_of_candidates_{a}"] = des.v2_at_edge
            metrics[f"certified_vg_max_{a}"] = des.vg_max
            for law, c in certs[a].items():
                metrics[f"grid_certified_fraction_{law}_{a}"] = c.fraction_certified
                metrics[f"grid_limit_min_{law}_{a}"] = float(min(p.limit for p in c.plants))
            b = des.certificate.binding()
            metrics[f"binding_worst_plant_{a}"] = b["worst"]["label"]
            metrics[f"binding_worst_frequency_rad_s_{a}"] = b["worst"]["frequency_rad_s"]
            metrics[f"binding_sector_by_axis_{a}"] = b["per_axis"]
            metrics[f"mismatch_free_limit_min_{a}"] = float(
                min(p["limit"] for p in b["mismatch_free_plants"])
            )
            params[f"design_{a}"] = des.as_dict()
            params[f"comparison_with_thesis_{a}"] = cmp
            v = np.geomspace(1e-3, max(th.v3, des.v3) * 1.3, 600)
            series[f"gains_{a}"] = {
                "velocity_rad_s": v,
                "constant_Nms_rad": np.full_like(v, app.controller.constant_gain),
                "thesis_vdtg_Nms_rad": vdtg_gain(v, th),
                "designed_vdtg_Nms_rad": vdtg_gain(v, des.params),
                "above_certified_Nms_rad": vdtg_gain(v, laws["above_certified"]),
            }
            series[f"v2_objective_{a}"] = {
                "v2_rad_s": des.v2_candidates,
                "hand_effort_N2s": des.v2_costs,
            }
            c = des.certificate
            series[f"grid_{a}"] = {
                "inertia_ratio": np.asarray([p.point.inertia_ratio for p in c.plants], dtype=float),
                "friction_scale": np.asarray([p.point.friction_scale for p in c.plants], dtype=float),
                "drive_time_constant_s": np.asarray(
                    [p.point.drive_time_constant for p in c.plants], dtype=float
                ),
                "extra_delay_samples": np.asarray(
                    [p.point.extra_delay_samples for p in c.plants], dtype=float
                ),
                # per law: its limit on each grid plant (the circle sector for a VD-TG, K_max for
                # the constant gain; the smallest over its velocities and the door angles), N m s/rad
                **{f"limit_{law}_Nms_rad": np.asarray([p.limit for p in certs[a][law].plants])
                   for law in LAWS},
                **{f"certified_{law}": np.asarray([float(p.certified) for p in certs[a][law].plants])
                   for law in LAWS},
            }  # fmt: skip
            params[f"laws_{a}"] = {k: _law_spec(g) for k, g in laws.items()}

    # 4: the Monte Carlo through the sweep engine (chunks of plants as cases), in two parts:
    # the laws given (constant, thesis VD-TG) beside the design, then the designed ones
    def mc_cases(laws: dict) -> dict:
        cases = {}
        for a in APPARATUS:
            pts = [p.as_dict() for p in samples[a]]
            for law in LAWS:
                if law not in laws[a]:
                    continue
                n = cfg.over_plants if law == "above_certified" else cfg.mc_plants
                for u in USERS:
                    for s in range(0, n, cfg.chunk):
                        chunk = pts[s : min(s + cfg.chunk, n)]
                        cases[f"{a}/{law}/{u}/{s}-{s + len(chunk)}"] = {
                            "apparatus": a,
                            "law": laws[a][law],
                            "user": u,
                            "points": chunk,
                            "duration": cfg.duration,
                            "fixed_axes": cfg.fixed_axes,
                            "initial_angle_deg": _start_angle_deg(door_apparatus(a), u, cfg),
                        }
        return cases

    store = Path(options.work_dir) / "sweep.jsonl" if options.work_dir is not None else None
    executor, threads = options.executor, None
    if check_executor_spec(executor) == "local":
        # this machine's cores: the chunks on threads, not processes. The compiled ensemble
        # releases the GIL (_ensemble_serial is nogil), so no worker process imports pydrake
        # and unpickles the cases (issue #22; measured in benchmarks/bench_vdtg_design.py)
        executor = threads = ThreadPoolExecutor(max_workers=os.cpu_count() or 1)
    context = {"study": NAME, "config": dataclasses.asdict(cfg)}

    def monte_carlo(cases: dict, part: str, first: bool) -> dict:
        t0 = time.perf_counter()
        out = run_sweep(
            _mc_chunk,
            cases,
            store=store,
            executor=executor,
            resume=options.resume,
            desc=f"VD-TG Monte Carlo, {part} (chunks of plants)",
            context=context,
            # one store for both parts: the first starts it anew unless resuming
            keep_others=options.resume or not first,
        )
        timings[f"monte_carlo_{part.replace(' ', '_')}"] = time.perf_counter() - t0
        return out

    given_cases = mc_cases(given)
    # beside the design on threads of this process (the design holds the GIL, the chunks
    # release it), only with the local threads: a pool of processes or dask would fork or
    # serialise beside a running design. POWERASSIST_SERIAL=1: one after the other
    beside = threads is not None and os.environ.get("POWERASSIST_SERIAL", "") in ("", "0")
    sweeper = ThreadPoolExecutor(max_workers=1, thread_name_prefix="vdtg-mc") if beside else None
    try:
        if sweeper is not None:
            first = sweeper.submit(monte_carlo, given_cases, "given laws", True)
            design_and_certify()
            res = first.result()
        else:
            design_and_certify()
            res = monte_carlo(given_cases, "given laws", True)
        for a in APPARATUS:  # the given laws' runs are those the design's laws name
            for law, spec in given[a].items():
                if params[f"laws_{a}"][law] != spec:
                    raise RuntimeError(f"vdtg_design: the {law} law of {a} changed in the design")
        designed = {
            a: {law: params[f"laws_{a}"][law] for law in ("designed_vdtg", "above_certified")}
            for a in APPARATUS
        }
        res.update(monte_carlo(mc_cases(designed), "designed laws", False))
    finally:
        if threads is not None:  # an error or Ctrl-C: no chunk starts, the running ones end
            threads.shutdown(wait=False, cancel_futures=True)
        if sweeper is not None:
            sweeper.shutdown(wait=True)
        if threads is not None:
            threads.shutdown(wait=True)
    cases = mc_cases({a: {law: params[f"laws_{a}"][law] for law in LAWS} for a in APPARATUS})
    res = {k: res[k] for k in cases}
    timings["monte_carlo"] = (
        timings["monte_carlo_given_laws"] + timings["monte_carlo_designed_laws"]
    )
    n_runs = sum(len(c["points"]) for c in cases.values())
    metrics["mc_runs"] = n_runs
    simulated["monte_carlo"] = n_runs
    metrics["mc_seconds"] = timings["monte_carlo"]
    metrics["mc_runs_per_second"] = n_runs / max(timings["monte_carlo"], 1e-9)

    # 5: outcomes, the certificate against the simulations, the thesis' claim
    mc_runs: dict = {a: [] for a in APPARATUS}  # [(law spec, {user: outcomes per plant})]
    for a in APPARATUS:
        app, unc, des = designs[a]
        pts = samples[a]
        mc = {
            "inertia_ratio": np.asarray([p.inertia_ratio for p in pts]),
            "friction_scale": np.asarray([p.friction_scale for p in pts]),
            "drive_time_constant_s": np.asarray([p.drive_time_constant for p in pts]),
            "extra_delay_samples": np.asarray([p.extra_delay_samples for p in pts], dtype=float),
        }
        stable = {}
        for law in LAWS:
            n = cfg.over_plants if law == "above_certified" else cfg.mc_plants
            by_user = []
            for u in USERS:
                col = []
                for key in cases:
                    if key.startswith(f"{a}/{law}/{u}/"):
                        col += res[key]["outcome"]
                by_user.append(col)
            # the runs of this law, per input, for the robustness test on the same plants
            mc_runs[a].append((params[f"laws_{a}"][law], dict(zip(USERS, by_user, strict=True))))
            outcome = _plant_outcome(by_user)
            inside = in_certified_region(pts[:n], certs[a][law])
            failed = np.asarray([o in FAILURES for o in outcome])
            k_stable = int(np.sum([o == "stable" for o in outcome]))
            k_ok = int(np.sum(~failed))
            lo, hi = clopper_pearson(k_ok, n)
            stable[law] = (k_ok, n)
            metrics[f"mc_stable_fraction_{law}_{a}"] = k_stable / n
            metrics[f"mc_failure_free_fraction_{law}_{a}"] = k_ok / n
            metrics[f"mc_failure_free_fraction_ci95_{law}_{a}"] = [lo, hi]
            metrics[f"mc_outcomes_{law}_{a}"] = {o: int(outcome.count(o)) for o in OUTCOMES}
            metrics[f"mc_in_certified_region_{law}_{a}"] = int(inside.sum())
            metrics[f"certificate_violations_{law}_{a}"] = int(np.sum(inside & failed))
            metrics[f"mc_failures_outside_certified_region_{law}_{a}"] = int(
                np.sum(~inside & failed)
            )
            metrics[f"mc_stable_outside_certified_region_{law}_{a}"] = int(
                np.sum(~inside & ~failed)
            )
            code = np.asarray([OUTCOMES.index(o) for o in outcome], dtype=float)
            mc[f"outcome_{law}"] = np.concatenate([code, np.full(cfg.mc_plants - n, np.nan)])
            mc[f"certified_{law}"] = np.concatenate(
                [inside.astype(float), np.full(cfg.mc_plants - n, np.nan)]
            )
        series[f"mc_{a}"] = mc
        k_c, n_c = stable["constant"]
        k_v, n_v = stable["thesis_vdtg"]
        metrics[f"vdtg_minus_constant_failure_free_fraction_{a}"] = k_v / n_v - k_c / n_c
        lo_v, _ = clopper_pearson(k_v, n_v)
        _, hi_c = clopper_pearson(k_c, n_c)
        metrics[f"thesis_vdtg_more_robust_than_constant_{a}"] = bool(lo_v > hi_c)
        metrics[f"above_certified_failures_{a}"] = (
            metrics[f"mc_outcomes_above_certified_{a}"]["diverging"]
            + metrics[f"mc_outcomes_above_certified_{a}"]["oscillating"]
        )

    t0 = time.perf_counter()
    reused_runs = 0  # robustness runs the Monte Carlo had simulated already
    for a in APPARATUS:
        app, unc, des = designs[a]
        worst = sorted(des.certificate.plants, key=lambda p: p.limit)
        # time responses of the designed VD-TG on the worst certified plant of the grid
        wp = worst[0]
        runs, rr = _simulate(app, unc, cfg, [("worst", wp.point, _law_spec(des.params))], [0, 1])
        simulated["traces"] += len(runs)
        for i, u in enumerate(USERS):
            tr = rr.traces[i]
            series[f"worst_plant_{u}_{a}"] = {
                "time_s": tr["time"],
                "door_angle_rad": tr["door_angle"],
                "door_velocity_rad_s": tr["door_velocity"],
                "model_velocity_rad_s": tr["model_velocity"],
                "feedback_gain_Nms_rad": tr["feedback_gain"],
                "torque_reference_Nm": tr["torque_reference"],
                "external_torque_Nm": tr["external_torque"],
                "actuator_force_N": tr["actuator_force"],
            }
        t1 = time.perf_counter()
        rob, n_rob, n_reused = _robustness(
            app, unc, des, samples[a][: cfg.robust_plants], cfg, mc_runs[a]
        )
        simulated["robustness"] += n_rob
        reused_runs += n_reused
        timings[f"robustness_{a}"] = time.perf_counter() - t1
        gains_nms = [des.vg_max * cfg.margin * f for f in cfg.robust_factors]
        series[f"robustness_{a}"] = {
            "peak_gain_Nms_rad": np.asarray(gains_nms),
            "failure_free_constant": np.asarray(rob["constant"]),
            "failure_free_vdtg": np.asarray(rob["vdtg"]),
        }

        def largest_safe(frac, gains=gains_nms):
            ok = [g for g, x in zip(gains, frac, strict=True) if x == 1.0]
            return max(ok) if ok else 0.0

        metrics[f"robust_failure_free_fraction_constant_{a}"] = rob["constant"]
        metrics[f"robust_failure_free_fraction_vdtg_{a}"] = rob["vdtg"]
        metrics[f"largest_failure_free_peak_gain_constant_{a}"] = largest_safe(rob["constant"])
        metrics[f"largest_failure_free_peak_gain_vdtg_{a}"] = largest_safe(rob["vdtg"])
        metrics[f"vdtg_robust_to_larger_gain_than_constant_{a}"] = bool(
            largest_safe(rob["vdtg"]) > largest_safe(rob["constant"])
        )
        metrics[f"worst_certified_plant_{a}"] = wp.point.label()
        metrics[f"worst_certified_plant_outcomes_{a}"] = [str(o) for _, _, o in runs]
    timings["robustness_and_traces"] = time.perf_counter() - t0
    timings["total"] = time.perf_counter() - t_all
    metrics["study_seconds"] = timings["total"]
    params["timings_s"] = timings
    params["simulated_runs"] = simulated
    params["robustness_runs_from_monte_carlo"] = reused_runs
    params["simulated_seconds"] = (
        cfg.duration * (sum(simulated.values()) - simulated["design_objective"])
        + EnsembleHandEffort().duration * simulated["design_objective"]
    )
    notes += NOTES
    # "no bound" (an infinite sector or gain margin) and "never" (NaN) are stored as None
    return Computed(finite_or_none(metrics), series, finite_or_none(params), notes)


NOTES = [
    "The door angle matters: the observers' nominal model matches the plant near the middle of "
    "the range, and the transmission h(theta) changes the reflected inertia and friction towards "
    "the ends, where the bound is smallest. At the middle alone the bound is hundreds of N m "
    "s/rad (the fspac_stability study); over the range it comes out near the thesis' hand-tuned "
    "VGmax (designed_over_thesis_vg_max_*, with the margin of 2).",
    "With the thesis' v1 the low-friction door is not certifiable at the ends of its range: the "
    "slider is slowest there (smallest |h|), so 0.005 rad/s lies in its Stribeck region and the "
    "open loop itself is unstable (grid_limit_min_thesis_vdtg_low = 0). The designed v1 comes "
    "from the friction model over the whole range.",
    "The Monte Carlo motions (weight release at 67 deg, hand push from 50 deg) do not reach the "
    "ends of the range where the certificate binds, so the simulated failures need VGmax well "
    "above the bound (smallest_failing_factor_of_bound_*): the certificate is conservative for "
    "these motions by that factor times the margin (certificate_conservatism_*).",
    "The certificate is the circle criterion on the loop broken at the gain (the generic "
    "open_loop on the Drake diagram), at frozen operating velocities in [v1, v3] and door angles over the range, on every plant "
    "of a grid over the uncertainty set, with a gain margin: the VD-TG is treated as any "
    "time-varying gain in [0, VGmax]. A Monte Carlo plant counts as certified when every corner "
    "of its grid cell is.",
    "What bounds the gain is the observers' nominal-model mismatch (J_n, B_n against the real "
    "plant): the disturbance observer reads the friction and inertia the nominal model gets wrong "
    "as the user's force, and the model impedance (J_M, B_M, ten times lighter) amplifies it. "
    "The force lag and extra delay lower the bound only where there is no mismatch (see "
    "binding_* and mismatch_free_limit_min_*).",
    "Below v1 neither law is certified (Stribeck friction, quantisation): stick-slip there is the "
    "plant's own, and the detector reports it apart from the failures (diverging, oscillating).",
    "Outcomes by the detector of powerassist.diagrams.door_ensemble.classify (thresholds and "
    "their reasons in that module); a plant's outcome under a law is the worst of its weight and "
    "hand runs.",
]


def _check_table(cfg: VdtgDesignConfig) -> dict[str, Check]:
    src = "design requirement: 'the certificate is never violated by the Monte Carlo'"
    table: dict[str, Check] = {}
    for a in APPARATUS:
        for law in LAWS:
            table[f"certificate_violations_{law}_{a}"] = Check(
                0,
                "equal",
                src,
                None,
                "certified plants (every corner of their grid cell) the simulation finds "
                "diverging or oscillating",
            )
        table[f"above_certified_failures_{a}"] = Check(
            1,
            "ge",
            "design requirement: a VGmax above the certified one makes some sampled plants oscillate",
            None,
            "the designed shape with VGmax at twice the smallest multiple of the margin-free "
            "bound that failed on the grid's worst plants (above_certified_vg_max_*)",
        )
        table[f"vdtg_robust_to_larger_gain_than_constant_{a}"] = Check(
            True,
            "equal",
            "thesis Sec. 4.3.2: 'Higher robustness' of the VD-TG to the nominal-model mismatch",
            None,
            "at equal peak gain g (multiples of the margin-free bound), the largest g at which "
            "every sampled plant is failure-free: the VD-TG's above the constant gain's",
        )
        table[f"thesis_vdtg_more_robust_than_constant_{a}"] = Check(
            None,
            "report",
            "thesis Sec. 4.3.2: 'Higher robustness' of the VD-TG to the nominal-model mismatch",
            None,
            "with the thesis' own gains (P and Tabs. 4.4/4.6): True when the VD-TG's failure-free "
            "fraction's 95 % interval lies above the constant gain's",
        )
        for k, tab in (
            ("v1", "4.4/4.6"),
            ("v2", "4.4/4.6"),
            ("v3", "4.4/4.6"),
            ("vg_max", "4.4/4.6"),
        ):
            table[f"recovered_{k}_{a}"] = Check(
                None,
                "report",
                f"thesis Tab. {tab.split('/')[0] if a == 'low' else tab.split('/')[1]}",
                None,
                "designed within 25 % of the thesis' hand-tuned value",
            )
        table[f"rule_of_thumb_v2_over_v1_recovered_{a}"] = Check(
            None, "report", "thesis Sec. 3.2: v2 'about 8 to 10 times v1'", None, ""
        )
        table[f"rule_of_thumb_vg_max_over_p_recovered_{a}"] = Check(
            None, "report", "thesis Sec. 3.2: VD-TGmax '1.4 to 2.4 times' the P gain", None, ""
        )
    return table


# ---- plots ------------------------------------------------------------------------------------
def plot(results: Results, out_dir: Path) -> list[str]:
    """The certified region with the Monte Carlo map, the gain curves, the outcome fractions, the
    worst certified plant's time responses and the design's objective."""
    # the other apparatus' three figures in a helper process (powerassist.core.parallel, where
    # it can fork) while this one draws the first apparatus' and the two shared ones: the same
    # files, listed in the same order
    first, *others = APPARATUS
    with Background(
        _apparatus_figures, results, out_dir, others, label="the vdtg_design figures"
    ) as job:
        files = _apparatus_figures(results, out_dir, [first])
        shared = _shared_figures(results, out_dir)
        return [*files, *job.result(), *shared]


def _apparatus_figures(results: Results, out_dir: Path, apparatus) -> list[str]:
    """Per apparatus: the certified region with the Monte Carlo map, the gain laws and the
    design's objective, the worst certified plant's time responses."""
    from powerassist.core.plotting import pyplot, save

    plt = pyplot()
    out_dir = Path(out_dir)
    files = []
    m = results.metrics
    outcomes = results.parameters["outcomes"]
    style = {
        "diverging": ("x", "tab:red"),
        "oscillating": ("^", "tab:orange"),
        "end-stop": ("v", "tab:blue"),
        "stick-slip": ("s", "tab:purple"),
        "stable": (".", "0.6"),
    }
    marker = {i: style.get(o, ("o", "k")) for i, o in enumerate(outcomes)}
    for a in apparatus:
        g = results.series[f"grid_{a}"]
        mc = results.series[f"mc_{a}"]
        fig, axes = plt.subplots(
            1, len(LAWS), figsize=(17, 5.0), sharey=True, constrained_layout=True
        )
        for ax, law in zip(axes, LAWS, strict=True):
            # the certified region: the smallest limit over the other axes at each (rJ, sf)
            rj, sf, lim = g["inertia_ratio"], g["friction_scale"], g[f"limit_{law}_Nms_rad"]
            ur, us = np.unique(rj), np.unique(sf)
            Z = np.full((us.size, ur.size), np.inf)
            for x, y, z in zip(rj, sf, lim, strict=True):
                i, j = int(np.searchsorted(us, y)), int(np.searchsorted(ur, x))
                Z[i, j] = min(Z[i, j], z)
            gain = _law_gain(results, a, law)
            need = gain * float(results.parameters["config"]["margin"])
            cs = ax.contourf(
                ur, us, np.log10(np.clip(Z, 1e-3, 1e6)), levels=20, cmap="Greens", alpha=0.6
            )
            try:
                ax.contour(ur, us, Z, levels=[need], colors="k", linewidths=1.5)
            except ValueError:
                pass
            ok = g[f"certified_{law}"] > 0.5
            ax.scatter(
                rj[ok], sf[ok], s=40, facecolors="none", edgecolors="k", clip_on=False,
                label=f"grid plants certified ({int(ok.sum())}/{ok.size})",
            )  # fmt: skip
            oc, x, y = mc[f"outcome_{law}"], mc["inertia_ratio"], mc["friction_scale"]
            for code, (mk, col) in marker.items():
                sel = oc == code
                if np.any(sel):
                    ax.scatter(
                        x[sel], y[sel], marker=mk, s=10 if outcomes[code] == "stable" else 22, c=col,
                        label=f"{outcomes[code]} ({int(sel.sum())})",
                    )  # fmt: skip
            ax.set_title(f"{LAW_LABELS[law]}\nmax gain {gain:.3g} N m s/rad", fontsize=9)
            ax.set_xlabel("inertia ratio J/J_n [-]")
            ax.legend(fontsize=6, loc="upper right")
        axes[0].set_ylabel("friction scale [-]")
        fig.colorbar(cs, ax=axes, label="log10 limit (circle sector / K_max) [N m s/rad]")
        fig.suptitle(
            f"{a} friction: certified region (shading: the law's limit, smallest over the other "
            "axes; black line: limit = margin x gain) and Monte Carlo outcomes\n(thesis "
            "Sec. 4.3.2)"
        )
        files.append(save(fig, out_dir, f"certified_region_mc_{a}.png"))

        s = results.series[f"gains_{a}"]
        fig, ax = plt.subplots(1, 2, figsize=(12, 4.2))
        for law in LAWS[:3]:  # the law above the bound is in the region figure (its VGmax)
            ax[0].plot(s["velocity_rad_s"], s[f"{law}_Nms_rad"], label=LAW_LABELS[law])
        ax[0].axhline(
            m[f"certified_vg_max_{a}"], color="k", ls=":", lw=1,
            label=f"certified VGmax {m[f'certified_vg_max_{a}']:.3g} (margin "
            f"{results.parameters['config']['margin']:g})",
        )  # fmt: skip
        ax[0].set_xscale("log")
        ax[0].set_xlabel("|v_a| [rad/s]")
        ax[0].set_ylabel("gain [N m s/rad]")
        ax[0].set_title("gain laws: designed vs thesis (Tabs. 4.4/4.6)")
        ax[0].legend(fontsize=7)
        ax[0].grid(alpha=0.3)
        o = results.series[f"v2_objective_{a}"]
        ax[1].plot(o["v2_rad_s"], o["hand_effort_N2s"], "o-")
        ax[1].axvline(m[f"designed_v2_{a}"], color="tab:green", label="designed v2")
        ax[1].axvline(m[f"thesis_v2_{a}"], color="tab:red", ls="--", label="thesis v2")
        ax[1].set_xscale("log")
        ax[1].xaxis.set_major_formatter(plt.matplotlib.ticker.ScalarFormatter())
        ax[1].xaxis.set_minor_formatter(plt.matplotlib.ticker.NullFormatter())
        ax[1].set_xlabel("v2 [rad/s]")
        ax[1].set_ylabel("user effort, integral F_hand^2 dt [N^2 s]")
        c = np.asarray(o["hand_effort_N2s"], dtype=float)
        ax[1].set_title(
            f"assist objective over v2 (push and pull; varies by {100 * np.ptp(c) / c.min():.1f} %)"
        )
        ax[1].legend(fontsize=7)
        ax[1].grid(alpha=0.3)
        fig.suptitle(f"{a} friction: the systematic VD-TG against the thesis' hand tuning")
        fig.tight_layout()
        files.append(save(fig, out_dir, f"gains_designed_vs_thesis_{a}.png"))

        fig, ax = plt.subplots(4, 2, figsize=(12, 9), sharex=True)
        for j, u in enumerate(USERS):
            w = results.series[f"worst_plant_{u}_{a}"]
            t = w["time_s"]
            ax[0, j].plot(t, np.degrees(w["door_angle_rad"]))
            ax[0, j].set_ylabel("door angle [deg]")
            ax[1, j].plot(t, w["door_velocity_rad_s"], label="v_a")
            ax[1, j].plot(t, w["model_velocity_rad_s"], "--", label="v_m")
            ax[1, j].set_ylabel("velocity [rad/s]")
            ax[1, j].legend(fontsize=7)
            ax[2, j].plot(t, w["torque_reference_Nm"], label="T1 reference")
            ax[2, j].plot(t, w["external_torque_Nm"], ":", label="input torque")
            ax[2, j].set_ylabel("torque [N m]")
            ax[2, j].legend(fontsize=7)
            ax[3, j].plot(t, w["feedback_gain_Nms_rad"], color="tab:purple")
            ax[3, j].set_ylabel("gain [N m s/rad]")
            ax[3, j].set_xlabel("time [s]")
            ax[0, j].set_title(f"{u} input")
            for r in range(4):
                ax[r, j].grid(alpha=0.3)
        fig.suptitle(
            f"{a} friction: designed VD-TG on the worst certified plant "
            f"({m[f'worst_certified_plant_{a}']})"
        )
        fig.tight_layout()
        files.append(save(fig, out_dir, f"worst_certified_plant_{a}.png"))
    return files


def _shared_figures(results: Results, out_dir: Path) -> list[str]:
    """Both apparatus: robustness at equal peak gain, the Monte Carlo's failure-free fractions."""
    from powerassist.core.plotting import pyplot, save

    plt = pyplot()
    out_dir = Path(out_dir)
    files = []
    m = results.metrics

    fig, axes = plt.subplots(1, 2, figsize=(12, 4.2), sharey=True)
    for ax, a in zip(axes, APPARATUS, strict=True):
        r = results.series[f"robustness_{a}"]
        ax.semilogx(
            r["peak_gain_Nms_rad"], r["failure_free_constant"], "o-", label="constant K = g"
        )
        ax.semilogx(
            r["peak_gain_Nms_rad"],
            r["failure_free_vdtg"],
            "s-",
            label="VD-TG (designed shape), VGmax = g",
        )
        ax.axvline(m[f"certified_vg_max_{a}"], color="k", ls=":", label="certified VGmax")
        ax.set_xlabel("peak gain g [N m s/rad]")
        ax.set_title(f"{a} friction")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    axes[0].set_ylabel("fraction of sampled plants failure-free [-]")
    fig.suptitle(
        "Thesis Sec. 4.3.2 tested: plants without divergence or oscillation at equal peak gain"
    )
    fig.tight_layout()
    files.append(save(fig, out_dir, "robustness_vdtg_vs_constant.png"))

    fig, axes = plt.subplots(1, 2, figsize=(12, 4.2), sharey=True)
    for ax, a in zip(axes, APPARATUS, strict=True):
        x = np.arange(len(LAWS))
        f = [m[f"mc_failure_free_fraction_{law}_{a}"] for law in LAWS]
        ci = np.asarray([m[f"mc_failure_free_fraction_ci95_{law}_{a}"] for law in LAWS])
        err = np.vstack([np.asarray(f) - ci[:, 0], ci[:, 1] - np.asarray(f)])
        ax.bar(x, f, yerr=err, capsize=4, color=["tab:blue", "tab:red", "tab:green", "0.5"])
        ax.plot(x, f, "k.", label="failure-free fraction (95 % Clopper-Pearson)")
        ax.set_xticks(x, [LAW_LABELS[law].replace(" (", "\n(") for law in LAWS], fontsize=7)
        ax.set_ylim(0, 1.05)
        ax.set_title(f"{a} friction")
        ax.grid(alpha=0.3, axis="y")
        ax.legend(fontsize=7, loc="lower left")
    axes[0].set_ylabel("fraction of sampled plants failure-free [-]")
    fig.suptitle(
        "Monte Carlo over the uncertainty set: plants neither diverging nor oscillating, per law"
    )
    fig.tight_layout()
    files.append(save(fig, out_dir, "mc_stable_fractions.png"))
    return files


def _law_gain(results: Results, a: str, law: str) -> float:
    spec = results.parameters[f"laws_{a}"][law]
    return float(spec["vdtg"][0] if "vdtg" in spec else spec["constant"])


STUDY = Study(
    name=NAME,
    title=TITLE,
    artefacts=ARTEFACTS,
    config=VdtgDesignConfig,
    compute=compute,
    checks=_check_table,
    plot=plot,
    sweeps=True,
)
run = STUDY.run  # run(config=None, quick=False, *, executor, resume, work_dir)
