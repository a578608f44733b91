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
    converts to AutoDiffXd. Otherwise (FMUs cannot convert) it linearises subsystem by subsystem
    (``"composed"``): an FMU that provides directional derivatives (flag read from its XML) gives
    its Jacobians from ``fmi2GetDirectionalDerivative`` / ``fmi3GetDirectionalDerivative``, every
    other leaf system from central differences of its own derivatives and outputs, and the
    diagram's connections (algebraic loops included) combine them. ``"autodiff"``,
    ``"composed"`` or ``"finite_difference"`` (central differences of the whole system) force
    one. The operating point is the state and the fixed inputs in ``context``; it need not be an
    equilibrium (Taylor approximation).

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
        method = "composed"
    if method == "composed":
        return _composed(system, context, u_port, y_port, step)
    if method != "finite_difference":
        raise ValueError(
            "linearize: method must be 'auto', 'autodiff', 'composed' or 'finite_difference'; "
            f"got {method!r}"
        )
    return _finite_difference(system, context, u_port, y_port, step)


class _Jacobians:
    """Linearisation of one system with all its vector ports: x' = A x + B u, y = C x + D u.

    ``u`` stacks every input port, ``y`` every output port, in port order (offsets in
    ``u_off`` / ``y_off``).
    """

    def __init__(self, system, A, B, C, D):
        self.system = system
        self.A, self.B, self.C, self.D = A, B, C, D
        sizes_u = [system.get_input_port(i).size() for i in range(system.num_input_ports())]
        sizes_y = [system.get_output_port(i).size() for i in range(system.num_output_ports())]
        self.u_off = np.concatenate([[0], np.cumsum(sizes_u)]).astype(int)
        self.y_off = np.concatenate([[0], np.cumsum(sizes_y)]).astype(int)


def _vector_ports(system, where):
    from pydrake.systems.framework import PortDataType

    for kind, n, get in (
        ("input", system.num_input_ports(), system.get_input_port),
        ("output", system.num_output_ports(), system.get_output_port),
    ):
        for i in range(n):
            if get(i).get_data_type() != PortDataType.kVectorValued:
                raise ValueError(
                    f"linearize ({where}): {system.get_name()} has the abstract {kind} port "
                    f"{get(i).get_name()!r}; only vector ports can be linearised"
                )


def _leaf_context(leaf, sub):
    """A standalone context of ``leaf`` equal to its subcontext ``sub``, inputs fixed at their values."""
    ctx = leaf.CreateDefaultContext()
    ctx.SetTimeStateAndParametersFrom(sub)
    for i in range(leaf.num_input_ports()):
        port = leaf.get_input_port(i)
        port.FixValue(ctx, np.array(port.Eval(sub), dtype=float))
    return ctx


def _leaf_jacobians(leaf, sub, step) -> _Jacobians:
    from powerassist.systems.fmi.fmu_model_exchange_system import FmuModelExchangeSystem

    _vector_ports(leaf, "composed")
    if sub.num_discrete_state_groups() or (
        sub.num_abstract_states() and not isinstance(leaf, FmuModelExchangeSystem)
    ):
        raise ValueError(
            f"linearize (composed): {leaf.get_name()} has discrete or abstract state; "
            "only continuous-time subsystems can be linearised this way"
        )
    ctx = _leaf_context(leaf, sub)
    if isinstance(leaf, FmuModelExchangeSystem) and leaf.provides_directional_derivative:
        return _Jacobians(leaf, *leaf.jacobians(ctx))
    x0 = ctx.get_continuous_state_vector().CopyToVector()
    ports = [leaf.get_input_port(i) for i in range(leaf.num_input_ports())]
    u0 = np.concatenate([np.asarray(p.Eval(ctx), dtype=float) for p in ports] + [np.zeros(0)])
    sizes = [p.size() for p in ports]
    deriv = leaf.AllocateTimeDerivatives()

    def evaluate(z):
        c = ctx.Clone()
        c.get_mutable_continuous_state_vector().SetFromVector(z[: len(x0)])
        k = len(x0)
        for p, n in zip(ports, sizes, strict=True):
            p.FixValue(c, z[k : k + n])
            k += n
        leaf.CalcTimeDerivatives(c, deriv)
        ys = [
            np.asarray(leaf.get_output_port(i).Eval(c), dtype=float)
            for i in range(leaf.num_output_ports())
        ]
        return np.concatenate([deriv.CopyToVector(), *ys])

    z0 = np.concatenate([x0, u0])
    J = np.zeros((len(evaluate(z0)), len(z0)))
    for j in range(len(z0)):
        h = step * max(1.0, abs(z0[j]))
        zp, zm = z0.copy(), z0.copy()
        zp[j] += h
        zm[j] -= h
        J[:, j] = (evaluate(zp) - evaluate(zm)) / (2 * h)
    nx = len(x0)
    return _Jacobians(leaf, J[:nx, :nx], J[:nx, nx:], J[nx:, :nx], J[nx:, nx:])


