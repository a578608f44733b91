"""The linear-programming maximum-force resolver (eq. (5.39)) as a Drake system."""

from powerassist.systems.redundancy.resolution import lp_max_force, torques_to_activations
from powerassist.systems.redundancy.resolver_templates import max_force_resolver


def _lp(system, context, theta_f, q):
    _, tau = lp_max_force(theta_f, q, system.limits, system.lengths)
    return torques_to_activations(tau, system.limits.moment_arm)


LinearProgrammingResolver_ = max_force_resolver(
    "LinearProgrammingResolver",
    _lp,
    """Maximum-force actuator torques by linear programming (HiGHS), eq. (5.39).

    Ports
    -----
    Input ``force_direction``: ``theta_f^*``, rad (size 1).
    Input ``joint_position``: ``(theta1, theta2)``, rad.
    Output ``muscle_activation``: ``(e1, f1, e2, f2, e3, f3)``, N, with zero sum mode
    (``f_i = (tau_i)^+ / r``, ``e_i = (tau_i)^- / r``, Fig. 6.12).
    Output ``actuator_torque``: Nm.

    Parameters
    ----------
    limits : MuscleLimits
        Maximum muscle forces and moment arm (unequal antagonists allowed).
    lengths : array_like, shape (2,)
        Link lengths in m.

    Notes
    -----
    Float only: the LP is solved by scipy's HiGHS, which AutoDiffXd cannot pass through. Where
    derivatives are needed use :class:`~powerassist.systems.redundancy.nlpdc_resolver.NlpdcResolver_`,
    which gives the same torques in closed form.

    References
    ----------
    Salvucci thesis (2011), Sec. 5.4.3, eqs. (5.28)-(5.39).
    """,
    T_list=[float],
)

#: The float instantiation.
LinearProgrammingResolver = LinearProgrammingResolver_[None]
