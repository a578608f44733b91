"""Break a loop of any Drake diagram at a connection and analyse the loop transfer there.

:func:`open_loop` linearises a closed-loop diagram (continuous, discrete or sampled-data; native
or FMU systems; see :mod:`powerassist.analysis.linearization`) with one connection cut, and
returns :class:`OpenLoop`, whose ``L`` is ready for the tools of
:mod:`powerassist.analysis.stability`.

Stability first: :meth:`OpenLoop.stability` says whether the loop closed at a gain factor is
stable (its closed-loop poles), how many poles of ``L`` lie outside the stability region, the
gain factors for which it is stable (:func:`stable_gain_ranges`: an interval or several), and
gives gain, phase and disk margins only when the closed loop is stable (else why not); an ``L``
identically zero at the operating point is said so. Operating points take one signature here
and in ``powerassist analyze --operating-point`` (:func:`operating_contexts`), including
:func:`powerassist.steady_state`.

Sign convention
---------------
Cut the connection ``source -> destination`` at ``at``. Inject ``u`` into the destination and
read ``r``, the signal the source sends back. The diagram's own loop is ``u = r``. The loop
transfer is ``L = -(r / u)``, so the loop is the negative feedback ``u = -K y, y = L u`` with
``K = 1``: ``1 + L`` is the return difference, Nyquist encirclements count around ``-1``, the
gain margin is the factor by which the whole loop may be scaled, and ``K_max`` from
:func:`~powerassist.analysis.stability.stable_gain_limit` is that factor for any stable or
unstable ``L``.

Sampled data: a cut on the digital side (the destination is read only by discrete updates)
reads ``r`` before the update at ``t_n``; a cut where the destination is read only by
continuous dynamics (the drive's held force into the plant) reads ``r`` after the update, the
value held over the period. Both give the exact loop of the sampled-data diagram. A cut whose
destination feeds both, or whose source varies between samples and feeds continuous
dynamics, has no exact discrete loop transfer and is refused.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass

import control
import numpy as np

from powerassist.analysis import stability as st
from powerassist.analysis.linearization import compose, prepare_context, sampled_data


def _build(system):
    """A Diagram from a Diagram, a DiagramBuilder or a factory (a callable, or ``"module:name"``)."""
    from pydrake.systems.framework import DiagramBuilder, System

    if isinstance(system, str):
        system = load_factory(system)
    if isinstance(system, DiagramBuilder):
        return system.Build()
    if isinstance(system, System):
        return system
    if callable(system):
        built = system()
        if isinstance(built, DiagramBuilder):
            return built.Build()
        if isinstance(built, System):
            return built
        who = getattr(system, "__qualname__", None) or repr(system)
        raise TypeError(
            f"the factory {who} returned {_what(built)}, not a Diagram or a DiagramBuilder"
        )
    raise TypeError(
        f"open_loop: expected a Diagram, a DiagramBuilder or a factory; got {type(system).__name__}"
    )


def _what(obj) -> str:
    """``obj`` named for an error message: its type, and its value if short."""
    if obj is None:
        return "None"
    text = repr(obj)
    kind = type(obj).__name__
    a = "an" if kind[:1].lower() in "aeiou" else "a"
    return f"{a} {kind} ({text})" if len(text) <= 60 and "\n" not in text else f"{a} {kind}"


def operating_contexts(diagram, operating_point=None, context=None) -> dict:
    """``{label: Context}`` from an operating point: one signature for the API and the CLI.

    Parameters
    ----------
    diagram : Diagram
    operating_point : None, str or callable
        None: ``context`` (default: the default Context). ``"steady"``: :func:`powerassist.steady_state`
        by simulation to rest; ``"steady:solve"``: by solving for the equilibrium.
        ``"MODULE:FUNC"``: the function named. A callable is called as ``FUNC(diagram, context)``
        (``FUNC(diagram)`` if it takes one argument) and may set ``context`` in place (return
        None), return a Context, or a non-empty dict ``{label: Context}`` for several points.
    context : Context, optional
        The Context handed to ``FUNC`` (default: a new default Context). Unfixed input ports
        are held at zero.
    """
    import inspect

    from pydrake.systems.framework import Context

    from powerassist.analysis.steady_state import steady_state

    ctx = prepare_context(diagram, diagram.CreateDefaultContext() if context is None else context)
    spec = operating_point
    if spec is None:
        return {"default": ctx}
    if spec in ("steady", "steady:solve"):
        method = "solve" if spec == "steady:solve" else "simulate"
        return {spec: steady_state(diagram, ctx, method=method)}
    func = load_factory(spec) if isinstance(spec, str) else spec
    if not callable(func):
        raise TypeError(
            f"an operating point is None, 'steady', 'steady:solve', MODULE:FUNC or a callable; "
            f"got {_what(func)}"
        )
    name = spec if isinstance(spec, str) else getattr(func, "__qualname__", repr(func))
    try:
        sig = inspect.signature(func)
    except (TypeError, ValueError):  # a builtin without a signature: the two-argument form
        sig = None
    args = (diagram, ctx)
    if sig is not None:
        for n in (2, 1):
            try:
                sig.bind(*args[:n])
                break
            except TypeError:
                continue
        else:
            raise ValueError(
                f"operating point {name}: FUNC must take (diagram, context) or (diagram); "
                f"its signature is {sig}"
            )
        args = args[:n]
    got = func(*args)
    if got is None:
        return {"operating point": ctx}
    if isinstance(got, Context):
        return {"operating point": prepare_context(diagram, got)}
    if isinstance(got, dict) and got and all(isinstance(c, Context) for c in got.values()):
        return {str(k): prepare_context(diagram, c) for k, c in got.items()}
    raise ValueError(
        f"operating point {name}: FUNC(diagram, context) must set the context (return None), "
        f"return a Context or a non-empty dict {{label: Context}}; got {_what(got)}"
    )


def load_factory(spec: str):
    """The callable named by ``"module:attribute"`` (the CLI's ``MODULE:FACTORY``)."""
    mod, sep, attr = spec.partition(":")
    if not sep or not mod or not attr:
        raise ValueError(f"expected MODULE:FACTORY (e.g. mypkg.loops:make_loop); got {spec!r}")
    try:
        module = importlib.import_module(mod)
    except ImportError as err:
        raise ValueError(f"cannot import module {mod!r} (from {spec!r}): {err}") from err
    obj = module
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise ValueError(f"module {mod!r} has no attribute {attr!r}")
        obj = getattr(obj, part)
    if not callable(obj):
        raise ValueError(f"{spec!r} is not callable")
    return obj


def parse_break(at, diagram=None) -> tuple[str, str]:
    """``(leaf path, port)`` from ``"path/to/system.port"`` or ``(path or System, port)``."""
    if isinstance(at, str):
        path, sep, port = at.rpartition(".")
        if not sep or not path or not port:
            raise ValueError(
                f"a break point is SYSTEM.PORT (nested systems joined with /, e.g. "
                f"controller/feedback_gain.feedback_torque); got {at!r}"
            )
        return path, port
    path, port = at
    if not isinstance(path, str):
        from powerassist.analysis.linearization import flatten

        flat = flatten(diagram)
        hits = [p for p, leaf in flat.leaves if leaf is path]
        if not hits:
            raise ValueError(f"open_loop: {path.get_name()} is not a leaf of {diagram.get_name()}")
        path = hits[0]
    return path, str(port)


#: Largest |L| (a loop gain, dimensionless) at which ``L`` counts as identically zero.
ZERO_LOOP_GAIN = 1e-12
#: Gain factors scanned for the stable ranges: log-spaced over [1e-6, 1e6].
GAIN_SCAN = (1e-6, 1e6, 600)


@st.small_linalg()
def stable_gain_ranges(L, k_lo=GAIN_SCAN[0], k_hi=GAIN_SCAN[1], n_scan=GAIN_SCAN[2], rtol=1e-6):
    """The gain factors ``K >= 0`` for which ``u = -K y`` around ``L`` is stable: ``[(lo, hi), ...]``.

    An interval or several (a conditionally stable loop has one that does not start at 0),
    from the closed-loop eigenvalues without the fixed modes (:func:`~powerassist.analysis.stability.loop_growth`)
    on ``K = 0`` and a log-spaced scan, each edge refined by bisection to ``rtol``. ``lo = 0``:
    stable from the smallest gains (``L`` itself stable, or marginal and stabilised by any small
    gain); ``hi = inf``: still stable at ``k_hi``. Ranges narrower than the scan's spacing
    (a factor 1.05) may be missed.
    """
    fixed = st.fixed_modes(L)

    def stable(k):
        return st.loop_growth(L, k, fixed) < 0

    ks = np.concatenate([[0.0], np.logspace(np.log10(k_lo), np.log10(k_hi), n_scan)])
    ok = [stable(k) for k in ks]
    if not ok[0] and ok[1] and st.loop_growth(L, 0.0, fixed) <= 1e-9:
        ok[0] = True  # a marginal L (an integrator) that every small gain stabilises

    def edge(a, b):  # stable at a, unstable at b (or the reverse): the gain between
        sa = stable(a)
        while abs(b - a) > rtol * max(abs(a), abs(b)):
            m = 0.5 * (a + b)
            a, b = (m, b) if stable(m) == sa else (a, m)
        return 0.5 * (a + b)

    ranges, start = [], 0.0 if ok[0] else None
    for i in range(1, len(ks)):
        if ok[i] and start is None:
            start = edge(ks[i - 1], ks[i])
        elif not ok[i] and start is not None:
            ranges.append((start, edge(ks[i - 1], ks[i])))
            start = None
    if start is not None:
        ranges.append((start, float("inf")))
    return ranges


@st.small_linalg()
def _range_holding(L, gain: float, factor: float = 1.01, rtol: float = 1e-6):
    """``(lo, hi)``: the stable range of gain factors around ``gain`` (stable there), by steps
    of ``factor`` out from it (to ``GAIN_SCAN``'s ends) and bisection."""
    fixed = st.fixed_modes(L)

    def stable(k):
        return st.loop_growth(L, k, fixed) < 0

    edges = []
    for step, end in ((factor, GAIN_SCAN[1]), (1 / factor, GAIN_SCAN[0])):
        a, b = gain, gain * step
        while stable(b) and (b < end if step > 1 else b > end):
            a, b = b, b * step
        if stable(b):
            edges.append(float("inf") if step > 1 else 0.0)
            continue
        while abs(b - a) > rtol * max(a, b):
            m = 0.5 * (a + b)
            a, b = (m, b) if stable(m) else (a, m)
        edges.append(0.5 * (a + b))
    return edges[1], edges[0]


def _fmt_complex(z: complex) -> str:
    if abs(z.imag) <= 1e-12 * max(1.0, abs(z)):
        return f"{z.real:.4g}"
    return f"{z.real:.4g}{z.imag:+.4g}j"


def _fmt_range(lo, hi) -> str:
    right = "inf)" if not np.isfinite(hi) else f"{hi:.4g})"
    return f"[0, {right}" if lo == 0 else f"({lo:.4g}, {right}"


@dataclass
class LoopStability:
    """Whether the loop ``gain * L`` is stable, and its margins where they mean something.

    Attributes
    ----------
    gain : float
        The gain factor on the loop (1: the diagram's own loop).
    closed_loop_poles : numpy.ndarray
        Eigenvalues of the loop closed with ``gain`` (complex; z-plane if discrete, s-plane if
        continuous), without the fixed modes.
    closed_loop_stable : bool
    open_loop_unstable_poles, open_loop_boundary_poles : int
        Poles of ``L`` outside the stability region (``|z| > 1`` or ``Re s > 0``), and on its
        boundary (to 1e-9).
    fixed_modes : numpy.ndarray
        The modes no gain at the cut moves (removed from ``L``); they are closed-loop poles at
        every gain. ``fixed_unstable`` and ``fixed_boundary`` count those outside / on the boundary.
    stable_ranges : list of (float, float)
        :func:`stable_gain_ranges` (SISO and MIMO: one common factor on every cut).
    identically_zero : bool
        ``|L| <= ZERO_LOOP_GAIN`` at every frequency: no gain at the cut acts at this operating point.
    margins : dict or None
        Only where defined: ``gain_margin`` (factor to the top of the stable range holding
        ``gain``), ``gain_reduction_margin`` (factor to its bottom; 0 if it starts at 0),
        ``phase_margin_deg`` and ``gain_crossover_rad_s`` (None without a gain crossover), and
        ``disk_margin`` (:class:`~powerassist.analysis.stability.DiskMargins`). SISO only for
        the gain and phase margins.
    not_defined : str or None
        Why there are no margins.
    """

    gain: float
    discrete: bool
    closed_loop_poles: np.ndarray
    closed_loop_stable: bool
    open_loop_unstable_poles: int
    open_loop_boundary_poles: int
    fixed_modes: np.ndarray
    fixed_unstable: int
    fixed_boundary: int
    stable_ranges: list
    identically_zero: bool
    margins: dict | None
    not_defined: str | None

    @property
    def k_max(self) -> float:
        """The top of the stable range that starts at 0 (0 if there is none)."""
        return next((hi for lo, hi in self.stable_ranges if lo == 0), 0.0)

    def lines(self) -> list[str]:
        """The statement, one line per fact, stability first."""
        region = "the unit circle" if self.discrete else "the left half-plane"
        if self.identically_zero:
            return [
                "L is identically zero at this operating point (no gain at the cut acts there, "
                "e.g. a velocity-dependent gain at rest): no margins; set an operating point "
                "(--operating-point MODULE:FUNC or steady; operating_point= in Python)"
            ]
        lam = self.closed_loop_poles
        worst = (
            (
                f"largest |z| {np.max(np.abs(lam)):.6g}"
                if self.discrete
                else f"largest Re s {np.max(lam.real):.4g}"
            )
            if len(lam)
            else "no poles"
        )
        verdict = "stable" if self.closed_loop_stable else "UNSTABLE"
        n_out, n_on = self.open_loop_unstable_poles, self.open_loop_boundary_poles
        ol = (
            f"L has {n_out} pole(s) outside {region}"
            if n_out
            else f"L has no pole outside {region}"
        )
        if n_on:
            ol += f" and {n_on} on its boundary"
        out = [f"closed loop at gain {self.gain:g}: {verdict} ({worst}); {ol}"]
        if len(self.fixed_modes):
            var = "z" if self.discrete else "s"
            at = (
                f" ({', '.join(f'{var} = {_fmt_complex(z)}' for z in self.fixed_modes)})"
                if len(self.fixed_modes) <= 3
                else ""
            )
            fx = f"{len(self.fixed_modes)} fixed mode(s){at} that no gain at the cut moves"
            if self.fixed_unstable:
                fx += f": {self.fixed_unstable} outside {region}, unstable at every gain"
            elif self.fixed_boundary:
                fx += f": {self.fixed_boundary} on the boundary (e.g. a position integrator)"
            out.append(fx)
        if self.stable_ranges:
            rs = " and ".join(_fmt_range(lo, hi) for lo, hi in self.stable_ranges)
            out.append(f"stable for gain factors in {rs}")
        else:
            out.append(
                f"stable for no gain factor in [0, {GAIN_SCAN[1]:g}] (scanned from {GAIN_SCAN[0]:g})"
            )
        if self.margins is None:
            out.append(self.not_defined)
            return out
        m, parts = self.margins, []
        if "gain_margin" in m:
            gm = m["gain_margin"]
            parts.append(
                "gain margin inf (stable at every larger gain scanned)"
                if not np.isfinite(gm)
                else f"gain margin x{gm:.4g} ({20 * np.log10(gm):.1f} dB)"
            )
            if m["gain_reduction_margin"] > 0:
                parts.append(f"gain reduction margin x{m['gain_reduction_margin']:.4g}")
            pm = m["phase_margin_deg"]
            parts.append(
                "phase margin: none (|K L| never crosses 1)"
                if pm is None
                else f"phase margin {pm:.4g} deg at {m['gain_crossover_rad_s']:.4g} rad/s"
            )
        dm = m["disk_margin"]
        parts.append(
            f"disk margin: gain x{dm.gain_margin:.4g}, phase {dm.phase_margin_deg:.1f} deg"
        )
        out.append(", ".join(parts))
        return out


@dataclass(repr=False)
class OpenLoop:
    """The loop transfer at a cut, at one operating point.

    Attributes
    ----------
    L : control.StateSpace
        ``-(returned / injected)`` (module docstring), its fixed modes (those no gain at the cut
        moves, e.g. a position integrator in a velocity loop) removed.
    L_full : control.StateSpace
        The same before removing them (every state of the diagram, named).
    at : list of str
        The cuts, ``path.port``.
    read_after_update : list of bool
        Per cut: the returned signal is read after the discrete update (module docstring).
    """

    L: control.StateSpace
    L_full: control.StateSpace
    at: list
    read_after_update: list

    @property
    def dt(self) -> float:
        return float(self.L.dt)

    def frequencies(self, n: int = 4000) -> np.ndarray:
        """A dense grid of frequencies, rad/s (up to Nyquist for a discrete loop)."""
        return st.loop_frequencies(self.L, n)

    def frequency_response(self, omega=None):
        """python-control's ``FrequencyResponseData`` of ``L`` (plot with ``.plot()``)."""
        return control.frequency_response(self.L, self.frequencies() if omega is None else omega)

    def gain_limit(self) -> tuple[float, bool]:
        """``(K_max, L stable)``: the loop is stable for every gain factor in ``[0, K_max)``."""
        return st.stable_gain_limit(self.L)

    def __repr__(self) -> str:
        kind = f"discrete, {self.dt:g} s" if self.dt else "continuous"
        removed = self.L_full.nstates - self.L.nstates
        cut = ", ".join(self.at)
        try:
            head = self._stability_head()
        except (ValueError, np.linalg.LinAlgError) as err:
            head = f"stability not evaluated ({err})"
        return (
            f"OpenLoop(cut at {cut}; {kind}; L {self.L.noutputs}x{self.L.ninputs} with "
            f"{self.L.nstates} states ({removed} fixed removed); {head})"
        )

    def _stability_head(self) -> str:
        if self.identically_zero():
            return "L identically zero here"
        lam = np.linalg.eigvals(st.closed_loop_matrix(self.L, 1.0)) if self.L.nstates else []
        grow = st.loop_growth(self.L, 1.0)
        ol = self._count_poles(np.linalg.eigvals(np.asarray(self.L.A)) if self.L.nstates else [])
        return (
            f"closed loop at gain 1 {'stable' if grow < 0 else 'UNSTABLE'} "
            f"({len(lam)} poles), {ol[0]} open-loop pole(s) outside the stability region"
        )

    def _count_poles(self, lam) -> tuple[int, int]:
        lam = np.asarray(lam, dtype=complex)
        g = np.abs(lam) - 1.0 if self.dt else lam.real
        return int(np.sum(g > 1e-9)), int(np.sum(np.abs(g) <= 1e-9))

    def identically_zero(self) -> bool:
        """``|L| <= ZERO_LOOP_GAIN`` at every frequency of :meth:`frequencies` (and ``D``)."""
        D = np.asarray(self.L.D)
        if np.any(np.abs(D) > ZERO_LOOP_GAIN):
            return False
        if not self.L.nstates:
            return True
        if not np.any(np.asarray(self.L.B)) or not np.any(np.asarray(self.L.C)):
            return True
        H = np.asarray(control.frequency_response(self.L, self.frequencies(400)).complex)
        return bool(np.max(np.abs(H)) <= ZERO_LOOP_GAIN)

    def stability(self, gain: float = 1.0) -> LoopStability:
        """Is ``gain * L`` stable (closed-loop poles), over which gains, and its margins if defined.

        Margins need a stable closed loop at ``gain`` and an ``L`` that is not zero; otherwise
        ``margins`` is None and ``not_defined`` says why (:class:`LoopStability`).
        """
        if not (np.isfinite(gain) and gain > 0):
            raise ValueError(f"stability: the gain factor must be positive; got {gain}")
        L = self.L
        # fixed modes: those removed from L, and any L still has (none once removed: the
        # projection takes real and complex ones; kept for an L built with remove_fixed=False)
        eig_L = np.linalg.eigvals(np.asarray(L.A)) if L.nstates else np.zeros(0)
        full = np.linalg.eigvals(np.asarray(self.L_full.A)) if self.L_full.nstates else []
        kept = st.fixed_modes(L)
        fixed = np.concatenate([_difference(full, eig_L), kept])
        f_out, f_on = self._count_poles(fixed)
        zero = self.identically_zero()
        lam = np.linalg.eigvals(st.closed_loop_matrix(L, gain)) if L.nstates else np.zeros(0)
        lam = _difference(lam, kept)  # the poles a gain moves
        stable = bool(st.loop_growth(L, gain, kept) < 0) and f_out == 0
        o_out, o_on = self._count_poles(_difference(eig_L, kept))
        ranges = [] if zero or f_out else stable_gain_ranges(L)
        margins, why = None, None
        if zero:
            why = "L is identically zero: margins not defined"
        elif not stable:
            why = f"closed loop unstable at gain {gain:g}: margins not defined"
        else:
            margins = {}
            if L.ninputs == 1 and L.noutputs == 1:
                lo, hi = next(((a, b) for a, b in ranges if a <= gain < b), (None, None))
                if lo is None:  # a range narrower than the scan's spacing: search from the gain
                    lo, hi = _range_holding(L, gain)
                    ranges = sorted([*ranges, (lo, hi)])
                w = self.frequencies()
                _, pm, _, wgc = st.margins_from_response(gain * st.frequency_response(L, w), w)
                margins.update(
                    gain_margin=hi / gain,
                    gain_margin_dB=float(20 * np.log10(hi / gain)) if np.isfinite(hi) else None,
                    gain_reduction_margin=lo / gain,
                    phase_margin_deg=float(pm) if np.isfinite(pm) else None,
                    gain_crossover_rad_s=float(wgc) if np.isfinite(pm) else None,
                )
            margins["disk_margin"] = st.disk_margins(gain * L)
        return LoopStability(
            float(gain),
            bool(self.dt),
            lam,
            stable,
            o_out,
            o_on,
            np.asarray(fixed, dtype=complex),
            f_out,
            f_on,
            ranges,
            zero,
            margins,
            why,
        )

    def margins(self, gain: float = 1.0, omega=None) -> dict:
        """Gain margin (factor and dB), phase margin (deg) and crossovers (rad/s) of ``gain * L``.

        Bode margins from the frequency response, as python-control gives them: they mean
        something only if the loop closed with ``gain`` is stable; :meth:`stability` says whether
        it is and gives the margins only then.
        """
        w = self.frequencies() if omega is None else np.asarray(omega)
        gm, pm, wpc, wgc = st.margins_from_response(gain * st.frequency_response(self.L, w), w)
        return {
            "gain_margin": gm,
            "gain_margin_dB": float(20 * np.log10(gm)) if np.isfinite(gm) else None,
            "phase_margin_deg": pm,
            "phase_crossover_rad_s": wpc,
            "gain_crossover_rad_s": wgc,
        }

    def disk_margins(self, gain: float = 1.0, skew: float = 0.0) -> st.DiskMargins:
        """python-control's disk margins of ``gain * L`` (SISO or MIMO)."""
        return st.disk_margins(gain * self.L, skew=skew)

    def circle_criterion(self, sector) -> st.CircleCriterionResult:
        """Circle criterion for any time-varying gain in ``sector = (k1, k2)`` (or ``k2``)."""
        k1, k2 = (0.0, float(sector)) if np.isscalar(sector) else map(float, sector)
        return st.circle_criterion(self.L, k2, k_min=k1)

    def describing_function(self, nonlinearity, amplitudes):
        """Limit cycles ``L N(a) = -1`` of a static non-linearity at the cut (python-control)."""
        return st.describing_function_check(self.L, nonlinearity, amplitudes)


def _difference(a, b) -> np.ndarray:
    """The eigenvalues of ``a`` not matched (nearest first) by one of ``b``."""
    rest = list(np.asarray(a, dtype=complex))
    for x in np.asarray(b, dtype=complex):
        if rest:
            rest.pop(int(np.argmin(np.abs(np.asarray(rest) - x))))
    return np.asarray(rest, dtype=complex)


def open_loop(
    system,
    at,
    context=None,
    *,
    operating_point=None,
    hold=(),
    freeze_states=(),
    method: str = "auto",
    step: float = 1e-6,
    remove_fixed: bool = True,
) -> OpenLoop:
    """The loop transfer ``L`` of ``system`` cut at ``at``.

    Parameters
    ----------
    system : Diagram, DiagramBuilder, callable or str
        The closed loop; a factory (or ``"module:factory"``) is called with no arguments.
    at : str, tuple, or list of them
        The cut: ``"path/to/leaf.port"`` or ``(path or leaf System, port name)``. An input port
        cuts its one connection; an output port cuts all of its connections. Several cuts give a
        MIMO ``L`` (for :meth:`OpenLoop.disk_margins`).
    context : Context, optional
        The diagram's Context at the operating point (default: its default Context; unfixed
        input ports are held at zero).
    operating_point : callable or str, optional
        As :func:`operating_contexts` (the CLI's ``--operating-point`` takes the same): e.g.
        ``operating_point(diagram, context)`` that puts the Context at the operating point,
        ``powerassist.steady_state``, or ``"steady"``. It must give one operating point.
    hold, freeze_states, method, step
        As :func:`powerassist.analysis.linearization.compose`: inputs held at their operating
        value, states frozen in their leaf's dynamics; how leaves are differentiated.
    remove_fixed : bool
        Remove from ``L`` the modes no gain at the cut moves (``L_full`` keeps them).

    Raises
    ------
    ValueError
        An unknown system or port, a port with nothing to cut, a cut with no exact discrete
        loop transfer (module docstring), or anything :func:`powerassist.linearize` refuses.
    """
    diagram = _build(system)
    cuts = [parse_break(a, diagram) for a in (at if isinstance(at, list) else [at])]
    contexts = operating_contexts(diagram, operating_point, context)
    if len(contexts) != 1:
        raise ValueError(
            f"open_loop: the operating point gives {len(contexts)} Contexts ({', '.join(contexts)}); "
            "open_loop analyses one (call it per Context, or use gain_limits)"
        )
    ctx = next(iter(contexts.values()))
    try:
        comp = compose(
            diagram,
            ctx,
            [],
            [],
            breaks=cuts,
            hold=hold,
            freeze_states=freeze_states,
            method=method,
            step=step,
        )
    except SystemExit as err:
        raise ValueError(f"open_loop: Drake refused {diagram.get_name()}: {err}") from err
    names = [f"{p}.{q}" for p, q in cuts]
    nc = comp.nc
    after = np.zeros(len(names), dtype=bool)
    if comp.period is not None and comp.nd:
        for j, name in enumerate(names):
            to_c = np.any(comp.B[:nc, j] != 0)
            to_d = np.any(comp.B[nc:, j] != 0)
            if to_c and to_d:
                raise ValueError(
                    f"open_loop: the cut {name} feeds both continuous dynamics and discrete "
                    "updates; a sampled-data loop has no exact discrete loop transfer there. Cut "
                    "where only the digital part reads the signal, or only the continuous part"
                )
            if to_c:
                if np.any(comp.C[j, :nc] != 0):
                    raise ValueError(
                        f"open_loop: the cut {name} carries a signal that varies between samples "
                        "into continuous dynamics; cut where the signal is held (a discrete output)"
                    )
                after[j] = True
    comp.after_update_rows = after
    U = comp.unrestricted
    if U is not None and U.size and comp.C_raw is not None:
        # a cut into a Co-Simulation FMU: its doStep reads the signal with every other
        # unrestricted update, from the Context before them (Jacobi), not after them
        for j in range(len(names)):
            col = np.asarray(comp.B[:, j]) != 0
            if col.any() and not col[np.setdiff1d(np.arange(col.size), U)].any():
                comp.C[j], comp.D[j] = comp.C_raw[j], comp.D_raw[j]
    A, B, C, D, dt = sampled_data(comp, None)
    T = control.ss(
        A,
        B,
        C,
        D,
        dt,
        inputs=[n.replace(".", ":") for n in names],
        outputs=[n.replace(".", ":") + ":return" for n in names],
        states=comp.state_names,
    )
    # L = -(r/u): C and D negated (python-control's -T), the states keep their meaning
    L_full = control.ss(
        A,
        B,
        -C,
        -D,
        dt,
        inputs=T.input_labels,
        outputs=T.output_labels,
        states=comp.state_names,
        name="L_full",
    )
    L = remove_fixed_modes_named(L_full) if remove_fixed else L_full
    return OpenLoop(L, L_full, names, list(after))


def remove_fixed_modes_named(L, tol: float | None = None):
    """:func:`~powerassist.analysis.stability.remove_fixed_modes`, keeping the states' names.

    The same projection (every fixed mode, real or complex:
    :func:`~powerassist.analysis.stability.fixed_mode_structure`), with the basis kept: a state
    that survives as itself (a column of the basis that is a coordinate vector, the usual case
    of a position integrator or a delay the cut never sees removed) keeps its name; a
    combination is named ``mix[i]~NAME`` after the state it weighs most.
    """
    sys = control.ss(L)
    A, B, C, Q_all = st.project_fixed_modes(sys.A, sys.B, sys.C, tol)
    D = np.asarray(sys.D, dtype=float)
    old_names = list(sys.state_labels)
    names = []
    for i in range(Q_all.shape[1]):
        q = Q_all[:, i]
        k = int(np.argmax(np.abs(q)))
        names.append(old_names[k] if abs(q[k]) >= 1 - 1e-12 else f"mix[{i}]~{old_names[k]}")
    return control.ss(
        A,
        B,
        C,
        D,
        sys.dt,
        inputs=sys.input_labels,
        outputs=sys.output_labels,
        states=names,
        name="L",
    )


def gain_limits(system, at, operating_points: dict, **kwargs) -> list[dict]:
    """``K_max`` over operating points: ``{label: operating_point(diagram, context)}``.

    Returns one dict per point: ``label``, ``k_max`` (the gain factor at the cut; ``inf`` if
    none up to 1e6), ``open_loop_stable``.
    """
    diagram = _build(system)
    out = []
    for label, setter in operating_points.items():
        lp = open_loop(diagram, at, operating_point=setter, **kwargs)
        k, ok = lp.gain_limit()
        out.append({"label": label, "k_max": k, "open_loop_stable": ok})
    return out
