"""Factories for the resolver systems, so each public module only states its math.

Two shapes of resolver exist (thesis Figs. 6.12-6.13):

- joint-torque resolvers (2-norm, infinity norm): ``joint_torque`` -> ``actuator_torque``;
- maximum-force resolvers (PDC, NLPDC, LP): ``force_direction`` and ``joint_position`` ->
  ``actuator_torque`` and ``muscle_activation`` for the largest force in that direction.

Actuator limits and link lengths are hardware constants passed at construction (a frozen
:class:`~powerassist.systems.redundancy.resolution.MuscleLimits`); the swept quantities (direction,
configuration) are inputs, so a sweep changes a Context, never the Diagram.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from pydrake.autodiffutils import AutoDiffXd
from pydrake.systems.framework import LeafSystem_

from powerassist.core.validation import positive
from powerassist.systems.arm.arm_kinematics import check_lengths
from powerassist.systems.ports import SystemTemplate, errors_named, eval_input
from powerassist.systems.redundancy.resolution import MuscleLimits, activations_to_torques

#: Scalar types of the templates. Symbolic Expression is left out on purpose: the math branches
#: on values (sectors, cases), which an Expression does not have. Drake then treats every output
#: as depending on every input, which is true of these systems.
SCALARS = (float, AutoDiffXd)


def joint_torque_resolver(name: str, resolve: Callable, doc: str, T_list=SCALARS):
    """A TemplateSystem mapping ``joint_torque`` (Nm) to ``actuator_torque`` (Nm).

    ``resolve(T, tau_max)`` is the vectorised numpy function of the method.
    """

    def template(T):
        class Impl(LeafSystem_[T]):
            def _construct(self, tau_max=(1.0, 1.0, 1.0), converter=None):
                LeafSystem_[T].__init__(self, converter)
                self._tau_max = np.array(positive(tau_max, f"{name} tau_max [Nm]", 3), dtype=float)
                self._joint_torque = self.DeclareVectorInputPort("joint_torque", 2)
                self._actuator_torque = self.DeclareVectorOutputPort(
                    "actuator_torque", 3, self._calc
                )

            def _construct_copy(self, other, converter=None):
                Impl._construct(self, other._tau_max, converter=converter)

            @property
            def tau_max(self) -> np.ndarray:
                """Actuator torque limits ``tau_i^m`` in Nm."""
                return self._tau_max.copy()

            def _calc(self, context, output):
                T_in = eval_input(self, self._joint_torque, context)
                with errors_named(self, context, "resolving joint_torque"):
                    output.SetFromVector(resolve(T_in, self._tau_max))

        return Impl

    template.__doc__ = doc
    template.__name__ = template.__qualname__ = f"{name}_"
    return SystemTemplate.define(f"{name}_", T_list=list(T_list))(template)


def max_force_resolver(name: str, activations: Callable, doc: str, T_list=SCALARS, sigma=False):
    """A TemplateSystem giving the maximum-force activations for a direction and a configuration.

    ``activations(system, context, theta_f, q)`` returns the six muscle activations (N).
    With ``sigma=True`` the system declares the numeric parameter ``sigma_fraction`` (3,).
    """

    def template(T):
        class Impl(LeafSystem_[T]):
            def _construct(
                self, limits: MuscleLimits | None = None, lengths=(1.0, 1.0), converter=None
            ):
                LeafSystem_[T].__init__(self, converter)
                limits = MuscleLimits.symmetric() if limits is None else limits
                if not isinstance(limits, MuscleLimits):
                    raise TypeError(
                        f"{name}: limits must be a MuscleLimits; got {type(limits).__name__}"
                    )
                self._limits = limits
                self._lengths = np.array(check_lengths(lengths), dtype=float)
                self._force_direction = self.DeclareVectorInputPort("force_direction", 1)
                self._joint_position = self.DeclareVectorInputPort("joint_position", 2)
                if sigma:
                    self._sigma_index = self.DeclareNumericParameter(_basic_vector(T, np.zeros(3)))
                self._actuator_torque = self.DeclareVectorOutputPort(
                    "actuator_torque", 3, self._calc_torque
                )
                self._muscle_activation = self.DeclareVectorOutputPort(
                    "muscle_activation", 6, self._calc_activation
                )

            def _construct_copy(self, other, converter=None):
                Impl._construct(self, other._limits, other._lengths, converter=converter)

            @property
            def limits(self) -> MuscleLimits:
                """The maximum muscle forces."""
                return self._limits

            @property
            def lengths(self) -> np.ndarray:
                """Link lengths ``(l1, l2)`` in m."""
                return self._lengths.copy()

            if sigma:

                def sigma_fraction(self, context) -> np.ndarray:
                    """Sum modes as fractions in [0, 1] of their eq.-(5.63) range."""
                    return context.get_numeric_parameter(self._sigma_index).CopyToVector()

                def set_sigma_fraction(self, context, fraction) -> None:
                    """Set the sum modes as fractions in [0, 1] of the eq.-(5.63) range."""
                    frac = np.asarray(fraction, dtype=float)
                    if frac.shape != (3,) or not np.all((frac >= 0) & (frac <= 1)):
                        raise ValueError(
                            f"{name}: sigma_fraction must be 3 numbers in [0, 1]; got {fraction!r}"
                        )
                    context.get_mutable_numeric_parameter(self._sigma_index).SetFromVector(frac)

            def _activations(self, context):
                theta = eval_input(self, self._force_direction, context)[0]
                q = eval_input(self, self._joint_position, context)
                with errors_named(self, context, "resolving force_direction"):
                    return activations(self, context, theta, q)

            def _calc_activation(self, context, output):
                output.SetFromVector(self._activations(context))

            def _calc_torque(self, context, output):
                act = self._activations(context)
                output.SetFromVector(activations_to_torques(act, self._limits.moment_arm))

        return Impl

    template.__doc__ = doc
    template.__name__ = template.__qualname__ = f"{name}_"
    return SystemTemplate.define(f"{name}_", T_list=list(T_list))(template)


def _basic_vector(T, value):
    from pydrake.systems.framework import BasicVector_

    return BasicVector_[T](value)
