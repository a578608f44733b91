"""Phase Different Control (PDC) as a Drake system."""

from powerassist.systems.redundancy.resolution import pdc_activations
from powerassist.systems.redundancy.resolver_templates import max_force_resolver


def _pdc(system, context, theta_f, q):
    return pdc_activations(theta_f, q, system.limits, system.lengths)


PdcResolver_ = max_force_resolver(
    "PdcResolver",
    _pdc,
    """PDC muscle activations for the maximum force in a direction, Table 5.2.

    Ports
    -----
    Input ``force_direction``: ``theta_f^*``, rad (size 1).
    Input ``joint_position``: ``(theta1, theta2)``, rad.
    Output ``muscle_activation``: ``(e1, f1, e2, f2, e3, f3)``, N.
    Output ``actuator_torque``: ``tau_i = (f_i - e_i) r``, Nm.

    Parameters
    ----------
    limits : MuscleLimits
        Maximum muscle forces and moment arm (unequal antagonists allowed).
    lengths : array_like, shape (2,)
        Link lengths in m.

    Notes
    -----
    Instantiated for float and AutoDiffXd. The activations interpolate linearly in the force
    angle between hexagon vertices, so the force produced deviates from ``theta_f^*``
    (thesis Fig. 6.18, eq. (6.9)). A singular ``joint_position`` raises ``ValueError``.

    References
    ----------
    Salvucci thesis (2011), Sec. 5.4.1, Table 5.2.
    """,
)

#: The float instantiation.
PdcResolver = PdcResolver_[None]
