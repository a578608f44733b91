"""FSPAC of the door apparatus (thesis Figs. 3.1-3.2): the controller and the closed loop.

The controller is the generic FSPAC controller
(:mod:`powerassist.systems.fspac.fspac_controller`, its wiring drawn there) with the door as its
nominal plant and the door's drive between the reference and the delay: a thin adapter,
:func:`make_fspac_door_controller`. Digital at ``sample_period`` (1 kHz) with a one-sample
computation delay::

    measured angle -> velocity_estimator -> v_a ------------------------------+
                                             |                                 |
            applied torque --> disturbance_observer -> d_hat -> model_impedance -> v_m
                                             |                                 |
                       feedback_gain(|v_a|) * (v_m - v_a) - DistG d_hat = Ref  |
                       Ref -> drive (F = Ref / h) -> one-sample delay -> rail force

With ``T0 = T1`` one observer gives both the disturbance and the force to assist (Fig. 3.2).
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder, PortDataType
from pydrake.systems.primitives import FirstOrderLowPassFilter

from powerassist.systems.door.door_apparatus import DoorApparatus
from powerassist.systems.door.door_drive import DoorDrive
from powerassist.systems.door.door_encoder import DoorEncoder
from powerassist.systems.door.door_plant import DoorPlant
from powerassist.systems.door.hand_contact_input import (
    HandContactInput,
    HandParameters,
    default_hand_schedule,
)
from powerassist.systems.door.hanging_weight_input import HangingWeightInput
from powerassist.systems.fspac.fspac_controller import (
    FspacDesign,
    NominalPlant,
    add_fspac_controller,
)
from powerassist.systems.fspac.fspac_controller import (
    make_fspac_controller as generic_fspac_controller,
)

GAINS = ("constant", "vdtg")
INPUTS = ("weight", "hand", "none")


def _gain_label(where: str, gain: str | None, feedback_gain) -> str:
    """The gain's name for the diagram's name, checking ``gain`` against ``feedback_gain``."""
    if feedback_gain is not None:
        if gain is not None:
            raise ValueError(
                f"{where}: give gain={gain!r} or feedback_gain=..., not both (your feedback_gain "
                "replaces the named gain)"
            )
        return feedback_gain.get_name() or type(feedback_gain).__name__
    gain = "vdtg" if gain is None else gain
    if gain not in GAINS:
        raise ValueError(f"{where}: gain must be one of {GAINS}; got {gain!r}")
    return gain


#: Outputs of the closed-loop diagram, in the order :func:`log_signals` logs them.
SIGNALS = (
    "door_angle",
    "door_velocity",
    "drive_torque",
    "torque_reference",
    "estimated_disturbance",
    "model_velocity",
    "feedback_gain",
    "measured_velocity",
    "external_torque",
    "actuator_force",
)


def door_nominal_plant(apparatus: DoorApparatus) -> NominalPlant:
    """The door as the FSPAC observer models it: ``J_n``, ``B_n`` about the hinge (rotary)."""
    c = apparatus.controller
    return NominalPlant(c.nominal_inertia, c.nominal_damping, kind="rotary")


def door_fspac_design(apparatus: DoorApparatus) -> FspacDesign:
    """The door controller's parameters (Tabs. 4.3-4.6) as an :class:`FspacDesign`."""
    c = apparatus.controller
    return FspacDesign(
        model_inertia=c.model_inertia,
        model_damping=c.model_damping,
        observer_time_constant=c.observer_time_constant,
        sample_period=c.sample_period,
        velocity_filter_time_constant=c.velocity_filter_time_constant,
        disturbance_gain=c.disturbance_gain,
        # one sample of computation delay, plus the optional unmodelled extra delay (issue #11)
        delay_samples=1 + c.extra_delay_samples,
    )


