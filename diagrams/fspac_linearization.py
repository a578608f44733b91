"""Linear models of the FSPAC loop, taken from the Drake diagrams at an operating velocity.

:func:`fspac_loop` is a thin use of the generic tools: it builds the closed-loop diagram of
:func:`~powerassist.diagrams.fspac_door.make_fspac_door_diagram` (encoder quantisation left out),
puts it at the steady state of an operating velocity, and cuts it at the feedback gain's input
with :func:`powerassist.analysis.loops.open_loop`, which gives the exact sampled-data loop (the
plant's zero-order-hold discretisation at the controller's period composed with the digital
controller; native or FMU plants alike). The gain in the cut diagram is a unit constant gain, so
``L`` is the loop the gain sees: with ``y = -(v_m - v_a)`` the gain closes ``u = -K y`` (``u`` the
feedback torque), and ``K_max`` is the gain margin of ``L`` when ``L`` is stable.

Frozen-parameter analysis of the velocity loop: the drive's transmission angle is held at the
operating angle, and the door angle's effect on the plant's own dynamics (the slow drift of
``h(theta)``) is frozen; the angle is then a pure integrator the loop cannot see, removed as a
fixed mode.

:func:`linearize_plant` and :func:`linearize_controller` linearise the two parts on their own
(the piecewise construction this module used before the generic path; the tests compare both).
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (
    ConstantVectorSource,
    Demultiplexer,
    Multiplexer,
)

from powerassist.analysis.linearization import discrete_taylor_approximation, linearize
from powerassist.analysis.loops import open_loop
from powerassist.analysis.stability import remove_fixed_modes
from powerassist.diagrams.fspac_door import make_fspac_controller, make_fspac_door_diagram
from powerassist.systems.door.door_apparatus import DoorApparatus
from powerassist.systems.door.door_encoder import DoorEncoder
from powerassist.systems.door.door_plant import DoorPlant, friction_force
from powerassist.systems.fspac.velocity_dependent_triangular_gain import (
    ConstantFeedbackGain,
    vdtg_gain,
)

#: Where fspac_loop cuts the closed loop: the feedback gain's input (the velocity error).
CUT = "controller/feedback_gain.velocity_error"
#: Held at the operating point: the drive's transmission angle (frozen-parameter analysis).
HOLD = (("controller/drive", "measured_door_angle"),)
#: Frozen in the plant's own dynamics: the door angle (state 0).
FREEZE = (("plant", 0),)


@dataclass(frozen=True)
class OperatingPoint:
    """A steady motion of the door at constant velocity under a constant external torque."""

    angle: float  # rad
    velocity: float  # rad/s
    gain: float  # N m s/rad, the feedback gain value there
    torque_reference: float  # N m
    estimated_disturbance: float  # N m
    model_velocity: float  # rad/s
    actuator_force: float  # N
    external_torque: float  # N m that holds the velocity


def operating_point(
    apparatus: DoorApparatus, velocity: float, gain: float, angle: float | None = None
) -> OperatingPoint:
    """Steady state of plant and controller at ``velocity`` (rad/s) with feedback gain ``gain``.

    Controller: ``d = B_n v - Ref``, ``v_m = d / B_M``, ``Ref = K (v_m - v) - DistG d``. Plant:
    the external torque that keeps the acceleration zero against friction and the drive.
    """
    c, p = apparatus.controller, apparatus.plant
    th = np.radians(np.mean(p.angle_range_deg)) if angle is None else float(angle)
    v, K, g = float(velocity), float(gain), c.disturbance_gain
    Bn, BM = c.nominal_damping, c.model_damping
    ref = (K * v * (Bn / BM - 1) - g * Bn * v) / (1 + K / BM - g)
    d = Bn * v - ref
    vm = d / BM
    h = float(p.linkage.transmission_ratio(th))
    dh = float(p.linkage.transmission_ratio_derivative(th))
    F = ref / h
    tau = (
        p.hinge_damping * v
        + h * float(friction_force(h * v, p.friction))
        - h * F
        + p.moving_mass * h * dh * v * v
    )
    return OperatingPoint(th, v, K, ref, d, vm, F, tau)


def linearize_plant(
    apparatus: DoorApparatus, op: OperatingPoint, plant=None, freeze_angle: bool = True
) -> control.StateSpace:
    """Linear model ``actuator_force (N) -> measured_door_angle (rad)`` at ``op``.

    Continuous for a native or Model Exchange plant; discrete at its communication step for a
    Co-Simulation FMU plant (its outputs read as Drake's discrete updates read them, after its
    ``doStep``). ``freeze_angle`` drops the dependence of the dynamics on the door angle (the
    transmission ``h(theta)`` varies slowly as the door moves): a frozen-parameter analysis of
    the velocity loop. The angle itself is then a pure integrator that the velocity loop cannot
    see, which :func:`powerassist.analysis.stability.fixed_modes` recognises.
    """
    b = DiagramBuilder()
    pl = b.AddNamedSystem("plant", plant if plant is not None else DoorPlant(apparatus.plant))
    enc = b.AddNamedSystem("encoder", DoorEncoder(apparatus.plant, quantize=False))
    b.Connect(pl.GetOutputPort("slider_position"), enc.GetInputPort("slider_position"))
    b.ExportInput(pl.GetInputPort("actuator_force"), "actuator_force")
    b.ExportInput(pl.GetInputPort("external_torque"), "external_torque")
    b.ExportOutput(enc.GetOutputPort("measured_door_angle"), "measured_door_angle")
    d = b.Build()
    ctx = d.CreateDefaultContext()
    pl.set_door_state(pl.GetMyMutableContextFromRoot(ctx), op.angle, op.velocity)
    d.GetInputPort("actuator_force").FixValue(ctx, [op.actuator_force])
    d.GetInputPort("external_torque").FixValue(ctx, [op.external_torque])
    # Drake's Taylor approximation when everything converts to AutoDiffXd; through an FMU
    # plant, its directional derivatives composed with the encoder's (powerassist.linearize)
    lin = linearize(
        d,
        ctx,
        d.GetInputPort("actuator_force"),
        d.GetOutputPort("measured_door_angle"),
        freeze_states=FREEZE if freeze_angle else (),  # the slow drift of h(theta), frozen
    )
    return control.ss(lin.A, lin.B, lin.C, lin.D, lin.dt, inputs=["F"], outputs=["theta"])


def set_controller_state(
    apparatus: DoorApparatus, controller, root_context, op: OperatingPoint
) -> None:
    """Put the controller diagram's states (in ``root_context``) at the steady state ``op``."""
    c = apparatus.controller
    vel = controller.GetSubsystemByName("velocity_estimator")
    vel.set_initial_angle(vel.GetMyMutableContextFromRoot(root_context), op.angle, op.velocity)
    dob = controller.GetSubsystemByName("disturbance_observer")
    dob.GetMyMutableContextFromRoot(root_context).get_mutable_discrete_state(0).SetFromVector(
        [op.estimated_disturbance - c.nominal_inertia / c.observer_time_constant * op.velocity]
    )
    imp = controller.GetSubsystemByName("model_impedance")
    imp.GetMyMutableContextFromRoot(root_context).get_mutable_discrete_state(0).SetFromVector(
        [op.model_velocity]
    )
    delay = controller.GetSubsystemByName("delay")
    buf = delay.GetMyMutableContextFromRoot(root_context).get_mutable_discrete_state(
        0
    )  # ring buffer of (Ref, F)
    buf.SetFromVector(np.tile([op.torque_reference, op.actuator_force], buf.size() // 2))


def linearize_controller(
    apparatus: DoorApparatus,
    op: OperatingPoint,
    gain: str = "constant",
    break_loop: bool = True,
    force_after_update: bool = True,
) -> control.StateSpace:
    """Discrete linear model of the controller at ``op``.

    With ``break_loop``: inputs ``(theta, u)``, outputs ``(F, e)`` (``u`` the feedback torque,
    ``e = v_m - v_a``). Without: the whole controller with its gain, ``theta -> F``.
    """
    c = apparatus.controller
    Ts = c.sample_period
    ctl = make_fspac_controller(apparatus, gain, break_loop=break_loop, separate_drive_angle=True)
    b = DiagramBuilder()
    sub = b.AddNamedSystem("controller", ctl)
    # The drive's angle is a separate input held at the operating point (frozen angle).
    ang = b.AddSystem(ConstantVectorSource([op.angle]))
    b.Connect(ang.get_output_port(0), sub.GetInputPort("drive_door_angle"))
    if break_loop:
        demux = b.AddSystem(Demultiplexer([1, 1]))
        b.ExportInput(demux.get_input_port(0), "inputs")
        b.Connect(demux.get_output_port(0), sub.GetInputPort("measured_door_angle"))
        b.Connect(demux.get_output_port(1), sub.GetInputPort("feedback_torque"))
        mux = b.AddSystem(Multiplexer([1, 1]))
        b.Connect(sub.GetOutputPort("actuator_force"), mux.get_input_port(0))
        b.Connect(sub.GetOutputPort("velocity_error"), mux.get_input_port(1))
        b.ExportOutput(mux.get_output_port(0), "outputs")
    else:
        b.ExportInput(sub.GetInputPort("measured_door_angle"), "inputs")
        b.ExportOutput(sub.GetOutputPort("actuator_force"), "outputs")
    d = b.Build()
    ctx = d.CreateDefaultContext()
    set_controller_state(apparatus, ctl, ctx, op)
    u0 = op.gain * (op.model_velocity - op.velocity)
    d.GetInputPort("inputs").FixValue(ctx, [op.angle, u0] if break_loop else [op.angle])
    A, B, Cm, D, period = discrete_taylor_approximation(
        d, ctx, d.GetInputPort("inputs"), d.GetOutputPort("outputs")
    )
    if abs(period - Ts) > 1e-12:
        raise RuntimeError(
            f"linearize_controller: expected a discrete system at {Ts} s; got period {period}"
        )
    # The force is the output of the one-sample delay, held by Drake over [t_n, t_n+1) from the
    # state *after* the update at t_n. In the usual discrete-time reading (y[n] from x[n]) that
    # is C x[n+1] = C A x[n] + C B u[n]; taking C x[n] would add a second sample of delay.
    # (force_after_update=False: the force as a Co-Simulation plant's doStep reads it, before
    # the controller's update at t_n.)
    if force_after_update:
        D[0, :] = Cm[0, :] @ B + D[0, :]
        Cm[0, :] = Cm[0, :] @ A
    if break_loop:
        return control.ss(A, B, Cm, D, Ts, inputs=["theta", "u"], outputs=["F", "e"])
    return control.ss(A, B, Cm, D, Ts, inputs=["theta"], outputs=["F"])


@dataclass(frozen=True)
class FspacLoop:
    """The linear loop at one operating point."""

    op: OperatingPoint
    L: (
        control.StateSpace
    )  # u -> y = -e, discrete, the door-angle integrator removed; u = -K y closes it
    closed_loop_vdtg: control.StateSpace | None  # the loop with the VD-TG inside, closed
    L_full: control.StateSpace | None = None  # L with every state of the diagram, named


_DIAGRAMS: dict = {}  # (id(apparatus), gain, plant key) -> (apparatus, plant source, diagram)


def fspac_loop_diagram(apparatus: DoorApparatus, gain: str = "unit", plant=None):
    """The closed-loop diagram ``fspac_loop`` linearises (built once per apparatus, gain, plant).

    ``gain``: ``"unit"`` (a unit constant gain, for the cut loop) or ``"vdtg"``. ``plant``: None
    (``DoorPlant``), a plant system, or a callable making one (a System can sit in one diagram
    only; the VD-TG loop needs its own).
    """
    key = (id(apparatus), gain, id(plant))
    hit = _DIAGRAMS.get(key)
    if hit is not None and hit[0] is apparatus and hit[1] is plant:
        return hit[2]
    pl = plant() if callable(plant) and not hasattr(plant, "get_name") else plant
    fg = ConstantFeedbackGain(1.0) if gain == "unit" else None
    d = make_fspac_door_diagram(
        apparatus,
        None if gain == "unit" else "vdtg",
        "none",
        quantize=False,
        plant=pl,
        feedback_gain=fg,
    )
    _DIAGRAMS[key] = (apparatus, plant, d)
    return d


def set_operating_point(apparatus: DoorApparatus, diagram, context, op: OperatingPoint) -> None:
    """Put a closed-loop door diagram (``user="none"``) at the steady state ``op``."""
    plant = diagram.GetSubsystemByName("plant")
    plant.set_door_state(plant.GetMyMutableContextFromRoot(context), op.angle, op.velocity)
    diagram.GetInputPort("external_torque").FixValue(context, [op.external_torque])
    set_controller_state(apparatus, diagram.GetSubsystemByName("controller"), context, op)
    if diagram.HasSubsystemNamed("drive_lag"):  # the force loop's lag, in steady state
        lag = diagram.GetSubsystemByName("drive_lag")
        lag.set_initial_output_value(lag.GetMyMutableContextFromRoot(context), [op.actuator_force])


def fspac_loop(
    apparatus: DoorApparatus,
    velocity: float,
    angle: float | None = None,
    with_vdtg: bool = True,
    plant=None,
) -> FspacLoop:
    """Linear loop ``L(z)`` cut at the gain, at door ``velocity`` (rad/s).

    ``plant``: None (``DoorPlant``), a door plant system (e.g. ``FmuDoorPlant``), or a callable
    making one (needed with ``with_vdtg``, whose loop has its own plant). ``with_vdtg`` also
    linearises the loop with the VD-TG in place (gain ``VDTG(v)`` plus the term ``VDTG'(v) e0``
    of its velocity dependence), closed, for an eigenvalue check.
    """
    c = apparatus.controller
    K_v = float(vdtg_gain(velocity, c.vdtg))
    op = operating_point(apparatus, velocity, K_v, angle)
    d = fspac_loop_diagram(apparatus, "unit", plant)
    lp = open_loop(
        d,
        CUT,
        operating_point=lambda dg, ctx: set_operating_point(apparatus, dg, ctx, op),
        hold=HOLD,
        freeze_states=FREEZE,
    )
    if abs(lp.dt - c.sample_period) > 1e-12:
        raise RuntimeError(f"fspac_loop: expected a loop at {c.sample_period} s; got {lp.dt}")
    closed = None
    if with_vdtg:
        if plant is not None and hasattr(plant, "get_name"):
            raise ValueError(
                "fspac_loop: with_vdtg needs a second plant; pass plant as a callable that makes one"
            )
        dv = fspac_loop_diagram(apparatus, "vdtg", plant)
        ctx = dv.CreateDefaultContext()
        set_operating_point(apparatus, dv, ctx, op)
        closed = remove_fixed_modes(
            linearize(dv, ctx, "external_torque", "actuator_force", hold=HOLD, freeze_states=FREEZE)
        )
    return FspacLoop(op, lp.L, closed, lp.L_full)
