"""Study results: the ``results.json`` format, document checks and their verdicts.

Every study returns a :class:`Results` and writes ``DIR/STUDY/results.json``::

    {"study": ..., "title": ..., "metrics": {name: number | list | bool},
     "document": {name: value}, "checks": {name: {comparison, tolerance, source, note}},
     "parameters": {...}, "figures": [...], "series": [...], "version": ..., "commit": ...}

plus one CSV per plotted series (never pickle). ``document`` holds the value each checked
metric has in the documents; ``checks`` says how it is compared. The report reads only these
files, so a new study joins it without changes to the report.
"""

from __future__ import annotations

import csv
import json
import math
import subprocess
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from powerassist import __version__
from powerassist.core.atomic import atomic_open, atomic_write_text

#: How a metric is compared with its document value.
COMPARISONS = {
    "abs": "|reproduced - document| <= tolerance",
    "rel": "|reproduced - document| <= tolerance * |document|",
    "lt": "reproduced < document",
    "le": "reproduced <= document",
    "ge": "reproduced >= document",
    "increasing": "the list strictly increases",
    "equal": "reproduced == document",
    "report": "reported only; no verdict (see note)",
}


@dataclass(frozen=True)
class Check:
    """How one metric is compared with the documents.

    Attributes
    ----------
    document : Any
        The document's value (number, list or bool); ``None`` for ``"increasing"`` or
        ``"report"``.
    comparison : str
        One of :data:`COMPARISONS`.
    source : str
        Where the value comes from, e.g. ``"thesis Fig. 6.15, Sec. 6.4.1"``.
    tolerance : float, optional
        For ``"abs"`` and ``"rel"``.
    note : str
        Known deviation and why, or how the value was derived.
    says : str
        What the document says, in its words, where that differs from ``document`` (the
        target, re-derived): e.g. ``"0.6"`` for a target of 0.6022 the documents round. The
        report shows it in its own column.
    """

    document: Any
    comparison: str
    source: str
    tolerance: float | None = None
    note: str = ""
    says: str = ""

    def __post_init__(self):
        if self.comparison not in COMPARISONS:
            raise ValueError(
                f"unknown comparison {self.comparison!r}; expected one of {sorted(COMPARISONS)}"
            )
        if self.comparison in ("abs", "rel") and (self.tolerance is None or self.tolerance < 0):
            raise ValueError(f"comparison {self.comparison!r} needs a tolerance >= 0")


def verdict(value: Any, check: Check | dict) -> str:
    """``"pass"``, ``"fail"`` or ``"n/a"`` for a reproduced ``value`` against ``check``."""
    if isinstance(check, dict):
        check = Check(**check)
    cmp, doc, tol = check.comparison, check.document, check.tolerance
    if cmp == "report" or value is None:
        return "n/a"
    if cmp == "increasing":
        v = np.asarray(value, dtype=float)
        return "pass" if v.ndim == 1 and np.all(np.diff(v) > 0) else "fail"
    if cmp == "equal":
        return "pass" if value == doc else "fail"
    v = np.asarray(value, dtype=float)
    d = np.asarray(doc, dtype=float)
    if v.shape != d.shape and d.ndim > 0:
        return "fail"
    if not np.all(np.isfinite(v)):
        return "fail"
    ok = {
        "abs": lambda: np.all(np.abs(v - d) <= tol),
        "rel": lambda: np.all(np.abs(v - d) <= tol * np.abs(d)),
        "lt": lambda: np.all(v < d),
        "le": lambda: np.all(v <= d),
        "ge": lambda: np.all(v >= d),
    }[cmp]()
    return "pass" if ok else "fail"


def finite_or_none(x):
    """``x`` with every non-finite float (inf, NaN) replaced by ``None``, recursively (dicts,
    lists, tuples, numpy scalars): for values where "no bound" or "not reached" is meaningful,
    which results.json cannot hold as numbers."""
    if isinstance(x, dict):
        return {k: finite_or_none(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [finite_or_none(v) for v in x]
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float) and not np.isfinite(x):
        return None
    return x


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, np.bool_ | bool):
        return bool(x)
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.floating | float):
        xf = float(x)
        if not math.isfinite(xf):
            raise ValueError(f"results must be finite numbers; got {xf}")
        return xf
    return x


