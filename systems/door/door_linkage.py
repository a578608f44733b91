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
from functools import lru_cache

import numpy as np

from powerassist.core.validation import in_range, values_of, whole_number

#: Step of the central difference that gives ``dh/dtheta1``, rad.
DH_STEP = 1e-6

#: One float angle or value: the checks compare it directly (no arrays, no numpy reductions).
_FLOATS = (float, np.float64)


# ---- kernels: plain scalar functions (float, AutoDiffXd, numpy arrays; numba via door_jit) ----
# ``g`` is the geometry tuple of :meth:`LinkageGeometry.kernel_args`:
# ``(l1, l2, ax, ay, p0x, p0y, branch)`` (rail direction ``a``, rail point ``p0`` at s = 0).
def closure_entries(theta1, g):
    """Loop-closure terms ``(ux, uy, dx, dy, da, disc)`` at ``theta1``; ``disc > 0`` if reachable."""
    l1, l2, ax, ay, p0x, p0y, _ = g
    ux, uy = np.cos(theta1), np.sin(theta1)
    dx, dy = p0x - l1 * ux, p0y - l1 * uy  # d = p0 - l1 u
    da = dx * ax + dy * ay
    disc = da * da - (dx * dx + dy * dy) + l2**2
    return ux, uy, dx, dy, da, disc


def slider_position_entry(theta1, g):
    """Slider position ``s = -d.a + branch sqrt(disc)`` (m) at door angle ``theta1`` (rad)."""
    return slider_of_closure(closure_entries(theta1, g), g)


def slider_of_closure(closure, g):
    """:func:`slider_position_entry` from the terms of :func:`closure_entries` at the angle."""
    da, disc = closure[4], closure[5]
    return -da + g[6] * np.sqrt(disc)


def transmission_ratio_entry(theta1, g):
    """``h = ds/dtheta1`` (m/rad), the analytic derivative of :func:`slider_position_entry`."""
    return ratio_of_closure(closure_entries(theta1, g), g)


def ratio_of_closure(closure, g):
    """:func:`transmission_ratio_entry` from the terms of :func:`closure_entries` at the angle.

    The checked float paths (the Drake plant, :meth:`LinkageGeometry.transmission_ratio`)
    compute one closure per angle, test its ``disc`` and pass it on here.
    """
    l1, ax, ay = g[0], g[2], g[3]
    ux, uy, dx, dy, da, disc = closure
    ddx, ddy = l1 * uy, -l1 * ux  # d' = -l1 u'
    dda = ddx * ax + ddy * ay
    ddisc = 2 * da * dda - 2 * (dx * ddx + dy * ddy)
    return -dda + g[6] * ddisc / (2 * np.sqrt(disc))


def transmission_ratio_and_derivative_entry(theta1, g):
    """``(h, dh/dtheta1)`` (m/rad, m/rad^2) from one loop closure; ``dh`` analytic.

    ``h`` is :func:`transmission_ratio_entry`'s expression, term for term. With ``d'' = l1 u``:
    ``dh = -d''.a + b (disc'' / (2 sqrt(disc)) - disc'^2 / (4 disc^(3/2)))``,
    ``disc'' = 2 (d'.a)^2 + 2 (d.a)(d''.a) - 2 (d'.d' + d.d'')``. Equal to the central
    difference :func:`transmission_ratio_derivative_entry` within 1e-9 relative (tested).
    """
    l1, _, ax, ay = g[0], g[1], g[2], g[3]
    ux, uy, dx, dy, da, disc = closure_entries(theta1, g)
    ddx, ddy = l1 * uy, -l1 * ux  # d' = -l1 u'
    dda = ddx * ax + ddy * ay
    ddisc = 2 * da * dda - 2 * (dx * ddx + dy * ddy)
    root = np.sqrt(disc)
    h = -dda + g[6] * ddisc / (2 * root)
    d2x, d2y = l1 * ux, l1 * uy  # d'' = l1 u
    d2a = d2x * ax + d2y * ay
    d2disc = 2 * dda * dda + 2 * da * d2a - 2 * (ddx * ddx + ddy * ddy + dx * d2x + dy * d2y)
    dh = -d2a + g[6] * (d2disc / (2 * root) - ddisc * ddisc / (4 * disc * root))
    return h, dh


def transmission_ratio_derivative_entry(theta1, g, step=DH_STEP):
    """``dh/dtheta1`` (m/rad^2): central difference of :func:`transmission_ratio_entry`."""
    return (
        transmission_ratio_entry(theta1 + step, g) - transmission_ratio_entry(theta1 - step, g)
    ) / (2 * step)


def slider_cosine_entries(s, g):
    """``(base, c)`` of the inverse kinematics: the door angle is ``base +- arccos(c)``."""
    l1, l2, ax, ay, p0x, p0y, _ = g
    tx, ty = p0x + s * ax, p0y + s * ay
    r = np.sqrt(tx * tx + ty * ty)
    c = (tx * tx + ty * ty + l1**2 - l2**2) / (2 * l1 * r)
    return np.arctan2(ty, tx), c


