"""Break a loop of any Drake diagram at a connection and analyse the loop transfer there.

:func:`open_loop` linearises a closed-loop diagram (continuous, discrete or sampled-data; native
or FMU systems; see :mod:`powerassist.analysis.linearization`) with one connection cut, and
returns :class:`OpenLoop`, whose ``L`` is ready for the tools of
:mod:`powerassist.analysis.stability`.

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
        return built.Build() if isinstance(built, DiagramBuilder) else built
    raise TypeError(
        f"open_loop: expected a Diagram, a DiagramBuilder or a factory; got {type(system).__name__}"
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


@dataclass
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

    def margins(self, gain: float = 1.0, omega=None) -> dict:
        """Gain margin (factor and dB), phase margin (deg) and crossovers (rad/s) of ``gain * L``."""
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
    operating_point : callable, optional
        ``operating_point(diagram, context)`` puts the Context at the operating point.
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
    ctx = prepare_context(diagram, diagram.CreateDefaultContext() if context is None else context)
    if operating_point is not None:
        operating_point(diagram, ctx)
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
        A, B, -C, -D, dt, inputs=T.input_labels, outputs=T.output_labels, states=comp.state_names
    )
    L = st.remove_fixed_modes(L_full) if remove_fixed else L_full
    return OpenLoop(L, L_full, names, list(after))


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
