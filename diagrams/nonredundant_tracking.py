"""The non-redundant arm's tracking diagram of thesis appendix E (Figs. E.4-E.6).

The arm (Tab. E.1) follows the cubic path (E.13) from x = 1 to 1.8 m in 5 s under joint PID
control, through the mono-mono or mono-bi saturation algorithms (E.11)/(E.12), with a vertical
force disturbance at the tip during a time window.
"""

from __future__ import annotations

import numpy as np

from powerassist.core.validation import as_array, positive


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

    Returns
    -------
    dict
        ``t`` (s), ``x`` (joint states, rad and rad/s, 4 x n), ``xd`` (desired states),
        ``Td`` (PID joint torques, Nm) and ``T`` (saturated joint torques, Nm).
    """
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.controllers import PidController
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import Adder, LogVectorOutput

    from powerassist.systems.arm.arm_dynamics import TwoLinkArmParameters
    from powerassist.systems.arm.arm_kinematics import inverse_kinematics
    from powerassist.systems.arm.nonredundant_arm import (
        CartesianCubicPathSource,
        NonRedundantSaturation,
        TipForceDisturbance,
    )
    from powerassist.systems.arm.two_link_arm_plant import TwoLinkArmPlant

    kp, ki, kd = as_array(pid, "simulate_tracking: pid (kp, ki, kd)")
    if min(kp, ki, kd) < 0:
        raise ValueError(f"simulate_tracking: pid gains must be >= 0; got {tuple(pid)}")
    limit, duration, log_period = positive(
        [limit, duration, log_period],
        "simulate_tracking: (limit [Nm], duration [s], log_period [s])",
        3,
    )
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
    logs = {
        "x": LogVectorOutput(pl.GetOutputPort("state"), b, log_period),
        "xd": LogVectorOutput(src.GetOutputPort("desired_state"), b, log_period),
        "Td": LogVectorOutput(pidc.get_output_port_control(), b, log_period),
        "T": LogVectorOutput(sat.GetOutputPort("joint_torque"), b, log_period),
    }
    d = b.Build()
    d.set_name(f"nonredundant_tracking_{configuration}")
    sim = Simulator(d)
    ctx = sim.get_mutable_context()
    q0 = inverse_kinematics(np.array([x0, 0.0]), p.lengths)
    pl.set_arm_states(pl.GetMyMutableContextFromRoot(ctx), np.r_[q0, 0.0, 0.0])
    sim.AdvanceTo(duration)
    out = {k: lg.FindLog(ctx).data() for k, lg in logs.items()}
    out["t"] = logs["x"].FindLog(ctx).sample_times()
    return out