def make_fspac_door_controller(
    apparatus: DoorApparatus,
    gain: str | None = None,
    *,
    break_loop: bool = False,
    feedback_gain=None,
    separate_drive_angle: bool = False,
) -> Diagram:
    """The door's FSPAC controller (thesis Fig. 3.1 with a constant gain, Fig. 3.2 with VD-TG).

    A thin adapter: the generic controller
    (:func:`powerassist.systems.fspac.fspac_controller.add_fspac_controller`) with the door's
    nominal plant (:func:`door_nominal_plant`), parameters (:func:`door_fspac_design`) and its
    drive (:class:`DoorDrive`: the transmission ``F = T_ref / h(theta)`` and the force limit),
    its ports named as the door's always were.

    Parameters
    ----------
    apparatus : DoorApparatus
        Controller parameters (Tabs. 4.3-4.6) and the drive (force limit, linkage).
    gain : {"constant", "vdtg"}, optional
        The feedback gain (default ``"vdtg"``); not together with ``feedback_gain``.
    break_loop : bool
        Leave the gain out: the diagram then has the input ``feedback_torque`` (N m) and the
        output ``velocity_error`` (rad/s), the two ends of the loop broken at the gain, for
        linear analysis.
    feedback_gain : System, optional
        A system with the gain's ports (``door_velocity`` or ``velocity``, ``velocity_error``
        -> ``feedback_torque`` or ``feedback_command``, ``feedback_gain``) to use instead of a
        named ``gain``; the diagram's name then carries the system's name (or its type's).
    separate_drive_angle : bool
        Give the drive its own input ``drive_door_angle`` (rad) instead of sharing
        ``measured_door_angle``; used to freeze the angle in a linearisation.

    Returns
    -------
    Diagram
        Input ``measured_door_angle`` (rad); outputs ``actuator_force`` (N, held one sample),
        ``torque_reference`` (the applied T1 reference, N m), ``measured_velocity`` (rad/s),
        ``estimated_disturbance`` (N m), ``model_velocity`` (rad/s), ``velocity_error``
        (rad/s) and, unless ``break_loop``, ``feedback_gain`` (N m s/rad).
    """
    gain = _gain_label("make_fspac_controller", gain, feedback_gain)
    c = apparatus.controller
    law = None
    if not break_loop:
        law = feedback_gain
        if law is None:
            law = c.constant_gain if gain == "constant" else c.vdtg
    b = DiagramBuilder()
    parts = add_fspac_controller(
        b,
        door_nominal_plant(apparatus),
        door_fspac_design(apparatus),
        law,
        drive=DoorDrive(apparatus.plant),
        break_loop=break_loop,
    )
    angle_in = b.ExportInput(parts.position_inputs[0], "measured_door_angle")
    if separate_drive_angle:
        b.ExportInput(parts.drive_position, "drive_door_angle")
    else:
        b.ConnectInput(angle_in, parts.drive_position)
    if break_loop:
        b.ExportInput(parts.feedback_input, "feedback_torque")
    else:
        b.ExportOutput(parts.feedback_gain, "feedback_gain")
    b.ExportOutput(parts.actuator_command, "actuator_force")
    b.ExportOutput(parts.reference, "torque_reference")
    b.ExportOutput(parts.velocity_estimate, "measured_velocity")
    b.ExportOutput(parts.estimated_disturbance, "estimated_disturbance")
    b.ExportOutput(parts.model_velocity, "model_velocity")
    b.ExportOutput(parts.velocity_error, "velocity_error")
    d = b.Build()
    d.set_name(f"fspac_controller_{apparatus.name}_{gain}")
    return d


def make_fspac_controller(plant, *args, **kwargs) -> Diagram:
    """The FSPAC controller: for any plant, or the door's.

    ``make_fspac_controller(NominalPlant(...), FspacDesign(...), gain=...)`` is
    :func:`powerassist.systems.fspac.fspac_controller.make_fspac_controller` (ports
    ``position``, ``velocity_estimate``, ``user_force_estimate``, ``command``);
    ``make_fspac_controller(apparatus, gain, ...)`` with a :class:`DoorApparatus` is
    :func:`make_fspac_door_controller` (the door's port names).
    """
    if isinstance(plant, DoorApparatus):
        return make_fspac_door_controller(plant, *args, **kwargs)
    return generic_fspac_controller(plant, *args, **kwargs)


