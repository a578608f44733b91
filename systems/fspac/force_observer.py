"""The FSPAC force observer (thesis Fig. 3.1)."""

from powerassist.systems.fspac.discrete_filters import observer_template

_DOC = """Force observer: a disturbance observer whose estimate is the force to assist (Fig. 3.1).

``estimated_force = (J_n s + B_n)/(T1 s + 1) v_a - 1/(T1 s + 1) tau``. With ``T1 = T0`` it equals
the :class:`DisturbanceObserver` output, which is how thesis Fig. 3.2 uses a single observer for
both (tested).

Ports
-----
Input ``door_velocity``: rad/s. Input ``applied_torque``: N m.
Output ``estimated_force``: N m about the hinge.

References
----------
Salvucci thesis (2011), Sec. 3.1, Figs. 3.1-3.2.
"""

ForceObserver_ = observer_template("ForceObserver", "estimated_force", _DOC)

#: The float instantiation.
ForceObserver = ForceObserver_[None]
