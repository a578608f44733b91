"""Closed-loop diagrams of the bi-articularly actuated arm (both papers) and their simulation.

One diagram can hold an ensemble of ``num_arms`` independent arms (ports of size N x k), so a
sweep over directions or configurations is a single simulation. Settling times and total errors
are taken from the integrator's dense output, not from a fixed logging grid.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Diagram, DiagramBuilder, EventStatus
from pydrake.trajectories import PiecewisePolynomial

from powerassist.core.validation import as_array, positive
from powerassist.systems.arm.arm_controllers import (
    PAPER_GAINS,
    MaxForceArmController,
    OperationalSpacePdController,
)
from powerassist.systems.arm.arm_dynamics import Q, TwoLinkArmParameters, forward_kinematics
from powerassist.systems.arm.arm_kinematics import check_in_workspace, check_num_arms
from powerassist.systems.arm.biarticular_transmission import BiarticularTransmission
from powerassist.systems.arm.muscle_model import MuscleModel
from powerassist.systems.arm.two_link_arm_plant import TwoLinkArmPlant
from powerassist.systems.redundancy.resolution import RESOLVERS, MuscleLimits

#: The methods with a closed-loop arm controller (from the resolver registry,
#: :data:`~powerassist.systems.redundancy.resolution.RESOLVERS`).
CONTROLLERS = tuple(m.name for m in RESOLVERS.values() if m.arm_controller)

#: Muscle maxima (Nm) for PDC/NLPDC: "designed big enough not to saturate" (NLPDC paper Sec. V);
#: the result does not depend on the value since eq. (20) scales the activations.
NONSATURATING_LIMITS = (1000.0, 1000.0, 1000.0)


def make_arm_diagram(
    controller: str,
    num_arms: int = 1,
    *,
    params: TwoLinkArmParameters | None = None,
    gains=PAPER_GAINS,
    limit_mode: str = "none",
    tau_max: float = 0.5760,
    limits: MuscleLimits | None = None,
    plant=None,
) -> Diagram:
    """Plant, controller and transmission for ``num_arms`` arms.

    Parameters
    ----------
    controller : {"two_norm", "infinity_norm", "pdc", "nlpdc"}
        Eq. (17) with the 2-norm or infinity norm (infinity-norm paper), or the NLPDC paper's
        PDC / NLPDC controller.
    num_arms : int
        Ensemble size.
    limit_mode, tau_max
        Actuator limit for the 2-norm / infinity-norm controllers (see
        :class:`~powerassist.systems.arm.arm_controllers.OperationalSpacePdController`).
    limits : MuscleLimits
        Maximum muscle forces for PDC / NLPDC (default :data:`NONSATURATING_LIMITS`).
    plant : System, optional
        A plant with the ports of :class:`TwoLinkArmPlant` (e.g. the MultibodyPlant version).

    Returns
    -------
    Diagram
        Input ``desired_position`` (m, 2 per arm); outputs ``state``, ``end_effector_position``,
        ``actuator_torque`` and ``joint_torque`` (and ``muscle_activation`` for PDC/NLPDC).
        Subsystems ``plant``, ``controller``, ``transmission`` (and ``muscles``).
    """
    if controller not in CONTROLLERS:
        raise ValueError(
            f"make_arm_diagram: controller must be one of {CONTROLLERS}; got {controller!r}"
        )
    entry = RESOLVERS[controller]
    num_arms = check_num_arms(num_arms, "make_arm_diagram")
    p = params or TwoLinkArmParameters()
    if plant is not None and getattr(plant, "num_arms", 1) != num_arms:
        raise ValueError(
            f"make_arm_diagram: the plant holds {getattr(plant, 'num_arms', 1)} arm(s), the "
            f"diagram num_arms = {num_arms}"
        )
    if limits is not None and not isinstance(limits, MuscleLimits):
        raise TypeError(
            f"make_arm_diagram: limits must be a MuscleLimits; got {type(limits).__name__}"
        )
    b = DiagramBuilder()
    pl = b.AddNamedSystem("plant", plant if plant is not None else TwoLinkArmPlant(p, num_arms))
    tr = b.AddNamedSystem("transmission", BiarticularTransmission(num_arms))
    if entry.arm_controller == "operational_space":
        ctl = b.AddNamedSystem(
            "controller",
            OperationalSpacePdController(controller, p, gains, tau_max, limit_mode, num_arms),
        )
        tau = ctl.GetOutputPort("actuator_torque")
    else:
        lim = limits or MuscleLimits.symmetric(NONSATURATING_LIMITS)
        ctl = b.AddNamedSystem(
            "controller", MaxForceArmController(controller, p, lim, gains, num_arms)
        )
        mus = b.AddNamedSystem("muscles", MuscleModel(lim, num_arms))
        b.Connect(ctl.GetOutputPort("muscle_activation"), mus.GetInputPort("muscle_activation"))
        b.ExportOutput(ctl.GetOutputPort("muscle_activation"), "muscle_activation")
        tau = mus.GetOutputPort("actuator_torque")
    b.Connect(tau, tr.GetInputPort("actuator_torque"))
    b.Connect(tr.GetOutputPort("joint_torque"), pl.GetInputPort("joint_torque"))
    b.Connect(pl.GetOutputPort("state"), ctl.GetInputPort("state"))
    b.ExportInput(ctl.GetInputPort("desired_position"), "desired_position")
    b.ExportOutput(pl.GetOutputPort("state"), "state")
    b.ExportOutput(pl.GetOutputPort("end_effector_position"), "end_effector_position")
    b.ExportOutput(tau, "actuator_torque")
    b.ExportOutput(tr.GetOutputPort("joint_torque"), "joint_torque")
    d = b.Build()
    d.set_name(f"arm_{controller}_x{num_arms}")
    return d


@dataclass
class ArmRun:
    """A simulated ensemble: the dense state trajectory and what was asked of it."""

    diagram: Diagram
    trajectory: object  # PiecewisePolynomial of the plant state (4 N), from dense output
    desired_position: np.ndarray  # (N, 2), m
    initial_state: np.ndarray  # (N, 4)
    t_final: float
    params: TwoLinkArmParameters

    def states(self, t: float) -> np.ndarray:
        """Plant states at time ``t`` (s), shape ``(N, 4)``."""
        return np.asarray(self.trajectory.value(t)).reshape(-1, 4)

    def states_at(self, times) -> np.ndarray:
        """Plant states at each of ``times`` (s), shape ``(len(times), N, 4)``.

        :meth:`states` of every time in one call (the trajectory's ``vector_values``: the same
        values as ``value(t)`` one by one).
        """
        times = np.asarray(times, dtype=float)
        values = np.asarray(self.trajectory.vector_values(times))
        return values.T.reshape(len(times), -1, 4)


def time_chunks(n_times: int, n_arms: int, rows: int = 1 << 16):
    """``(j0, j1)`` slices of ``range(n_times)`` with at most ``rows`` (time, arm) pairs each.

    For evaluating a run's dense output vectorised over time without holding every
    intermediate of a large ensemble at once (results do not depend on the chunks).
    """
    step = max(1, rows // max(n_arms, 1))
    for j0 in range(0, n_times, step):
        yield j0, min(n_times, j0 + step)


def _arm_logger(diagram: Diagram, log, params: TwoLinkArmParameters, X_des: np.ndarray):
    """A Simulator monitor writing every step's signals of every arm to ``log`` (an McapLog)."""
    from pydrake.systems.framework import EventStatus

    from powerassist.systems.arm.arm_control import nonsingular_or_raise
    from powerassist.systems.arm.arm_kinematics import (
        SINGULAR_SIN_TOL,
        check_lengths,
        jacobian_entries,
        solve_2x2_transpose,
    )

    n = X_des.shape[0]
    has_act = diagram.HasOutputPort("muscle_activation")
    names = ("state", "end_effector_position", "joint_torque", "actuator_torque")
    ports = [diagram.GetOutputPort(name) for name in names]
    act_port = diagram.GetOutputPort("muscle_activation") if has_act else None
    l1, l2 = check_lengths(params.lengths)
    for k in range(n):
        log.channel(
            f"/arm{k}/joint",
            ("q1", "q2", "qd1", "qd2"),
            {"q1": "rad", "q2": "rad", "qd1": "rad/s", "qd2": "rad/s"},
        )
        log.channel(
            f"/arm{k}/end_effector",
            ("x", "y", "x_des", "y_des", "err"),
            dict.fromkeys(("x", "y", "x_des", "y_des", "err"), "m"),
        )
        log.channel(
            f"/arm{k}/torque",
            ("T1", "T2", "tau1", "tau2", "tau3"),
            dict.fromkeys(("T1", "T2", "tau1", "tau2", "tau3"), "Nm"),
        )
        log.channel(f"/arm{k}/force", ("Fx", "Fy"), {"Fx": "N", "Fy": "N"})
        if has_act:
            log.channel(f"/arm{k}/activation", ("e1", "f1", "e2", "f2", "e3", "f3"), None)

    def monitor(context):
        t = context.get_time()
        x, X, T, tau = (
            port.Eval(context).reshape(n, k) for port, k in zip(ports, (4, 2, 2, 3), strict=True)
        )
        act = act_port.Eval(context).reshape(n, 6) if has_act else None
        for name, v in zip(names, (x, X, T, tau), strict=True):
            if not np.all(np.isfinite(v)):
                return EventStatus.Failed(None, f"signal {name} is not finite at t = {t:.6g} s")
        # end_effector_force(T, x[:, Q], lengths) of the finite signals: its check, J^-T T
        nonsingular_or_raise(x, params.lengths, "end_effector_force", SINGULAR_SIN_TOL)
        a, b, c, d = jacobian_entries(x[:, 0], x[:, 1], l1, l2)
        F = np.stack(solve_2x2_transpose(a, b, c, d, T[:, 0], T[:, 1]), axis=-1)
        for k in range(n):
            log.write(f"/arm{k}/joint", t, x[k])
            err = float(np.hypot(*(X_des[k] - X[k])))
            log.write(f"/arm{k}/end_effector", t, [*X[k], *X_des[k], err])
            log.write(f"/arm{k}/torque", t, [*T[k], *tau[k]])
            log.write(f"/arm{k}/force", t, F[k])
            if has_act:
                log.write(f"/arm{k}/activation", t, act[k])
        return EventStatus.Succeeded()

    return monitor


