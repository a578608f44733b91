"""Robust stability over an uncertainty set, and a systematic VD-TG design (issue #11).

The thesis designs the VD-TG by rules of thumb (Sec. 3.2): ``v1`` where friction becomes linear
in velocity, ``v2`` "about 8 to 10 times v1", VD-TGmax "1.4 to 2.4 times" the constant P gain
and "not too large to avoid system instability", ``v3`` the largest safe velocity. Its strongest
claim (Sec. 4.3.2) is robustness to the model mismatch that humidity and temperature drift
caused. This module turns both into computations on the Drake diagrams:

- :class:`UncertaintySet`: the plants the controller must work with (the observers' nominal
  model ``J_n, B_n`` against a real inertia and friction that differ from it, and two
  unmodelled dynamics: the amplifier's force loop and extra delay), each axis an assumption
  with its physical reason and default range, each switchable off;
- :func:`robust_gain_limit`: for *any* loop (a function returning an ``L`` per point of a set,
  e.g. the generic :func:`powerassist.open_loop` on your own diagram) the largest constant gain
  and the largest circle-criterion sector that hold over the whole set, with a margin;
- :func:`certify`: the FSPAC certificate of a gain law (constant ``K`` or
  :class:`VdtgParameters`) over a grid of plants, built on it (K_max(v), gain/phase margins at
  ``v2``, the circle criterion for ``v >= v1``, a verdict per plant);
- :func:`certified_vg_max`: the largest VD-TGmax certified over the grid;
- :func:`design_vdtg`: ``(v1, v2, v3, VGmax)`` from the friction model, a safety limit, the
  certificate and an assist objective, and :func:`compare_with_thesis`.

Which mechanism binds
---------------------
:meth:`Certificate.binding` reports, from the computation, the plant and velocity where the
certified sector is smallest, the frequency at which ``Re L`` reaches its minimum there, the
smallest sector with each axis held at each of its grid values (an axis whose values move it
binds) and the mismatch-free plants; :func:`mechanism_limits` certifies with one axis on at a
time. Measured on the default set (5 x 5 x 2 x 2 plants, 6 velocities in ``[v1, v3]``, the
designed ``v1``, ``v3``; 2026-12-15):

- low friction: the inertia mismatch binds. The worst plant is ``r_J = 0.8`` (friction scale
  1.5) at ``v1``, sector 23.2 N m s/rad with ``Re L`` smallest at 3.1 rad/s (the observers'
  bandwidth ``1/T`` is 6.7 rad/s); per inertia ratio 0.8 / 0.9 / 1.0 / 1.1 / 1.2 the smallest
  sector is 23 / 52 / 268 / 345 / 162; the 1 ms lag and the extra sample move it by ~1 %.
- high friction: the friction mismatch binds: scale 0.5 gives 10.37 at ``v1`` at DC (a real
  closed-loop pole through ``z = 1``: the assist feeds the observers' damping error
  ``(B_n - B) v`` back as if it were the user's force), 0.75 gives 44.8, >= 1 gives 650-690;
  the inertia ratio, the lag and the delay move it by < 1e-6.
- the unmodelled dynamics bind only where there is no mismatch: on the plants at the
  apparatus' own inertia ratio and friction scale 1 the sector falls from 801 (low) / 977
  (high) without them to 604 / 736 with the 1 ms lag and one extra sample, at 61-69 rad/s.

Grid density and cost (measured 2026-12-15 on this 2-core machine, shared, load 4-6): halving
the step of each axis in turn (9 inertia ratios, 9 friction scales, 3 lags, 11 velocities)
changed the certified VGmax by 0 (low) and at most 9e-7 relative (high). The default grid
(:data:`FULL_GRID`, 100 plants x 6 velocities) takes 33-59 s a certificate, the quick one
(:data:`QUICK_GRID`, 36 plants x 2 velocities) 5.8 s; each plant is one diagram (pydrake never
frees them: ~1-2 MB each), reused by :class:`PlantLoops` across calls. A process pool
(``executor="local"``) took 6.9 s for the quick grid: no gain on these two shared cores.

Assumptions (stated with every verdict): the loop is linearised at each operating velocity
(frozen parameters, the door angle frozen at each of :data:`DEFAULT_ANGLES` angles over its
usable range, ends included: the mismatch to ``J_n, B_n`` grows towards the ends); for ``|v| >= v1`` the
friction is viscous plus a Coulomb term that is constant there (the Stribeck term has decayed
by the definition of ``v1``), so the circle criterion applies there, where the VD-TG acts; the
VD-TG is treated as any time-varying gain in ``[0, VGmax]`` (absolute stability, Khalil Thm.
7.1); quantisation, the force limit and the friction below ``v1`` are outside the linear part.

References
----------
Salvucci thesis (2011), Secs. 3.2-3.3, 4.2 (Tabs. 4.3-4.6), 4.3.1-4.3.2, 7.2. H. K. Khalil,
*Nonlinear Systems*, 3rd ed., Thm. 7.1. ANSI/BHMA A156.19-1997 (low-energy power-operated
swinging doors), Sec. 4.5: "The kinetic energy of a door in motion shall not exceed 1.25 lbf-ft
(1.69 Nm)".
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from powerassist.analysis import stability as st
from powerassist.core.validation import in_range, whole_number
from powerassist.systems.door.door_apparatus import DoorApparatus
from powerassist.systems.fspac.velocity_dependent_triangular_gain import VdtgParameters

AXES = ("inertia_ratio", "friction_scale", "drive_time_constant", "extra_delay_samples")
_UNITS = {
    "inertia_ratio": "",
    "friction_scale": "",
    "drive_time_constant": "s",
    "extra_delay_samples": "samples",
}
_LIMITS = {  # allowed values of each axis (physically meaningful, and what the model accepts)
    "inertia_ratio": (0.05, 20.0),
    "friction_scale": (0.0, 20.0),
    "drive_time_constant": (0.0, 0.1),
}


# --------------------------------------------------------------------------------------------
# The uncertainty set
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class UncertaintyPoint:
    """One plant of an :class:`UncertaintySet`; ``None`` on an axis that is off (the apparatus'
    own value). Units: ratios (1), seconds, samples."""

    inertia_ratio: float | None = None
    friction_scale: float | None = None
    drive_time_constant: float | None = None
    extra_delay_samples: int | None = None

    def as_dict(self) -> dict:
        return {a: getattr(self, a) for a in AXES}

    def label(self) -> str:
        parts = []
        for a, short, fmt in (
            ("inertia_ratio", "rJ", "{:.3g}"),
            ("friction_scale", "sf", "{:.3g}"),
            ("drive_time_constant", "tau_ms", None),
            ("extra_delay_samples", "delay", "{}"),
        ):
            v = getattr(self, a)
            if v is None:
                continue
            parts.append(f"{short}={v * 1e3:.3g}" if fmt is None else f"{short}={fmt.format(v)}")
        return ", ".join(parts) or "nominal"


def _axis(value, name: str, integer: bool = False):
    """Normalise one axis: ``None`` (off), a single value, or a range / set (a sorted tuple)."""
    owner = f"UncertaintySet.{name}"
    if value is None:
        return None
    if integer:
        vals = (
            (value,)
            if isinstance(value, int | np.integer) and not isinstance(value, bool)
            else value
        )
        try:
            vals = tuple(vals)
        except TypeError:
            raise ValueError(
                f"{owner} must be None (off), a whole number >= 0 or a set of them; got {value!r}"
            ) from None
        if not vals:
            raise ValueError(f"{owner} must not be empty (use None to switch the axis off)")
        ints = sorted({whole_number(v, f"{owner}[{i}]", lo=0) for i, v in enumerate(vals)})
        if ints[-1] > 10:
            raise ValueError(f"{owner} must be <= 10 samples (10 ms at 1 kHz); got {ints[-1]}")
        return tuple(ints)
    lo, hi = _LIMITS[name]
    unit = _UNITS[name]
    if isinstance(value, int | float | np.number) and not isinstance(value, bool):
        x = in_range(value, owner, lo, hi, unit=unit, lo_open=name == "inertia_ratio")
        return (x, x)
    try:
        vals = tuple(value)
    except TypeError:
        raise ValueError(
            f"{owner} must be None (off), a number or a range (lo, hi); got {value!r}"
        ) from None
    if len(vals) != 2:
        raise ValueError(f"{owner} must be a range (lo, hi) of two numbers; got {value!r}")
    a, b = (
        in_range(v, f"{owner}[{i}]", lo, hi, unit=unit, lo_open=name == "inertia_ratio")
        for i, v in enumerate(vals)
    )
    if a > b:
        raise ValueError(f"{owner} must be increasing (lo <= hi); got {value!r}")
    return (a, b)


@dataclass(frozen=True)
class UncertaintySet:
    """The plants a controller must be stable with: four axes, each a stated assumption.

    Each axis is ``None`` (off: the apparatus' own value, so today's results are reproduced
    exactly), a single value (fixed) or a range ``(lo, hi)`` (``extra_delay_samples``: a whole
    number or a small set of them).

    Attributes
    ----------
    inertia_ratio : (float, float) or float or None
        ``r_J = J_total / J_n``, the real inertia about the hinge (door plus the drive's moving
        mass reflected, ``J_door + m h(theta_mid)^2`` at the middle of the angle range) over the
        observers' nominal ``J_n`` (thesis Tabs. 4.3, 4.5). Physical reason: ``J_n`` is
        identified once (the thesis does not say how) and the load changes (bricks moved,
        another door leaf); an identification of a geared drive with friction is rarely better
        than 10-20 %. Default ``(0.8, 1.2)``, an assumption. The model's own plants sit at
        0.995 (low) and 1.063 (high).
    friction_scale : (float, float) or float or None
        A factor on every friction term (hinge damping, the drive's viscous, Coulomb and static
        friction; the Stribeck and smoothing velocities are kept), against the nominal
        ``B_n`` that stays as identified. Physical reason: thesis Sec. 4.3.2, "slightly
        different humidity and room temperature conditions" changed the plant enough for the
        constant gain to need a new nominal model; grease and guide friction drift with
        temperature (a lithium grease's viscosity roughly halves for +10-15 K) and humidity.
        Default ``(0.5, 1.5)``, an assumption (a room between ~15 and ~30 C around the day of
        identification).
    drive_time_constant : (float, float) or float or None
        s, the amplifier's force (current) loop as a first-order lag between the controller and
        the rail (``DoorPlantParameters.drive_time_constant``). Physical reason: a servo
        amplifier's current loop has a finite bandwidth (coil inductance over resistance and its
        own PI): 0.3-3 kHz typically, 0.05-0.5 ms, up to a few ms for a large linear-motor coil.
        Default ``(0, 1e-3)`` s, an assumption.
    extra_delay_samples : int or tuple of int or None
        Samples of delay beyond the controller's one-sample computation delay
        (``FspacControllerParameters.extra_delay_samples``): a slow bus between the PC and the
        amplifier, a busy real-time loop. Default ``(0, 1)``, an assumption.
    """

    inertia_ratio: tuple[float, float] | float | None = (0.8, 1.2)
    friction_scale: tuple[float, float] | float | None = (0.5, 1.5)
    drive_time_constant: tuple[float, float] | float | None = (0.0, 1e-3)
    extra_delay_samples: tuple[int, ...] | int | None = (0, 1)

    def __post_init__(self):
        for a in AXES:
            object.__setattr__(self, a, _axis(getattr(self, a), a, a == "extra_delay_samples"))

    @classmethod
    def off(cls) -> UncertaintySet:
        """Every axis off: the one plant of the apparatus as it is."""
        return cls(None, None, None, None)

    @property
    def active_axes(self) -> tuple[str, ...]:
        """The axes that hold more than one value."""
        out = []
        for a in AXES:
            v = getattr(self, a)
            if v is not None and (len(v) > 1 if a == "extra_delay_samples" else v[0] < v[1]):
                out.append(a)
        return tuple(out)

    def axis_values(self, n: int | Mapping[str, int] = 5, step: Mapping[str, float] | None = None):
        """The grid values of every axis: ``{axis: tuple}`` (``(None,)`` on an axis that is off).

        ``n``: points per continuous axis (an int, or per axis); ``step``: the largest spacing
        per axis instead (the grid then has ``ceil((hi - lo) / step) + 1`` evenly spaced points,
        ends included). The delay axis always takes every value of its set.
        """
        out = {}
        for a in AXES:
            v = getattr(self, a)
            if v is None:
                out[a] = (None,)
            elif a == "extra_delay_samples":
                out[a] = v
            elif v[0] == v[1]:
                out[a] = (v[0],)
            else:
                if step is not None and a in step:
                    s = in_range(step[a], f"UncertaintySet.grid: step[{a!r}]", 0.0, lo_open=True)
                    k = math.ceil((v[1] - v[0]) / s - 1e-9) + 1
                else:
                    k = n.get(a, 5) if isinstance(n, Mapping) else n
                    k = whole_number(k, f"UncertaintySet.grid: n[{a!r}]", lo=2)
                out[a] = tuple(float(x) for x in np.linspace(v[0], v[1], k))
        return out

    def grid(
        self, n: int | Mapping[str, int] = 5, step: Mapping[str, float] | None = None
    ) -> list[UncertaintyPoint]:
        """Every combination of :meth:`axis_values` (the corners included)."""
        vals = self.axis_values(n, step)
        return [UncertaintyPoint(*combo) for combo in itertools.product(*(vals[a] for a in AXES))]

    def sample(self, n: int, seed: int = 0) -> list[UncertaintyPoint]:
        """``n`` points drawn uniformly from the set (delays uniformly from their set), for a
        Monte Carlo; the same ``seed`` gives the same points."""
        n = whole_number(n, "UncertaintySet.sample: n", lo=1)
        rng = np.random.default_rng(seed)
        cols = {}
        for a in AXES:
            v = getattr(self, a)
            if v is None:
                cols[a] = [None] * n
            elif a == "extra_delay_samples":
                cols[a] = [int(x) for x in rng.choice(v, size=n)]
            else:
                cols[a] = [float(x) for x in rng.uniform(v[0], v[1], size=n)]
        return [UncertaintyPoint(*(cols[a][i] for a in AXES)) for i in range(n)]

    def nominal_point(self) -> UncertaintyPoint:
        """The apparatus as it is on every axis (``None`` everywhere)."""
        return UncertaintyPoint()

    def contains(self, point: UncertaintyPoint) -> bool:
        """Whether ``point`` lies in the set (an off axis only holds ``None``)."""
        for a in AXES:
            v, x = getattr(self, a), getattr(point, a)
            if v is None or x is None:
                if v is None and x is not None:
                    return False
                continue
            if a == "extra_delay_samples":
                if x not in v:
                    return False
            elif not v[0] - 1e-12 <= x <= v[1] + 1e-12:
                return False
        return True

    def apply(self, apparatus: DoorApparatus, point: UncertaintyPoint) -> DoorApparatus:
        """The apparatus with the plant of ``point`` (the one place mapping a point to a plant).

        - ``inertia_ratio`` ``r``: ``door_inertia = r J_n - m h(theta_mid)^2`` (``theta_mid``
          the middle of the plant's angle range, where :func:`fspac_loop` linearises), so that
          ``J_total(theta_mid) / J_n = r``;
        - ``friction_scale`` ``s``: hinge damping, viscous, Coulomb and static friction times
          ``s`` (Stribeck and smoothing velocities kept; the friction model's own validation
          runs on the result);
        - ``drive_time_constant`` and ``extra_delay_samples`` set as they are.

        The controller (its nominal model, gains) is unchanged. An axis that is ``None`` leaves
        the apparatus' value as it is: ``apply(app, UncertaintyPoint())`` equals ``app``.
        """
        if not isinstance(apparatus, DoorApparatus):
            raise TypeError(
                f"UncertaintySet.apply: apparatus must be a DoorApparatus; got {apparatus!r}"
            )
        if not isinstance(point, UncertaintyPoint):
            raise TypeError(
                f"UncertaintySet.apply: point must be an UncertaintyPoint; got {point!r}"
            )
        p, c = apparatus.plant, apparatus.controller
        changes, cchanges = {}, {}
        if point.inertia_ratio is not None:
            r = in_range(point.inertia_ratio, "UncertaintyPoint.inertia_ratio", 0.0, lo_open=True)
            th = np.radians(np.mean(p.angle_range_deg))
            h = float(p.linkage.transmission_ratio(th))
            J_door = r * c.nominal_inertia - p.moving_mass * h * h
            if not J_door > 0:
                raise ValueError(
                    f"UncertaintyPoint.inertia_ratio {r:g} gives a door inertia {J_door:.4g} kg m^2 "
                    f"<= 0 (the drive alone reflects {p.moving_mass * h * h:.4g} kg m^2 against "
                    f"J_n = {c.nominal_inertia:g} kg m^2); need inertia_ratio > "
                    f"{p.moving_mass * h * h / c.nominal_inertia:.4g}"
                )
            changes["door_inertia"] = J_door
        if point.friction_scale is not None:
            s = in_range(point.friction_scale, "UncertaintyPoint.friction_scale", 0.0, lo_open=True)
            f = p.friction
            changes["friction"] = dataclasses.replace(
                f, viscous=s * f.viscous, coulomb=s * f.coulomb, static=s * f.static
            )
            changes["hinge_damping"] = s * p.hinge_damping
        if point.drive_time_constant is not None:
            changes["drive_time_constant"] = float(point.drive_time_constant)
        if point.extra_delay_samples is not None:
            cchanges["extra_delay_samples"] = int(point.extra_delay_samples)
        if not changes and not cchanges:
            return apparatus
        return dataclasses.replace(
            apparatus,
            plant=dataclasses.replace(p, **changes) if changes else p,
            controller=dataclasses.replace(c, **cchanges) if cchanges else c,
        )


def inertia_ratio(apparatus: DoorApparatus) -> float:
    """``J_total(theta_mid) / J_n`` of an apparatus (the :class:`UncertaintySet` axis)."""
    p = apparatus.plant
    th = np.radians(np.mean(p.angle_range_deg))
    return float(p.inertia(th) / apparatus.controller.nominal_inertia)


# --------------------------------------------------------------------------------------------
# Robust gain limit of any loop
# --------------------------------------------------------------------------------------------


def _loop_L(got):
    """A ``control.StateSpace`` from what a ``loop_of`` returned (``L``, OpenLoop, FspacLoop)."""
    L = getattr(got, "L", got)
    import control

    if not isinstance(L, control.StateSpace):
        raise TypeError(
            "robust_gain_limit: loop_of(point) must return a control.StateSpace L (u = -K y) or "
            f"an object with .L (OpenLoop); got {type(got).__name__}"
        )
    return L


@dataclass(frozen=True)
class LoopLimits:
    """The gain limits of one loop ``L`` (negative feedback ``u = -K y``; MIMO: ``u = -K I y``).

    Attributes
    ----------
    k_max : float
        The loop is stable for every constant gain in ``[0, k_max)`` (0 if ``L`` is unstable).
    open_loop_stable : bool
        ``L`` itself (gain 0) stable, its fixed modes left out.
    circle_sector : float
        The largest ``k`` the circle criterion certifies for any time-varying gain in
        ``[0, k]`` (SISO: ``-1 / min Re L``; MIMO: ``-1 / min lambda_min((L + L^H) / 2)``; 0 if
        ``L`` is unstable).
    circle_frequency : float
        rad/s where that minimum is (what binds the sector: a low frequency for a slow
        mechanism, near Nyquist for a delay or lag).
    gain_ranges : tuple of (float, float)
        MIMO only (empty for SISO): every stable interval of the common gain ``K``
        (:func:`powerassist.analysis.loops.stable_gain_ranges`); ``k_max`` is the top of the
        one from 0. A conditionally stable loop has more than one; the ones that do not start
        at 0 are not part of ``k_max`` (a gain rising from 0 passes through instability).
    """

    k_max: float
    open_loop_stable: bool
    circle_sector: float
    circle_frequency: float
    gain_ranges: tuple = ()


def _mimo_response(L, omega: np.ndarray) -> np.ndarray:
    """``L(e^{j w dt})`` (or ``L(j w)``) at every frequency, ``(len(omega), p, m)``, one batched
    solve (the MIMO form of :func:`stability.frequency_response`)."""
    A, B, C, D = st._abcd(L)
    z = np.exp(1j * omega * L.dt) if st._is_discrete(L) else 1j * omega
    if not A.size:
        return np.broadcast_to(D.astype(complex), (len(z), *D.shape)).copy()
    M = z[:, None, None] * np.eye(A.shape[0]) - A
    X = np.linalg.solve(M, np.broadcast_to(B.astype(complex), (len(z), *B.shape)))
    return C @ X + D


def loop_limits(L, n_frequencies: int = 4000) -> LoopLimits:
    """:class:`LoopLimits` of one loop ``L``, SISO or square MIMO with the gain ``K I``.

    SISO: :func:`stability.stable_gain_limit` and the circle criterion's largest sector
    (:func:`stability.circle_criterion`, the frequency of its bound).

    MIMO (``p = m`` channels, ``u = -K y`` with one scalar ``K`` on every channel): ``k_max``
    from the closed-loop spectrum without the fixed modes, the top of the stable interval
    holding 0 (:func:`powerassist.analysis.loops.stable_gain_ranges`; all intervals in
    ``gain_ranges``). The circle criterion for a time-varying scalar gain ``k(t)`` in
    ``[0, kbar]`` (``u = -k(t) I y``, a sector ``[0, kbar I]``; Khalil Thm. 7.1, multivariable
    form): absolutely stable if ``L`` is stable and ``I + kbar L`` is strictly positive real,
    i.e. the Hermitian part of ``I + kbar L(jw)`` positive definite at every frequency:
    ``1 + kbar lambda_min((L + L^H)/2) > 0``, so the sector is
    ``-1 / min_w lambda_min((L + L^H)/2)`` (``inf`` if that minimum is >= 0). For 1 x 1 it is
    ``-1 / min Re L``; the SISO path is kept as it was.
    """
    p, m = L.noutputs, L.ninputs
    if p == 1 and m == 1:
        k, ok = st.stable_gain_limit(L)
        w = st.loop_frequencies(L, n_frequencies)
        H = st.frequency_response(L, w)
        i = int(np.argmin(H.real))
        mn = float(H.real[i])
        sector = (float("inf") if mn >= 0 else -1.0 / mn) if ok else 0.0
        return LoopLimits(float(k), bool(ok), float(sector), float(w[i]))
    if p != m:
        raise ValueError(
            f"loop_limits: a gain K I on every channel needs a square L; got {p} x {m}"
        )
    from powerassist.analysis.loops import stable_gain_ranges

    ranges = tuple((float(lo), float(hi)) for lo, hi in stable_gain_ranges(L))
    k = next((hi for lo, hi in ranges if lo == 0.0), 0.0)
    ok = bool(st.is_stable(L))
    w = st.loop_frequencies(L, n_frequencies)
    H = _mimo_response(L, w)
    lam = np.linalg.eigvalsh(0.5 * (H + np.conj(np.swapaxes(H, 1, 2))))[:, 0]
    i = int(np.argmin(lam))
    mn = float(lam[i])
    sector = (float("inf") if mn >= 0 else -1.0 / mn) if ok else 0.0
    return LoopLimits(float(k), ok, float(sector), float(w[i]), ranges)


@dataclass
class RobustGainLimit:
    """:func:`robust_gain_limit` over a set of points (one loop each).

    Attributes
    ----------
    points : list
        The points, as given.
    limits : list of LoopLimits
        Per point.
    margin : float
        The gain factor ``m`` asked for: a gain ``K`` is certified when ``m K`` is below the
        limit.
    k_max : float
        ``min k_max / m``: every constant gain in ``[0, k_max)`` is stable at every point, with
        the margin (N m s/rad for the FSPAC loop; the cut's units in general).
    sector : float
        ``min circle_sector / m``: any time-varying gain in ``[0, sector)`` is absolutely stable
        at every point, with the margin (0 if some ``L`` is unstable).
    worst_k_max, worst_sector : int
        Index of the point that binds each.
    seconds : float
        Wall time of the computation.
    """

    points: list
    limits: list
    margin: float
    k_max: float
    sector: float
    worst_k_max: int
    worst_sector: int
    seconds: float = 0.0

    def column(self, name: str) -> np.ndarray:
        """One field of :class:`LoopLimits` for every point, as an array."""
        return np.asarray([getattr(lim, name) for lim in self.limits])


@st.small_linalg()  # BLAS on one thread for the small matrices
def robust_gain_limit(
    loop_of: Callable,
    points: Sequence,
    margin: float = 1.0,
    *,
    n_frequencies: int = 4000,
    cache: dict | None = None,
) -> RobustGainLimit:
    """The largest gain stable over a set of loops, with a margin: for any loop, any diagram.

    Parameters
    ----------
    loop_of : callable
        ``loop_of(point)`` returns the loop at ``point``: a ``control.StateSpace`` ``L`` in the
        convention ``y = L u, u = -K y`` (e.g. ``powerassist.open_loop(...).L``), or an
        object with ``.L`` (:class:`~powerassist.analysis.loops.OpenLoop`). SISO, or square
        MIMO with one scalar gain on every channel (``u = -K I y``; :func:`loop_limits`). Build your diagram
        once per distinct plant and reuse it: pydrake never frees Python systems.
    points : sequence
        The set, as any objects ``loop_of`` understands (plants, operating points, pairs).
    margin : float
        Gain factor ``m >= 1``: the limits returned are divided by it.
    n_frequencies : int
        Frequencies of the circle criterion's grid (:func:`stability.loop_frequencies`).
    cache : dict, optional
        ``{point: LoopLimits}`` already computed (hashable points); filled with the new ones.

    Returns
    -------
    RobustGainLimit
        ``k_max`` (constant gains) and ``sector`` (time-varying gains, circle criterion), both
        over every point and divided by ``margin``, and the points that bind them.
    """
    m = in_range(margin, "robust_gain_limit: margin", 1.0)
    pts = list(points)
    if not pts:
        raise ValueError("robust_gain_limit: points is empty")
    t0 = time.perf_counter()
    limits = []
    from powerassist.core.progress import progress

    todo = sum(1 for p in pts if cache is None or p not in cache)
    bar = progress(total=todo, desc="linearise loops", unit="loop", disable=todo < 50, leave=False)
    for p in pts:
        lim = None if cache is None else cache.get(p)
        if lim is None:
            lim = loop_limits(_loop_L(loop_of(p)), n_frequencies)
            bar.update(1)
            if cache is not None:
                cache[p] = lim
        limits.append(lim)
    bar.close()
    k = np.asarray([lim.k_max for lim in limits])
    s = np.asarray([lim.circle_sector for lim in limits])
    ik, isec = int(np.argmin(k)), int(np.argmin(s))
    return RobustGainLimit(
        pts, limits, m, float(k[ik] / m), float(s[isec] / m), ik, isec, time.perf_counter() - t0
    )


# --------------------------------------------------------------------------------------------
# The FSPAC certificate over a grid of plants
# --------------------------------------------------------------------------------------------

#: Points per continuous axis of the default grid, and of the ``--quick`` grid.
FULL_GRID = {"inertia_ratio": 5, "friction_scale": 5, "drive_time_constant": 2}
QUICK_GRID = {"inertia_ratio": 3, "friction_scale": 3, "drive_time_constant": 2}
#: Velocities per plant in [v1, v3] (log-spaced, both ends) for the full and quick grids.
FULL_VELOCITIES = 6
QUICK_VELOCITIES = 2
#: Door angles per plant (evenly over its usable ``angle_range_deg``, both ends): the
#: transmission ``h(theta)`` sets the reflected inertia ``m h^2`` and friction ``h^2 b``, so the
#: mismatch to the observers' ``J_n, B_n`` (matched near the middle) grows towards the ends of
#: the range (measured on the low-friction door, inertia 0.83, friction 0.74: K_max 2050 at
#: 62.5 deg, 9.5 at 15 deg, 1.6 at 110 deg).
DEFAULT_ANGLES = 3


def operating_angles(apparatus: DoorApparatus, angles: int | Sequence[float] | None) -> list:
    """The door angles (rad) a certificate linearises at: ``None`` (the middle of the range
    only, the frozen angle of :func:`fspac_loop`), a count (evenly over ``angle_range_deg``,
    both ends) or the angles themselves (rad, inside the range)."""
    lo, hi = np.radians(apparatus.plant.angle_range_deg)
    if angles is None:
        return [None]
    if isinstance(angles, int | np.integer) and not isinstance(angles, bool):
        n = whole_number(angles, "certify: angles", lo=1)
        return [float(x) for x in (np.linspace(lo, hi, n) if n > 1 else [(lo + hi) / 2])]
    out = [float(a) for a in angles]
    if not out or not all(lo - 1e-12 <= a <= hi + 1e-12 for a in out):
        raise ValueError(
            f"certify: angles must lie in the plant's range {apparatus.plant.angle_range_deg} deg "
            f"(in rad); got {angles!r}"
        )
    return out


class PlantLoops:
    """The FSPAC loops of the plants of a grid, built once and reused (``L`` per velocity).

    ``loop(point, v)`` linearises the apparatus of ``point`` at door velocity ``v`` (rad/s) with
    :func:`powerassist.diagrams.fspac_linearization.fspac_loop` (the generic ``open_loop`` cut
    at the feedback gain) and keeps the result: a certificate, the VGmax search and the design
    share the diagrams (one per plant; pydrake never frees them) and the linearisations.
    """

    def __init__(self, apparatus: DoorApparatus, uncertainty: UncertaintySet):
        self.apparatus = apparatus
        self.uncertainty = uncertainty
        self._apps: dict = {}
        self._loops: dict = {}
        self._limits: dict = {}
        self._stable: dict = {}  # (point, v) -> L stable (certify, or a pool: _limits_on_pool)

    def plant(self, point: UncertaintyPoint) -> DoorApparatus:
        app = self._apps.get(point)
        if app is None:
            app = self._apps[point] = self.uncertainty.apply(self.apparatus, point)
        return app

    def loop(self, point: UncertaintyPoint, velocity: float, angle: float | None = None):
        """``L`` at door velocity ``velocity`` (rad/s) and door angle ``angle`` (rad; default the
        middle of the angle range, where the transmission is frozen)."""
        key = (point, float(velocity)) if angle is None else (point, float(velocity), float(angle))
        got = self._loops.get(key)
        if got is None:
            from powerassist.diagrams.fspac_linearization import fspac_loop

            got = self._loops[key] = fspac_loop(
                self.plant(point),
                float(velocity),
                angle=None if angle is None else float(angle),
                with_vdtg=False,
            )
        return got.L

    def limits(
        self, point: UncertaintyPoint, velocity: float, angle: float | None = None
    ) -> LoopLimits:
        key = (point, float(velocity)) if angle is None else (point, float(velocity), float(angle))
        got = self._limits.get(key)
        if got is None:
            got = self._limits[key] = loop_limits(self.loop(point, velocity, angle))
        return got


def _plant_case(args) -> dict:
    """One plant's loop limits at ``velocities`` and ``L``'s stability at ``below`` (a worker)."""
    apparatus, unc, point, velocities, below = args
    loops = PlantLoops(apparatus, unc)
    return {
        "limits": [dataclasses.astuple(loops.limits(point, v)) for v in velocities],
        "below": [bool(st.is_stable(loops.loop(point, v))) for v in below],
    }


def _limits_on_pool(apparatus, unc, points, velocities, below, loops, executor) -> None:
    """Fill ``loops``' caches by :func:`powerassist.core.sweep.run_sweep` (one case per plant)."""
    from powerassist.core.sweep import run_sweep

    vs = [float(v) for v in velocities]
    bs = [float(v) for v in below]
    todo = {
        f"plant{i}": (apparatus, unc, p, vs, bs)
        for i, p in enumerate(points)
        if any((p, v) not in loops._limits for v in vs)
    }
    got = run_sweep(_plant_case, todo, executor=executor, desc="certify", report=lambda _: None)
    for key, res in got.items():
        p = todo[key][2]
        for v, row in zip(vs, res["limits"], strict=True):
            loops._limits[(p, v)] = LoopLimits(*row)
        for v, ok in zip(bs, res["below"], strict=True):
            loops._stable[(p, v)] = ok


def velocity_grid(v1: float, v3: float, n: int) -> np.ndarray:
    """``n`` log-spaced velocities over ``[v1, v3]`` (rad/s), both ends included."""
    n = whole_number(n, "velocity_grid: n", lo=2)
    return np.geomspace(v1, v3, n)


def _law(gain_law, apparatus: DoorApparatus):
    if gain_law is None:
        return apparatus.controller.vdtg
    if isinstance(gain_law, VdtgParameters):
        return gain_law
    return in_range(
        gain_law, "certify: gain_law (a constant gain)", 0.0, lo_open=True, unit="N m s/rad"
    )


@dataclass
class PlantCertificate:
    """The certificate of a gain law on one plant of the grid (gains N m s/rad, rad/s).

    Attributes
    ----------
    point : UncertaintyPoint
    velocities : ndarray
        The operating velocities checked in ``[v1, v3]``, rad/s.
    k_max : ndarray
        ``K_max(v)``, the largest stable constant gain at each velocity.
    open_loop_stable : ndarray of bool
        ``L`` (gain 0) stable at each velocity.
    circle_sector : ndarray
        The circle criterion's largest sector at each velocity (0 where ``L`` is unstable).
    circle_frequency : ndarray
        rad/s where ``Re L`` is smallest, per velocity.
    below_v1 : dict
        ``{velocity: L stable}`` at the velocities below ``v1`` (gain 0 there for the VD-TG:
        stick-slip of the Stribeck friction shows as an unstable ``L``; neither caused nor
        cured by the gain, reported, not part of the verdict).
    limit : float
        What the law is checked against: ``min circle_sector`` (VD-TG) or ``min k_max``
        (constant gain) over ``velocities``.
    certified : bool
        ``margin * gain <= limit`` and ``L`` stable at every velocity in ``[v1, v3]``.
    gain, v2 : float
        The law's largest gain (VGmax or the constant K) and the velocity of :meth:`margins`.
    angle_of_limit : ndarray
        rad: the door angle where the limit at each velocity is reached (NaN: the middle of the
        range only was checked).
    """

    point: UncertaintyPoint
    velocities: np.ndarray
    k_max: np.ndarray
    open_loop_stable: np.ndarray
    circle_sector: np.ndarray
    circle_frequency: np.ndarray
    below_v1: dict
    limit: float
    certified: bool
    gain: float = 0.0
    v2: float = 0.0
    _loops: object = field(default=None, repr=False)
    _margins: dict | None = field(default=None, repr=False)
    angle_of_limit: np.ndarray | None = None

    def margins(self) -> dict:
        """Gain margin (factor) and phase margin (deg) of ``gain * L`` at ``v2`` (computed on
        first use: python-control's margins on the response data cost ~0.1 s a plant), and
        ``k_max_over_gain``, the exact factor ``K_max(v2) / gain``: python-control's gain margin
        misses a crossing at DC (a real pole through ``z = 1``, the high-friction door's
        low-friction plants), which ``K_max`` catches."""
        if self._margins is None:
            th = None
            if self.angle_of_limit is not None and np.isfinite(self.angle_of_limit).any():
                j = int(np.argmin(np.abs(self.velocities - self.v2)))
                th = float(self.angle_of_limit[j])  # the binding angle near v2
            L2 = self._loops.loop(self.point, self.v2, th)
            w = st.loop_frequencies(L2, 3000)
            gm, pm, wpc, wgc = st.margins_from_response(self.gain * st.frequency_response(L2, w), w)
            k2, _ = st.stable_gain_limit(L2)
            self._margins = {
                "velocity_rad_s": self.v2,
                "gain": self.gain,
                "k_max_over_gain": float(k2 / self.gain) if self.gain > 0 else float("inf"),
                "gain_margin": float(gm),
                "phase_margin_deg": float(pm),
                "phase_crossover_rad_s": float(wpc),
                "gain_crossover_rad_s": float(wgc),
            }
        return self._margins

    @property
    def binding_velocity(self) -> float:
        """rad/s where the limit is reached (the circle sector's for a VD-TG, else K_max's)."""
        col = self.circle_sector if np.any(self.circle_sector == self.limit) else self.k_max
        return float(self.velocities[int(np.argmin(col))])

    def as_dict(self) -> dict:
        return {
            "point": self.point.as_dict(),
            "label": self.point.label(),
            "velocities_rad_s": self.velocities.tolist(),
            "k_max": self.k_max.tolist(),
            "open_loop_stable": self.open_loop_stable.tolist(),
            "circle_sector": self.circle_sector.tolist(),
            "circle_frequency_rad_s": self.circle_frequency.tolist(),
            "below_v1_open_loop_stable": {f"{v:.6g}": ok for v, ok in self.below_v1.items()},
            "limit": self.limit,
            "certified": self.certified,
            "angle_of_limit_deg": None
            if self.angle_of_limit is None
            else [
                None if not np.isfinite(a) else float(np.degrees(a)) for a in self.angle_of_limit
            ],
        }


@dataclass
class Certificate:
    """:func:`certify` over a grid of plants.

    Attributes
    ----------
    apparatus : str
    law : float or VdtgParameters
        The gain law certified.
    gain : float
        Its largest gain: VGmax, or the constant ``K`` (N m s/rad).
    margin : float
        The gain factor ``m``: a plant is certified when ``m * gain <= limit``.
    v1, v2, v3 : float
        rad/s: ``[v1, v3]`` the velocities checked, ``v2`` where the margins are taken.
    plants : list of PlantCertificate
    robust : RobustGainLimit
        :func:`robust_gain_limit` over every (plant, velocity) of the grid.
    certified_gain : float
        The largest gain certified on every plant with the margin: ``min limit / m``.
    seconds : float
    assumptions : str
    """

    apparatus: str
    law: object
    gain: float
    margin: float
    v1: float
    v2: float
    v3: float
    plants: list
    robust: RobustGainLimit
    certified_gain: float
    seconds: float
    uncertainty: UncertaintySet
    axis_values: dict
    loops: PlantLoops | None = field(default=None, repr=False)
    nominal_inertia_ratio: float = 1.0
    assumptions: str = (
        "frozen-velocity linearisations at door angles over the usable range (ends and middle); "
        "for |v| >= v1 the "
        "friction is viscous plus a constant Coulomb term; the VD-TG as any time-varying gain in "
        "[0, VGmax] (circle criterion); quantisation, the force limit and the friction below v1 "
        "outside the linear part"
    )

    @property
    def certified(self) -> bool:
        """Every plant of the grid certified."""
        return all(p.certified for p in self.plants)

    @property
    def fraction_certified(self) -> float:
        return float(np.mean([p.certified for p in self.plants]))

    @property
    def is_vdtg(self) -> bool:
        return isinstance(self.law, VdtgParameters)

    def worst(self) -> PlantCertificate:
        """The plant with the smallest limit."""
        return min(self.plants, key=lambda p: p.limit)

    def binding(self) -> dict:
        """Which mechanism binds, and where, from the computation.

        ``worst``: the plant, velocity (rad/s) and frequency (rad/s, where ``Re L`` is smallest)
        of the smallest limit; ``per_axis``: for each axis of the set, the smallest limit over
        the grid with the axis held at each of its values (an axis whose values move it binds);
        ``mismatch_free_plants``: the limit, velocity and frequency on the plants of the grid
        nearest the apparatus' own inertia ratio and friction scale 1 (one per value of the
        unmodelled dynamics), where only those act.
        """
        w = self.worst()
        i = int(np.argmin(w.circle_sector if self.is_vdtg else w.k_max))
        per_axis = {}
        for a in AXES:
            vals = self.axis_values[a]
            if len(vals) < 2:
                continue
            per_axis[a] = {
                f"{v:g}": float(min(p.limit for p in self.plants if getattr(p.point, a) == v))
                for v in vals
            }
        # the plants without mismatch (the grid values nearest the apparatus' own inertia
        # ratio and friction scale 1): where only the unmodelled dynamics act
        own = {}
        for a, target in (("inertia_ratio", self.nominal_inertia_ratio), ("friction_scale", 1.0)):
            vals = [v for v in self.axis_values[a] if v is not None]
            if vals:
                own[a] = min(vals, key=lambda v, t=target: abs(v - t))
        free = [p for p in self.plants if all(getattr(p.point, a) == v for a, v in own.items())]
        mismatch_free = []
        for p in free:
            j = int(np.argmin(p.circle_sector if self.is_vdtg else p.k_max))
            mismatch_free.append(
                {
                    "label": p.point.label(),
                    "limit": p.limit,
                    "velocity_rad_s": float(p.velocities[j]),
                    "frequency_rad_s": float(p.circle_frequency[j]),
                }
            )
        return {
            "mismatch_free_plants": mismatch_free,
            "worst": {
                "point": w.point.as_dict(),
                "label": w.point.label(),
                "limit": w.limit,
                "velocity_rad_s": float(w.velocities[i]),
                "angle_deg": None
                if w.angle_of_limit is None or not np.isfinite(w.angle_of_limit[i])
                else float(np.degrees(w.angle_of_limit[i])),
                "frequency_rad_s": float(w.circle_frequency[i]),
                "nyquist_rad_s": float(np.pi / self.loops.apparatus.controller.sample_period),
            },
            "per_axis": per_axis,
        }

    def summary(self) -> dict:
        """A JSON-able summary (gains N m s/rad, velocities rad/s, frequencies rad/s)."""
        law = dataclasses.asdict(self.law) if self.is_vdtg else {"constant_gain": float(self.law)}
        return {
            "apparatus": self.apparatus,
            "law": law,
            "gain": self.gain,
            "margin": self.margin,
            "v1": self.v1,
            "v2": self.v2,
            "v3": self.v3,
            "n_plants": len(self.plants),
            "n_velocities": len(self.plants[0].velocities),
            "certified": self.certified,
            "fraction_certified": self.fraction_certified,
            "certified_gain": self.certified_gain,
            "robust_k_max": self.robust.k_max,
            "robust_sector": self.robust.sector,
            "binding": self.binding(),
            "margins_at_v2_worst_plant": self.worst().margins(),
            "uncertainty": {a: getattr(self.uncertainty, a) for a in AXES},
            "seconds": self.seconds,
            "assumptions": self.assumptions,
            "units": {"gain": "N m s/rad", "velocity": "rad/s", "frequency": "rad/s"},
        }


@st.small_linalg()  # BLAS on one thread for the small matrices
def certify(
    apparatus: DoorApparatus,
    gain_law=None,
    uncertainty: UncertaintySet | None = None,
    margin: float = 2.0,
    *,
    grid: int | Mapping[str, int] | None = None,
    step: Mapping[str, float] | None = None,
    velocities: int | Sequence[float] = FULL_VELOCITIES,
    v1: float | None = None,
    v3: float | None = None,
    below_v1: Sequence[float] = (0.5, 0.9),
    loops: PlantLoops | None = None,
    executor=None,
    angles: int | Sequence[float] | None = DEFAULT_ANGLES,
) -> Certificate:
    """Certify a gain law on every plant of a grid over ``uncertainty``.

    Parameters
    ----------
    apparatus : DoorApparatus
        The nominal apparatus (its controller is kept on every plant).
    gain_law : float or VdtgParameters, optional
        A constant gain ``K`` (N m s/rad) or a VD-TG; default the apparatus' VD-TG.
    uncertainty : UncertaintySet, optional
        Default :class:`UncertaintySet` ``()`` (its stated default ranges).
    margin : float
        Gain factor ``m >= 1`` (default 2, 6 dB): a plant is certified when ``m VGmax`` is below
        the circle criterion's sector at every velocity in ``[v1, v3]`` (a constant gain:
        ``m K < K_max(v)``) and ``L`` is stable there.
    grid, step
        Points per continuous axis (:data:`FULL_GRID` by default) or the largest spacing per
        axis (:meth:`UncertaintySet.axis_values`).
    velocities : int or sequence
        The velocities (rad/s) in ``[v1, v3]`` checked per plant, or how many (log-spaced).
    v1, v3 : float, optional
        rad/s; default the VD-TG's (for a constant gain: the apparatus' VD-TG's).
    below_v1 : sequence of float
        Fractions of ``v1`` where the open loop's stability at gain 0 is reported.
    loops : PlantLoops, optional
        Linearisations to reuse (from an earlier call on the same apparatus and set).
    angles : int, sequence of float or None
        Door angles (rad) at which each (plant, velocity) is linearised, or how many evenly over
        the plant's ``angle_range_deg`` (default :data:`DEFAULT_ANGLES`, ends included); the
        limit at a velocity is the smallest over them. ``None``: the middle of the range only.
    executor : Executor or str, optional
        Linearise the plants on a process pool or Dask (:func:`powerassist.core.sweep.run_sweep`,
        one case per plant; e.g. ``"local"``) instead of in this process. Measured on this
        2-core machine (shared, load ~4): no faster than serial (each worker imports pydrake
        and builds its own diagrams), so the default is serial.
    """
    t0 = time.perf_counter()
    unc = UncertaintySet() if uncertainty is None else uncertainty
    m = in_range(margin, "certify: margin", 1.0)
    law = _law(gain_law, apparatus)
    vd = law if isinstance(law, VdtgParameters) else apparatus.controller.vdtg
    v1 = vd.v1 if v1 is None else in_range(v1, "certify: v1", 0.0, lo_open=True, unit="rad/s")
    v3 = vd.v3 if v3 is None else in_range(v3, "certify: v3", v1, lo_open=True, unit="rad/s")
    v2 = vd.v2 if v1 < vd.v2 < v3 else math.sqrt(v1 * v3)
    vs = (
        velocity_grid(v1, v3, velocities)
        if isinstance(velocities, int | np.integer)
        else np.asarray(sorted(float(v) for v in velocities))
    )
    if not (vs.size and np.all(vs >= v1 * (1 - 1e-12)) and np.all(vs <= v3 * (1 + 1e-12))):
        raise ValueError(f"certify: velocities must lie in [v1, v3] = [{v1:g}, {v3:g}] rad/s")
    if loops is None or loops.apparatus is not apparatus or loops.uncertainty != unc:
        loops = PlantLoops(apparatus, unc)
    vals = unc.axis_values(FULL_GRID if grid is None else grid, step)
    points = unc.grid(FULL_GRID if grid is None else grid, step)
    ths = operating_angles(apparatus, angles)

    def key(p, v, th):
        return (p, float(v)) if th is None else (p, float(v), th)

    pairs = [key(p, v, th) for p in points for v in vs for th in ths]
    # L's stability below v1 per (plant, velocity), kept with the loops: the certificates of
    # other laws with the same v1 on these loops read it instead of testing it again
    below_cache = loops._stable
    if executor is not None and ths != [None]:
        raise ValueError(
            "certify: executor= linearises at the middle of the angle range only; pass "
            "angles=None with it"
        )
    if executor is not None:
        _limits_on_pool(apparatus, unc, points, vs, [f * v1 for f in below_v1], loops, executor)
    robust = robust_gain_limit(lambda pv: loops.loop(*pv), pairs, m, cache=loops._limits)
    lim_of = dict(zip(pairs, robust.limits, strict=True))
    gain = law.vg_max if isinstance(law, VdtgParameters) else float(law)
    plants = []
    for p in points:
        rows, at = [], []
        for v in vs:  # the smallest limit over the angles at each velocity
            by_angle = [lim_of[key(p, v, th)] for th in ths]
            j = int(np.argmin([r.circle_sector if isinstance(law, VdtgParameters) else r.k_max
                               for r in by_angle]))  # fmt: skip
            r = by_angle[j]
            rows.append(
                LoopLimits(
                    min(x.k_max for x in by_angle),
                    all(x.open_loop_stable for x in by_angle),
                    min(x.circle_sector for x in by_angle),
                    r.circle_frequency,
                )
            )
            at.append(np.nan if ths[j] is None else ths[j])
        k = np.asarray([r.k_max for r in rows])
        ol = np.asarray([r.open_loop_stable for r in rows])
        cs = np.asarray([r.circle_sector for r in rows])
        cf = np.asarray([r.circle_frequency for r in rows])
        below = {}
        for frac in below_v1:
            v = float(frac) * v1
            got = below_cache.get((p, v))
            if got is None:
                got = below_cache[(p, v)] = bool(st.is_stable(loops.loop(p, v)))
            below[v] = got
        limit = float(np.min(cs) if isinstance(law, VdtgParameters) else np.min(k))
        plants.append(
            PlantCertificate(
                p, vs, k, ol, cs, cf, below, limit, bool(ol.all() and m * gain <= limit),
                float(gain), float(v2), loops, None, np.asarray(at),
            )
        )  # fmt: skip
    cert_gain = float(min(pl.limit for pl in plants) / m)
    return Certificate(
        apparatus.name, law, float(gain), m, float(v1), float(v2), float(v3), plants, robust,
        cert_gain, time.perf_counter() - t0, unc, vals, loops, inertia_ratio(apparatus),
    )  # fmt: skip


def mechanism_limits(
    apparatus: DoorApparatus,
    uncertainty: UncertaintySet | None = None,
    margin: float = 2.0,
    *,
    grid: int | Mapping[str, int] | None = None,
    velocities: int | Sequence[float] = FULL_VELOCITIES,
    v1: float | None = None,
    v3: float | None = None,
    angles: int | Sequence[float] | None = DEFAULT_ANGLES,
) -> dict:
    """Which mechanism binds: the VD-TG sector certificate with one axis of the set on at a time.

    For each active axis of ``uncertainty`` (the others off: the apparatus' own values), and for
    the apparatus alone: the smallest circle-criterion sector over ``[v1, v3]`` divided by
    ``margin`` (N m s/rad), the plant and velocity (rad/s) where it is reached and the frequency
    (rad/s) of the minimum of ``Re L`` there (low: the observers' model mismatch; near the
    Nyquist frequency ``pi / T``: a delay or lag). The grid of each axis is that of
    :func:`certify`.
    """
    unc = UncertaintySet() if uncertainty is None else uncertainty
    off = {a: None for a in AXES}
    sets = {"apparatus_alone": UncertaintySet(**off)}
    for a in unc.active_axes:
        sets[a] = UncertaintySet(**{**off, a: getattr(unc, a)})
    out = {}
    for name, u in sets.items():
        c = certify(
            apparatus, None, u, margin, grid=grid, velocities=velocities, v1=v1, v3=v3,
            below_v1=(), angles=angles,
        )  # fmt: skip
        b = c.binding()["worst"]
        out[name] = {
            "certified_gain": c.certified_gain,
            "worst": b["label"],
            "velocity_rad_s": b["velocity_rad_s"],
            "frequency_rad_s": b["frequency_rad_s"],
            "axis_values": list(c.axis_values[name]) if name in AXES else None,
        }
    out["nyquist_rad_s"] = float(np.pi / apparatus.controller.sample_period)
    out["units"] = {"certified_gain": "N m s/rad", "velocity": "rad/s", "frequency": "rad/s"}
    return out


def certified_vg_max(
    apparatus: DoorApparatus,
    velocities: tuple[float, float, float],
    uncertainty: UncertaintySet | None = None,
    margin: float = 2.0,
    grid: int | Mapping[str, int] | None = None,
    *,
    step: Mapping[str, float] | None = None,
    n_velocities: int = FULL_VELOCITIES,
    loops: PlantLoops | None = None,
    angles: int | Sequence[float] | None = DEFAULT_ANGLES,
) -> tuple[float, Certificate]:
    """The largest VD-TGmax certified over the grid for ``(v1, v2, v3)`` (rad/s) and ``margin``.

    ``VGmax = min over plants and v in [v1, v3] of circle_sector / margin``: with it every plant
    of the grid is certified (the sector certificate does not depend on ``v2``; ``v2`` sets only
    where the margins are reported). Returns ``(VGmax in N m s/rad, the Certificate at it)``.
    """
    v1, v2, v3 = (float(v) for v in velocities)
    probe = VdtgParameters(vg_max=1.0, v1=v1, v2=v2, v3=v3)
    c0 = certify(
        apparatus, probe, uncertainty, margin, grid=grid, step=step, velocities=n_velocities,
        loops=loops, angles=angles,
    )  # fmt: skip
    vg = c0.certified_gain
    if not (np.isfinite(vg) and vg > 0):
        raise ValueError(
            f"certified_vg_max: no VD-TG is certified on {apparatus.name!r} over the set (the "
            f"smallest sector is {vg * c0.margin:g}; some open loop is unstable in [v1, v3])"
        )
    # the same grid again at VGmax (linearisations and limits reused): margins at v2 with it
    vg *= 1 - 1e-9  # just inside the bound, so that the worst plant is certified
    law = VdtgParameters(vg_max=vg, v1=v1, v2=v2, v3=v3)
    cert = certify(
        apparatus, law, uncertainty, margin, grid=grid, step=step, velocities=n_velocities,
        loops=c0.loops, angles=angles,
    )  # fmt: skip
    return vg, cert


# --------------------------------------------------------------------------------------------
# The systematic design: v1 from friction, v3 from a safety limit, VGmax certified, v2 optimal
# --------------------------------------------------------------------------------------------


def _friction_points(uncertainty: UncertaintySet | None) -> list[UncertaintyPoint]:
    """The friction scales of the set (its two ends and 1, or the fixed value; None if off)."""
    fs = None if uncertainty is None else uncertainty.friction_scale
    scales = [None] if fs is None else sorted({fs[0], fs[1]})
    return [UncertaintyPoint(friction_scale=s) for s in scales]


def friction_nonlinearity(
    apparatus: DoorApparatus,
    velocity,
    uncertainty: UncertaintySet | None = None,
    n_angles: int = 61,
) -> tuple[np.ndarray, np.ndarray]:
    """How far the drive friction is from linear-plus-Coulomb at door velocity ``velocity``.

    Returns ``(force, slope)``, dimensionless, vectorised over ``velocity`` (rad/s):

    - ``force = max |F_f(u) - (b u + F_c sign u)| / F_c``,
    - ``slope = max |dF_f/du (u) - b| / b`` (the incremental damping a linearisation sees),

    at slider velocity ``u = h v``, with ``F_f``
    :func:`powerassist.systems.door.door_plant.friction_force` (viscous + Coulomb + Stribeck,
    tanh-regularised; the slope by central differences, relative step 1e-6) of the plant scaled
    by each friction scale of ``uncertainty`` (:meth:`UncertaintySet.apply`), and
    ``h = ds/dtheta`` over ``n_angles`` angles of the plant's whole usable range
    ``angle_range_deg`` (the door can be anywhere in it; the smallest ``|h|`` is the slowest
    slider).
    """
    from powerassist.systems.door.door_plant import friction_force

    v = np.abs(np.atleast_1d(np.asarray(velocity, dtype=float)))
    unc = UncertaintySet.off() if uncertainty is None else uncertainty
    dev = np.zeros_like(v)
    sdev = np.zeros_like(v)
    for pt in _friction_points(uncertainty):
        app = unc.apply(apparatus, pt) if pt.friction_scale is not None else apparatus
        p, f = app.plant, app.plant.friction
        th = np.radians(np.linspace(*p.angle_range_deg, n_angles))
        h = np.abs(np.asarray(p.linkage.transmission_ratio(th), dtype=float))
        u = h[:, None] * v[None, :]  # slider velocity, m/s (>= 0)
        lin = f.viscous * u + f.coulomb * np.sign(u)
        dev = np.maximum(dev, np.max(np.abs(friction_force(u, f) - lin), axis=0) / f.coulomb)
        du = 1e-6 * np.maximum(u, 1e-9)
        slope = (friction_force(u + du, f) - friction_force(u - du, f)) / (2 * du)
        sdev = np.maximum(sdev, np.max(np.abs(slope - f.viscous), axis=0) / f.viscous)
    return dev, sdev


def linear_friction_velocity(
    apparatus: DoorApparatus,
    tolerance: float = 0.05,
    uncertainty: UncertaintySet | None = None,
    v_max: float = 10.0,
    slope_tolerance: float | None = None,
) -> float:
    """``v1``: the smallest door velocity (rad/s) above which friction is linear within tolerance.

    Thesis Sec. 3.2: "The velocity at which the friction function in respect to the velocity
    becomes linear is v1". Here: the smallest ``v1`` such that at every ``|v|`` in
    ``[v1, v_max]`` :func:`friction_nonlinearity` gives a force within ``tolerance * F_c`` of
    ``b u + F_c`` and a slope within ``slope_tolerance * b`` of the viscous ``b`` (default
    ``slope_tolerance = tolerance``), over the friction scales of ``uncertainty`` and the whole
    angle range. Both matter: the slope is what the linear certificate sees (a force already
    within 5 % of ``F_c`` can still have a Stribeck slope several times ``-b``: a negative
    damping, an unstable loop). Default 5 % each (an assumption: below the run-to-run spread
    of a real guide's friction).
    """
    tol = in_range(tolerance, "linear_friction_velocity: tolerance", 0.0, 1.0, lo_open=True)
    stol = tol if slope_tolerance is None else in_range(
        slope_tolerance, "linear_friction_velocity: slope_tolerance", 0.0, 1.0, lo_open=True
    )  # fmt: skip

    def nonlinear(v):
        dev, sdev = friction_nonlinearity(apparatus, v, uncertainty)
        return (dev > tol) | (sdev > stol)

    vs = np.geomspace(1e-7, v_max, 4001)
    bad = nonlinear(vs)
    if not bad.any():
        return float(vs[0])
    i = int(np.nonzero(bad)[0][-1])
    if i == len(vs) - 1:
        raise ValueError(
            f"linear_friction_velocity: friction of {apparatus.name!r} is not linear within "
            f"{tol:g} F_c and {stol:g} b below {v_max:g} rad/s"
        )
    lo, hi = float(vs[i]), float(vs[i + 1])
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if nonlinear(mid)[0]:
            lo = mid
        else:
            hi = mid
    return hi


#: ANSI/BHMA A156.19-1997 Sec. 4.5 (low-energy power-operated swinging doors): 1.25 lbf ft.
DOOR_KINETIC_ENERGY_LIMIT = 1.25 * 4.4482216152605 * 0.3048  # J (= 1.695 J)


@dataclass(frozen=True)
class SafetyLimit:
    """The largest safe door speed, ``v3`` (thesis Sec. 3.2: "a dangerous velocity, at which the
    device does not have to operate").

    Attributes
    ----------
    kinetic_energy : float or None
        J: the door's kinetic energy ``J_total omega^2 / 2`` may not exceed it. Default
        :data:`DOOR_KINETIC_ENERGY_LIMIT`, 1.69 J (ANSI/BHMA A156.19-1997 Sec. 4.5, low-energy
        power-operated swinging doors; an assumption that a power-assist door should meet what
        a low-energy automatic door must), with the largest inertia of the uncertainty set.
    tip_speed : float or None
        m/s at the door's tip (``door_length`` from the hinge), if given.

    ``v3`` is the smallest of the limits given.
    """

    kinetic_energy: float | None = DOOR_KINETIC_ENERGY_LIMIT
    tip_speed: float | None = None

    def __post_init__(self):
        if self.kinetic_energy is None and self.tip_speed is None:
            raise ValueError("SafetyLimit: give kinetic_energy (J) or tip_speed (m/s), or both")
        if self.kinetic_energy is not None:
            in_range(self.kinetic_energy, "SafetyLimit.kinetic_energy", 0.0, lo_open=True, unit="J")
        if self.tip_speed is not None:
            in_range(self.tip_speed, "SafetyLimit.tip_speed", 0.0, lo_open=True, unit="m/s")

    def max_velocity(
        self, apparatus: DoorApparatus, uncertainty: UncertaintySet | None = None
    ) -> float:
        """``v3`` (rad/s) for ``apparatus`` over ``uncertainty``'s largest inertia ratio."""
        out = []
        if self.kinetic_energy is not None:
            ir = None if uncertainty is None else uncertainty.inertia_ratio
            app = apparatus
            if ir is not None:
                app = UncertaintySet.off().apply(apparatus, UncertaintyPoint(inertia_ratio=ir[1]))
            p = app.plant
            th = np.radians(np.linspace(*p.angle_range_deg, 61))
            J = float(np.max(p.inertia(th)))
            out.append(math.sqrt(2.0 * self.kinetic_energy / J))
        if self.tip_speed is not None:
            out.append(self.tip_speed / apparatus.plant.door_length)
        return float(min(out))


def with_vdtg(apparatus: DoorApparatus, vdtg: VdtgParameters) -> DoorApparatus:
    """The apparatus with another VD-TG (everything else as it is)."""
    return dataclasses.replace(
        apparatus, controller=dataclasses.replace(apparatus.controller, vdtg=vdtg)
    )


def hand_runs(apparatus_list: Sequence[DoorApparatus], duration: float, strokes: int) -> list:
    """Simulate each apparatus (VD-TG) under the first ``strokes`` strokes of its default hand
    schedule with the Drake diagram (``make_fspac_door_diagram(app, "vdtg", "hand")`` and
    ``simulate_fspac``); returns one signal dict per apparatus (``time`` s, ``hand_force`` N,
    ``hand_contact``, ``hand_stroke_active``, ``door_velocity`` rad/s, ...)."""
    from powerassist.diagrams.fspac_door import make_fspac_door_diagram, simulate_fspac
    from powerassist.systems.door.hand_contact_input import default_hand_schedule

    out = []
    for app in apparatus_list:
        full = default_hand_schedule(app.name)
        hand = dataclasses.replace(full, strokes=full.strokes[:strokes])
        out.append(
            simulate_fspac(make_fspac_door_diagram(app, "vdtg", "hand", hand=hand), duration)
        )
    return out


@dataclass(frozen=True)
class HandEffort:
    """The default assist objective: the user's effort to swing the door through a hand stroke.

    ``cost = integral of F_hand(t)^2 dt`` (N^2 s) over ``duration`` s of the first ``strokes``
    strokes of :func:`~powerassist.systems.door.hand_contact_input.default_hand_schedule` (a
    push and a pull by default: 0.3-2.0 s and 2.7-4.0 s, thesis Sec. 4.2.1), ``F_hand`` the
    contact force of the hand (a relaxed arm following a minimum-jerk stroke). Smaller is less
    effort. ``simulate(apparatus_list, duration, strokes) -> list of signal dicts`` runs the
    plants (default :func:`hand_runs`, the Drake diagram, ~3 s a run on this machine); another
    runner (an ensemble) plugs in there, or pass your own objective to :func:`design_vdtg`.
    """

    duration: float = 4.0  # s
    strokes: int = 2
    simulate: Callable | None = None
    name: str = "hand_effort_N2s"

    def __call__(self, apparatus_list: Sequence[DoorApparatus]) -> np.ndarray:
        run = hand_runs if self.simulate is None else self.simulate
        logs = run(list(apparatus_list), self.duration, self.strokes)
        return np.asarray([hand_effort(log) for log in logs])


@dataclass(frozen=True)
class ReferenceAssist:
    """A simulation-free objective: minus the VD-TG's mean over the angle of a reference stroke.

    ``cost = -integral VDTG(v_ref) v_ref dt / integral v_ref dt`` (N m s/rad) along a
    minimum-jerk stroke of ``stroke_deg`` in ``duration`` s (default the low-friction door's
    push, thesis Sec. 4.2.1 timing, 15 deg in 1.7 s). The assist torque is
    ``VDTG(v) (v_m - v)``, so for a given velocity error the assist's work over the stroke is
    ``(v_m - v) integral VDTG(v) dtheta``: the more of it, the less the user's own work (a
    linear reading; :class:`HandEffort` simulates it). Cheap (no simulation), for quick designs
    and tests.
    """

    stroke_deg: float = 15.0
    duration: float = 1.7  # s
    n: int = 400
    name: str = "reference_assist_neg_angle_mean_gain"

    def __call__(self, apparatus_list: Sequence[DoorApparatus]) -> np.ndarray:
        from powerassist.systems.door.hand_contact_input import minimum_jerk
        from powerassist.systems.fspac.velocity_dependent_triangular_gain import vdtg_gain

        tau = (np.arange(self.n) + 0.5) / self.n
        v = np.radians(self.stroke_deg) * minimum_jerk(tau)[1] / self.duration  # rad/s
        return np.asarray(
            [
                -float(np.sum(vdtg_gain(v, a.controller.vdtg) * v) / np.sum(v))
                for a in apparatus_list
            ]
        )


def hand_effort(signals: Mapping[str, np.ndarray]) -> float:
    """``integral of hand_force^2 dt`` (N^2 s) of one run (trapezoidal)."""
    t = np.asarray(signals["time"], dtype=float)
    F = np.asarray(signals["hand_force"], dtype=float)
    return float(np.sum(0.5 * (F[1:] ** 2 + F[:-1] ** 2) * np.diff(t)))


@dataclass
class VdtgDesign:
    """:func:`design_vdtg`'s result (rad/s and N m s/rad).

    Attributes
    ----------
    v1, v2, v3, vg_max : float
        The designed VD-TG.
    params : VdtgParameters
    certificate : Certificate
        Of the designed VD-TG over the uncertainty set's grid (every plant certified).
    v2_candidates, v2_costs : ndarray
        Every ``v2`` tried in ``(v1, v3)`` (the grid and the refinement, sorted) and the
        objective's costs there.
    v2_at_edge : bool
        The best grid candidate lay at an end of the grid (the objective did not bracket a
        minimum; the refinement then searched towards that end).
    friction_tolerance : float
        ``v1``'s tolerance (fraction of the Coulomb force, and of the viscous slope).
    safety : SafetyLimit
    objective : str
    seconds : dict
        Wall time of each step, s.
    """

    v1: float
    v2: float
    v3: float
    vg_max: float
    params: VdtgParameters
    certificate: Certificate
    v2_candidates: np.ndarray
    v2_costs: np.ndarray
    v2_at_edge: bool
    friction_tolerance: float
    safety: SafetyLimit
    objective: str
    margin: float
    seconds: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        return {
            "v1": self.v1,
            "v2": self.v2,
            "v3": self.v3,
            "vg_max": self.vg_max,
            "margin": self.margin,
            "friction_tolerance": self.friction_tolerance,
            "safety": dataclasses.asdict(self.safety),
            "objective": self.objective,
            "v2_candidates": self.v2_candidates.tolist(),
            "v2_costs": self.v2_costs.tolist(),
            "v2_at_edge": self.v2_at_edge,
            "certificate": self.certificate.summary(),
            "seconds": self.seconds,
            "units": {"velocity": "rad/s", "gain": "N m s/rad"},
        }


def _refine_min(objective, make, xs, ys, rounds: int, per_side: int):
    """Shrink a bracket around the best point, evaluating one batch of new points a round.

    Each round puts ``per_side`` log-spaced points between the best point and each of its
    neighbours (one side only at an end) and keeps every value: the bracket shrinks by
    ``1 / (per_side + 1)`` a round. Returns all ``(xs, ys)``, sorted by ``xs``.
    """
    xs, ys = np.asarray(xs, dtype=float), np.asarray(ys, dtype=float)
    for _ in range(rounds):
        order = np.argsort(xs)
        xs, ys = xs[order], ys[order]
        b = int(np.argmin(ys))
        new = []
        for j in (b - 1, b + 1):
            if 0 <= j < len(xs):
                new += np.geomspace(xs[b], xs[j], per_side + 2)[1:-1].tolist()
        new = np.asarray(new)
        got = np.asarray(objective([make(x) for x in new]), dtype=float)
        if got.shape != new.shape or not np.all(np.isfinite(got)):
            raise ValueError(
                f"design_vdtg: the objective must return {len(new)} finite costs; got {got!r}"
            )
        xs, ys = np.concatenate([xs, new]), np.concatenate([ys, got])
    order = np.argsort(xs)
    return xs[order], ys[order]


@st.small_linalg()  # BLAS on one thread for the small matrices
def design_vdtg(
    apparatus: DoorApparatus,
    uncertainty: UncertaintySet | None = None,
    margin: float = 2.0,
    objective: Callable | None = None,
    *,
    friction_tolerance: float = 0.05,
    safety: SafetyLimit | None = None,
    n_v2: int = 6,
    refine_rounds: int = 3,
    refine_points: int = 1,
    grid: int | Mapping[str, int] | None = None,
    step: Mapping[str, float] | None = None,
    n_velocities: int = FULL_VELOCITIES,
    loops: PlantLoops | None = None,
    angles: int | Sequence[float] | None = DEFAULT_ANGLES,
) -> VdtgDesign:
    """A systematic VD-TG: ``(v1, v2, v3, VGmax)`` and its certificate.

    1. ``v1`` = :func:`linear_friction_velocity` (friction linear within ``friction_tolerance``:
       its force within that fraction of the Coulomb force, its slope within that fraction of
       the viscous coefficient, over the set's friction scales and the angle range);
    2. ``v3`` = ``safety.max_velocity`` (:class:`SafetyLimit`: the door's kinetic energy limit
       of ANSI/BHMA A156.19 at the set's largest inertia, by default);
    3. ``VGmax`` = :func:`certified_vg_max` for ``[v1, v3]`` and ``margin`` over the set's grid
       (independent of ``v2``);
    4. ``v2`` minimises ``objective(list of apparatus) -> costs`` over ``n_v2`` log-spaced
       candidates in ``(v1, v3)``, each the apparatus with the VD-TG ``(v1, v2, v3, VGmax)``,
       then ``refine_rounds`` rounds (one batch each) of ``refine_points`` candidates on each
       side of the best one, between it and its neighbours; ``v2`` is the best evaluated (its
       resolution: the grid's log step times ``(refine_points + 1)^-refine_rounds``). Default
       objective :class:`HandEffort` (the user's effort, N^2 s).

    The designed VD-TG is certified on every plant of the grid (``certificate``).
    """
    times = {}
    t0 = time.perf_counter()
    unc = UncertaintySet() if uncertainty is None else uncertainty
    safety = SafetyLimit() if safety is None else safety
    objective = HandEffort() if objective is None else objective
    n_v2 = whole_number(n_v2, "design_vdtg: n_v2", lo=3)
    v1 = linear_friction_velocity(apparatus, friction_tolerance, unc)
    v3 = safety.max_velocity(apparatus, unc)
    if not v3 > 2 * v1:
        raise ValueError(
            f"design_vdtg: v3 = {v3:g} rad/s from the safety limit is not above 2 v1 = {2 * v1:g}"
        )
    times["v1_v3"] = time.perf_counter() - t0
    t = time.perf_counter()
    vg, cert0 = certified_vg_max(
        apparatus, (v1, math.sqrt(v1 * v3), v3), unc, margin, grid, step=step,
        n_velocities=n_velocities, loops=loops, angles=angles,
    )  # fmt: skip
    times["vg_max"] = time.perf_counter() - t
    t = time.perf_counter()
    cands = np.geomspace(v1, v3, n_v2 + 2)[1:-1]

    def make(v2):
        return with_vdtg(apparatus, VdtgParameters(vg, v1, float(v2), v3))

    costs = np.asarray(objective([make(v2) for v2 in cands]), dtype=float)
    if costs.shape != cands.shape or not np.all(np.isfinite(costs)):
        raise ValueError(
            f"design_vdtg: the objective must return {len(cands)} finite costs; got {costs!r}"
        )
    edge = int(np.argmin(costs)) in (0, len(cands) - 1)
    xs, ys = _refine_min(
        objective, make, cands, costs,
        whole_number(refine_rounds, "design_vdtg: refine_rounds", lo=0),
        whole_number(refine_points, "design_vdtg: refine_points", lo=1),
    )  # fmt: skip
    v2 = float(xs[int(np.argmin(ys))])
    times["v2"] = time.perf_counter() - t
    t = time.perf_counter()
    params = VdtgParameters(vg, v1, v2, v3)
    cert = certify(
        apparatus, params, unc, margin, grid=grid, step=step, velocities=n_velocities,
        loops=cert0.loops, angles=angles,
    )  # fmt: skip
    times["certificate"] = time.perf_counter() - t
    times["total"] = time.perf_counter() - t0
    name = getattr(objective, "name", getattr(objective, "__name__", type(objective).__name__))
    return VdtgDesign(
        v1, v2, v3, vg, params, cert, xs, ys, edge, float(friction_tolerance), safety,
        str(name), float(margin), times,
    )  # fmt: skip


#: The thesis' rules of thumb (Sec. 3.2): v2 / v1 and VD-TGmax / P.
RULE_V2_OVER_V1 = (8.0, 10.0)
RULE_VGMAX_OVER_P = (1.4, 2.4)


def compare_with_thesis(
    design: VdtgDesign, apparatus: DoorApparatus, rel_tol: float = 0.25
) -> dict:
    """The designed VD-TG against the thesis' hand-tuned one and its rules of thumb.

    The hand-tuned values are the apparatus' (thesis Tabs. 4.4, 4.6; the constant P gain of
    Secs. 4.2.1-4.2.2). A parameter is "recovered" when the designed value is within
    ``rel_tol`` (default 25 %) of the thesis'; a rule when the designed ratio lies in the
    thesis' range (``v2/v1`` in 8-10, ``VGmax/P`` in 1.4-2.4).
    """
    tol = in_range(rel_tol, "compare_with_thesis: rel_tol", 0.0, lo_open=True)
    th = apparatus.controller.vdtg
    P = apparatus.controller.constant_gain
    out = {"rel_tol": tol, "units": {"velocity": "rad/s", "gain": "N m s/rad"}}
    for name, d, t in (
        ("v1", design.v1, th.v1),
        ("v2", design.v2, th.v2),
        ("v3", design.v3, th.v3),
        ("vg_max", design.vg_max, th.vg_max),
    ):
        out[name] = {
            "designed": d,
            "thesis": t,
            "ratio": d / t,
            "recovered": bool(abs(d / t - 1) <= tol),
        }
    for name, d, t, rng in (
        ("v2_over_v1", design.v2 / design.v1, th.v2 / th.v1, RULE_V2_OVER_V1),
        ("vg_max_over_p", design.vg_max / P, th.vg_max / P, RULE_VGMAX_OVER_P),
    ):
        out[name] = {
            "designed": d,
            "thesis_values": t,
            "rule": list(rng),
            "recovered": bool(rng[0] <= d <= rng[1]),
        }
    return out
