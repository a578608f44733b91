"""The public API: exports of powerassist.systems / powerassist.diagrams, help() and type names."""

import inspect
import pydoc
import subprocess
import sys

import pytest
from pydrake.autodiffutils import AutoDiffXd
from pydrake.systems.framework import System

import powerassist.diagrams as pd
import powerassist.systems as ps
from powerassist.systems.door.door_apparatus import LOW_FRICTION

SYSTEMS = [
    *sorted(
        n
        for n in ps.__all__
        if inspect.isclass(getattr(ps, n)) and issubclass(getattr(ps, n), System)
    ),
    "ConstantFeedbackGain",
]

UNITS = ("rad", "N m", "Nm", "m/s", " N", " m", " s")


def test_import_is_cheap():
    code = (
        "import sys, powerassist.systems, powerassist.diagrams; "
        "print(sorted(m for m in ('pydrake', 'fmpy', 'scipy') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


@pytest.mark.parametrize("name", ps.__all__)
def test_systems_export_resolves(name):
    obj = getattr(ps, name)
    assert obj is not None
    assert name in dir(ps)


@pytest.mark.parametrize("name", pd.__all__)
def test_diagrams_export_resolves(name):
    assert callable(getattr(pd, name))


def test_from_import_and_subpackages():
    from powerassist.systems import TwoNormResolver, redundancy
    from powerassist.systems.redundancy.two_norm_resolver import TwoNormResolver as T2

    assert TwoNormResolver is T2
    assert redundancy.max_force is not None
    with pytest.raises(AttributeError, match="no attribute 'NoSuchSystem'"):
        ps.NoSuchSystem  # noqa: B018


@pytest.mark.parametrize("name", SYSTEMS)
def test_help_shows_ports_and_units(name):
    obj = getattr(ps, name)
    head = "\n".join(pydoc.plain(pydoc.render_doc(obj)).splitlines()[:8])
    # the class line and its signature (Drake's inherited methods keep Drake's own names)
    assert "𝓣" not in head, head
    assert "*args, **kwargs" not in head, f"{name}: no signature"
    doc = inspect.getdoc(obj) or ""
    assert "port" in doc.lower(), f"{name}: the docstring names no ports"
    assert any(u in doc for u in UNITS), f"{name}: the docstring gives no units"


@pytest.mark.parametrize(
    "name", sorted(n for n in ps.__all__ if n.endswith("_") and not n.startswith("_"))
)
def test_template_instantiations_read_well(name):
    template = getattr(ps, name)
    base = name[:-1]
    assert template[None] is template[float]
    assert template[float].__name__ == base
    assert template[float].__doc__
    assert "converter" not in str(inspect.signature(template[float]))
    for (T,) in template.param_list[1:]:
        assert T is AutoDiffXd
        assert template[T].__name__ == f"{name}[AutoDiffXd]"
        assert template[T].__doc__ == template[float].__doc__


def test_error_names_the_system_readably():
    native = ps.DoorPlant(LOW_FRICTION.plant)
    native.set_name("door")
    plant = native.ToAutoDiffXd()
    ctx = plant.CreateDefaultContext()
    with pytest.raises(
        ValueError,
        match=r"door \(DoorPlant_\[AutoDiffXd\]\): input port 'actuator_force' is not connected",
    ):
        plant.EvalTimeDerivatives(ctx)
