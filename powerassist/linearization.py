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
