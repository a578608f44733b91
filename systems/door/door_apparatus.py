"""Parameters of the two FSPAC door apparatus of thesis ch. 4, as frozen dataclasses.

Controller values come from thesis Tabs. 4.3-4.6. The thesis does not give the real plant (its
inertia and friction differ from the nominal model by design), the drive geometry, the encoders'
resolution or the weight's pulley: those are **assumptions**, chosen physically plausible and
marked ``# assumption`` with the reasoning. ``LOW_FRICTION`` and ``HIGH_FRICTION`` are the two
apparatus; :func:`door_apparatus` looks them up by name.

Units: SI throughout (m, kg, N, s, rad); gains are in N m s/rad (torque per rad/s of velocity
error).

References
----------
Salvucci thesis (2011), Sec. 4.1 (Tabs. 4.1-4.2, Figs. 4.2, 4.4, 4.5), Sec. 4.2 (Tabs. 4.3-4.6),
Sec. 4.3.1 (ERRATA 8).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from powerassist.core.validation import in_range, point, whole_number
from powerassist.systems.door.door_linkage import LinkageGeometry
from powerassist.systems.fspac.velocity_dependent_triangular_gain import VdtgParameters


def _positive_fields(obj, units: dict[str, str], owner: str) -> None:
    """Each field must be a finite number > 0; the error names field, range (unit) and value."""
    for n, unit in units.items():
        in_range(getattr(obj, n), f"{owner}.{n}", 0.0, lo_open=True, unit=unit)


@dataclass(frozen=True)
class FrictionParameters:
    """Friction of the drive at the slider: viscous + Coulomb + Stribeck, regularised.

    ``F_f(v) = b v + (F_c + (F_s - F_c) exp(-(v / v_s)^2)) tanh(v / v_eps)`` for slider velocity
    ``v`` (m/s). The tanh with a small ``v_eps`` replaces sign(v) so the dynamics stay smooth.
    """

    viscous: float  # N s/m
    coulomb: float  # N
    static: float  # N, breakaway force (>= coulomb)
    stribeck_velocity: float  # m/s
    smoothing_velocity: float  # m/s, regularisation of sign(v)

    def __post_init__(self):
        _positive_fields(
            self,
            {
                "viscous": "N s/m",
                "coulomb": "N",
                "static": "N",
                "stribeck_velocity": "m/s",
                "smoothing_velocity": "m/s",
            },
            "FrictionParameters",
        )
        if self.static < self.coulomb:
            raise ValueError(
                f"FrictionParameters: static friction {self.static} N must be >= Coulomb friction {self.coulomb} N"
            )


@dataclass(frozen=True)
class DoorPlantParameters:
    """The real door and its drive (what the controller's nominal model approximates)."""

    door_inertia: float  # kg m^2 about the hinge: door and bricks
    hinge_damping: float  # N m s/rad
    moving_mass: float  # kg: drive inertia reflected to the slider (slider, nut, rotor)
    friction: FrictionParameters
    linkage: LinkageGeometry
    force_limit: float  # N, peak rail force
    continuous_force: float  # N, continuous rail force rating
    encoder_resolution: float  # m of slider travel per count
    door_length: float = 0.75  # m, thesis Tabs. 4.1-4.2 (wooden bar 0.75 x 0.1 x 0.027 m)
    angle_range_deg: tuple[float, float] = (25.0, 95.0)  # usable door angles, deg
    # Unmodelled dynamic (issue #11), off by default so the documents' results stay as they
    # were: the amplifier's force (current) loop as a first-order lag ``tau_c F' = F_cmd - F``
    # between the controller and the rail. Physical reason: a servo amplifier's current loop
    # has a finite bandwidth (coil inductance over resistance, the loop's own PI), typically
    # 0.3-3 kHz, i.e. tau_c of 0.05-0.5 ms, and up to a few ms for a large linear-motor coil
    # behind a slow amplifier. 0 = an ideal drive.
    drive_time_constant: float = 0.0  # s

    def __post_init__(self):
        in_range(
            self.drive_time_constant, "DoorPlantParameters.drive_time_constant", 0.0, 0.1, unit="s"
        )
        _positive_fields(
            self,
            {
                "door_inertia": "kg m^2",
                "hinge_damping": "N m s/rad",
                "moving_mass": "kg",
                "force_limit": "N",
                "continuous_force": "N",
                "encoder_resolution": "m",
                "door_length": "m",
            },
            "DoorPlantParameters",
        )
        if self.continuous_force > self.force_limit:
            raise ValueError(
                f"DoorPlantParameters.continuous_force must be <= force_limit "
                f"({self.force_limit:g} N); got {self.continuous_force:g} N"
            )
        if not isinstance(self.friction, FrictionParameters):
            raise ValueError(
                f"DoorPlantParameters.friction must be FrictionParameters; got {self.friction!r}"
            )
        if not isinstance(self.linkage, LinkageGeometry):
            raise ValueError(
                f"DoorPlantParameters.linkage must be LinkageGeometry; got {self.linkage!r}"
            )
        name = "DoorPlantParameters.angle_range_deg"
        lo, hi = point(self.angle_range_deg, name, 2, "deg")
        for i, v in enumerate((lo, hi)):
            in_range(v, f"{name}[{i}]", 0.0, 180.0, unit="deg")
        if not lo < hi:
            raise ValueError(f"{name} must be increasing (lo < hi) deg; got {self.angle_range_deg}")
        th = np.radians(np.linspace(lo, hi, 50))
        self.linkage.check_reachable(th, "DoorPlantParameters.angle_range_deg")

    def inertia(self, theta1):
        """Total inertia about the hinge (kg m^2): ``J_door + m h(theta1)^2``."""
        h = self.linkage.transmission_ratio(theta1)
        return self.door_inertia + self.moving_mass * h * h


@dataclass(frozen=True)
class FspacControllerParameters:
    """Controller of thesis Figs. 3.1-3.2, Tabs. 4.3 and 4.5 (one observer, T0 = T1 = T)."""

    nominal_inertia: float  # J_n, kg m^2
    nominal_damping: float  # B_n, N m s/rad
    model_inertia: float  # J_M, kg m^2
    model_damping: float  # B_M, N m s/rad
    observer_time_constant: float  # T, s
    disturbance_gain: float  # DistG, dimensionless
    constant_gain: float  # N m s/rad, FSPAC with constant impedance (P gain)
    vdtg: VdtgParameters
    sample_period: float = 1e-3  # s: 1 kHz, one-sample computation delay  # assumption
    velocity_filter_time_constant: float = (
        0.005  # s, on the encoder's backward difference  # assumption
    )
    # Unmodelled dynamic (issue #11), off by default: samples of delay beyond the one-sample
    # computation delay (a slow bus between the PC and the amplifier, a busy real-time loop).
    extra_delay_samples: int = 0

    def __post_init__(self):
        _positive_fields(
            self,
            {
                "nominal_inertia": "kg m^2",
                "nominal_damping": "N m s/rad",
                "model_inertia": "kg m^2",
                "model_damping": "N m s/rad",
                "observer_time_constant": "s",
                "sample_period": "s",
                "velocity_filter_time_constant": "s",
            },
            "FspacControllerParameters",
        )
        whole_number(
            self.extra_delay_samples, "FspacControllerParameters.extra_delay_samples", lo=0
        )
        in_range(self.disturbance_gain, "FspacControllerParameters.disturbance_gain", 0.0)
        in_range(
            self.constant_gain, "FspacControllerParameters.constant_gain", 0.0, unit="N m s/rad"
        )
        if not isinstance(self.vdtg, VdtgParameters):
            raise ValueError(
                f"FspacControllerParameters.vdtg must be VdtgParameters; got {self.vdtg!r}"
            )
        if self.observer_time_constant <= 2 * self.sample_period:
            raise ValueError(
                f"FspacControllerParameters: observer_time_constant {self.observer_time_constant} s "
                f"must exceed two sample periods ({2 * self.sample_period} s)"
            )


@dataclass(frozen=True)
class DoorApparatus:
    """One apparatus: plant, controller, and the constant-magnitude-force input of Fig. 4.5.

    The pulley is not described in the thesis beyond "connected to the tip of the door by a wire
    and a pulley system". It is placed far from the door (the wire's direction changes little)
    at ``(3.2, 1.7) m``, calibrated once so that the high-friction door with constant gain reaches
    the weight's home limit at about 1.5 s, as in Fig. 4.12(a) (Sec. 4.2.2). Every other
    constant-force result, including the VD-TG's earlier home time (Fig. 4.12(b): about 1.3 s),
    follows from the model.
    """

    name: str
    plant: DoorPlantParameters
    controller: FspacControllerParameters
    weight_mass: float  # kg, thesis Sec. 4.1.3 (1.5 low, 2.0 high)
    pulley_position: tuple[float, float] = (3.2, 1.7)  # m: calibrated, see DoorApparatus docstring
    release_angle_deg: float = 67.0  # thesis Sec. 4.1.3
    home_angle_deg: float = 52.0  # thesis Sec. 4.1.3: the weight reaches its home limit
    notes: tuple[str, ...] = field(default_factory=tuple)

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"DoorApparatus.name must be a non-empty string; got {self.name!r}")
        for attr, cls in (
            ("plant", DoorPlantParameters),
            ("controller", FspacControllerParameters),
        ):
            if not isinstance(getattr(self, attr), cls):
                raise ValueError(
                    f"DoorApparatus.{attr} must be {cls.__name__}; got {getattr(self, attr)!r}"
                )
        in_range(self.weight_mass, "DoorApparatus.weight_mass", 0.0, lo_open=True, unit="kg")
        px, py = point(self.pulley_position, "DoorApparatus.pulley_position", 2, "m")
        if np.hypot(px, py) <= self.plant.door_length:
            raise ValueError(
                f"DoorApparatus.pulley_position must lie farther from the hinge than the door's "
                f"tip ({self.plant.door_length:g} m); got ({px:g}, {py:g}) m, "
                f"{np.hypot(px, py):.4g} m away"
            )
        lo, hi = self.plant.angle_range_deg
        for attr in ("release_angle_deg", "home_angle_deg"):
            in_range(getattr(self, attr), f"DoorApparatus.{attr}", lo, hi, unit="deg")
        if not self.home_angle_deg < self.release_angle_deg:
            raise ValueError(
                f"DoorApparatus.home_angle_deg must be < release_angle_deg "
                f"({self.release_angle_deg:g} deg: the weight pulls the door towards home); "
                f"got {self.home_angle_deg:g} deg"
            )
        if not isinstance(self.notes, tuple):
            raise ValueError(f"DoorApparatus.notes must be a tuple of str; got {self.notes!r}")


