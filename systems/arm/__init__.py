"""The two-link arm: kinematics and dynamics math, the plants (native, MultibodyPlant, FMU), the
bi-articular transmission, muscles and the closed-loop controllers of both papers."""
