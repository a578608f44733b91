"""A closed-loop arm step, logged to MCAP and read back (NLPDC paper, Fig. 7).

The NLPDC controller moves the bi-articularly actuated arm 1 cm from theta = (0, 15 deg)
towards theta_des = 90 deg. Every integrator step's signals go to an MCAP file (open it in
Foxglove: ``/arm0/end_effector.err`` is the position error, m); the script reads the file
back and takes the settling time (2 % band) from the logged error.

    python examples/arm_step_mcap.py [OUT.mcap]     # default: a temporary file
"""

import sys
import tempfile
from pathlib import Path

import numpy as np

from powerassist.core.logs import McapLog, read_mcap
from powerassist.diagrams import make_arm_diagram, settling, simulate_arms
from powerassist.systems.arm.arm_controllers import desired_positions

DIST = 0.01  # m, the step (NLPDC paper Sec. V)


def main(out: Path) -> None:
    q0 = np.radians([0.0, 15.0])  # rad
    X_des = desired_positions(q0, np.radians(90.0), DIST)[0]  # m
    diagram = make_arm_diagram("nlpdc")
    with McapLog(out) as log:
        run = simulate_arms(diagram, q0, X_des, t_final=3.0, log=log)
    st, errtot = settling(run, DIST)  # s, m s, from the integrator's dense output

    logged = read_mcap(out)  # {topic: {"time": s, field: values}}
    ee = next(v for k, v in logged.items() if k.endswith("/end_effector"))
    joint = next(v for k, v in logged.items() if k.endswith("/joint"))
    grid = np.arange(0.0, 3.0 + 1e-9, 1e-3)
    err = np.interp(grid, ee["time"], ee["err"])  # m, on a 1 ms grid
    st_logged = grid[np.nonzero(err > 0.02 * DIST)[0][-1] + 1]  # first sample inside for good

    print(f"log: {out.name}, {len(ee['time'])} steps, topics {sorted(logged)}")
    print(f"settling time: {st[0]:.4f} s from the run, {st_logged:.4f} s from the log")
    print(f"total error: {errtot[0]:.5f} m s; final error {ee['err'][-1] * 1e3:.4f} mm")
    assert abs(st[0] - 0.95) < 0.01, st  # NLPDC paper Fig. 7: st = 0.95 s
    assert abs(st_logged - st[0]) < 2e-3, (st_logged, st)  # the log holds the same run
    assert ee["err"][-1] < 0.02 * DIST
    assert abs(joint["q1"][-1] - run.states(3.0)[0, 0]) < 1e-9


if __name__ == "__main__":
    if len(sys.argv) > 1:
        main(Path(sys.argv[1]))
    else:
        with tempfile.TemporaryDirectory() as tmp:
            main(Path(tmp) / "arm_step.mcap")
    print("OK")