# Linear motor (low friction), thesis Tabs. 4.1, 4.3, 4.4.
LOW_FRICTION = DoorApparatus(
    name="low",
    plant=DoorPlantParameters(
        door_inertia=5.0,  # assumption: bar 15 kg + bricks; with the slider the total is ~5.4 vs J_n = 5.6
        hinge_damping=0.5,  # assumption
        moving_mass=3.0,  # assumption: SGLFW-35 coil and table, link
        friction=FrictionParameters(
            viscous=20.0,  # assumption: N s/m, linear guide; with the hinge ~4.3 N m s/rad vs B_n = 4.4
            coulomb=4.0,  # assumption: low-friction linear guide
            static=6.0,  # assumption
            stribeck_velocity=5e-4,  # assumption: decayed below v1 = 0.005 rad/s (Sec. 3.2)
            smoothing_velocity=5e-5,  # assumption
        ),
        linkage=LinkageGeometry(
            l1=0.3, l2=0.6, rail_axis="x", rail_offset=-0.2, branch=1
        ),  # assumption
        force_limit=220.0,  # thesis Tab. 4.1, peak
        continuous_force=80.0,  # thesis Tab. 4.1
        encoder_resolution=0.078e-6,  # assumption: 20 um scale with 256-fold interpolation
        angle_range_deg=(15.0, 110.0),  # reachable by this linkage
    ),
    controller=FspacControllerParameters(
        nominal_inertia=5.6,  # thesis Tab. 4.3
        nominal_damping=4.4,  # thesis Tab. 4.3
        model_inertia=0.56,  # thesis Tab. 4.3
        model_damping=2.86,  # thesis Tab. 4.3
        observer_time_constant=0.15,  # thesis Tab. 4.3
        disturbance_gain=0.05,  # thesis Tab. 4.3
        constant_gain=0.6,  # thesis Sec. 4.2.1
        vdtg=VdtgParameters(vg_max=0.85, v1=0.005, v2=0.05, v3=1.2),  # thesis Tab. 4.4
    ),
    weight_mass=1.5,  # thesis Sec. 4.1.3
)