def make_fspac_door_diagram(
    apparatus: DoorApparatus,
    gain: str | None = None,
    user: str = "weight",
    *,
    hand: HandParameters | None = None,
    quantize: bool = True,
    plant=None,
    feedback_gain=None,
) -> Diagram:
    """The closed loop: door plant, encoder, FSPAC controller and an input.

    Parameters
    ----------
    apparatus : DoorApparatus
        ``LOW_FRICTION`` or ``HIGH_FRICTION`` (or your own).
    gain : {"constant", "vdtg"}, optional
        FSPAC with constant impedance or with the VD-TG (default ``"vdtg"``); not together
        with ``feedback_gain``.
    user : {"weight", "hand", "none"}
        The constant-magnitude-force input (Fig. 4.5), a user's hand (Figs. 4.8, 4.11), or
        none: the plant's ``external_torque`` (N m) is then an input of the diagram.
    hand : HandParameters, optional
        The hand's schedule; default :func:`default_hand_schedule`.
    quantize : bool
        Quantise the encoder (default True).
    plant : System, optional
        A plant with the ports of :class:`DoorPlant` to use instead (a swappable part).
    feedback_gain : System, optional
        Your own gain law instead of ``gain``, passed to :func:`make_fspac_controller`.

    Returns
    -------
    Diagram
        Outputs :data:`SIGNALS` (plus ``hand_contact`` and ``hand_force`` with a hand).
        Subsystems: ``plant``, ``encoder``, ``controller``, ``user``, and ``drive_lag``
        (a first-order lag on the rail force) when ``apparatus.plant.drive_time_constant > 0``.
        Named
        ``fspac_door_APPARATUS_GAIN_USER``, GAIN the gain's name or your system's.

    Notes
    -----
    Signs: angles, velocities and every torque about the hinge (``drive_torque``,
    ``torque_reference``, ``external_torque``, ``estimated_disturbance``) are positive in the
    direction of increasing door angle. ``actuator_force`` is the force along the rail, and
    ``drive_torque = h(theta) * actuator_force`` with ``h = ds/dtheta``: on the low-friction
    door (linear motor along x) ``h < 0`` over the whole range (-0.14 to -0.44 m/rad), so the
    rail force has the opposite sign to the torque it makes; on the high-friction door
    (ballscrew along y) ``h > 0``. The drive inverts ``h`` (``F = T_ref / h``), so the
    controller works with torques only. The weight pulls the door towards
    ``apparatus.home_angle_deg`` (a negative torque from the release angle).
    """
    if not isinstance(apparatus, DoorApparatus):
        raise TypeError(
            "make_fspac_door_diagram: apparatus must be a DoorApparatus (LOW_FRICTION, "
            f"HIGH_FRICTION or door_apparatus('low'|'high')); got {apparatus!r}"
        )
    gain = _gain_label("make_fspac_door_diagram", gain, feedback_gain)
    if user not in INPUTS:
        raise ValueError(f"make_fspac_door_diagram: user must be one of {INPUTS}; got {user!r}")
    b = DiagramBuilder()
    p = b.AddNamedSystem("plant", plant if plant is not None else DoorPlant(apparatus.plant))
    enc = b.AddNamedSystem("encoder", DoorEncoder(apparatus.plant, quantize))
    ctl = b.AddNamedSystem(
        "controller",
        make_fspac_door_controller(
            apparatus, None if feedback_gain is not None else gain, feedback_gain=feedback_gain
        ),
    )
    b.Connect(p.GetOutputPort("slider_position"), enc.GetInputPort("slider_position"))
    b.Connect(enc.GetOutputPort("measured_door_angle"), ctl.GetInputPort("measured_door_angle"))
    tau_c = apparatus.plant.drive_time_constant
    if tau_c > 0:  # the amplifier's force loop as a first-order lag (issue #11; off when 0)
        lag = b.AddNamedSystem("drive_lag", FirstOrderLowPassFilter(tau_c, 1))
        b.Connect(ctl.GetOutputPort("actuator_force"), lag.get_input_port())
        b.Connect(lag.get_output_port(), p.GetInputPort("actuator_force"))
    else:
        b.Connect(ctl.GetOutputPort("actuator_force"), p.GetInputPort("actuator_force"))
    if user == "weight":
        src = b.AddNamedSystem(
            "user",
            HangingWeightInput(
                apparatus.weight_mass,
                apparatus.plant.door_length,
                apparatus.pulley_position,
                np.radians(apparatus.home_angle_deg),
            ),
        )
        b.Connect(p.GetOutputPort("door_angle"), src.GetInputPort("door_angle"))
        ext = src.GetOutputPort("external_torque")
    elif user == "hand":
        src = b.AddNamedSystem(
            "user",
            HandContactInput(
                hand or default_hand_schedule(apparatus.name), apparatus.controller.sample_period
            ),
        )
        b.Connect(p.GetOutputPort("door_angle"), src.GetInputPort("door_angle"))
        b.Connect(p.GetOutputPort("door_velocity"), src.GetInputPort("door_velocity"))
        b.ExportOutput(src.GetOutputPort("hand_contact"), "hand_contact")
        b.ExportOutput(src.GetOutputPort("hand_force"), "hand_force")
        b.ExportOutput(src.GetOutputPort("hand_stroke_active"), "hand_stroke_active")
        ext = src.GetOutputPort("external_torque")
    else:
        ext = None
        b.ExportInput(p.GetInputPort("external_torque"), "external_torque")
    if ext is not None:
        b.Connect(ext, p.GetInputPort("external_torque"))
    for name in ("door_angle", "door_velocity", "drive_torque"):
        b.ExportOutput(p.GetOutputPort(name), name)
    for name in (
        "torque_reference",
        "estimated_disturbance",
        "model_velocity",
        "feedback_gain",
        "measured_velocity",
        "actuator_force",
    ):
        b.ExportOutput(ctl.GetOutputPort(name), name)
    if ext is not None:
        b.ExportOutput(ext, "external_torque")
    d = b.Build()
    d.set_name(f"fspac_door_{apparatus.name}_{gain}_{user}")
    d.apparatus = apparatus  # for simulate_fspac's defaults (the release angle)
    return d


