"""The door of the FSPAC apparatus, driven through a link by a slider (linear motor or ballscrew)."""

from __future__ import annotations

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.systems.framework import BasicVector_, LeafSystem_

from powerassist.core.validation import values_of
from powerassist.systems.door.door_apparatus import DoorPlantParameters, FrictionParameters
from powerassist.systems.door.door_linkage import (
    DH_STEP,
    closure_entries,
    ratio_of_closure,
    transmission_ratio_derivative_entry,
    transmission_ratio_entry,
)
from powerassist.systems.ports import SystemTemplate, eval_scalar


# ---- kernels: plain scalar functions (float, AutoDiffXd, numpy arrays; numba via door_jit) ----
def friction_entry(v, fr):
    """Friction (N) at slider velocity ``v`` (m/s); ``fr`` = :func:`friction_args`."""
    viscous, coulomb, static, stribeck_velocity, smoothing_velocity = fr
    stribeck = np.exp(-((v / stribeck_velocity) ** 2))
    return viscous * v + (coulomb + (static - coulomb) * stribeck) * np.tanh(v / smoothing_velocity)


def transmission_and_derivative(theta, g):
    """``(h, dh/dtheta)`` for :func:`door_acceleration_entry`: ``h`` and its central difference.

    The Python form (the Drake plant's, unchanged) is the central difference with step
    ``DH_STEP``; the compiled form (numba, registered in door_jit) is the analytic derivative
    of the same ``h`` (:func:`~powerassist.systems.door.door_linkage.transmission_ratio_and_derivative_entry`),
    24 % less CPU per ensemble lane (measured). They differ by the central difference's
    rounding error: < 1e-9 of max |dh| over the workspace (tested).
    """
    return transmission_ratio_entry(theta, g), transmission_ratio_derivative_entry(theta, g)


def door_acceleration_entry(theta, omega, force, external_torque, plant, fr, g):
    """Door angular acceleration (rad/s^2); ``plant = (J_door, m, B_h)``, ``fr``, ``g`` tuples.

    ``M(theta) omega' + m h h' omega^2 = h (F - F_f(h omega)) + tau_ext - B_h omega``.
    """
    h, dh = transmission_and_derivative(theta, g)
    return acceleration_of_ratio(h, dh, omega, force, external_torque, plant, fr)


def acceleration_of_ratio(h, dh, omega, force, external_torque, plant, fr):
    """:func:`door_acceleration_entry` given ``h`` and ``dh/dtheta`` at the angle."""
    door_inertia, moving_mass, hinge_damping = plant
    M = door_inertia + moving_mass * h * h
    rhs = h * (force - friction_entry(h * omega, fr)) + external_torque - hinge_damping * omega
    return (rhs - moving_mass * h * dh * omega * omega) / M


def friction_args(f: FrictionParameters) -> tuple:
    """``(viscous, coulomb, static, stribeck_velocity, smoothing_velocity)`` for the kernels."""
    return (
        float(f.viscous),
        float(f.coulomb),
        float(f.static),
        float(f.stribeck_velocity),
        float(f.smoothing_velocity),
    )


def plant_args(p: DoorPlantParameters) -> tuple:
    """``(door_inertia, moving_mass, hinge_damping)`` for :func:`door_acceleration_entry`."""
    return (float(p.door_inertia), float(p.moving_mass), float(p.hinge_damping))


def friction_force(slider_velocity, f: FrictionParameters):
    """Drive friction (N) at slider velocity ``v`` (m/s): viscous + Coulomb + Stribeck.

    ``b v + (F_c + (F_s - F_c) exp(-(v/v_s)^2)) tanh(v / v_eps)``; float or AutoDiffXd.
    """
    # exp(-x^2) -> 0 and tanh(x) -> +-1 (derivative -> 0) far from zero velocity, as meant
    with np.errstate(over="ignore", under="ignore"):
        return friction_entry(slider_velocity, friction_args(f))


def door_acceleration(theta, omega, force, external_torque, p: DoorPlantParameters):
    """Door angular acceleration (rad/s^2) from the Lagrangian of door + reflected drive mass.

    ``M(theta) omega' + m h h' omega^2 = h (F - F_f(h omega)) + tau_ext - B_h omega`` with
    ``M = J_door + m h^2`` and ``h = ds/dtheta`` (thesis eqs. (4.2)-(4.3), see door_linkage).
    """
    lk = p.linkage
    return _checked_acceleration(
        theta, omega, force, external_torque, lk, plant_args(p), friction_args(p.friction)
    )


def _checked_acceleration(theta, omega, force, external_torque, lk, plant, fr):
    """:func:`door_acceleration` with its argument tuples made (the plant makes them once).

    For a float angle each of the three angles' loop closure is computed once, checked and
    used (the check and the kernel computed each twice before); the arithmetic is
    :func:`door_acceleration_entry`'s, operation for operation.
    """
    g = lk.kernel_args()
    thetas = (theta, theta + DH_STEP, theta - DH_STEP)  # h and its central difference
    if type(theta) is float:
        closures = [closure_entries(th, g) for th in thetas]
        if all(c[-1] > 0 for c in closures):
            h, hp, hm = (ratio_of_closure(c, g) for c in closures)
            dh = (hp - hm) / (2 * DH_STEP)  # transmission_ratio_derivative_entry's
            with np.errstate(over="ignore", under="ignore"):
                return acceleration_of_ratio(h, dh, omega, force, external_torque, plant, fr)
    for th in thetas:
        lk.check_reachable(th, "transmission_ratio")
    with np.errstate(over="ignore", under="ignore"):
        return door_acceleration_entry(theta, omega, force, external_torque, plant, fr, g)


