"""Helpers shared by the project's Drake systems: checked input reads and error context."""

from __future__ import annotations

from contextlib import contextmanager

import numpy as np

from powerassist.core.validation import values_of


def system_label(system) -> str:
    """``"Name (ClassName)"`` for error messages."""
    name = system.get_name()
    cls = type(system).__name__
    return f"{name} ({cls})" if name else cls


def eval_input(system, port, context) -> np.ndarray:
    """Evaluate a vector input port and check that it is connected and finite.

    Raises
    ------
    ValueError
        Naming the system, the port, the simulation time and the bad values.
    """
    if not port.HasValue(context):
        raise ValueError(f"{system_label(system)}: input port '{port.get_name()}' is not connected")
    value = port.Eval(context)
    vals = values_of(value)
    if not np.all(np.isfinite(vals)):
        raise ValueError(
            f"{system_label(system)}: input port '{port.get_name()}' is not finite at "
            f"t = {values_of(context.get_time()):.6g} s: {vals}"
        )
    return value


@contextmanager
def errors_named(system, context, what: str):
    """Re-raise ``ValueError`` from the math with the system, the time and ``what`` it was doing."""
    try:
        yield
    except ValueError as err:
        raise ValueError(
            f"{system_label(system)} at t = {values_of(context.get_time()):.6g} s, {what}: {err}"
        ) from err
