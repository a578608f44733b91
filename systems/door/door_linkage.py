"""Kinematics of the door drives: a slider on a straight rail pushing the door through a link.

Both apparatus of thesis ch. 4 drive the door (joint 1, angle ``theta1`` about the hinge) through
a link of length ``l2`` pinned to the door at ``l1`` from the hinge. The link's far end rides on a
rail: the linear motor's slider along x (low friction, Fig. 4.2, eq. (4.2)) or the ballscrew's
nut along y (high friction, Fig. 4.4, eq. (4.3)). ``s`` is the slider position along the rail.

Transmission. By virtual work the door torque of a rail force ``F`` is ``T1 = h(theta1) F`` with
``h = ds/dtheta1``. Eqs. (4.2)-(4.3) write ``T1`` as the first row of ``J^T F`` with ``F`` along
the rail only; the pin between door and link carries no torque (``T2 = 0``), which needs the
rail's reaction across it. With that reaction, ``T1 = F l1 sin(theta2) / cos(theta12)`` for the
x rail and ``T1 = F l1 sin(theta2) / sin(theta12)`` for the y rail, which equals ``ds/dtheta1``
(tested). The functions accept float or AutoDiffXd arrays.

Signs. ``h`` carries the sign of the geometry: on the low-friction door (x rail) the slider
moves towards -x as the door opens, so ``h < 0`` over the whole range and a positive rail
force closes the door; on the high-friction door (y rail) ``h > 0``. Torques about the hinge
are positive towards larger ``theta1`` everywhere; the drive divides by ``h``
(``F = T1_ref / h``), so the controller never sees the sign.

References
----------
Salvucci thesis (2011), Sec. 4.1, Figs. 4.2 and 4.4, eqs. (4.1)-(4.3).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from powerassist.core.validation import in_range, values_of, whole_number


@dataclass(frozen=True)
class LinkageGeometry:
    """Geometry of a rail-and-link drive (all lengths in m, angles in rad).

    Attributes
    ----------
    l1 : float
        Hinge to the door-link pin, m.
    l2 : float
        Link length, m.
    rail_axis : str
        ``"x"`` (linear motor, eq. (4.2)) or ``"y"`` (ballscrew, eq. (4.3)).
    rail_offset : float
        The rail is the line ``y = rail_offset`` (x rail) or ``x = rail_offset`` (y rail), m.
    branch : int
        +1 or -1: which of the two slider positions solves the loop closure.
    """

    l1: float
    l2: float
    rail_axis: str
    rail_offset: float
    branch: int = 1

    def __post_init__(self):
        for name in ("l1", "l2"):
            in_range(getattr(self, name), f"LinkageGeometry.{name}", 0.0, lo_open=True, unit="m")
        in_range(self.rail_offset, "LinkageGeometry.rail_offset", unit="m")
        if self.rail_axis not in ("x", "y"):
            raise ValueError(
                f"LinkageGeometry.rail_axis must be 'x' or 'y'; got {self.rail_axis!r}"
            )
        whole_number(self.branch, "LinkageGeometry.branch", allowed=(1, -1))

    # ---- helpers ---------------------------------------------------------------------------
    def _rail(self):
        """Unit vector along the rail and the point of the rail at s = 0."""
        if self.rail_axis == "x":
            return np.array([1.0, 0.0]), np.array([0.0, self.rail_offset])
        return np.array([0.0, 1.0]), np.array([self.rail_offset, 0.0])

    def _closure(self, theta1):
        a, p0 = self._rail()
        ux, uy = np.cos(theta1), np.sin(theta1)
        dx, dy = p0[0] - self.l1 * ux, p0[1] - self.l1 * uy  # d = p0 - l1 u
        da = dx * a[0] + dy * a[1]
        disc = da * da - (dx * dx + dy * dy) + self.l2**2
        return a, ux, uy, dx, dy, da, disc

    def check_reachable(self, theta1, where: str = "") -> None:
        """Raise ``ValueError`` if the link cannot reach the rail at ``theta1``."""
        *_, disc = self._closure(theta1)
        bad = values_of(disc) <= 0
        if np.any(bad):
            th = np.degrees(np.atleast_1d(values_of(theta1))[np.argmax(np.atleast_1d(bad))])
            raise ValueError(
                f"{where + ': ' if where else ''}door angle theta1 = {th:.4g} deg is outside the "
                f"drive's workspace: the {self.l2} m link cannot reach the {self.rail_axis} rail"
            )

    # ---- kinematics --------------------------------------------------------------------------
    def slider_position(self, theta1):
        """Slider position ``s`` (m) along the rail for door angle ``theta1`` (rad)."""
        self.check_reachable(theta1, "slider_position")
        _, _, _, _, _, da, disc = self._closure(theta1)
        return -da + self.branch * np.sqrt(disc)

    def transmission_ratio(self, theta1):
        """``h = ds/dtheta1`` in m/rad: the door torque per newton of rail force."""
        self.check_reachable(theta1, "transmission_ratio")
        a, ux, uy, dx, dy, da, disc = self._closure(theta1)
        ddx, ddy = self.l1 * uy, -self.l1 * ux  # d' = -l1 u'
        dda = ddx * a[0] + ddy * a[1]
        ddisc = 2 * da * dda - 2 * (dx * ddx + dy * ddy)
        return -dda + self.branch * ddisc / (2 * np.sqrt(disc))

    def transmission_ratio_derivative(self, theta1, step: float = 1e-6):
        """``dh/dtheta1`` in m/rad^2 (central difference of the analytic ``h``)."""
        return (self.transmission_ratio(theta1 + step) - self.transmission_ratio(theta1 - step)) / (
            2 * step
        )

    def link_angle(self, theta1):
        """Absolute link angle ``theta12 = theta1 + theta2`` (rad)."""
        a, p0 = self._rail()
        s = self.slider_position(theta1)
        tx = p0[0] + s * a[0] - self.l1 * np.cos(theta1)
        ty = p0[1] + s * a[1] - self.l1 * np.sin(theta1)
        return np.arctan2(ty, tx)

    def door_angle(self, s, reference_theta1: float):
        """Door angle (rad) for slider position ``s`` (m): the inverse of :meth:`slider_position`.

        Of the two solutions, the one on the same side as ``reference_theta1`` is returned.
        """
        a, p0 = self._rail()
        tx, ty = p0[0] + s * a[0], p0[1] + s * a[1]
        r = np.sqrt(tx * tx + ty * ty)
        c = (tx * tx + ty * ty + self.l1**2 - self.l2**2) / (2 * self.l1 * r)
        cv = values_of(c)
        if np.any(np.abs(cv) > 1):
            raise ValueError(
                f"door_angle: slider position {values_of(s)} m is outside the drive's workspace"
            )
        base = np.arctan2(ty, tx)
        off = np.arccos(c)
        # the sign whose solution gives back the reference angle (same assembly mode)
        ref = float(reference_theta1)
        s_ref = float(values_of(self.slider_position(ref)))
        t0x, t0y = p0[0] + s_ref * a[0], p0[1] + s_ref * a[1]
        r0 = np.hypot(t0x, t0y)
        off0 = np.arccos((r0 * r0 + self.l1**2 - self.l2**2) / (2 * self.l1 * r0))
        base0 = np.arctan2(t0y, t0x)
        err = [abs(np.angle(np.exp(1j * (base0 + sg * off0 - ref)))) for sg in (1.0, -1.0)]
        sign = 1.0 if err[0] <= err[1] else -1.0
        return base + sign * off

    def eq_4_2_3_ratio(self, theta1):
        """The transmission written as the documents' ``J^T F`` plus the rail reaction.

        x rail: ``l1 sin(theta2) / cos(theta12)``; y rail: ``l1 sin(theta2) / sin(theta12)``.
        Equal to :meth:`transmission_ratio` (tested); kept as the link to eqs. (4.2)-(4.3).
        """
        th12 = self.link_angle(theta1)
        th2 = th12 - theta1
        if self.rail_axis == "x":
            return self.l1 * np.sin(th2) / np.cos(th12)
        return self.l1 * np.sin(th2) / np.sin(th12)
