"""Fresh diagrams in a loop do not grow the process (issue #20 sec. 2, Leaks).

A user loop that builds a fresh FSPAC door diagram each time (and simulates it) grew by 3.4 MB
per diagram while diagrams/fspac_door.py kept a Simulator per diagram (``_SIMULATORS``, keyed
by ``id(diagram)``, never emptied). Here 200 fresh door diagrams, native and with the door FMU
as their plant, must grow RSS by less than 0.1 MB per diagram, after 20 diagrams of warm-up
(imports, caches, the allocator's first arenas).

Measured on drake 1.58 (this machine, loaded): native 0.080 MB, FMU Co-Simulation 0.023 MB,
FMU Model Exchange 1.14 MB per diagram. The Model Exchange wrapper still leaks: it uses
abstract output ports, cache entries and witness functions, which stay immortal on drake 1.58
(drake#24162), so its FMU instance and buffers are never freed; that case is an expected
failure (strict: it fails loudly once the leak is fixed, so the marker goes).
"""

import gc

import numpy as np
import pytest

WARMUP, N = 20, 200
BOUND_MB = 0.1  # per diagram: the bound; on drake < 1.58 (every Python leaf system
# stays: ~1.0 MB native, 1.1 MB with the FMU plant, measured on 3.11 / drake 1.51.1) the
# native and Co-Simulation cases are strict expected failures (marker frees_leaf_systems)


def _one(kind, app, fmu):
    from powerassist.diagrams.fspac_door import make_fspac_door_diagram, simulate_fspac
    from powerassist.systems.door.fmu_door_plant import FmuDoorPlant, FmuDoorPlantCoSimulation

    plant = {
        "native": lambda: None,
        "fmu_me": lambda: FmuDoorPlant(app.plant, fmu),
        "fmu_cs": lambda: FmuDoorPlantCoSimulation(app.plant, fmu, app.controller.sample_period),
    }[kind]()
    d = make_fspac_door_diagram(app, "vdtg", "weight", plant=plant)
    simulate_fspac(d, 0.001, np.radians(60.0))  # one sample: the loop, not the run, is measured


@pytest.mark.slow
@pytest.mark.parametrize(
    "kind",
    [
        pytest.param("native", marks=pytest.mark.frees_leaf_systems),
        pytest.param("fmu_cs", marks=pytest.mark.frees_leaf_systems),
        pytest.param(
            "fmu_me",
            marks=pytest.mark.xfail(
                strict=True,
                reason="FmuModelExchangeSystem leaks ~1.1 MB per instance on drake 1.58 "
                "(abstract ports, cache entries, witness functions immortal: drake#24162; "
                "on drake < 1.58 every Python leaf system: drake#22515)",
            ),
        ),
    ],
)
def test_200_fresh_door_diagrams_grow_rss_by_less_than_0_1_mb_each(kind, rss_mb):
    from powerassist.fmus.build import ensure_fmu
    from powerassist.systems.door.door_apparatus import LOW_FRICTION

    fmu = ensure_fmu("door")
    for _ in range(WARMUP):
        _one(kind, LOW_FRICTION, fmu)
    gc.collect()
    before = rss_mb()
    for _ in range(N):
        _one(kind, LOW_FRICTION, fmu)
    gc.collect()
    per = (rss_mb() - before) / N
    assert per < BOUND_MB, f"{kind}: {per:.3f} MB per diagram"
