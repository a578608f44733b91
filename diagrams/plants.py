"""One factory for every plant: ``make_plant(model, kind)``, the one place a plant is added.

A plant is a swappable part of the diagram factories (``make_arm_diagram(plant=...)``,
``make_fspac_door_diagram(plant=...)``): the native Drake system, a MultibodyPlant, or the
project's FMU of the same model (FMI 2.0 or 3.0, Model Exchange or Co-Simulation), or any FMU
file with the model's variables. Each row of :data:`PLANTS` builds one (model, kind); the
studies and the CLI select plants only through :func:`make_plant`.

========  ===========  ===============================================================
model     kind         plant
========  ===========  ===============================================================
arm       native       ``TwoLinkArmPlant`` (float and AutoDiffXd; ``num_arms`` arms)
arm       multibody    ``MultibodyArmPlant`` (Drake MultibodyPlant from the URDF)
arm       fmu / fmu3   ``FmuArmPlant``: the arm FMU, FMI 2.0 / 3.0 Model Exchange
arm       cs           ``FmuArmPlantCoSimulation``: the FMI 2.0 FMU as Co-Simulation
door      native       ``DoorPlant`` (float and AutoDiffXd)
door      fmu / fmu3   ``FmuDoorPlant``: the door FMU, FMI 2.0 / 3.0 Model Exchange
door      cs           ``FmuDoorPlantCoSimulation``: the FMI 2.0 FMU as Co-Simulation
either    PATH.fmu     that FMU file as Model Exchange with the model's ports
========  ===========  ===============================================================
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

#: The project FMU (``fmus/NAME``) of each model.
FMU_MODELS = {"arm": "two_link_arm", "door": "door"}

#: Default communication step of the Co-Simulation plants, s.
CS_STEP = 1e-3


def plant_fmu(model: str, kind: str) -> Path | None:
    """The FMU file a (model, kind) runs, built on first use; ``None`` for non-FMU plants.

    Call it once before a parallel sweep so that the workers do not build it concurrently.
    """
    _check(model, kind)
    if kind in ("fmu", "cs"):
        from powerassist.fmus.build import ensure_fmu

        return ensure_fmu(FMU_MODELS[model], fmi_version="2.0")
    if kind == "fmu3":
        from powerassist.fmus.build import ensure_fmu

        return ensure_fmu(FMU_MODELS[model], fmi_version="3.0")
    if _is_path(kind):
        return Path(kind)
    return None


def _arm_params(params):
    from powerassist.systems.arm.arm_controllers import check_params

    return check_params(params, "make_plant('arm', ...)")


def _door_params(params):
    from powerassist.systems.door.door_apparatus import DoorPlantParameters, door_apparatus

    if params is None:
        return door_apparatus("low").plant
    if not isinstance(params, DoorPlantParameters):
        raise TypeError(
            f"make_plant('door', ...): params must be DoorPlantParameters; got {type(params).__name__}"
        )
    return params


def _arm_native(params, path, num_arms=1, **_):
    from powerassist.systems.arm.two_link_arm_plant import TwoLinkArmPlant

    return TwoLinkArmPlant(_arm_params(params), num_arms)


def _arm_multibody(params, path, **_):
    from powerassist.systems.arm.multibody_arm_plant import MultibodyArmPlant

    return MultibodyArmPlant(_arm_params(params))


def _arm_fmu(params, path, **_):
    from powerassist.systems.arm.fmu_arm_plant import FmuArmPlant

    return FmuArmPlant(_arm_params(params), path)


def _arm_cs(params, path, step=CS_STEP, **_):
    from powerassist.systems.arm.fmu_arm_plant import FmuArmPlantCoSimulation

    return FmuArmPlantCoSimulation(_arm_params(params), path, step)


def _door_native(params, path, **_):
    from powerassist.systems.door.door_plant import DoorPlant

    return DoorPlant(_door_params(params))


def _door_fmu(params, path, **_):
    from powerassist.systems.door.fmu_door_plant import FmuDoorPlant

    return FmuDoorPlant(_door_params(params), path)


def _door_cs(params, path, step=CS_STEP, **_):
    from powerassist.systems.door.fmu_door_plant import FmuDoorPlantCoSimulation

    return FmuDoorPlantCoSimulation(_door_params(params), path, step)


@dataclass(frozen=True)
class PlantKind:
    """How to build one (model, kind): ``build(params, fmu_path, **options) -> System``."""

    build: Callable
    description: str
    single_arm: bool = False  # only one arm (num_arms = 1)


#: Every plant, by (model, kind). To add a plant, add its row here.
PLANTS: dict[tuple[str, str], PlantKind] = {
    ("arm", "native"): PlantKind(_arm_native, "TwoLinkArmPlant (the papers' arm)"),
    ("arm", "multibody"): PlantKind(_arm_multibody, "MultibodyArmPlant from the URDF", True),
    ("arm", "fmu"): PlantKind(_arm_fmu, "the arm FMU, FMI 2.0 Model Exchange", True),
    ("arm", "fmu3"): PlantKind(_arm_fmu, "the arm FMU, FMI 3.0 Model Exchange", True),
    ("arm", "cs"): PlantKind(_arm_cs, "the arm FMU, FMI 2.0 Co-Simulation", True),
    ("door", "native"): PlantKind(_door_native, "DoorPlant"),
    ("door", "fmu"): PlantKind(_door_fmu, "the door FMU, FMI 2.0 Model Exchange"),
    ("door", "fmu3"): PlantKind(_door_fmu, "the door FMU, FMI 3.0 Model Exchange"),
    ("door", "cs"): PlantKind(_door_cs, "the door FMU, FMI 2.0 Co-Simulation"),
}

#: Model Exchange builders for a user's FMU file, per model.
_PATH_BUILDERS = {"arm": _arm_fmu, "door": _door_fmu}


def plant_kinds(model: str) -> tuple[str, ...]:
    """The kinds of ``model``'s plants (besides an FMU path)."""
    return tuple(k for m, k in PLANTS if m == model)


