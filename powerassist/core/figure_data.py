"""Each figure's data and caption beside it: ``NAME.csv`` (what is plotted) and ``NAME.json``.

:func:`write_figure_data` is called by :func:`powerassist.core.plotting.save` for every figure,
so a reader of the report can take the numbers of any curve without re-running the study:

- ``NAME.csv``: every line and scatter of every panel in long format, columns ``panel``
  (the panel's title, or its number), ``series`` (the legend label, or ``line K``), ``x`` and
  ``y`` (in the units of the panel's axis labels);
- ``NAME.json``: the caption (the figure's title: the document's figure number and what is
  compared), each panel's title, axis labels and series, and the CSV's name.

:func:`caption_of` reads the caption back for the report.
"""

from __future__ import annotations

import csv
import io
import json
import re
from pathlib import Path

import numpy as np


def _caption(fig) -> str:
    sup = getattr(fig, "_suptitle", None)
    if sup is not None and sup.get_text().strip():
        return sup.get_text().strip()
    titles = [ax.get_title().strip() for ax in fig.axes if ax.get_title().strip()]
    return titles[0] if len(titles) == 1 else ""


def _series(ax):
    """``(label, x, y)`` of the lines and scatters of one axes."""
    out = []
    for k, line in enumerate(ax.get_lines()):
        label = line.get_label()
        if not label or label.startswith("_"):
            label = f"line {k}"
        x, y = (np.asarray(v, dtype=float).ravel() for v in line.get_data(orig=False))
        if x.size:
            out.append((label, x, y))
    for k, coll in enumerate(ax.collections):
        offsets = np.asarray(coll.get_offsets(), dtype=float)
        if offsets.ndim == 2 and offsets.shape[1] == 2 and offsets.shape[0] > 0:
            label = coll.get_label()
            if not label or label.startswith("_"):
                label = f"points {k}"
            out.append((label, offsets[:, 0], offsets[:, 1]))
    return out


def _column(v: np.ndarray) -> list[str]:
    """``repr`` of each value (the shortest string that reads back exactly); "" where not finite."""
    out = list(map(repr, v.tolist()))
    for i in np.flatnonzero(~np.isfinite(v)).tolist():
        out[i] = ""
    return out


def write_figure_data(fig, png_path) -> tuple[Path, Path]:
    """Write ``NAME.csv`` and ``NAME.json`` beside ``png_path`` for ``fig``; return both paths.

    Both are written atomically (complete or absent; a full disk is one line naming the file).
    """
    from powerassist.core.atomic import atomic_open, atomic_write_text

    png_path = Path(png_path)
    csv_path, json_path = png_path.with_suffix(".csv"), png_path.with_suffix(".json")
    panels = []
    with atomic_open(csv_path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["panel", "series", "x", "y"])
        for i, ax in enumerate(fig.axes):
            if not ax.get_visible():
                continue
            name = " ".join(ax.get_title().split()) or f"panel {i}"
            series = _series(ax)
            for label, x, y in series:
                # the quoted "panel,series," once per series, then the rows as csv.writer
                # would write them (its default dialect ends rows with \r\n)
                buf = io.StringIO()
                csv.writer(buf).writerow([name, label, ""])
                prefix = buf.getvalue()[:-2]  # "panel,series," without the row's end
                n = min(x.size, y.size)
                fh.write(
                    "".join(
                        [
                            f"{prefix}{a},{b}\r\n"
                            for a, b in zip(_column(x[:n]), _column(y[:n]), strict=True)
                        ]
                    )
                )
            panels.append(
                {
                    "panel": name,
                    "xlabel": ax.get_xlabel(),
                    "ylabel": ax.get_ylabel(),
                    "series": [label for label, _, _ in series],
                }
            )
    meta = {
        "figure": png_path.name,
        "caption": " ".join(_caption(fig).split()),
        "compared": _compared(panels),
        "data": csv_path.name,
        "results": "results.json",
        "panels": panels,
    }
    atomic_write_text(json_path, json.dumps(meta, indent=2, ensure_ascii=False) + "\n")
    return csv_path, json_path


def _compared(panels: list[dict], most: int = 8) -> str:
    """What a figure compares, from its legend labels and panel titles."""

    def unique(items):
        seen = []
        for it in items:
            it = it.strip()  # mathtext kept: the report renders it
            if it and it not in seen:
                seen.append(it)
        return seen

    generic = re.compile(r"^(line|points|panel) \d+$")
    curves = unique(c for p in panels for c in p["series"] if not generic.match(c))
    titles = unique(p["panel"] for p in panels if not generic.match(p["panel"]))
    parts = []
    if curves:
        parts.append(
            "Curves: " + ", ".join(curves[:most]) + (", ..." if len(curves) > most else "")
        )
    if len(titles) > 1:
        parts.append(
            "Panels: " + "; ".join(titles[:most]) + ("; ..." if len(titles) > most else "")
        )
    return ". ".join(parts)


_GREEK = {
    "alpha": "α",
    "beta": "β",
    "gamma": "γ",
    "delta": "δ",
    "Delta": "Δ",
    "epsilon": "ε",
    "zeta": "ζ",
    "theta": "θ",
    "lambda": "λ",
    "mu": "μ",
    "pi": "π",
    "rho": "ρ",
    "sigma": "σ",
    "tau": "τ",
    "phi": "φ",
    "omega": "ω",
    "Omega": "Ω",
    "infty": "∞",
    "leq": "≤",
    "geq": "≥",
    "le": "≤",
    "ge": "≥",
    "pm": "±",
    "times": "×",
    "cdot": "·",
    "circ": "°",
    "approx": "≈",
}


def plain_text(text: str) -> str:
    """A matplotlib mathtext label as readable Unicode text (for captions in HTML/Markdown).

    ``"Bode of $K\\,L(e^{j\\omega T})$"`` -> ``"Bode of K L(e^(jωT))"``;
    ``"$\\mathrm{VG}_{max}$"`` -> ``"VG_max"``. Text outside ``$...$`` is kept as it is.
    """

    def convert(m: re.Match) -> str:
        s = m.group(1)
        s = re.sub(r"\\(?:mathrm|mathit|mathbf|text|operatorname)\{([^{}]*)\}", r"\1", s)
        s = re.sub(r"\\[,;:! ]", " ", s)
        s = re.sub(r"\\([A-Za-z]+) ?", lambda g: _GREEK.get(g.group(1), g.group(1)), s)
        s = re.sub(
            r"\^\{([^{}]*)\}",
            lambda g: "^" + (g.group(1) if len(g.group(1)) == 1 else f"({g.group(1)})"),
            s,
        )
        s = re.sub(r"_\{([^{}]*)\}", r"_\1", s)
        return s.replace("{", "").replace("}", "")

    return re.sub(r"\$([^$]*)\$", convert, text)


def caption_of(png_path) -> str:
    """The caption recorded beside a figure (its ``.json``), with what it compares, or ``""``.

    Mathtext (``$...$``) is kept as the figure has it; the report renders it
    (:func:`powerassist.app.report.render_math`), :func:`plain_text` gives a plain version.
    """
    meta_path = Path(png_path).with_suffix(".json")
    try:
        meta = json.loads(meta_path.read_text())
    except (OSError, ValueError):
        return ""
    caption = str(meta.get("caption", ""))
    compared = str(meta.get("compared", ""))
    if caption and compared:
        return f"{caption.rstrip('.')}. {compared}."
    return caption or compared