def door_angle_entry(s, g, sign):
    """Door angle (rad) of slider position ``s`` (m) in the assembly mode ``sign`` (+1 or -1)."""
    base, c = slider_cosine_entries(s, g)
    return base + sign * np.arccos(c)


def quantize_entry(s, q):
    """``round(s / q) q``: a position quantised to the encoder resolution ``q`` (half to even)."""
    return np.round(s / q) * q


@lru_cache(maxsize=64)
def _assembly_sign(geometry: LinkageGeometry, reference_theta1: float) -> float:
    """The sign of :func:`door_angle_entry` whose solution gives back ``reference_theta1``."""
    ref = float(reference_theta1)
    g = geometry.kernel_args()
    s_ref = float(values_of(geometry.slider_position(ref)))
    l1, l2, ax, ay, p0x, p0y, _ = g
    t0x, t0y = p0x + s_ref * ax, p0y + s_ref * ay
    r0 = np.hypot(t0x, t0y)
    off0 = np.arccos((r0 * r0 + l1**2 - l2**2) / (2 * l1 * r0))
    base0 = np.arctan2(t0y, t0x)
    err = [abs(np.angle(np.exp(1j * (base0 + sg * off0 - ref)))) for sg in (1.0, -1.0)]
    return 1.0 if err[0] <= err[1] else -1.0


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
        # the kernels' tuple, made once: the door loop asks for it at every derivative (an
        # lru_cache keyed by the geometry hashed the five fields at each call)
        object.__setattr__(self, "_args", self._kernel_args())

    # ---- kernel arguments -------------------------------------------------------------------
    def kernel_args(self) -> tuple:
        """``(l1, l2, ax, ay, p0x, p0y, branch)``: the geometry tuple of the kernels above."""
        return self._args

    def _kernel_args(self) -> tuple:
        a, p0 = self._rail()
        return (
            float(self.l1),
            float(self.l2),
            float(a[0]),
            float(a[1]),
            float(p0[0]),
            float(p0[1]),
            float(self.branch),
        )

    def _rail(self):
        """Unit vector along the rail and the point of the rail at s = 0."""
        if self.rail_axis == "x":
            return np.array([1.0, 0.0]), np.array([0.0, self.rail_offset])
        return np.array([0.0, 1.0]), np.array([self.rail_offset, 0.0])

    def check_reachable(self, theta1, where: str = "") -> None:
        """Raise ``ValueError`` if the link cannot reach the rail at ``theta1``."""
        if type(theta1) in _FLOATS and closure_entries(theta1, self._args)[-1] > 0:
            return  # one float angle inside the workspace (the door loop's case, every step)
        disc = closure_entries(theta1, self._args)[-1]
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
        if type(theta1) in _FLOATS:  # one closure, checked and used
            closure = closure_entries(theta1, self._args)
            if closure[-1] > 0:
                return slider_of_closure(closure, self._args)
        self.check_reachable(theta1, "slider_position")
        return slider_position_entry(theta1, self._args)

    def transmission_ratio(self, theta1):
        """``h = ds/dtheta1`` in m/rad: the door torque per newton of rail force."""
        if type(theta1) in _FLOATS:  # one closure, checked and used
            closure = closure_entries(theta1, self._args)
            if closure[-1] > 0:
                return ratio_of_closure(closure, self._args)
        self.check_reachable(theta1, "transmission_ratio")
        return transmission_ratio_entry(theta1, self._args)

    def transmission_ratio_derivative(self, theta1, step: float = DH_STEP):
        """``dh/dtheta1`` in m/rad^2 (central difference of the analytic ``h``)."""
        self.check_reachable(theta1 + step, "transmission_ratio")
        self.check_reachable(theta1 - step, "transmission_ratio")
        return transmission_ratio_derivative_entry(theta1, self.kernel_args(), step)

    def link_angle(self, theta1):
        """Absolute link angle ``theta12 = theta1 + theta2`` (rad)."""
        a, p0 = self._rail()
        s = self.slider_position(theta1)
        tx = p0[0] + s * a[0] - self.l1 * np.cos(theta1)
        ty = p0[1] + s * a[1] - self.l1 * np.sin(theta1)
        return np.arctan2(ty, tx)

    def assembly_sign(self, reference_theta1: float) -> float:
        """+1 or -1: the inverse kinematics' solution on the side of ``reference_theta1`` (rad)."""
        return _assembly_sign(self, float(reference_theta1))

    def door_angle(self, s, reference_theta1: float):
        """Door angle (rad) for slider position ``s`` (m): the inverse of :meth:`slider_position`.

        Of the two solutions, the one on the same side as ``reference_theta1`` is returned.
        """
        g = self._args
        _, c = slider_cosine_entries(s, g)
        if (abs(c) > 1) if type(c) in _FLOATS else np.any(np.abs(values_of(c)) > 1):
            raise ValueError(
                f"door_angle: slider position {values_of(s)} m is outside the drive's workspace"
            )
        return door_angle_entry(s, g, self.assembly_sign(reference_theta1))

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