def _node_jacobians(system, context, step) -> _Jacobians:
    """Jacobians of a leaf, or of a diagram from its children's and its connections."""
    from pydrake.systems.framework import Diagram

    if not isinstance(system, Diagram):
        return _leaf_jacobians(system, context, step)
    _vector_ports(system, "composed")
    children = system.GetSystems()
    parts = [_node_jacobians(c, system.GetSubsystemContext(c, context), step) for c in children]
    index = {id(c): k for k, c in enumerate(children)}
    nxs = [p.A.shape[0] for p in parts]
    nus = [p.B.shape[1] for p in parts]
    nys = [p.C.shape[0] for p in parts]
    x_off = np.concatenate([[0], np.cumsum(nxs)]).astype(int)
    U_off = np.concatenate([[0], np.cumsum(nus)]).astype(int)
    Y_off = np.concatenate([[0], np.cumsum(nys)]).astype(int)
    nx, nU, nY = x_off[-1], U_off[-1], Y_off[-1]
    A = np.zeros((nx, nx))
    B = np.zeros((nx, nU))
    C = np.zeros((nY, nx))
    D = np.zeros((nY, nU))
    for k, p in enumerate(parts):
        xs, us, ys = (
            slice(x_off[k], x_off[k + 1]),
            slice(U_off[k], U_off[k + 1]),
            slice(Y_off[k], Y_off[k + 1]),
        )
        A[xs, xs], B[xs, us], C[ys, xs], D[ys, us] = p.A, p.B, p.C, p.D

    def u_index(sys, port):
        k = index[id(sys)]
        port = int(port)
        a = U_off[k] + parts[k].u_off[port]
        return np.arange(a, a + sys.get_input_port(port).size())

    def y_index(sys, port):
        k = index[id(sys)]
        port = int(port)
        a = Y_off[k] + parts[k].y_off[port]
        return np.arange(a, a + sys.get_output_port(port).size())

    M = np.zeros((nU, nY))  # children's inputs from children's outputs
    for (dst, dst_port), (src, src_port) in system.connection_map().items():
        M[u_index(dst, dst_port), y_index(src, src_port)] = 1.0
    sizes_u = [system.get_input_port(i).size() for i in range(system.num_input_ports())]
    e_off = np.concatenate([[0], np.cumsum(sizes_u)]).astype(int)
    E = np.zeros((nU, e_off[-1]))  # children's inputs from the diagram's inputs
    for i in range(system.num_input_ports()):
        for sys, port in system.GetInputPortLocators(system.get_input_port(i).get_index()):
            E[u_index(sys, port), np.arange(e_off[i], e_off[i + 1])] = 1.0
    sizes_y = [system.get_output_port(i).size() for i in range(system.num_output_ports())]
    o_off = np.concatenate([[0], np.cumsum(sizes_y)]).astype(int)
    S = np.zeros((o_off[-1], nY))  # the diagram's outputs from children's outputs
    for i in range(system.num_output_ports()):
        sys, port = system.get_output_port_locator(system.get_output_port(i).get_index())
        S[np.arange(o_off[i], o_off[i + 1]), y_index(sys, port)] = 1.0
    # U = M Y + E u, Y = C x + D U  =>  U = (I - M D)^-1 (M C x + E u)
    L = np.eye(nU) - M @ D
    if np.linalg.matrix_rank(L) < nU:
        raise ValueError(f"linearize (composed): {system.get_name()} has a singular algebraic loop")
    G = np.linalg.solve(L, np.column_stack([M @ C, E]))
    Ux, Uu = G[:, :nx], G[:, nx:]
    return _Jacobians(system, A + B @ Ux, B @ Uu, S @ (C + D @ Ux), S @ D @ Uu)


def _composed(system, context, u_port, y_port, step):
    import control

    J = _node_jacobians(system, context, step)  # linearize() has refused discrete states
    cols = (
        np.arange(J.u_off[int(u_port.get_index())], J.u_off[int(u_port.get_index()) + 1])
        if u_port is not None
        else np.zeros(0, dtype=int)
    )
    rows = (
        np.arange(J.y_off[int(y_port.get_index())], J.y_off[int(y_port.get_index()) + 1])
        if y_port is not None
        else np.zeros(0, dtype=int)
    )
    return control.ss(J.A, J.B[:, cols], J.C[rows, :], J.D[np.ix_(rows, cols)])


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
