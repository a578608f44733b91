"""The weighted infinity-norm resolver (closed form) as a Drake system."""

from powerassist.systems.redundancy.resolution import infinity_norm_torques
from powerassist.systems.redundancy.resolver_templates import joint_torque_resolver

InfinityNormResolver_ = joint_torque_resolver(
    "InfinityNormResolver",
    infinity_norm_torques,
    """Weighted minimum-infinity-norm actuator torques, closed form (5.41)-(5.49).

    Ports
    -----
    Input ``joint_torque``: ``(T1, T2)``, Nm.
    Output ``actuator_torque``: ``(tau1, tau2, tau3)``, Nm, with ``T = A tau`` exactly.

    Parameters
    ----------
    tau_max : array_like, shape (3,)
        Actuator torque limits ``tau_i^m`` in Nm, the weights of eq. (5.40).

    Notes
    -----
    Instantiated for float and AutoDiffXd. The map is piecewise linear in ``T`` (three cones,
    eqs. (5.47)-(5.49) with non-strict comparisons, ERRATA 5); ``Linearize`` gives the matrix of
    the cone that contains the operating point.

    References
    ----------
    Salvucci thesis (2011), eqs. (5.40)-(5.52) (with ERRATA 3-5) and appendix B.
    """,
)

#: The float instantiation.
InfinityNormResolver = InfinityNormResolver_[None]