def simulate_arms(
    diagram: Diagram,
    q0,
    X_des,
    t_final: float,
    accuracy: float = 1e-8,
    params: TwoLinkArmParameters | None = None,
    log=None,
) -> ArmRun:
    """Simulate from rest at configurations ``q0`` (rad, ``(N, 2)`` or ``(2,)``) towards ``X_des``.

    Uses Drake's error-controlled RK3 with dense output (Hermite interpolation between steps).
    With ``log`` (an open :class:`~powerassist.core.logs.McapLog`) every step's q, qdot, X, X_des,
    err, T, tau, activations and F of every arm are logged as the run goes, so a run that fails
    keeps what it logged.

    Raises
    ------
    ValueError
        If a target lies outside the workspace (farther than l1 + l2 or nearer than |l1 - l2|).
    RuntimeError
        If the simulation fails, e.g. a non-finite signal or a singular configuration on the
        way, naming the signal or configuration and the time.
    """
    p = params or TwoLinkArmParameters()
    t_final = positive([t_final], "simulate_arms: t_final [s]", 1)[0]
    accuracy = positive([accuracy], "simulate_arms: accuracy", 1)[0]
    plant = diagram.GetSubsystemByName("plant")
    n = getattr(plant, "num_arms", 1)
    q0, X_des = (
        np.broadcast_to(as_array(v, f"simulate_arms: {name}", last_dim=2), (n, 2))
        for v, name in ((q0, "q0 [rad]"), (X_des, "X_des [m]"))
    )
    x0 = np.column_stack([q0, np.zeros((n, 2))])
    check_in_workspace(X_des, p.lengths, "simulate_arms")
    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    pctx = plant.GetMyMutableContextFromRoot(ctx)
    if hasattr(plant, "set_arm_states"):
        plant.set_arm_states(pctx, x0)
    else:
        plant.SetPositionsAndVelocities(pctx, x0.ravel())
    diagram.GetInputPort("desired_position").FixValue(ctx, X_des.ravel())
    integ = sim.get_mutable_integrator()
    integ.set_target_accuracy(accuracy)
    logger = _arm_logger(diagram, log, p, np.asarray(X_des)) if log is not None else None
    # a plant without continuous state (an FMU as Co-Simulation) has no dense output: its
    # state is recorded at every step (its communication points) and held in between
    discrete = diagram.num_continuous_states() == 0
    samples = []

    def monitor(context):
        if discrete:
            samples.append(
                (context.get_time(), diagram.GetOutputPort("state").Eval(context).copy())
            )
        return logger(context) if logger is not None else EventStatus.Succeeded()

    if logger is not None or discrete:
        sim.set_monitor(monitor)
    sim.Initialize()
    if not discrete:
        integ.StartDenseIntegration()
    try:
        sim.AdvanceTo(t_final)
    except (RuntimeError, ValueError) as err:
        if not discrete:
            integ.StopDenseIntegration()
        raise RuntimeError(
            f"{diagram.get_name()}: simulation failed at t = {ctx.get_time():.4f} s: {err}"
        ) from err
    if discrete:
        last = dict(samples)  # the last sample at each time (the state after its update)
        times = np.array([*last, t_final + 1.0])
        values = np.column_stack([*last.values(), samples[-1][1]])
        traj = PiecewisePolynomial.ZeroOrderHold(times, values)
    else:
        traj = integ.StopDenseIntegration()
    return ArmRun(diagram, traj, np.array(X_des), x0, t_final, p)


