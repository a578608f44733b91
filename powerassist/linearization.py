"""Linearisation helpers beyond what Drake's ``Linearize`` accepts.

Drake's ``Linearize`` and ``FirstOrderTaylorApproximation`` take a discrete system only if all
its state is in one group, which a Diagram of several discrete systems never is. The digital
controllers here are such diagrams, so :func:`discrete_taylor_approximation` linearises them
with AutoDiffXd through Drake's own unique periodic discrete update: exact derivatives, no
finite differences.
"""

from __future__ import annotations

import numpy as np
from pydrake.autodiffutils import ExtractGradient, InitializeAutoDiff


def _group_sizes(context):
    dv = context.get_discrete_state()
    return [dv.get_vector(g).size() for g in range(dv.num_groups())]


def discrete_taylor_approximation(system, context, input_port, output_port):
    """``(A, B, C, D, period)`` of a discrete system around the state and input in ``context``.

    ``x[n+1] ~ A dx + B du + x0[n+1]``, ``y ~ C dx + D du + y0``, with the state stacked over all
    discrete groups in their order. Every subsystem must convert to AutoDiffXd and all periodic
    updates must share one period and offset.

    Parameters
    ----------
    system : System
        Float system (a Diagram is fine).
    context : Context
        Its context at the operating point; ``input_port`` must be fixed there.
    input_port, output_port : InputPort, OutputPort
        Of ``system``, vector-valued.
    """
    if context.num_continuous_states():
        raise ValueError(
            f"{system.get_name()}: discrete_taylor_approximation needs a system without continuous state"
        )
    period = system.GetUniquePeriodicDiscreteUpdateAttribute()
    if period is None:
        raise ValueError(
            f"{system.get_name()}: needs one periodic discrete update period for all its state"
        )
    ad = system.ToAutoDiffXd()
    ad_ctx = ad.CreateDefaultContext()
    ad_ctx.SetTimeStateAndParametersFrom(context)
    sizes = _group_sizes(context)
    x0 = (
        np.concatenate(
            [context.get_discrete_state().get_vector(g).CopyToVector() for g in range(len(sizes))]
        )
        if sizes
        else np.zeros(0)
    )
    u0 = input_port.Eval(context)
    nx, nu = len(x0), len(u0)
    z = InitializeAutoDiff(np.concatenate([x0, u0]))[:, 0]
    off = 0
    for g, n in enumerate(sizes):
        ad_ctx.get_mutable_discrete_state().get_mutable_vector(g).SetFromVector(z[off : off + n])
        off += n
    ad.get_input_port(input_port.get_index()).FixValue(ad_ctx, z[nx:])
    upd = ad.EvalUniquePeriodicDiscreteUpdate(ad_ctx)
    xn = (
        np.concatenate([upd.get_vector(g).CopyToVector() for g in range(len(sizes))])
        if sizes
        else np.zeros(0, dtype=object)
    )
    AB = ExtractGradient(xn).reshape(nx, nx + nu) if nx else np.zeros((0, nu))
    y = ad.get_output_port(output_port.get_index()).Eval(ad_ctx)
    CD = ExtractGradient(y).reshape(len(y), nx + nu)
    return AB[:, :nx], AB[:, nx:], CD[:, :nx], CD[:, nx:], period.period_sec()


def linearize(
    system, context, input_port=None, output_port=None, *, method: str = "auto", step: float = 1e-6
):
    """Linearise a continuous-time system (a Diagram may hold FMUs) into a python-control model.

    ``method="auto"`` uses Drake's ``FirstOrderTaylorApproximation`` when every subsystem
    converts to AutoDiffXd, and central finite differences otherwise (FMUs cannot convert).
    ``"autodiff"`` or ``"finite_difference"`` force one. The operating point is the state and
    the fixed inputs in ``context``; it need not be an equilibrium (Taylor approximation).

    Parameters
    ----------
    system, context
        The system and its context at the operating point (``input_port`` fixed there).
    input_port, output_port : InputPort, OutputPort, optional
        Default: the first of each (or none).
    step : float
        Relative step of the central differences.

    Returns
    -------
    control.StateSpace
        ``(A, B, C, D)`` of the deviations about the operating point.
    """
    import control

    if context.num_discrete_state_groups():
        raise ValueError(
            f"{system.get_name()}: linearize handles continuous-time systems; use discrete_taylor_approximation"
        )
    u_port = (
        input_port
        if input_port is not None
        else (system.get_input_port(0) if system.num_input_ports() else None)
    )
    y_port = (
        output_port
        if output_port is not None
        else (system.get_output_port(0) if system.num_output_ports() else None)
    )
    if method in ("auto", "autodiff"):
        try:
            system.ToAutoDiffXd()
            convertible = True
        except RuntimeError:
            convertible = False
        if method == "autodiff" and not convertible:
            raise ValueError(
                f"{system.get_name()}: not every subsystem converts to AutoDiffXd (an FMU?); use finite differences"
            )
        if convertible:
            from pydrake.systems.primitives import FirstOrderTaylorApproximation

            aff = FirstOrderTaylorApproximation(
                system,
                context,
                u_port.get_index() if u_port is not None else -1,
                y_port.get_index() if y_port is not None else -1,
            )
            return control.ss(aff.A(), aff.B(), aff.C(), aff.D())
    elif method != "finite_difference":
        raise ValueError(
            f"linearize: method must be 'auto', 'autodiff' or 'finite_difference'; got {method!r}"
        )
    return _finite_difference(system, context, u_port, y_port, step)


def _finite_difference(system, context, u_port, y_port, step):
    import control

    ctx = context.Clone()
    x0 = ctx.get_continuous_state_vector().CopyToVector()
    u0 = u_port.Eval(ctx).copy() if u_port is not None else np.zeros(0)
    nx, nu = len(x0), len(u0)
    deriv = system.AllocateTimeDerivatives()

    def evaluate(x, u):
        ctx.get_mutable_continuous_state_vector().SetFromVector(x)
        if u_port is not None:
            u_port.FixValue(ctx, u)
        system.CalcTimeDerivatives(ctx, deriv)
        y = y_port.Eval(ctx).copy() if y_port is not None else np.zeros(0)
        return deriv.CopyToVector(), y

    ny = len(evaluate(x0, u0)[1])
    A, B = np.zeros((nx, nx)), np.zeros((nx, nu))
    C, D = np.zeros((ny, nx)), np.zeros((ny, nu))
    for j in range(nx + nu):
        z = np.concatenate([x0, u0])
        h = step * max(1.0, abs(z[j]))
        zp, zm = z.copy(), z.copy()
        zp[j] += h
        zm[j] -= h
        fp, yp = evaluate(zp[:nx], zp[nx:])
        fm, ym = evaluate(zm[:nx], zm[nx:])
        col_f, col_y = (fp - fm) / (2 * h), (yp - ym) / (2 * h)
        if j < nx:
            A[:, j], C[:, j] = col_f, col_y
        else:
            B[:, j - nx], D[:, j - nx] = col_f, col_y
    return control.ss(A, B, C, D)
