"""The two-link arm as an FMU plant, swappable for :class:`~powerassist.systems.arm.two_link_arm_plant.TwoLinkArmPlant`."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder
from pydrake.systems.primitives import Demultiplexer, Multiplexer

from powerassist.systems.arm.arm_dynamics import TwoLinkArmParameters
from powerassist.systems.fmi.fmu_co_simulation_system import FmuCoSimulationSystem
from powerassist.systems.fmi.fmu_model_exchange_system import FmuModelExchangeSystem

#: The FMU's state variables, in the order of :data:`STATE_NAMES`.
FMU_STATES = ("q1", "q2", "qd1", "qd2")


def _params(params, where: str) -> TwoLinkArmParameters:
    if params is None:
        return TwoLinkArmParameters()
    if not isinstance(params, TwoLinkArmParameters):
        raise TypeError(
            f"{where}: params must be a TwoLinkArmParameters; got {type(params).__name__}"
        )
    return params


def arm_fmu_parameters(p: TwoLinkArmParameters) -> dict[str, float]:
    """The arm FMU's parameters (fmus/two_link_arm/readme.md)."""
    (l1, l2), (m1, m2), (c1, c2), (i1, i2), (b1, b2) = (
        p.lengths,
        p.masses,
        p.com,
        p.inertias,
        p.joint_damping,
    )
    return {
        "l1": l1,
        "l2": l2,
        "m1": m1,
        "m2": m2,
        "com1": c1,
        "com2": c2,
        "inertia1": i1,
        "inertia2": i2,
        "damping1": b1,
        "damping2": b2,
    }


class FmuArmPlant(Diagram):
    """The arm FMU (Model Exchange) with the ports of ``TwoLinkArmPlant`` (one arm).

    Input ``joint_torque`` (N m, 2); outputs ``state`` (rad, rad/s, 4), ``end_effector_position``
    (m, 2), ``end_effector_velocity`` (m/s, 2).
    """

    def __init__(self, params: TwoLinkArmParameters | None, fmu_path: Path):
        super().__init__()
        self._p = _params(params, "FmuArmPlant")
        self.num_arms = 1
        b = DiagramBuilder()
        fmu = b.AddNamedSystem(
            "fmu",
            FmuModelExchangeSystem(
                fmu_path,
                inputs=["T1", "T2"],
                outputs=["x", "y", "xdot", "ydot"],
                parameters=arm_fmu_parameters(self._p),
            ),
        )
        self._fmu = fmu
        demux = b.AddSystem(Demultiplexer(2))
        b.ExportInput(demux.get_input_port(0), "joint_torque")
        b.Connect(demux.get_output_port(0), fmu.GetInputPort("T1"))
        b.Connect(demux.get_output_port(1), fmu.GetInputPort("T2"))
        b.ExportOutput(fmu.GetOutputPort("fmu_state"), "state")
        for name, (a, c) in (
            ("end_effector_position", ("x", "y")),
            ("end_effector_velocity", ("xdot", "ydot")),
        ):
            mux = b.AddSystem(Multiplexer(2))
            b.Connect(fmu.GetOutputPort(a), mux.get_input_port(0))
            b.Connect(fmu.GetOutputPort(c), mux.get_input_port(1))
            b.ExportOutput(mux.get_output_port(0), name)
        b.BuildInto(self)

    @property
    def params(self) -> TwoLinkArmParameters:
        return self._p

    def set_arm_states(self, context, x) -> None:
        """Set the state (``theta1, theta2, theta1_dot, theta2_dot``) in this diagram's context."""
        self._fmu.set_continuous_state(
            self.GetMutableSubsystemContext(self._fmu, context),
            np.asarray(x, dtype=float).reshape(4),
        )


class FmuArmPlantCoSimulation(Diagram):
    """The arm FMU as Co-Simulation (``doStep`` every ``step`` s), with the ports of ``TwoLinkArmPlant``.

    Inputs are sampled at the communication points, outputs held in between, so the result
    differs from the native plant by an error that shrinks with ``step``. One arm.
    """

    def __init__(self, params: TwoLinkArmParameters | None, fmu_path: Path, step: float):
        super().__init__()
        self._p = _params(params, "FmuArmPlantCoSimulation")
        self.num_arms = 1
        b = DiagramBuilder()
        fmu = b.AddNamedSystem(
            "fmu",
            FmuCoSimulationSystem(
                fmu_path,
                step,
                inputs=["T1", "T2"],
                outputs=[*FMU_STATES, "x", "y", "xdot", "ydot"],
                parameters=arm_fmu_parameters(self._p),
            ),
        )
        self._fmu = fmu
        demux = b.AddSystem(Demultiplexer(2))
        b.ExportInput(demux.get_input_port(0), "joint_torque")
        b.Connect(demux.get_output_port(0), fmu.GetInputPort("T1"))
        b.Connect(demux.get_output_port(1), fmu.GetInputPort("T2"))
        for name, vars_ in (
            ("state", FMU_STATES),
            ("end_effector_position", ("x", "y")),
            ("end_effector_velocity", ("xdot", "ydot")),
        ):
            mux = b.AddSystem(Multiplexer(len(vars_)))
            for i, v in enumerate(vars_):
                b.Connect(fmu.GetOutputPort(v), mux.get_input_port(i))
            b.ExportOutput(mux.get_output_port(0), name)
        b.BuildInto(self)

    @property
    def params(self) -> TwoLinkArmParameters:
        return self._p

    def set_arm_states(self, context, x) -> None:
        """Restart the FMU at ``(theta1, theta2, theta1_dot, theta2_dot)``."""
        x = np.asarray(x, dtype=float).reshape(4)
        self._fmu.reinitialize(
            self.GetMutableSubsystemContext(self._fmu, context),
            dict(zip(FMU_STATES, x, strict=True)),
        )
