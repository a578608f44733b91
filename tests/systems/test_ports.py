"""systems/ports.py: SystemTemplate finds its scopes without ``inspect.stack()`` (issue #22)."""

from __future__ import annotations

import inspect
import sys

import pytest
from pydrake.autodiffutils import AutoDiffXd
from pydrake.common import cpp_template
from pydrake.systems.framework import LeafSystem_

from powerassist.systems.ports import SystemTemplate, _module_of_caller


def _define():
    @SystemTemplate.define("Probe_", T_list=[float, AutoDiffXd])
    def Probe_(T):
        """A probe system."""

        class Impl(LeafSystem_[T]):
            def _construct(self, converter=None):
                LeafSystem_[T].__init__(self, converter)

            def _construct_copy(self, other, converter=None):
                Impl._construct(self, converter=converter)

        return Impl

    return Probe_


def test_scopes_are_pydrakes_without_inspect_stack(monkeypatch):
    def no_stack(*args, **kwargs):
        raise AssertionError("inspect.stack() called")

    monkeypatch.setattr(inspect, "stack", no_stack)
    Probe_ = _define()
    ad = Probe_[AutoDiffXd]  # instantiation: TemplateSystem._on_add makes two TemplateMethods
    assert Probe_._scope is sys.modules[__name__]  # the module that called define
    # pydrake's own lookup gives the module of TemplateSystem._on_add for its methods
    assert ad.ToScalarType._scope.__name__ == "pydrake.systems.scalar_conversion"
    assert Probe_[float]().ToAutoDiffXd() is not None
    assert cpp_template._get_module_from_stack is not _module_of_caller  # restored


@pytest.mark.parametrize("frame", [1, 2, 3])
def test_module_of_caller_is_pydrakes_lookup(frame):
    def inner():
        return _module_of_caller(frame), cpp_template._get_module_from_stack(frame)

    got, expected = inner()
    assert got is expected


@pytest.mark.parametrize("n", [1, 2, 4, 16, 17])  # each branch: one element, a few, many
@pytest.mark.parametrize("bad", [None, float("nan"), float("inf"), -float("inf")])
def test_eval_input_checks_every_element_of_any_size(n, bad):
    import numpy as np
    from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem
    from pydrake.systems.primitives import ConstantVectorSource

    from powerassist.systems.ports import eval_input

    class Sink(LeafSystem):
        def __init__(self):
            super().__init__()
            self.u = self.DeclareVectorInputPort("u", BasicVector(n))

    values = np.arange(1.0, n + 1.0)
    if bad is not None:
        values[-1] = bad  # the last element: a check of element 0 alone would miss it
    b = DiagramBuilder()
    src, sink = b.AddSystem(ConstantVectorSource(values)), b.AddSystem(Sink())
    b.Connect(src.get_output_port(), sink.u)
    d = b.Build()
    ctx = sink.GetMyContextFromRoot(d.CreateDefaultContext())
    if bad is None:
        np.testing.assert_array_equal(eval_input(sink, sink.u, ctx), values)  # same values
    else:
        with pytest.raises(ValueError, match=r"input port 'u' is not finite at t = 0 s"):
            eval_input(sink, sink.u, ctx)
