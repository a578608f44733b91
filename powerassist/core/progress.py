"""Progress bars that belong on a terminal, and stay out of logs and pipes.

:func:`progress` is ``tqdm`` with the project's rules:

- on a terminal (standard error is a TTY), an ordinary tqdm bar;
- elsewhere (a pipe, a CI log, a file), no carriage-return updates: at most one line per 10 %
  of the total (a start line, one per tenth, a last line), each ending in a newline;
- with ``POWERASSIST_QUIET=1`` (``powerassist --quiet``, inherited by worker processes), none.

Bars always go to standard error, never into a command's results on standard output.
"""

from __future__ import annotations

import os
import re
import sys

from tqdm import tqdm

#: Set to "1" by ``powerassist --quiet``: no progress bars, no notes.
QUIET_ENV = "POWERASSIST_QUIET"

_ANSI = re.compile(r"\x1b\[[0-9;]*[A-Za-z]")
_COUNT = re.compile(r"\b\d+/\d*\b|\b\d+(?=\w* \[)")


def quiet() -> bool:
    """True when ``--quiet`` asked for errors only."""
    return os.environ.get(QUIET_ENV) == "1"


def _isatty(stream) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):
        return False


class _LineWriter:
    """A file for tqdm off a terminal: each refresh becomes one line, no ``\\r``."""

    def __init__(self, stream):
        self._stream = stream
        self._last = None

    def write(self, text: str) -> None:
        line = _ANSI.sub("", text).replace("\r", "").strip()
        if not line:
            return
        count = _COUNT.search(line)
        key = count.group(0) if count else line
        if key != self._last:  # tqdm repeats the last count on close
            self._stream.write(line + "\n")
            self._last = key

    def flush(self) -> None:
        self._stream.flush()


class _Bar(tqdm):
    """tqdm without its monitor thread: a process with a second Python thread cannot fork
    its helpers (:mod:`powerassist.core.parallel`, :mod:`powerassist.core.supervise`), and
    these bars refresh by count anyway."""

    monitor_interval = 0


def progress(iterable=None, *, total=None, file=None, **kwargs) -> tqdm:
    """A tqdm bar under the rules of this module; arguments as for ``tqdm``.

    Parameters
    ----------
    iterable : iterable, optional
        What to iterate over (its ``len`` is the total when it has one).
    total : int, optional
        The number of steps, when ``iterable`` has no length or is None.
    file : stream, optional
        Default standard error.
    **kwargs
        Passed to ``tqdm`` (``desc``, ``unit``, ``initial``, ``leave``, ``disable``, ...).
    """
    stream = sys.stderr if file is None else file
    if quiet():
        kwargs["disable"] = True
    if _isatty(stream) or kwargs.get("disable"):
        return _Bar(iterable, total=total, file=stream, **kwargs)
    if total is None and iterable is not None:
        try:
            total = len(iterable)
        except TypeError:
            total = None
    step = max(1, -(-int(total) // 10)) if total else 1
    kwargs.setdefault("ascii", True)
    kwargs.setdefault("ncols", 80)
    kwargs.pop("dynamic_ncols", None)
    return _Bar(
        iterable,
        total=total,
        file=_LineWriter(stream),
        miniters=step,  # at most one refresh per tenth of the total
        mininterval=0,
        maxinterval=float("inf"),  # no refresh by time in between
        **kwargs,
    )