def _is_path(kind) -> bool:
    return isinstance(kind, Path) or (isinstance(kind, str) and kind.endswith(".fmu"))


def _check(model: str, kind) -> None:
    if model not in FMU_MODELS:
        raise ValueError(f"make_plant: model must be one of {tuple(FMU_MODELS)}; got {model!r}")
    if _is_path(kind):
        if not Path(kind).is_file():
            raise ValueError(f"make_plant({model!r}, ...): FMU file {str(kind)!r} does not exist")
        return
    if (model, kind) not in PLANTS:
        raise ValueError(
            f"make_plant({model!r}, ...): kind must be one of {plant_kinds(model)} or a path to "
            f"an .fmu file; got {kind!r}"
        )


def make_plant(model: str, kind="native", params=None, **options):
    """The plant ``kind`` of ``model`` (``"arm"`` or ``"door"``), see the module's table.

    Parameters
    ----------
    model : {"arm", "door"}
        The papers' two-link arm or the FSPAC door apparatus.
    kind : str or Path
        ``"native"``, ``"multibody"`` (arm), ``"fmu"``, ``"fmu3"``, ``"cs"``, or the path of an
        FMU file with the model's variables (Model Exchange).
    params : TwoLinkArmParameters or DoorPlantParameters, optional
        The plant's parameters (default: the papers' arm; the low-friction door).
    **options
        ``num_arms`` (native arm), ``step`` (Co-Simulation, s; default :data:`CS_STEP`).

    Raises
    ------
    ValueError
        For an unknown model or kind, a missing FMU file, or ``num_arms > 1`` with a plant that
        holds one arm.
    """
    _check(model, kind)
    path = plant_fmu(model, kind)
    if _is_path(kind):
        return _PATH_BUILDERS[model](params, path, **options)
    entry = PLANTS[(model, kind)]
    if entry.single_arm and options.get("num_arms", 1) != 1:
        raise ValueError(
            f"make_plant({model!r}, {kind!r}): this plant holds one arm; got num_arms = "
            f"{options['num_arms']!r}"
        )
    return entry.build(params, path, **options)
