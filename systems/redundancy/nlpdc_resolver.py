"""Non-Linear Phase Different Control (NLPDC) as a Drake system."""

import numpy as np

from powerassist.core.validation import values_of
from powerassist.systems.redundancy.resolution import nlpdc_activations, nlpdc_sigma_range
from powerassist.systems.redundancy.resolver_templates import max_force_resolver


def _nlpdc(system, context, theta_f, q):
    frac = values_of(system.sigma_fraction(context))
    if not np.any(frac):
        return nlpdc_activations(theta_f, q, system.limits, system.lengths)
    upper = nlpdc_sigma_range(theta_f, q, system.limits, system.lengths)
    return nlpdc_activations(theta_f, q, system.limits, system.lengths, sigma=frac * upper)


NlpdcResolver_ = max_force_resolver(
    "NlpdcResolver",
    _nlpdc,
    """NLPDC muscle activations for the maximum force in a direction, Table 5.3.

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

    Numeric parameter ``sigma_fraction`` (3,), default 0: the sum modes ``sigma_1..sigma_3`` as
    fractions in [0, 1] of their range (5.63) in the current sector; set it with
    ``set_sigma_fraction(context, ...)``. The difference modes, hence the torques, do not depend
    on it.

    Notes
    -----
    Instantiated for float and AutoDiffXd. The force produced points exactly along
    ``theta_f^*`` with the magnitude of LP and the infinity norm.

    References
    ----------
    Salvucci thesis (2011), Sec. 5.4.5, Table 5.3, eqs. (5.57)-(5.63); appendix D.
    """,
    sigma=True,
)

#: The float instantiation.
NlpdcResolver = NlpdcResolver_[None]