def settling_of_samples(err, dt, lim):
    """Settling time ``st`` (s) and total error ``errtot`` (m s) from errors sampled every ``dt``.

    ``err[j]`` is ``|X_des - X|`` (m) at ``t = j dt``. ``st`` is the last time err enters the
    band ``lim`` (m) and stays, interpolated linearly between samples; ``errtot`` the
    trapezoidal integral of err from 0 to ``st`` (NLPDC paper eqs. (21)-(22), ERRATA). NaN if
    err is outside the band at the last sample, or a sample is NaN (not simulated). A kernel:
    numba compiles it for :mod:`~powerassist.diagrams.arm_batch`.
    """
    inside = False
    st = np.nan
    errtot = np.nan
    integral = 0.0
    e_prev = err[0]
    t_prev = 0.0
    for j in range(1, err.shape[0]):
        t = j * dt
        e = err[j]
        now_in = e <= lim
        frac = min(max((e_prev - lim) / max(e_prev - e, 1e-300), 0.0), 1.0)
        tc = t_prev + frac * (t - t_prev)
        if now_in and not inside:
            st = tc
            errtot = integral + 0.5 * (e_prev + (e_prev + frac * (e - e_prev))) * (tc - t_prev)
        if inside and not now_in:
            st = np.nan
            errtot = np.nan
        integral += 0.5 * (e_prev + e) * (t - t_prev)
        inside = now_in
        e_prev = e
        t_prev = t
    return st, errtot


