"""Input checks shared by the numeric functions and the Drake systems.

Every check raises ``ValueError`` with a message that names the offending argument, what was
expected and what was received, so that bad input never turns into NaN further down.
"""

from __future__ import annotations

import numpy as np


def values_of(x) -> np.ndarray:
    """Return the float values of ``x``: an array of float or of AutoDiffXd alike."""
    arr = np.asarray(x)
    if arr.dtype == object:
        flat = [v.value() if hasattr(v, "value") else float(v) for v in arr.ravel()]
        return np.asarray(flat, dtype=float).reshape(arr.shape)
    return arr.astype(float, copy=False)


def as_array(x, name: str, last_dim: int | None = None) -> np.ndarray:
    """Return ``x`` as an array (float, or object for AutoDiffXd), checked finite and shaped.

    Parameters
    ----------
    x : array_like
        The input.
    name : str
        Name used in error messages, e.g. ``"joint_torque"``.
    last_dim : int, optional
        Required size of the last axis (e.g. 2 for ``(..., 2)``); ``None`` accepts any shape.
    """
    arr = np.asarray(x)
    if arr.dtype != object:
        if not np.issubdtype(arr.dtype, np.number) or np.issubdtype(arr.dtype, np.complexfloating):
            raise ValueError(f"{name} must be real numbers; got dtype {arr.dtype}")
        arr = arr.astype(float, copy=False)
    if last_dim is not None and (arr.ndim == 0 or arr.shape[-1] != last_dim):
        raise ValueError(f"{name} must have shape (..., {last_dim}); got shape {arr.shape}")
    vals = values_of(arr)
    bad = ~np.isfinite(vals)
    if bad.any():
        idx = tuple(int(i) for i in np.argwhere(bad)[0])
        raise ValueError(
            f"{name} must be finite; got {vals[idx]} at index {idx} ({int(bad.sum())} bad values)"
        )
    return arr


def positive(x, name: str, size: int | None = None) -> np.ndarray:
    """Return ``x`` as a float array of strictly positive, finite values."""
    arr = as_array(x, name)
    if size is not None and arr.shape != (size,):
        raise ValueError(f"{name} must have shape ({size},); got shape {arr.shape}")
    vals = values_of(arr)
    if (vals <= 0).any():
        i = int(np.argmax(vals <= 0))
        raise ValueError(f"{name} must be > 0; got {vals.ravel()[i]} at index {i}")
    return arr


def _range_text(lo, hi, lo_open, hi_open) -> str:
    if lo is not None and hi is not None:
        return f"in {'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"
    if lo is not None:
        return f"{'>' if lo_open else '>='} {lo:g}"
    if hi is not None:
        return f"{'<' if hi_open else '<='} {hi:g}"
    return "(any finite value)"


def in_range(
    value,
    name: str,
    lo: float | None = None,
    hi: float | None = None,
    *,
    lo_open: bool = False,
    hi_open: bool = False,
    unit: str = "",
) -> float:
    """Return ``value`` as a float if it is a finite real number within the range, else raise.

    The ``ValueError`` names the parameter, the allowed range (with ``unit``) and the value,
    e.g. ``DoorApparatus.home_angle_deg must be a finite number in [15, 110] deg; got nan``.
    """
    rng = _range_text(lo, hi, lo_open, hi_open) + (f" {unit}" if unit else "")
    if isinstance(value, bool | np.bool_) or not isinstance(value, int | float | np.number):
        raise ValueError(f"{name} must be a finite number {rng}; got {value!r}")
    x = float(value)
    ok = np.isfinite(x)
    if ok and lo is not None:
        ok = x > lo if lo_open else x >= lo
    if ok and hi is not None:
        ok = x < hi if hi_open else x <= hi
    if not ok:
        raise ValueError(f"{name} must be a finite number {rng}; got {x:g}")
    return x


def point(value, name: str, size: int = 2, unit: str = "m") -> tuple[float, ...]:
    """Return ``value`` as a tuple of ``size`` finite floats, else a ``ValueError`` naming it."""
    try:
        vals = tuple(value)
    except TypeError:
        vals = None
    if vals is None or isinstance(value, str) or len(vals) != size:
        raise ValueError(
            f"{name} must be {size} finite numbers ({unit}); got {value!r}"
            + (f" of length {len(vals)}" if vals is not None and not isinstance(value, str) else "")
        )
    return tuple(in_range(v, f"{name}[{i}]", unit=unit) for i, v in enumerate(vals))


def whole_number(value, name: str, allowed=None, lo: int | None = None) -> int:
    """Return ``value`` as an int (not a bool or float), in ``allowed`` or ``>= lo``."""
    if isinstance(value, bool | np.bool_) or not isinstance(value, int | np.integer):
        raise ValueError(f"{name} must be a whole number (int); got {value!r}")
    n = int(value)
    if allowed is not None and n not in allowed:
        raise ValueError(f"{name} must be one of {tuple(allowed)}; got {n}")
    if lo is not None and n < lo:
        raise ValueError(f"{name} must be >= {lo}; got {n}")
    return n
