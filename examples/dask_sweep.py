"""A sweep on a Dask cluster: NLPDC step responses in four directions (NLPDC paper, Fig. 8).

Each case is one closed-loop Drake simulation of the arm (a 1 cm step from theta = (0, 15
deg) towards ``theta_des``, 1.2 s) returning its settling time and total error. ``run_sweep`` sends
the cases to a dask.distributed ``LocalCluster`` (``executor="dask-local"``; a running
scheduler is ``"dask://HOST:PORT"``), shows a progress bar and appends each result to a
JSON-lines store as it finishes, so ``resume=True`` would only run what is missing. The script
checks the cluster's results against the same cases run in this process.

    python examples/dask_sweep.py [--executor dask-local|dask://HOST:PORT|local]
"""

import argparse
import json
import tempfile
from pathlib import Path

import numpy as np

from powerassist.core.sweep import run_sweep

DIST = 0.01  # m (NLPDC paper Sec. V)


def step_case(theta_des_deg: float) -> dict:
    """Settling time (s) and total error (m s) of one NLPDC step; top-level, so it pickles."""
    from powerassist.diagrams import make_arm_diagram, settling, simulate_arms
    from powerassist.systems.arm.arm_controllers import desired_positions

    q0 = np.radians([0.0, 15.0])
    X_des = desired_positions(q0, np.radians(theta_des_deg), DIST)[0]
    run = simulate_arms(make_arm_diagram("nlpdc"), q0, X_des, t_final=1.2)
    st, errtot = settling(run, DIST)
    return {"st": float(st[0]), "errtot": float(errtot[0])}


def main(executor: str) -> None:
    cases = {f"theta_des={d:g}": float(d) for d in range(0, 360, 90)}
    with tempfile.TemporaryDirectory() as tmp:
        store = Path(tmp) / "sweep.jsonl"
        results = run_sweep(step_case, cases, store=store, executor=executor, desc="NLPDC steps")
        stored = [json.loads(line) for line in store.read_text().splitlines()]
    for key, r in results.items():
        print(f"{key:>14}: st = {r['st']:.4f} s, errtot = {r['errtot']:.5f} m s")
    assert sorted(rec["key"] for rec in stored) == sorted(cases)
    # the cluster ran the same simulations as this process does
    assert results["theta_des=90"] == step_case(cases["theta_des=90"])
    assert abs(results["theta_des=90"]["st"] - 0.95) < 0.01  # NLPDC paper Fig. 7: 0.95 s
    assert all(0 < r["st"] < 0.96 for r in results.values())  # Fig. 8: NLPDC st <= 0.949 s


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--executor", default="dask-local", help="dask-local, dask://HOST:PORT or local"
    )
    main(ap.parse_args().executor)
    print("OK")
