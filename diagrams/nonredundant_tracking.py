"""The non-redundant arm's tracking diagram of thesis appendix E (Figs. E.4-E.6).

The arm (Tab. E.1) follows the cubic path (E.13) from x = 1 to 1.8 m in 5 s under joint PID
control, through the mono-mono or mono-bi saturation algorithms (E.11)/(E.12), with a vertical
force disturbance at the tip during a time window.
"""

from __future__ import annotations

import numpy as np

from powerassist.core.validation import as_array, positive


def make_tracking_diagram(
    configuration: str,
    *,
    inertia: float = 2.25,
    damping: float = 0.01,
    pid=(30.0, 3.0, 30.0),
    limit: float = 1.0,
    disturbance_N: float = 3.5,
    disturbance_window=(3.0, 3.5),
    path=(1.0, 1.8, 5.0),
):
    """The Fig. E.6 closed loop: path, PID, saturation (E.11)/(E.12), disturbance, arm.

    Parameters as :func:`simulate_tracking`. Outputs ``state`` (rad, rad/s), ``desired_state``,
    ``desired_joint_torque`` (the PID's, Nm) and ``joint_torque`` (saturated, Nm); subsystems
    ``plant``, ``path``, ``pid``, ``saturation``, ``disturbance``.
    """
    from pydrake.systems.controllers import PidController
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import Adder

    from powerassist.systems.arm.arm_dynamics import TwoLinkArmParameters
    from powerassist.systems.arm.nonredundant_arm import (
        CartesianCubicPathSource,
        NonRedundantSaturation,
        TipForceDisturbance,
    )
    from powerassist.systems.arm.two_link_arm_plant import TwoLinkArmPlant

    kp, ki, kd = as_array(pid, "simulate_tracking: pid (kp, ki, kd)")
    if min(kp, ki, kd) < 0:
        raise ValueError(f"simulate_tracking: pid gains must be >= 0; got {tuple(pid)}")
    (limit,) = positive([limit], "simulate_tracking: limit [Nm]", 1)
    t_on, t_off = as_array(disturbance_window, "simulate_tracking: disturbance_window [s]", 2)
    x0, xf, tf = as_array(path, "simulate_tracking: path (x0 [m], xf [m], tf [s])", 3)
    p = TwoLinkArmParameters(inertias=(inertia,) * 2, joint_damping=(damping,) * 2)
    b = DiagramBuilder()
    pl = b.AddNamedSystem("plant", TwoLinkArmPlant(p))
    src = b.AddNamedSystem("path", CartesianCubicPathSource(x0, xf, tf, p.lengths))
    pidc = b.AddNamedSystem("pid", PidController(np.full(2, kp), np.full(2, ki), np.full(2, kd)))
    sat = b.AddNamedSystem("saturation", NonRedundantSaturation(configuration, (limit,) * 2))
    dist = b.AddNamedSystem(
        "disturbance", TipForceDisturbance([0.0, disturbance_N], t_on, t_off, p.lengths)
    )
    add = b.AddSystem(Adder(2, 2))
    b.Connect(pl.GetOutputPort("state"), pidc.get_input_port_estimated_state())
    b.Connect(src.GetOutputPort("desired_state"), pidc.get_input_port_desired_state())
    b.Connect(pidc.get_output_port_control(), sat.GetInputPort("desired_joint_torque"))
    b.Connect(sat.GetOutputPort("joint_torque"), add.get_input_port(0))
    b.Connect(pl.GetOutputPort("state"), dist.GetInputPort("state"))
    b.Connect(dist.GetOutputPort("joint_torque"), add.get_input_port(1))
    b.Connect(add.get_output_port(0), pl.GetInputPort("joint_torque"))
    b.ExportOutput(pl.GetOutputPort("state"), "state")
    b.ExportOutput(src.GetOutputPort("desired_state"), "desired_state")
    b.ExportOutput(pidc.get_output_port_control(), "desired_joint_torque")
    b.ExportOutput(sat.GetOutputPort("joint_torque"), "joint_torque")
    d = b.Build()
    d.set_name(f"nonredundant_tracking_{configuration}")
    return d