def git_commit(path: Path | None = None) -> str:
    """The git commit of the source tree (with ``+dirty`` if it has changes), or ``"unknown"``.

    An installed (non-editable) package has no checkout: it reads the commit its wheel was
    built from (``powerassist/_build_info.json``, written by setup.py's build hook).
    """
    package = Path(__file__).resolve().parent.parent
    if path is None and not (package.parent / "pyproject.toml").is_file():
        import json

        try:
            info = json.loads((package / "_build_info.json").read_text(encoding="utf-8"))
            return str(info.get("commit") or "unknown")
        except (OSError, ValueError, AttributeError):
            return "unknown"
    cwd = Path(path or Path(__file__).resolve().parent)
    try:
        sha = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=cwd, capture_output=True, text=True, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=cwd,
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return sha + ("+dirty" if dirty else "")


@dataclass
class Results:
    """What a study computed: metrics, the documents' values, parameters and plotted series.

    ``series`` maps a name to a table (column name -> 1-D array, equal lengths); each is saved as
    ``series_<name>.csv`` and is all that ``plot`` may read besides the metrics.
    """

    study: str
    title: str
    metrics: dict[str, Any]
    checks: dict[str, Check] = field(default_factory=dict)
    parameters: dict[str, Any] = field(default_factory=dict)
    series: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)
    figures: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    def __post_init__(self):
        missing = sorted(set(self.checks) - set(self.metrics))
        if missing:
            raise ValueError(f"{self.study}: checks without a metric: {missing}")

    @property
    def document(self) -> dict[str, Any]:
        """The documents' value of each checked metric."""
        return {k: c.document for k, c in self.checks.items() if c.document is not None}

    def verdicts(self) -> dict[str, str]:
        """Verdict of every checked metric."""
        return {k: verdict(self.metrics[k], c) for k, c in self.checks.items()}

    def to_json(self) -> dict[str, Any]:
        return _jsonable(
            {
                "study": self.study,
                "title": self.title,
                "metrics": self.metrics,
                "document": self.document,
                "checks": {k: c.__dict__ for k, c in self.checks.items()},
                "verdicts": self.verdicts(),
                "parameters": self.parameters,
                "figures": self.figures,
                "series": [f"series_{n}.csv" for n in self.series],
                "notes": self.notes,
                "version": __version__,
                "commit": git_commit(),
            }
        )

    def save(self, out_dir: Path, *, series: bool = True) -> Path:
        """Write ``results.json``, then the series CSVs, into ``out_dir``; return the JSON path.

        ``series=False`` rewrites ``results.json`` alone (after the figures were added to a
        results whose series are already on disk).

        Every file is written atomically (:mod:`powerassist.core.atomic`): complete or absent,
        never truncated. ``results.json`` goes first, so a full disk loses no numbers that were
        computed; a failing write raises an ``OSError`` whose message is one line naming the
        file (``cannot write DIR/results.json: No space left on device``).
        """
        out_dir = Path(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        path = out_dir / "results.json"
        atomic_write_text(path, json.dumps(self.to_json(), indent=2) + "\n")
        for name, table in self.series.items() if series else ():
            write_csv(out_dir / f"series_{name}.csv", table)
        return path

    @classmethod
    def load(cls, out_dir: Path) -> Results:
        """Read back what :meth:`save` wrote (metrics, checks, parameters and series)."""
        out_dir = Path(out_dir)
        data = json.loads((out_dir / "results.json").read_text())
        series = {
            Path(f).stem.removeprefix("series_"): read_csv(out_dir / f)
            for f in data.get("series", [])
        }
        return cls(
            study=data["study"],
            title=data.get("title", data["study"]),
            metrics=data["metrics"],
            checks={k: Check(**c) for k, c in data.get("checks", {}).items()},
            parameters=data.get("parameters", {}),
            series=series,
            figures=data.get("figures", []),
            notes=data.get("notes", []),
        )


def write_csv(path: Path, table: dict[str, np.ndarray]) -> None:
    """Write columns of equal length as a CSV with a header row (atomically)."""
    cols = {k: np.asarray(v, dtype=float).ravel() for k, v in table.items()}
    lengths = {len(v) for v in cols.values()}
    if len(lengths) > 1:
        raise ValueError(f"{path.name}: columns have different lengths {sorted(lengths)}")
    with atomic_open(path, "w", newline="") as fh:  # complete or absent, never truncated
        csv.writer(fh).writerow(cols)
        # the rows as csv.writer writes them (repr of each float: it reads back exactly;
        # rows end with \r\n), formatted a column at a time
        texts = [list(map(repr, v.tolist())) for v in cols.values()]
        fh.write("".join([",".join(row) + "\r\n" for row in zip(*texts, strict=True)]))


def read_csv(path: Path) -> dict[str, np.ndarray]:
    """Read a CSV written by :func:`write_csv`."""
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    header, body = rows[0], np.array(rows[1:], dtype=float).reshape(-1, len(rows[0]))
    return {h: body[:, i] for i, h in enumerate(header)}
