"""The static maximum-force diagram of the BiWi experiments (thesis Figs. 6.12-6.14).

``force_direction`` -> resolver -> statics -> ``end_effector_force``, with the configuration
as a second input. The resolver is a swappable part: any of the five methods.
"""

from __future__ import annotations

from pydrake.systems.framework import Diagram, DiagramBuilder

from powerassist.systems.redundancy.end_effector_statics import EndEffectorStatics
from powerassist.systems.redundancy.resolution import MuscleLimits, resolver_method


def make_static_max_force_diagram(method: str, limits: MuscleLimits, lengths=(1.0, 1.0)) -> Diagram:
    """Build the feed-forward maximum-force diagram for one method (Fig. 6.14).

    Parameters
    ----------
    method : {"pdc", "nlpdc", "lp"}
        The muscle-level resolver (Fig. 6.12): a ``"max_force"`` entry of
        :data:`~powerassist.systems.redundancy.resolution.RESOLVERS`. The 2-norm and infinity norm resolve a given
        force rather than a direction (Fig. 6.13); compose them with their own
        ``joint_torque`` input instead.
    limits : MuscleLimits
        Maximum muscle forces.
    lengths : array_like, shape (2,)
        Link lengths in m.

    Returns
    -------
    Diagram
        Inputs ``force_direction`` (rad, size 1) and ``joint_position`` (rad, size 2); outputs
        ``end_effector_force`` (N), ``joint_torque`` (Nm), ``actuator_torque`` (Nm) and
        ``muscle_activation`` (N). Subsystems are named ``resolver`` and ``statics``.
    """
    entry = resolver_method(method, "make_static_max_force_diagram", kind="max_force")
    if not isinstance(limits, MuscleLimits):
        raise TypeError(
            f"make_static_max_force_diagram: limits must be a MuscleLimits; got {type(limits).__name__}"
        )
    builder = DiagramBuilder()
    resolver = builder.AddNamedSystem("resolver", entry.drake_system()(limits, lengths))
    statics = builder.AddNamedSystem("statics", EndEffectorStatics(lengths))
    builder.Connect(
        resolver.GetOutputPort("actuator_torque"), statics.GetInputPort("actuator_torque")
    )
    builder.ExportInput(resolver.GetInputPort("force_direction"), "force_direction")
    q_in = builder.ExportInput(resolver.GetInputPort("joint_position"), "joint_position")
    builder.ConnectInput(q_in, statics.GetInputPort("joint_position"))
    builder.ExportOutput(statics.GetOutputPort("end_effector_force"), "end_effector_force")
    builder.ExportOutput(statics.GetOutputPort("joint_torque"), "joint_torque")
    builder.ExportOutput(resolver.GetOutputPort("actuator_torque"), "actuator_torque")
    builder.ExportOutput(resolver.GetOutputPort("muscle_activation"), "muscle_activation")
    diagram = builder.Build()
    diagram.set_name(f"static_max_force_{method}")
    return diagram
