"""The door's and the FSPAC controller's kernels, registered with numba.

Nothing here re-derives an equation. The kernels are the plain scalar functions the Drake
systems call (:mod:`~powerassist.systems.door.door_linkage`,
:mod:`~powerassist.systems.door.door_plant`, :mod:`~powerassist.systems.door.door_drive`,
:mod:`~powerassist.systems.door.hanging_weight_input`,
:mod:`~powerassist.systems.door.hand_contact_input`,
:mod:`~powerassist.systems.fspac.discrete_filters`,
:mod:`~powerassist.systems.fspac.velocity_dependent_triangular_gain`); numba's
``register_jitable`` makes each callable from compiled code while it stays an ordinary Python
function for the numpy and AutoDiffXd paths. :mod:`powerassist.diagrams.door_ensemble` composes
them into the closed loop.

numba's cache does not see edits of the functions a cached function calls; the cache of the
ensemble is dropped whenever a kernel's source changes (:func:`drop_stale_cache`, a hash of the
kernel modules kept beside the cache files, as for the arm).
"""

from __future__ import annotations

import inspect

from numba.extending import overload, register_jitable

from powerassist.systems.arm import arm_jit
from powerassist.systems.door import (
    door_drive,
    door_linkage,
    door_plant,
    hand_contact_input,
    hanging_weight_input,
)
from powerassist.systems.fspac import discrete_filters, velocity_dependent_triangular_gain

#: The modules holding the kernels (their sources are hashed for numba's cache).
KERNEL_MODULES = (
    door_linkage,
    door_plant,
    door_drive,
    hanging_weight_input,
    hand_contact_input,
    discrete_filters,
    velocity_dependent_triangular_gain,
)

#: The kernels compiled here (each also an ordinary Python function).
KERNELS = (
    door_linkage.closure_entries,
    door_linkage.slider_position_entry,
    door_linkage.slider_of_closure,
    door_linkage.transmission_ratio_entry,
    door_linkage.ratio_of_closure,
    door_linkage.transmission_ratio_derivative_entry,
    door_linkage.transmission_ratio_and_derivative_entry,
    door_linkage.slider_cosine_entries,
    door_linkage.door_angle_entry,
    door_linkage.quantize_entry,
    door_plant.friction_entry,
    door_plant.door_acceleration_entry,
    door_plant.acceleration_of_ratio,
    door_drive.drive_force,
    door_drive.drive_lag_force,
    hanging_weight_input.wire_torque,
    hanging_weight_input.weight_torque_entry,
    hand_contact_input.minimum_jerk_polynomial,
    hand_contact_input.stroke_active,
    hand_contact_input.active_stroke,
    hand_contact_input.hand_latch,
    hand_contact_input.hand_contact_entry,
    discrete_filters.velocity_estimate,
    discrete_filters.observer_output,
    discrete_filters.observer_update,
    discrete_filters.impedance_update,
    velocity_dependent_triangular_gain.triangle_gain,
    velocity_dependent_triangular_gain.constant_gain_value,
)
for _k in KERNELS:
    register_jitable(_k)


@overload(door_plant.transmission_and_derivative)
def _transmission_and_derivative(theta, g):
    """Compiled: ``h`` and its analytic derivative (see door_plant.transmission_and_derivative)."""
    return lambda theta, g: door_linkage.transmission_ratio_and_derivative_entry(theta, g)


def drop_stale_cache(modules) -> None:
    """Delete numba's cache files of ``modules`` (paths) if a door or controller kernel changed."""
    arm_jit.drop_stale_cache(modules, [inspect.getfile(m) for m in KERNEL_MODULES] + [__file__])