def settling(run: ArmRun, dist: float, band: float = 0.02, dt: float = 1e-3):
    """Settling time ``st`` (s) and total error ``errtot`` (m s) per arm (NLPDC paper (21)-(22)).

    ``err(t) = |X_des - X(t)|`` is evaluated from the dense output every ``dt``;
    :func:`settling_of_samples` gives ``st`` and ``errtot`` (arms not settled by the end get NaN).
    """
    dist, band, dt = positive([dist, band, dt], "settling: (dist [m], band, dt [s])", 3)
    n_t = int(np.floor((run.t_final + 0.5 * dt) / dt)) + 1
    n = run.desired_position.shape[0]
    err = np.empty((n, n_t))
    ts = np.arange(n_t) * dt  # j dt
    for j0, j1 in time_chunks(n_t, n):
        X = forward_kinematics(run.states_at(ts[j0:j1])[..., Q], run.params.lengths)
        d = run.desired_position - X
        err[:, j0:j1] = np.hypot(d[..., 0], d[..., 1]).T
    from powerassist.diagrams.arm_batch import settling_rows  # compiled settling_of_samples

    out = settling_rows(err, dt, band * dist)
    return out[:, 0], out[:, 1]


def settling_over_directions(
    method: str,
    theta2_deg: float,
    step_deg: float,
    dist: float,
    duration: float,
    tol: float,
    engine: str = "compiled",
):
    """Settling times (s) and total errors (m s) of steps in every direction at theta = (0, theta2).

    The NLPDC paper's Fig. 8/9 case: from rest at ``(0, theta2_deg)`` deg, a step of ``dist`` m
    towards ``theta_des = 0, step_deg, ... < 360`` deg, ``duration`` s. ``engine="compiled"``:
    :func:`~powerassist.diagrams.arm_batch.simulate_settling` (per-arm Dormand-Prince,
    ``rtol = tol``, ``atol = tol / 100``); ``"drake"``: one Drake ensemble diagram (RK3 at
    accuracy ``tol``) and :func:`settling`.
    """
    from powerassist.systems.arm.arm_controllers import desired_positions

    if engine not in ("compiled", "drake"):
        raise ValueError(
            f"settling_over_directions: engine must be 'compiled' or 'drake'; got {engine!r}"
        )
    step_deg = positive([step_deg], "settling_over_directions: step_deg [deg]", 1)[0]
    th = np.radians(np.arange(0.0, 360.0, step_deg))
    q0 = np.tile(np.radians([0.0, theta2_deg]), (len(th), 1))
    Xd = desired_positions(q0, th, dist)
    if engine == "compiled":
        from powerassist.diagrams.arm_batch import simulate_settling

        r = simulate_settling(method, q0, Xd, duration, dist, rtol=tol, atol=tol * 1e-2)
        return r.st, r.errtot
    run = simulate_arms(make_arm_diagram(method, len(th)), q0, Xd, duration, tol)
    return settling(run, dist)