def simulate_fspac(
    diagram: Diagram,
    duration: float,
    initial_angle: float | None = None,
    *,
    initial_velocity: float = 0.0,
    external_torque: float | None = None,
    log_period: float = 1e-3,
    accuracy: float = 1e-6,
    initialize=None,
    log=None,
) -> dict[str, np.ndarray]:
    """Simulate a closed-loop door diagram from rest and return its logged signals.

    Parameters
    ----------
    diagram : Diagram
        From :func:`make_fspac_door_diagram`.
    duration : float
        Simulated time, s.
    initial_angle : float, optional
        Door angle at t = 0, rad (the door is released there). Default: the apparatus'
        release angle (``apparatus.release_angle_deg``, 67 deg, thesis Sec. 4.1.3) of a
        diagram from :func:`make_fspac_door_diagram`.
    initial_velocity : float
        Door velocity at t = 0, rad/s.
    external_torque : float, optional
        N m, a constant for a diagram built with ``user="none"``.
    log_period : float
        Sample period of the logs, s.
    accuracy : float
        Target accuracy of the error-controlled integrator (RK3).
    initialize : callable, optional
        ``initialize(diagram, root_context)`` after the default initial state is set, e.g. to
        start the controller at a steady state.
    log : McapLog, optional
        An open :class:`~powerassist.core.logs.McapLog`: the signals are written to it, one
        channel per part (:data:`LOG_CHANNELS`, fields with their units: an FMU plant's as
        the FMU declares them), also when the run fails (what was simulated until then).

    Returns
    -------
    dict
        ``"time"`` (s) and one array per output port of the diagram (SI units as the ports).

    Raises
    ------
    RuntimeError
        If the simulation fails or a signal becomes non-finite, naming the signal and time.
    """
    if initial_angle is None:
        apparatus = getattr(diagram, "apparatus", None)
        if apparatus is None:
            raise ValueError(
                f"simulate_fspac: give initial_angle (rad) for {diagram.get_name()!r}, which "
                "make_fspac_door_diagram did not build (no apparatus to take the release angle from)"
            )
        initial_angle = float(np.radians(apparatus.release_angle_deg))
    check_run_arguments(
        duration=duration,
        initial_angle=initial_angle,
        initial_velocity=initial_velocity,
        log_period=log_period,
        accuracy=accuracy,
        external_torque=external_torque,
    )
    from pydrake.systems.analysis import Simulator

    first = getattr(diagram, "_fspac_log_period", None)
    if first is not None and first != log_period:
        raise ValueError(
            f"simulate_fspac: {diagram.get_name()!r} was first simulated with log_period "
            f"{first} s; a diagram keeps its log period (build another one for "
            f"log_period {log_period} s)"
        )
    diagram._fspac_log_period = log_period
    # A Simulator of the diagram itself, made per run and dropped after it: nothing outlives
    # the run, so a diagram the caller drops is freed (a process-wide cache of roots and
    # Simulators, keyed by id(diagram), kept every diagram ever simulated: 3.4 MB each).
    sim = Simulator(diagram)
    ctx = sim.get_mutable_context()
    plant = diagram.GetSubsystemByName("plant")
    plant.set_door_state(plant.GetMyMutableContextFromRoot(ctx), initial_angle, initial_velocity)
    if diagram.HasInputPort("external_torque"):
        if external_torque is None:
            raise ValueError(
                f"{diagram.get_name()}: give external_torque for a diagram with user='none'"
            )
        diagram.GetInputPort("external_torque").FixValue(ctx, [external_torque])
    ctl = diagram.GetSubsystemByName("controller")
    vel = ctl.GetSubsystemByName("velocity_estimator")
    vel.set_initial_angle(vel.GetMyMutableContextFromRoot(ctx), initial_angle, initial_velocity)
    if initialize is not None:
        initialize(diagram, ctx)
    integ = sim.get_mutable_integrator()
    integ.set_target_accuracy(accuracy)
    integ.set_maximum_step_size(log_period)
    ports = [diagram.get_output_port(i) for i in range(diagram.num_output_ports())]
    names = [p.get_name() for p in ports]
    rows, times = [], []
    # element 0 of each output, read from the port's BasicVector (the same double as
    # ``Eval(ctx)[0]``, without the array Eval copies out); a port of another kind is Eval'ed
    vector = PortDataType.kVectorValued
    readers = [
        (lambda c, ev=p.EvalBasicVector: ev(c).GetAtIndex(0))
        if p.get_data_type() == vector
        else (lambda c, ev=p.Eval: ev(c)[0])
        for p in ports
    ]

    def sample():
        # what a log sink publishes at t_k: the outputs after the step to t_k, before the
        # discrete updates at t_k (the simulator handles those at the start of the next step)
        times.append(ctx.get_time())
        rows.append([read(ctx) for read in readers])

    n = int(np.floor(duration / log_period + 1e-9))
    while n > 0 and n * log_period > duration:  # the sinks' times: k * period <= duration
        n -= 1
    sim.Initialize()
    try:
        sample()
        for k in range(1, n + 1):
            sim.AdvanceTo(k * log_period)  # k * period: the times a periodic event has
            sample()
        if duration > n * log_period:
            sim.AdvanceTo(duration)
    except (RuntimeError, ValueError, SystemExit) as err:  # Drake aborts with SystemExit
        if log is not None:
            write_fspac_log(log, _signals(names, times, rows), _plant_units(plant))
        raise RuntimeError(
            f"{diagram.get_name()}: simulation failed at t = {ctx.get_time():.4f} s: {err}"
        ) from err
    out = _signals(names, times, rows)
    if log is not None:
        write_fspac_log(log, out, _plant_units(plant))
    for name in names:
        bad = ~np.isfinite(out[name])
        if bad.any():
            k = int(np.argmax(bad))
            raise RuntimeError(
                f"{diagram.get_name()}: signal {name!r} is not finite at t = {out['time'][k]:.4f} s"
            )
    return out