def simulate_tracking(
    configuration: str,
    *,
    inertia: float = 2.25,
    damping: float = 0.01,
    pid=(30.0, 3.0, 30.0),
    limit: float = 1.0,
    duration: float = 20.0,
    disturbance_N: float = 3.5,
    disturbance_window=(3.0, 3.5),
    path=(1.0, 1.8, 5.0),
    log_period: float = 0.01,
    log=None,
) -> dict:
    """Simulate the Fig. E.6 run; returns sampled signals (every ``log_period`` s).

    Parameters
    ----------
    configuration : {"mono-mono", "mono-bi"}
        The two actuators' arrangement (thesis (E.1)-(E.4)).
    inertia, damping : float
        Link inertia about the COM (kg m^2) and joint damping (N m s/rad), Tab. E.1.
    pid : (kp, ki, kd)
        Joint PID gains, N m/rad, N m/(rad s), N m s/rad (>= 0; the thesis gives none).
    limit : float
        Each actuator's torque limit, Nm (> 0).
    duration : float
        Simulated time, s.
    disturbance_N, disturbance_window
        The vertical tip force (N) and when it acts (s, ``[t_on, t_off)``).
    path : (x0, xf, tf)
        The cubic path along x (m, m, s), eq. (E.13).
    log : McapLog, optional
        An open :class:`~powerassist.core.logs.McapLog`: the sampled signals go to
        ``/arm0/joint`` (q1, q2 rad; qd1, qd2 rad/s), ``/arm0/end_effector`` (x, y, x_des,
        y_des, err, m) and ``/arm0/torque`` (T1_pid, T2_pid, T1, T2, N m), so a Meshcat replay
        can be made of it (``powerassist replay``).

    Returns
    -------
    dict
        ``t`` (s), ``x`` (joint states, rad and rad/s, 4 x n), ``xd`` (desired states),
        ``Td`` (PID joint torques, Nm) and ``T`` (saturated joint torques, Nm).
    """
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import LogVectorOutput

    from powerassist.systems.arm.arm_kinematics import inverse_kinematics

    limit, duration, log_period = positive(
        [limit, duration, log_period],
        "simulate_tracking: (limit [Nm], duration [s], log_period [s])",
        3,
    )
    loop = make_tracking_diagram(
        configuration,
        inertia=inertia,
        damping=damping,
        pid=pid,
        limit=limit,
        disturbance_N=disturbance_N,
        disturbance_window=disturbance_window,
        path=path,
    )
    b = DiagramBuilder()
    d = b.AddNamedSystem("tracking", loop)
    logs = {
        key: LogVectorOutput(d.GetOutputPort(port), b, log_period)
        for key, port in (
            ("x", "state"),
            ("xd", "desired_state"),
            ("Td", "desired_joint_torque"),
            ("T", "joint_torque"),
        )
    }
    root = b.Build()
    sim = Simulator(root)
    ctx = sim.get_mutable_context()
    pl = loop.GetSubsystemByName("plant")
    q0 = inverse_kinematics(np.array([float(path[0]), 0.0]), pl.params.lengths)
    pl.set_arm_states(pl.GetMyMutableContextFromRoot(ctx), np.r_[q0, 0.0, 0.0])
    sim.AdvanceTo(duration)
    out = {k: lg.FindLog(ctx).data() for k, lg in logs.items()}
    out["t"] = logs["x"].FindLog(ctx).sample_times()
    if log is not None:
        _write_log(log, out, pl.params.lengths)
    return out


def _write_log(log, out: dict, lengths) -> None:
    """The sampled signals of :func:`simulate_tracking` as the arm channels of an McapLog."""
    from powerassist.systems.arm.arm_dynamics import forward_kinematics

    X = forward_kinematics(out["x"][:2].T, lengths)  # (n, 2), m
    X_des = forward_kinematics(out["xd"][:2].T, lengths)
    err = np.hypot(*(X_des - X).T)
    joint = ("q1", "q2", "qd1", "qd2")
    log.channel(
        "/arm0/joint", joint, dict(zip(joint, ("rad", "rad", "rad/s", "rad/s"), strict=True))
    )
    ee = ("x", "y", "x_des", "y_des", "err")
    log.channel("/arm0/end_effector", ee, dict.fromkeys(ee, "m"))
    torque = ("T1_pid", "T2_pid", "T1", "T2")
    log.channel("/arm0/torque", torque, dict.fromkeys(torque, "N m"))
    for k, t in enumerate(out["t"]):
        log.write("/arm0/joint", float(t), out["x"][:, k])
        log.write("/arm0/end_effector", float(t), [*X[k], *X_des[k], err[k]])
        log.write("/arm0/torque", float(t), [*out["Td"][:, k], *out["T"][:, k]])
