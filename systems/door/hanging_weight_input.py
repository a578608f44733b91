"""The constant-magnitude-force input of thesis Fig. 4.5: a weight over a pulley at the door tip."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import LeafSystem

from powerassist.core.validation import in_range, point, values_of
from powerassist.systems.ports import eval_scalar

GRAVITY = 9.80665  # m/s^2


def wire_torque(theta1, mass, door_length, pulley_x, pulley_y):
    """Torque (N m) of the taut wire, ``r_tip x (m g u_wire)``: a kernel (numba via door_jit)."""
    tx, ty = door_length * np.cos(theta1), door_length * np.sin(theta1)
    wx, wy = pulley_x - tx, pulley_y - ty
    n = np.sqrt(wx * wx + wy * wy)
    return mass * GRAVITY * (tx * wy - ty * wx) / n


def weight_torque_entry(theta1, mass, door_length, pulley_x, pulley_y, home_angle):
    """:func:`weight_torque` of one float angle (a kernel): zero once the door is home."""
    if theta1 > home_angle:
        return wire_torque(theta1, mass, door_length, pulley_x, pulley_y)
    return 0.0


def weight_torque(theta1, mass: float, door_length: float, pulley, home_angle: float):
    """Torque (N m) of the weight's wire on the door: ``r_tip x (m g u_wire)``; zero at home.

    The wire runs from the door tip to the pulley; the weight hangs below the pulley, so the
    tension ``m g`` is constant in magnitude but not in direction (thesis Sec. 4.1.3). When the
    door reaches ``home_angle`` (rad) the weight rests on its home limit and the wire goes slack.
    Neglects the weight's own inertia, as the thesis does.
    """
    tau = wire_torque(theta1, mass, door_length, pulley[0], pulley[1])
    return np.where(np.asarray(values_of(theta1)) > home_angle, tau, 0.0 * tau)


class HangingWeightInput(LeafSystem):
    """The weight-and-pulley input as a Drake system (thesis Sec. 4.1.3, Fig. 4.5).

    Ports
    -----
    Input ``door_angle``: rad. Output ``external_torque``: N m about the hinge.

    Parameters
    ----------
    mass : float
        kg (1.5 low friction, 2.0 high friction).
    door_length : float
        m, hinge to tip.
    pulley_position : tuple of float
        m, in the door's plane.
    home_angle : float
        rad: the weight reaches its home limit (52 deg in the thesis).
    """

    def __init__(self, mass: float, door_length: float, pulley_position, home_angle: float):
        super().__init__()
        self._args = (
            in_range(mass, "HangingWeightInput.mass", 0.0, lo_open=True, unit="kg"),
            in_range(door_length, "HangingWeightInput.door_length", 0.0, lo_open=True, unit="m"),
            point(pulley_position, "HangingWeightInput.pulley_position", 2, "m"),
            in_range(home_angle, "HangingWeightInput.home_angle", -np.pi, np.pi, unit="rad"),
        )
        self._angle = self.DeclareVectorInputPort("door_angle", 1)
        self.DeclareVectorOutputPort("external_torque", 1, self._calc)

    def _calc(self, context, output):
        th = eval_scalar(self, self._angle, context)
        if type(th) is float:  # weight_torque of one float angle, without the arrays
            mass, length, (px, py), home = self._args
            tau = wire_torque(th, mass, length, px, py)
            output.SetAtIndex(0, float(tau if th > home else 0.0 * tau))
        else:
            output.SetAtIndex(0, float(weight_torque(th, *self._args)))
