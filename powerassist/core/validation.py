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