@SystemTemplate.define("DoorPlant_", T_list=[float, AutoDiffXd])
def DoorPlant_(T):
    """One-degree-of-freedom door about a vertical axis (no gravity), thesis Sec. 4.1.

    State ``(theta1, omega1)``: door angle (rad) and velocity (rad/s).

    Ports
    -----
    Input ``actuator_force``: rail force of the linear motor or ballscrew nut, N.
    Input ``external_torque``: user or weight torque about the hinge, N m.
    Output ``door_angle`` (rad), ``door_velocity`` (rad/s), ``slider_position`` (m along the
    rail), ``drive_torque`` (``T1 = h(theta1) F``, N m) and ``state``.

    Signs: angles and torques about the hinge are positive towards larger door angles. The
    rail force ``F`` is positive along the rail's axis, and ``h = ds/dtheta1`` is negative on
    the low-friction door (-0.14 to -0.44 m/rad over its range: a positive force closes it)
    and positive on the high-friction one (0.29 to 0.80 m/rad).

    Parameters
    ----------
    params : DoorPlantParameters
        The real plant (it differs from the controller's nominal ``J_n, B_n`` on purpose).

    References
    ----------
    Salvucci thesis (2011), Sec. 4.1, Figs. 4.2 and 4.4, eqs. (4.2)-(4.3).
    """

    class Impl(LeafSystem_[T]):
        def _construct(self, params: DoorPlantParameters, converter=None):
            LeafSystem_[T].__init__(self, converter)
            if not isinstance(params, DoorPlantParameters):
                raise TypeError(
                    f"DoorPlant: params must be DoorPlantParameters; got {type(params).__name__}"
                )
            self._p = params
            th0 = np.radians(np.mean(params.angle_range_deg))
            lo, hi = np.radians(params.angle_range_deg)
            self._workspace = (lo - 0.2, hi + 0.2)  # rad: the derivative's bounds on the angle
            self._plant_args = plant_args(params)
            self._friction_args = friction_args(params.friction)
            self._state_index = self.DeclareContinuousState(BasicVector_[T]([th0, 0.0]), 1, 1, 0)
            self._force = self.DeclareVectorInputPort("actuator_force", 1)
            self._torque = self.DeclareVectorInputPort("external_torque", 1)
            state = {self.all_state_ticket()}
            self.DeclareVectorOutputPort(
                "door_angle",
                1,
                lambda c, o: o.SetAtIndex(0, c.get_continuous_state_vector().GetAtIndex(0)),
                prerequisites_of_calc=state,
            )
            self.DeclareVectorOutputPort(
                "door_velocity",
                1,
                lambda c, o: o.SetAtIndex(0, c.get_continuous_state_vector().GetAtIndex(1)),
                prerequisites_of_calc=state,
            )
            self.DeclareVectorOutputPort(
                "slider_position", 1, self._calc_slider, prerequisites_of_calc=state
            )
            self.DeclareVectorOutputPort("drive_torque", 1, self._calc_drive_torque)
            self.DeclareStateOutputPort("state", self._state_index)

        def _construct_copy(self, other, converter=None):
            Impl._construct(self, other._p, converter=converter)

        @property
        def params(self) -> DoorPlantParameters:
            return self._p

        def _angle(self, context):
            return context.get_continuous_state_vector().GetAtIndex(0)

        def _calc_slider(self, context, output):
            output.SetAtIndex(0, self._p.linkage.slider_position(self._angle(context)))

        def _calc_drive_torque(self, context, output):
            F = eval_scalar(self, self._force, context)
            output.SetAtIndex(0, self._p.linkage.transmission_ratio(self._angle(context)) * F)

        def set_door_state(self, context, angle: float, velocity: float = 0.0) -> None:
            """Set the door angle (rad) and velocity (rad/s), checked inside the workspace."""
            lo, hi = np.radians(self._p.angle_range_deg)
            a = float(values_of(angle))
            if not (np.isfinite(a) and np.isfinite(velocity)):
                raise ValueError(
                    f"DoorPlant.set_door_state: angle and velocity must be finite; got {angle}, {velocity}"
                )
            if not lo <= a <= hi:
                raise ValueError(
                    f"DoorPlant.set_door_state: door angle {np.degrees(a):.4g} deg is outside the usable range "
                    f"{self._p.angle_range_deg} deg"
                )
            context.get_mutable_continuous_state_vector().SetFromVector([angle, velocity])

        def DoCalcTimeDerivatives(self, context, derivatives):
            x = context.get_continuous_state_vector()
            theta, omega = x.GetAtIndex(0), x.GetAtIndex(1)
            F = eval_scalar(self, self._force, context)
            tau = eval_scalar(self, self._torque, context)
            lo, hi = self._workspace
            th = theta if type(theta) is float else float(values_of(theta))
            if not lo <= th <= hi:
                raise ValueError(
                    f"DoorPlant at t = {float(values_of(context.get_time())):.4g} s: door angle "
                    f"{np.degrees(th):.4g} deg has left the drive's workspace {self._p.angle_range_deg} deg"
                )
            acc = _checked_acceleration(
                theta, omega, F, tau, self._p.linkage, self._plant_args, self._friction_args
            )
            v = derivatives.get_mutable_vector()
            v.SetAtIndex(0, omega)
            v.SetAtIndex(1, acc)

    return Impl


#: The float instantiation.
DoorPlant = DoorPlant_[None]