def _signals(names, times, rows) -> dict[str, np.ndarray]:
    """``{"time": s, name: values}`` from the sampled rows."""
    data = np.asarray(rows, dtype=float).reshape(len(times), len(names))
    out = {"time": np.asarray(times, dtype=float)}
    for j, name in enumerate(names):
        out[name] = data[:, j].copy()
    return out


def check_run_arguments(**kwargs) -> None:
    """Refuse non-finite or out-of-range run arguments before Drake sees them.

    ``duration``, ``log_period`` and ``accuracy`` must be finite and > 0; angles, velocities
    and torques finite (Drake would abort with SystemExit on some of these).
    """
    for name, v in kwargs.items():
        if v is None:
            continue
        try:
            x = float(v)
        except (TypeError, ValueError):
            raise ValueError(f"simulate_fspac: {name} must be a number; got {v!r}") from None
        if not np.isfinite(x):
            raise ValueError(f"simulate_fspac: {name} must be finite; got {x}")
        if name in ("duration", "log_period", "accuracy") and x <= 0:
            raise ValueError(f"simulate_fspac: {name} must be > 0; got {x}")


#: Units of the closed loop's signals (SI; torques about the hinge).
SIGNAL_UNITS = {
    "door_angle": "rad",
    "door_velocity": "rad/s",
    "drive_torque": "N m",
    "torque_reference": "N m",
    "estimated_disturbance": "N m",
    "model_velocity": "rad/s",
    "feedback_gain": "N m s/rad",
    "measured_velocity": "rad/s",
    "external_torque": "N m",
    "actuator_force": "N",
    "hand_contact": "1 in contact, 0 not",
    "hand_force": "N",
    "hand_stroke_active": "1 during a stroke, 0 not",
}

