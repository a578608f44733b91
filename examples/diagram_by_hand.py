"""Build a closed loop by hand from powerassist's systems and Drake's primitives.

The infinity-norm paper's arm (eq. (17) with the infinity-norm resolver and the exact actuator
limit ``tau_max = 0.576 Nm``): a ``TwoLinkArmPlant``, an ``OperationalSpacePdController``, the
``BiarticularTransmission`` (``T = B tau``), a constant target from Drake's
``ConstantVectorSource`` and a ``VectorLogSink``. Ports are looked up by name; ``help()`` on a
system lists its ports with their units. The script checks the hand-built loop against the
factory ``make_arm_diagram`` (the same run, final states within 1e-6), the limit and the
final error.

    python examples/diagram_by_hand.py
"""

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from powerassist.diagrams import make_arm_diagram, simulate_arms
from powerassist.systems import (
    BiarticularTransmission,
    OperationalSpacePdController,
    TwoLinkArmParameters,
    TwoLinkArmPlant,
)
from powerassist.systems.arm.arm_controllers import desired_positions

TAU_MAX = 0.5760  # Nm, actuator limit (infinity-norm paper Sec. VI)
params = TwoLinkArmParameters()
q0 = np.radians([-30.0, 90.0])  # rad
X_des = desired_positions(q0, np.radians(45.0), 0.05, params)[0]  # 5 cm at 45 deg, m

b = DiagramBuilder()
plant = b.AddNamedSystem("plant", TwoLinkArmPlant(params))
controller = b.AddNamedSystem(
    "controller",
    OperationalSpacePdController("infinity_norm", params, tau_max=TAU_MAX, limit_mode="exact"),
)
transmission = b.AddNamedSystem("transmission", BiarticularTransmission())
target = b.AddNamedSystem("target", ConstantVectorSource(X_des))
b.Connect(target.get_output_port(), controller.GetInputPort("desired_position"))
b.Connect(plant.GetOutputPort("state"), controller.GetInputPort("state"))
b.Connect(controller.GetOutputPort("actuator_torque"), transmission.GetInputPort("actuator_torque"))
b.Connect(transmission.GetOutputPort("joint_torque"), plant.GetInputPort("joint_torque"))
state_log = LogVectorOutput(plant.GetOutputPort("state"), b, 1e-3)
tau_log = LogVectorOutput(controller.GetOutputPort("actuator_torque"), b, 1e-3)
position_log = LogVectorOutput(plant.GetOutputPort("end_effector_position"), b, 1e-3)
diagram = b.Build()
diagram.set_name("my_infinity_norm_arm")

sim = Simulator(diagram)
context = sim.get_mutable_context()
plant.set_arm_states(plant.GetMyMutableContextFromRoot(context), np.r_[q0, 0.0, 0.0])
sim.get_mutable_integrator().set_target_accuracy(1e-8)
sim.AdvanceTo(2.0)
x_end = state_log.FindLog(context).data()[:, -1]
tau = tau_log.FindLog(context).data()  # Nm, (3, samples)
err = np.hypot(*(X_des - position_log.FindLog(context).data()[:, -1]))  # m

factory = simulate_arms(
    make_arm_diagram("infinity_norm", tau_max=TAU_MAX, limit_mode="exact"), q0, X_des, 2.0
)
print(f"{diagram.get_name()}: {len(diagram.GetSystems())} subsystems, 2 s simulated")
print(
    f"peak |tau_i| = {np.abs(tau).max():.4f} Nm (limit {TAU_MAX}); final error {err * 1e3:.3f} mm"
)
print(
    f"hand-built vs make_arm_diagram, final state: {np.abs(x_end - factory.states(2.0)[0]).max():.1e}"
)
assert np.abs(tau).max() <= TAU_MAX * (1 + 1e-9)
assert err < 1e-3  # m: within 1 mm of the target after 2 s
assert np.allclose(x_end, factory.states(2.0)[0], rtol=0, atol=1e-6)
print("OK")
