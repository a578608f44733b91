"""Helpers shared by the project's Drake systems: checked input reads and error context."""

from __future__ import annotations

import inspect
import math
import sys
import threading
from contextlib import contextmanager

import numpy as np
from pydrake.common import cpp_template as _cpp_template
from pydrake.systems.scalar_conversion import TemplateSystem

from powerassist.core.validation import values_of


def _module_of_caller(frame: int = 2):
    """The module of the frame ``frame`` levels up: pydrake's ``_get_module_from_stack`` without
    ``inspect.stack()``.

    pydrake 1.58 (``pydrake/common/cpp_template.py``) finds a template's scope with
    ``inspect.getmodule(inspect.stack()[frame][0])``: ``inspect.stack()`` reads the source lines
    of every frame on the stack and ``getmodule`` scans ``sys.modules``, 34 ms a call (measured,
    CPU time: 58 calls, 1.95 s of the 6.2 s of ``analyze("low", validate=False)``, most of them
    from ``TemplateSystem._on_add``, two ``TemplateMethod`` per instantiation). The frame is the
    same (``sys._getframe(frame)`` here is ``inspect.stack()[frame][0]`` there) and so is its
    module, read from the frame's globals. Upstream: an ``inspect.stack(0)`` or
    ``sys._getframe`` there would do the same.
    """
    f = sys._getframe(frame)
    return sys.modules.get(f.f_globals.get("__name__")) or inspect.getmodule(f)


_LOOKUP_LOCK = threading.RLock()


@contextmanager
def _fast_module_lookup():
    """Within the block pydrake's template classes look their scope up by
    :func:`_module_of_caller` (the scope argument of ``TemplateMethod`` cannot be passed
    through ``TemplateSystem._on_add``)."""
    with _LOOKUP_LOCK:
        old = _cpp_template._get_module_from_stack
        _cpp_template._get_module_from_stack = _module_of_caller
        try:
            yield
        finally:
            _cpp_template._get_module_from_stack = old


class SystemTemplate(TemplateSystem):
    """Drake's ``TemplateSystem`` whose instantiations read well in ``help()`` and errors.

    Drake names an instantiation ``DoorPlant_𝓣float𝓤``, leaves its docstring empty and its
    constructor as ``(*args, **kwargs)``. Defined through this class instead, every
    instantiation gets

    - the name ``DoorPlant`` for the first (default, float) scalar type and the Python
      expression ``DoorPlant_[AutoDiffXd]`` for the others;
    - the docstring of the function the template is defined with (ports and units);
    - the signature of its ``_construct`` without ``converter``.

    Use it exactly like ``TemplateSystem``::

        @SystemTemplate.define("DoorPlant_", T_list=[float, AutoDiffXd])
        def DoorPlant_(T):
            \"\"\"Docstring with Ports and units.\"\"\"
            ...

        DoorPlant = DoorPlant_[None]
    """

    @classmethod
    def define(cls, name, T_list=None, T_pairs=None, *args, scope=None, **kwargs):
        if scope is None:
            scope = _module_of_caller()  # the module that calls define
        decorate = super().define(name, T_list, T_pairs, *args, scope=scope, **kwargs)

        def decorator(instantiation_func):
            template = decorate(instantiation_func)
            template.__doc__ = inspect.getdoc(instantiation_func) or ""
            return template

        return decorator

    def _on_add(self, param, cls, skip_rename):
        with _fast_module_lookup():  # its TemplateMethods would call inspect.stack()
            cls = super()._on_add(param, cls, skip_rename)
        (T,) = param
        base = self.name[:-1] if self.name.endswith("_") else self.name
        default = T is self.param_list[0][0]
        readable = base if default else f"{self.name}[{getattr(T, '__name__', T)}]"
        cls.__name__ = cls.__qualname__ = readable
        if not cls.__doc__:
            cls.__doc__ = self.__doc__
        construct = inspect.signature(cls._construct)
        cls.__signature__ = construct.replace(
            parameters=[
                p for name, p in construct.parameters.items() if name not in ("self", "converter")
            ]
        )
        return cls


def system_label(system) -> str:
    """``"Name (ClassName)"`` for error messages."""
    name = system.get_name()
    cls = type(system).__name__
    return f"{name} ({cls})" if name else cls


def _unconnected(system, port) -> ValueError:
    return ValueError(f"{system_label(system)}: input port '{port.get_name()}' is not connected")


def _not_finite(system, port, context, vals) -> ValueError:
    return ValueError(
        f"{system_label(system)}: input port '{port.get_name()}' is not finite at "
        f"t = {values_of(context.get_time()):.6g} s: {vals}"
    )


_FLOAT64 = np.dtype(np.float64)


def eval_input(system, port, context) -> np.ndarray:
    """Evaluate a vector input port and check that it is connected and finite.

    Raises
    ------
    ValueError
        Naming the system, the port, the simulation time and the bad values.
    """
    if not port.HasValue(context):
        raise _unconnected(system, port)
    value = port.Eval(context)
    if type(value) is np.ndarray and value.dtype is _FLOAT64:
        # float: the values are the array itself (values_of's astype(float, copy=False)); one
        # element is checked by math.isfinite (np.all(np.isfinite(...)): 9 us a call, measured)
        n = value.size
        if n == 1:
            if math.isfinite(value[0]):
                return value
        elif n <= 16 and value.ndim == 1:
            # a few elements (the arm's 2-6): Python floats through math.isfinite, 0.6 us for 4
            # against 2.7 us for np.isfinite(...).all() (measured); the same verdict
            if all(map(math.isfinite, value.tolist())):
                return value
        elif np.isfinite(value).all():
            return value
        raise _not_finite(system, port, context, value)
    vals = values_of(value)
    if not np.all(np.isfinite(vals)):
        raise _not_finite(system, port, context, vals)
    return value


def eval_scalar(system, port, context):
    """Element 0 of a vector input port, checked as :func:`eval_input` checks the port.

    ``eval_input(system, port, context)[0]`` for every port size and scalar type, with the same
    errors; a float port is read through its ``BasicVector`` (no array copy), so the value is
    a Python float (the same double ``eval_input(...)[0]`` gives as ``numpy.float64``). For a
    port of size 1 (the door loop's ports) only that element is checked, as before; a longer
    port is read and checked whole by :func:`eval_input`.
    """
    if port.size() == 1:
        try:
            x = port.EvalBasicVector(context).GetAtIndex(0)
        except RuntimeError:
            if not port.HasValue(context):
                raise _unconnected(system, port) from None
            raise
        if type(x) is float and math.isfinite(x):
            return x
    return eval_input(system, port, context)[0]


@contextmanager
def errors_named(system, context, what: str):
    """Re-raise ``ValueError`` from the math with the system, the time and ``what`` it was doing."""
    try:
        yield
    except ValueError as err:
        raise ValueError(
            f"{system_label(system)} at t = {values_of(context.get_time()):.6g} s, {what}: {err}"
        ) from err