#: MCAP channels of :func:`simulate_fspac` (``log=``): topic -> signals (fields).
LOG_CHANNELS = {
    "/door/plant": ("door_angle", "door_velocity", "drive_torque", "actuator_force"),
    "/door/controller": (
        "measured_velocity",
        "model_velocity",
        "estimated_disturbance",
        "feedback_gain",
        "torque_reference",
    ),
    "/door/user": ("external_torque", "hand_contact", "hand_force", "hand_stroke_active"),
}


def _plant_units(plant) -> dict[str, str]:
    """The units an FMU plant declares for its ports (none for the native plant)."""
    from powerassist.systems.fmi.fmu_units import port_units

    return port_units(plant)


def write_fspac_log(log, signals: dict[str, np.ndarray], units: dict | None = None) -> None:
    """Write a door run's signals (``{"time": s, name: values}``) to an open ``McapLog``.

    One channel per part (:data:`LOG_CHANNELS`); signals the diagram lacks are left out, others
    go to ``/door/other``. ``units`` overrides :data:`SIGNAL_UNITS` (e.g. an FMU's declared
    units).
    """
    units = {**SIGNAL_UNITS, **(units or {})}
    t = signals["time"]
    names = [n for n in signals if n != "time"]
    known = {n for fields in LOG_CHANNELS.values() for n in fields}
    channels = {
        topic: [n for n in fields if n in signals] for topic, fields in LOG_CHANNELS.items()
    }
    channels["/door/other"] = [n for n in names if n not in known]
    for topic, fields in channels.items():
        if not fields:
            continue
        log.channel(topic, fields, {n: units[n] for n in fields if n in units})
        data = np.column_stack([signals[n] for n in fields])
        for k in range(len(t)):
            log.write(topic, float(t[k]), data[k])