# AC motor and 5 mm-lead ballscrew (high friction), thesis Tabs. 4.2, 4.5, 4.6.
_ROTOR_INERTIA = 0.0414e-4  # kg m^2, assumption: a 50 W servo motor (SGMJV-A5A class)
_LEAD = 0.005  # m, thesis Tab. 4.2
HIGH_FRICTION = DoorApparatus(
    name="high",
    plant=DoorPlantParameters(
        door_inertia=5.0,  # the same door as the low-friction apparatus
        hinge_damping=0.5,  # assumption
        moving_mass=0.5
        + _ROTOR_INERTIA * (2 * np.pi / _LEAD) ** 2,  # nut and table + rotor reflected
        friction=FrictionParameters(
            viscous=280.0,  # assumption: N s/m, preloaded ballscrew; ~25 N m s/rad vs B_n = 29.15
            coulomb=15.0,  # assumption
            static=22.0,  # assumption
            stribeck_velocity=1e-3,  # assumption: decayed below v1 = 0.01 rad/s (Sec. 4.2.2)
            smoothing_velocity=1e-4,  # assumption
        ),
        linkage=LinkageGeometry(
            l1=0.3, l2=0.4, rail_axis="y", rail_offset=0.35, branch=-1
        ),  # assumption
        force_limit=2
        * np.pi
        * 0.557
        * 0.9
        / _LEAD,  # assumption: 0.557 N m peak motor torque, 90 % screw efficiency
        continuous_force=2 * np.pi * 0.159 * 0.9 / _LEAD,  # assumption: 0.159 N m rated
        encoder_resolution=_LEAD / 2**20,  # assumption: 20-bit rotary encoder on the motor
    ),
    controller=FspacControllerParameters(
        nominal_inertia=5.3,  # thesis Tab. 4.5
        nominal_damping=29.15,  # thesis Tab. 4.5
        model_inertia=1.59,  # thesis Tab. 4.5
        model_damping=7.3,  # thesis Tab. 4.5
        observer_time_constant=0.15,  # thesis Tab. 4.5
        disturbance_gain=0.05,  # thesis Tab. 4.5
        constant_gain=1.7,  # thesis Sec. 4.2.2
        vdtg=VdtgParameters(vg_max=4.1, v1=0.01, v2=0.08, v3=0.7),  # thesis Tab. 4.6
    ),
    weight_mass=2.0,  # thesis Sec. 4.1.3
)

APPARATUS = {"low": LOW_FRICTION, "high": HIGH_FRICTION}


def door_apparatus(name: str) -> DoorApparatus:
    """``"low"`` (linear motor) or ``"high"`` (ballscrew)."""
    try:
        return APPARATUS[name]
    except KeyError:
        raise ValueError(f"unknown apparatus {name!r}; expected 'low' or 'high'") from None
