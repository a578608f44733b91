"""FSPAC of the door apparatus (thesis Figs. 3.1-3.2): the controller and the closed loop.

The controller is digital, at ``sample_period`` (1 kHz) with a one-sample computation delay::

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
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import (
    Demultiplexer,
    DiscreteTimeDelay,
    FirstOrderLowPassFilter,
    MatrixGain,
    Multiplexer,
)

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
from powerassist.systems.fspac.disturbance_observer import DisturbanceObserver
from powerassist.systems.fspac.model_impedance import ModelImpedance
from powerassist.systems.fspac.velocity_dependent_triangular_gain import (
    ConstantFeedbackGain,
    VelocityDependentTriangularGain,
)
from powerassist.systems.fspac.velocity_estimator import VelocityEstimator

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


def make_fspac_controller(
    apparatus: DoorApparatus,
    gain: str | None = None,
    *,
    break_loop: bool = False,
    feedback_gain=None,
    separate_drive_angle: bool = False,
) -> Diagram:
    """The digital FSPAC controller (thesis Fig. 3.1 with a constant gain, Fig. 3.2 with VD-TG).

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
        A system with the gain's ports (``door_velocity``, ``velocity_error`` ->
        ``feedback_torque``, ``feedback_gain``) to use instead of a named ``gain``; the
        diagram's name then carries the system's name (or its type's).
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
    Ts = c.sample_period
    b = DiagramBuilder()
    vel = b.AddNamedSystem(
        "velocity_estimator", VelocityEstimator(c.velocity_filter_time_constant, Ts)
    )
    dob = b.AddNamedSystem(
        "disturbance_observer",
        DisturbanceObserver(c.nominal_inertia, c.nominal_damping, c.observer_time_constant, Ts),
    )
    imp = b.AddNamedSystem("model_impedance", ModelImpedance(c.model_inertia, c.model_damping, Ts))
    err_mux = b.AddNamedSystem("error_mux", Multiplexer([1, 1]))
    err = b.AddNamedSystem("velocity_error", MatrixGain(np.array([[1.0, -1.0]])))
    ref_mux = b.AddNamedSystem("reference_mux", Multiplexer([1, 1]))
    ref = b.AddNamedSystem("torque_reference", MatrixGain(np.array([[1.0, -c.disturbance_gain]])))
    drive = b.AddNamedSystem("drive", DoorDrive(apparatus.plant))
    hold_mux = b.AddNamedSystem("hold_mux", Multiplexer([1, 1]))
    # one sample of computation delay, plus the optional unmodelled extra delay (issue #11)
    delay = b.AddNamedSystem("delay", DiscreteTimeDelay(Ts, 1 + c.extra_delay_samples, 2))
    hold = b.AddNamedSystem("hold_demux", Demultiplexer([1, 1]))

    angle_in = b.ExportInput(vel.GetInputPort("measured_door_angle"), "measured_door_angle")
    if separate_drive_angle:
        b.ExportInput(drive.GetInputPort("measured_door_angle"), "drive_door_angle")
    else:
        b.ConnectInput(angle_in, drive.GetInputPort("measured_door_angle"))
    b.Connect(vel.GetOutputPort("door_velocity"), dob.GetInputPort("door_velocity"))
    b.Connect(dob.GetOutputPort("estimated_disturbance"), imp.GetInputPort("estimated_force"))
    b.Connect(imp.GetOutputPort("model_velocity"), err_mux.get_input_port(0))
    b.Connect(vel.GetOutputPort("door_velocity"), err_mux.get_input_port(1))
    b.Connect(err_mux.get_output_port(0), err.get_input_port(0))
    if break_loop:
        b.ExportInput(ref_mux.get_input_port(0), "feedback_torque")
    else:
        fg = feedback_gain
        if fg is None:
            fg = (
                ConstantFeedbackGain(c.constant_gain)
                if gain == "constant"
                else VelocityDependentTriangularGain(c.vdtg)
            )
        fg = b.AddNamedSystem("feedback_gain", fg)
        b.Connect(vel.GetOutputPort("door_velocity"), fg.GetInputPort("door_velocity"))
        b.Connect(err.get_output_port(0), fg.GetInputPort("velocity_error"))
        b.Connect(fg.GetOutputPort("feedback_torque"), ref_mux.get_input_port(0))
        b.ExportOutput(fg.GetOutputPort("feedback_gain"), "feedback_gain")
    b.Connect(dob.GetOutputPort("estimated_disturbance"), ref_mux.get_input_port(1))
    b.Connect(ref_mux.get_output_port(0), ref.get_input_port(0))
    b.Connect(ref.get_output_port(0), drive.GetInputPort("torque_reference"))
    b.Connect(ref.get_output_port(0), hold_mux.get_input_port(0))
    b.Connect(drive.GetOutputPort("actuator_force"), hold_mux.get_input_port(1))
    b.Connect(hold_mux.get_output_port(0), delay.get_input_port())
    b.Connect(delay.get_output_port(), hold.get_input_port(0))
    b.Connect(hold.get_output_port(0), dob.GetInputPort("applied_torque"))
    b.ExportOutput(hold.get_output_port(1), "actuator_force")
    b.ExportOutput(hold.get_output_port(0), "torque_reference")
    b.ExportOutput(vel.GetOutputPort("door_velocity"), "measured_velocity")
    b.ExportOutput(dob.GetOutputPort("estimated_disturbance"), "estimated_disturbance")
    b.ExportOutput(imp.GetOutputPort("model_velocity"), "model_velocity")
    b.ExportOutput(err.get_output_port(0), "velocity_error")
    d = b.Build()
    d.set_name(f"fspac_controller_{apparatus.name}_{gain}")
    return d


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
        make_fspac_controller(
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
    root, sim, loggers = _simulator(diagram, log_period)
    ctx = sim.get_mutable_context()
    root.SetDefaultContext(ctx)  # a reused diagram starts every run from its defaults
    ctx.SetTime(0.0)
    for lg in loggers.values():
        lg.FindMutableLog(ctx).Clear()
    plant = diagram.GetSubsystemByName("plant")
    plant.set_door_state(plant.GetMyMutableContextFromRoot(ctx), initial_angle, initial_velocity)
    if diagram.HasInputPort("external_torque"):
        if external_torque is None:
            raise ValueError(
                f"{diagram.get_name()}: give external_torque for a diagram with user='none'"
            )
        root.GetInputPort("external_torque").FixValue(ctx, [external_torque])
    ctl = diagram.GetSubsystemByName("controller")
    vel = ctl.GetSubsystemByName("velocity_estimator")
    vel.set_initial_angle(vel.GetMyMutableContextFromRoot(ctx), initial_angle, initial_velocity)
    if initialize is not None:
        initialize(diagram, ctx)
    integ = sim.get_mutable_integrator()
    integ.Reset()  # forget the step sizes of a previous run of this diagram
    integ.set_target_accuracy(accuracy)
    integ.set_maximum_step_size(log_period)
    sim.Initialize()
    try:
        sim.AdvanceTo(duration)
    except (RuntimeError, ValueError, SystemExit) as err:  # Drake aborts with SystemExit
        if log is not None:
            write_fspac_log(log, _logged(loggers, ctx), _plant_units(plant))
        raise RuntimeError(
            f"{diagram.get_name()}: simulation failed at t = {ctx.get_time():.4f} s: {err}"
        ) from err
    if log is not None:
        write_fspac_log(log, _logged(loggers, ctx), _plant_units(plant))
    out = {"time": None}
    for n, lg in loggers.items():
        log = lg.FindLog(ctx)
        if out["time"] is None:
            out["time"] = log.sample_times().copy()
        data = log.data()[0].copy()
        bad = ~np.isfinite(data)
        if bad.any():
            k = int(np.argmax(bad))
            raise RuntimeError(
                f"{diagram.get_name()}: signal {n!r} is not finite at t = {out['time'][k]:.4f} s"
            )
        out[n] = data
    return out


#: Root diagram, Simulator and log sinks of every door diagram simulated in this process.
#: pydrake never frees Python systems (drake#22515): a diagram is built once and reused.
_SIMULATORS: dict[int, tuple] = {}


def _simulator(diagram: Diagram, log_period: float):
    """The (root, Simulator, loggers) of ``diagram``, built on its first run and then reused."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.primitives import LogVectorOutput

    got = _SIMULATORS.get(id(diagram))
    if got is not None and got[0] is diagram:
        if got[4] != log_period:
            raise ValueError(
                f"simulate_fspac: {diagram.get_name()!r} was first simulated with log_period "
                f"{got[4]} s; a diagram keeps its log period (build another one for "
                f"log_period {log_period} s)"
            )
        return got[1:4]
    b = DiagramBuilder()
    d = b.AddNamedSystem("closed_loop", diagram)
    if diagram.HasInputPort("external_torque"):
        b.ExportInput(d.GetInputPort("external_torque"), "external_torque")
    names = [diagram.get_output_port(i).get_name() for i in range(diagram.num_output_ports())]
    loggers = {n: LogVectorOutput(d.GetOutputPort(n), b, log_period) for n in names}
    root = b.Build()
    sim = Simulator(root)
    _SIMULATORS[id(diagram)] = (diagram, root, sim, loggers, log_period)
    return root, sim, loggers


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


def _logged(loggers, context) -> dict[str, np.ndarray]:
    """What the vector-log sinks hold: ``{"time": ..., signal: ...}``."""
    out = {}
    for n, lg in loggers.items():
        log = lg.FindLog(context)
        out.setdefault("time", log.sample_times().copy())
        out[n] = log.data()[0].copy()
    return out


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
