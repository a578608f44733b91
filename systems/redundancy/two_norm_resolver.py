"""The weighted 2-norm (pseudo-inverse) resolver as a Drake system."""

from powerassist.systems.redundancy.resolution import two_norm_torques
from powerassist.systems.redundancy.resolver_templates import joint_torque_resolver

TwoNormResolver_ = joint_torque_resolver(
    "TwoNormResolver",
    two_norm_torques,
    """Weighted minimum-2-norm actuator torques for given joint torques, eqs. (5.22)-(5.24).

    Ports
    -----
    Input ``joint_torque``: ``(T1, T2)``, Nm.
    Output ``actuator_torque``: ``(tau1, tau2, tau3)``, Nm, with ``T = A tau`` exactly.

    Parameters
    ----------
    tau_max : array_like, shape (3,)
        Actuator torque limits ``tau_i^m`` in Nm, the weights of eq. (5.21).

    Notes
    -----
    Instantiated for float and AutoDiffXd. The map is linear, so ``Linearize`` gives its exact
    matrix.

    References
    ----------
    Salvucci thesis (2011), eqs. (5.21)-(5.27) and appendix A.
    """,
)

#: The float instantiation.
TwoNormResolver = TwoNormResolver_[None]
