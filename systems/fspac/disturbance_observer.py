"""The FSPAC disturbance observer (thesis Fig. 3.1)."""

from powerassist.systems.fspac.discrete_filters import observer_template

_DOC = """Disturbance observer: the inverse nominal model and the low-pass filter of thesis Fig. 3.1.

``estimated_disturbance = (J_n s + B_n)/(T0 s + 1) v_a - 1/(T0 s + 1) tau``, discretised exactly
(zero-order hold) at ``sample_period``. With ``tau`` the torque actually applied (the
controller's previous reference), the output has no feedthrough from ``tau``, so the observer
closes the loop without an algebraic loop.

Ports
-----
Input ``door_velocity``: v_a, rad/s.
Input ``applied_torque``: N m.
Output ``estimated_disturbance``: N m; external torques plus friction and model error.

Parameters
----------
nominal_inertia, nominal_damping : float
    J_n (kg m^2), B_n (N m s/rad), thesis Tabs. 4.3 and 4.5.
time_constant : float
    T0, s.
sample_period : float
    s.

References
----------
Salvucci thesis (2011), Sec. 3.1, Fig. 3.1; Tabs. 4.3, 4.5.
"""

DisturbanceObserver_ = observer_template("DisturbanceObserver", "estimated_disturbance", _DOC)

#: The float instantiation.
DisturbanceObserver = DisturbanceObserver_[None]
